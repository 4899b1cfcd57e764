"""Shared pytest configuration."""

import pytest
from hypothesis import settings

# Property tests explore the same examples on every run and machine, so that a CI result
# reproduces bit for bit; widen the search locally with --hypothesis-seed or another profile.
settings.register_profile("deterministic", derandomize=True, database=None, deadline=None)
settings.load_profile("deterministic")


@pytest.fixture(scope="session")
def tiny_cylinder_model(tmp_path_factory):
    """A real tiny model with geometry, for the viewer's tests: 300 Barrett/cylinder lattice
    candidates, K = 6 (about 20 s)."""
    from graspgmm.cli import main

    d = tmp_path_factory.mktemp("tiny_model")
    data, model = d / "cyl.npz", d / "cyl.json"
    gen = ["generate", "--hand", "barrett", "--object", "cylinder", "--candidates", "300"]
    assert main([*gen, "--out", str(data), "--seed", "1", "--no-progress"]) == 0
    assert main(["fit", str(data), "--out", str(model), "--components", "6", "--no-progress"]) == 0
    return model
