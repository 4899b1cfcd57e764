"""`graspgmm demo` end to end on small sizes: every stage runs and the report shows its figures."""

from __future__ import annotations

import re

import numpy as np
import pytest

import graspgmm
from graspgmm.cli import main


@pytest.mark.slow
def test_demo_writes_a_report(tmp_path) -> None:
    out = tmp_path / "demo"
    code = main(
        [
            "demo",
            "--out",
            str(out),
            "--candidates",
            "900",
            "--queries",
            "100",
            "--workers",
            "1",
            "--no-progress",
        ]
    )
    assert code == 0
    report = (out / "report.md").read_text()
    for image in re.findall(r"\]\((\w+\.png)\)", report):
        assert (out / image).stat().st_size > 1000, image
    assert {"training_grasps.png", "planned_grasps.png", "k_sweep.png", "model_slice.png"} <= set(
        re.findall(r"\]\((\w+\.png)\)", report)
    )
    model = graspgmm.GmmModel.load(out / "model.json")
    assert model.metadata["hand"] == "barrett" and model.metadata["training_size"] > 0
    assert "projected onto a component" in report
    assert model.geometry is not None  # as `graspgmm fit` writes it


@pytest.mark.slow
def test_demo_on_a_mesh_path_plans_with_the_geometry_check(tmp_path) -> None:
    """An absolute mesh path names the files by its stem; the README's ten lines on the demo's
    model give a checked grasp (collision_free a bool, a finite clearance)."""
    import trimesh

    mesh = tmp_path / "meshes" / "ball.stl"
    mesh.parent.mkdir()
    trimesh.creation.icosphere(subdivisions=3, radius=0.045).export(mesh)
    out = tmp_path / "demo"
    argv = ["demo", "--out", str(out), "--object", str(mesh.resolve()), "--candidates", "600"]
    argv += ["--queries", "20", "--components", "auto", "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    assert (out / "barrett_ball.npz").is_file()
    assert "# graspgmm demo: Barrett hand, ball" in (out / "report.md").read_text()
    planner = graspgmm.Planner.load(out / "model.json")
    object_pose = np.array([0.5, 0.0, 0.1, 0, 0, 0, 1.0])
    hand_pose = np.array([0.5, 0.1, 0.4, 1.0, 0, 0, 0])
    grasp = planner.plan(hand_pose, object_pose)
    assert grasp.collision_free in (True, False)
    assert np.isfinite(grasp.clearance) and grasp.attempts >= 1


def test_demo_rejects_bad_sizes(capsys) -> None:
    assert main(["demo", "--candidates", "0"]) == 2
    assert "positive" in capsys.readouterr().err
