# The two commands of the README: `make demo` and `make test`. Both install what they need.
PYTHON ?= python3
PIP ?= $(PYTHON) -m pip
STAMP := .setup-stamp

.PHONY: setup demo test test-rust test-python lint bench fuzz clean

# System packages, then the package itself in editable mode (this builds the Rust extension in
# release mode) with the test and iCub extras.
$(STAMP): pyproject.toml Cargo.toml crates/gmm-core/Cargo.toml crates/pygrasp/Cargo.toml
	bash scripts/install-system-deps.sh
	# --no-build-isolation below applies to the dependencies too: cyipopt builds from source and
	# needs Cython, setuptools and numpy in this environment.
	$(PIP) install -q --upgrade "maturin>=1.5,<2.0" "cython>=3.0" "setuptools>=64" wheel "numpy>=1.24"
	$(PIP) install -q --no-build-isolation -e ".[dev,icub]"
	touch $(STAMP)

setup: $(STAMP)

# The main job: generate Barrett grasps on the bundled ashtray, fit, plan and render
# (demo-out/report.md), then a 1 kHz planning loop from Rust (crates/gmm-core/examples).
demo: setup
	$(PYTHON) -m graspgmm demo --out demo-out
	cargo run --release -q -p gmm-core --example control_loop -- --seconds 3

lint: setup
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -- -D warnings
	ruff check python tests benches
	ruff format --check python tests benches

test-rust:
	cargo test -p gmm-core

test-python: setup
	# Rebuild the extension if the Rust sources changed since setup.
	$(PIP) install -q --no-build-isolation -e ".[dev,icub]"
	$(PYTHON) -m pytest

test: setup lint test-rust test-python

bench: setup
	cargo bench -p gmm-core --bench planner
	$(PYTHON) benches/bench_python.py

# The loader and planner fuzz harness (crates/gmm-core/examples/fuzz.rs): FUZZ_INPUTS seeded
# inputs; prints inputs, accepted, rejected by error kind, panics and NaN answers.
FUZZ_INPUTS ?= 1000000
FUZZ_SEED ?= 1
fuzz:
	nice -n 10 cargo run --release -q -p gmm-core --example fuzz -- --inputs $(FUZZ_INPUTS) --seed $(FUZZ_SEED)

clean:
	rm -rf target $(STAMP) python/graspgmm/_core*.so
