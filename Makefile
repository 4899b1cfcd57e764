# The two commands of the README: `make demo` and `make test`. Both install what they need.
PYTHON ?= python3
PIP ?= $(PYTHON) -m pip
STAMP := .setup-stamp
# Every Python package the tests and the demo run on, pinned (`make lock` refreshes it).
LOCK := requirements/lock.txt
UV_VERSION := 0.13.15

.PHONY: setup demo test test-rust test-python lint bench bench-bound fuzz lock wheel wheel-check same-outputs clean

# System packages, then the package itself in editable mode (this builds the Rust extension in
# release mode) with every extra, all at the versions of $(LOCK).
$(STAMP): pyproject.toml Cargo.toml crates/gmm-core/Cargo.toml crates/pygrasp/Cargo.toml $(LOCK)
	bash scripts/install-system-deps.sh
	# --no-build-isolation below applies to the dependencies too: cyipopt builds from source and
	# needs Cython, setuptools and numpy in this environment.
	$(PIP) install -q -c $(LOCK) maturin cython setuptools wheel ziglang numpy
	$(PIP) install -q --no-build-isolation -c $(LOCK) -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

# Re-resolve $(LOCK) from pyproject.toml's ranges and requirements/build.in: the newest releases
# for CPython 3.11 on x86-64 Linux. Run the tests on the result before committing it.
lock:
	$(PIP) install -q "uv==$(UV_VERSION)"
	$(PYTHON) -m uv pip compile pyproject.toml requirements/build.in --all-extras \
		--python-version 3.11 --python-platform x86_64-unknown-linux-gnu -o $(LOCK)

# The main job: generate Barrett grasps on the bundled ashtray, fit, plan and render
# (demo-out/report.md), then the core's 1 kHz planning loop on that model, from the extension
# the setup built (gmm_core::control_loop; the Rust example is the same loop), then the
# moving-object demo on it (demo-out/moving.md: replanning at 1 kHz against 10 Hz and one plan).
demo: setup
	$(PYTHON) -m graspgmm demo --out demo-out
	$(PYTHON) -m graspgmm loop demo-out/model.json --seconds 3
	$(PYTHON) -m graspgmm demo --moving --out demo-out

lint: setup
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -- -D warnings
	ruff check python tests benches
	ruff format --check python tests benches

test-rust:
	cargo test -p gmm-core

test-python: setup
	# Rebuild the extension if the Rust sources changed since setup.
	$(PIP) install -q --no-build-isolation -c $(LOCK) -e ".[dev]"
	$(PYTHON) -m pytest

test: setup lint test-rust test-python wheel-check

# Same seeds, same outputs as the revision BASE: one Barrett and one iCub row at small sizes
# (generate, fit by success, evaluate), compared file by file (scripts/same_outputs.py; about
# 20 min on two cores). FORMAT_BUMP=1 when BASE wrote an older model schema version.
BASE ?= HEAD
same-outputs: setup
	$(PYTHON) scripts/same_outputs.py check $(BASE) $(if $(FORMAT_BUMP),--format-bump,)

# A manylinux wheel (zig links against an old glibc, so it installs on any current Linux).
wheel: setup
	$(PYTHON) -m maturin build --release --zig --compatibility manylinux2014 -o dist

# The wheel installs into a fresh venv with numpy alone and plans there.
wheel-check: wheel
	bash scripts/check-wheel.sh dist $(LOCK)

bench: setup
	cargo bench -p gmm-core --bench planner
	$(PYTHON) benches/bench_python.py

# The timing bound on every Table I row (docs/timing.md): inputs from benches/prepare_bound.py
# (models fitted at fixed K, evaluator queries; TABLE=a graspgmm table --out folder to reuse its
# datasets, GRASPIT=the GraspIt! meshes for those rows), then 10M checked and unchecked calls per
# row; the README's timing table is rewritten from the run.
BOUND_DIR ?= target/bench-bound
bench-bound: setup
	$(PYTHON) benches/prepare_bound.py --out $(BOUND_DIR) $(if $(TABLE),--table $(TABLE),) \
		$(if $(GRASPIT),--graspit-dir $(GRASPIT),--rows table)
	GRASPGMM_BOUND_DIR=$(abspath $(BOUND_DIR)) GRASPGMM_BOUND_README=$(abspath README.md),$(abspath docs/timing.md) \
		cargo bench -p gmm-core --bench bound

# The loader and planner fuzz harness (crates/gmm-core/examples/fuzz.rs): FUZZ_INPUTS seeded
# inputs; prints inputs, accepted, rejected by error kind, panics and NaN answers.
FUZZ_INPUTS ?= 1000000
FUZZ_SEED ?= 1
fuzz:
	nice -n 10 cargo run --release -q -p gmm-core --example fuzz -- --inputs $(FUZZ_INPUTS) --seed $(FUZZ_SEED)

clean:
	rm -rf target dist $(STAMP) python/graspgmm/_core*.so
