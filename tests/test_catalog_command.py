"""``graspgmm catalog`` and :mod:`graspgmm.parallel`: Ray tasks give the plain commands' bytes,
a killed catalogue resumes, and bad objects fail alone."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from graspgmm.catalog import (
    CatalogError,
    ObjectOptions,
    load_index,
    load_planner,
    read_object_options,
    resolve_objects,
)
from graspgmm.cli import main
from graspgmm.parallel import ClusterError, map_unordered, ray_tasks

ray = pytest.importorskip("ray")
# Ray's workers cannot import this test module by name: send its functions by value.
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
#: Small sizes: two objects in a few minutes on two cores.
CANDIDATES = "200"
SIZES = [
    "--candidates",
    CANDIDATES,
    "--queries",
    "20",
    "--lift-queries",
    "4",
    "--success-queries",
    "20",
    "--k-range",
    "2:3",
    "--landing-queries",
    "40",
    "--lift-prune-queries",
    "0",
    "--seed",
    "3",
]


def _square(_state, x: int) -> int:
    return x * x


def _exit_worker(_state, x: int) -> int:
    os._exit(1)  # the worker process dies, as when its node goes away


def _catalog(out: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "graspgmm",
        "catalog",
        "sphere",
        "cylinder",
        "--hand",
        "barrett",
        "--out",
        str(out),
        "--num-cpus",
        "2",
        "--no-progress",
        *SIZES,
        *extra,
    ]


@pytest.mark.slow
def test_ray_chunks_equal_local_ones_and_a_lost_worker_is_a_cluster_error(tmp_path):
    from graspgmm.generation.lattice import LatticeTask
    from graspgmm.generation.runner import run

    task = LatticeTask("barrett", "sphere", 1.0, 60)
    kw = dict(seed=4, chunk_size=20, progress=False)
    run(task, 60, tmp_path / "one.npz", workers=1, **kw)
    with ray_tasks(num_cpus=2):
        run(task, 60, tmp_path / "ray.npz", workers=1, **kw)
        assert sorted(map_unordered(_square, range(7))) == [x * x for x in range(7)]
        with pytest.raises(ClusterError, match="Ray lost a chunk"):
            list(map_unordered(_exit_worker, [1]))
    assert (tmp_path / "one.npz").read_bytes() == (tmp_path / "ray.npz").read_bytes()
    assert sorted(map_unordered(_square, range(5), workers=2)) == [0, 1, 4, 9, 16]


@pytest.mark.slow
def test_killed_catalogue_resumes_to_the_plain_commands_bytes(tmp_path):
    out = tmp_path / "cat"
    proc = subprocess.Popen(
        _catalog(out),
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its local Ray's processes die with it (killpg below)
    )
    # Killed once the first step of an object is done: the rest must resume.
    deadline = time.time() + 600
    while time.time() < deadline and not list((out / "state").glob("*.generate.json")):
        time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = subprocess.run(_catalog(out, "--json"), env=ENV, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    index = json.loads(done.stdout)
    assert index == load_index(out)
    assert [e["name"] for e in index["objects"]] == ["sphere", "cylinder"]
    assert all(e["status"] == "done" for e in index["objects"])
    figures = index["objects"][0]["figures"]
    assert 0 <= figures["success_rate"] <= 1 and figures["queries"] == 20

    # The plain commands with the same seeds write the same dataset and model.
    plain = tmp_path / "plain"
    plain.mkdir()
    for name in ("sphere", "cylinder"):
        data, model = plain / f"{name}.npz", plain / f"{name}.json"
        gen = ["generate", "--hand", "barrett", "--object", name, "--candidates", CANDIDATES]
        assert main([*gen, "--seed", "3", "--workers", "1", "--out", str(data)]) == 0
        fit = [
            "fit",
            str(data),
            "--out",
            str(model),
            "--seed",
            "3",
            "--workers",
            "1",
            *("--success-queries", "20", "--k-range", "2:3", "--landing-queries", "40"),
            *("--lift-prune-queries", "0", "--no-progress"),
        ]
        assert main(fit) == 0
        assert data.read_bytes() == (out / "data" / f"{name}.npz").read_bytes()
        assert model.read_bytes() == (out / "models" / f"{name}.json").read_bytes()

    # A second run skips everything; the catalogue plans like its own models.
    again = subprocess.run(_catalog(out), env=ENV, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr[-2000:]
    planner = load_planner(out)
    assert sorted(planner.names) == ["cylinder", "sphere"]
    import graspgmm

    own = graspgmm.Planner.load(out / "models" / "sphere.json")
    pose = np.array([0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0])
    ident = np.array([0.0, 0, 0, 0, 0, 0, 1])
    a, b = planner.plan(pose, "sphere", ident), own.plan(pose, ident)
    np.testing.assert_array_equal(a.hand_pose, b.hand_pose)


def test_objects_resolve_from_names_files_and_folders(tmp_path):
    import trimesh

    folder = tmp_path / "meshes"
    folder.mkdir()
    trimesh.creation.box((0.05, 0.05, 0.05)).export(folder / "box.stl")
    trimesh.creation.icosphere(radius=0.03).export(folder / "ball.obj")
    (folder / "notes.txt").write_text("not a mesh")
    objs = resolve_objects(["sphere", str(folder)], {"box": ObjectOptions(scale=2.0)})
    assert [o.name for o in objs] == ["sphere", "ball", "box"]
    assert objs[0].builtin and not objs[1].builtin
    assert objs[2].options.scale == 2.0 and Path(objs[2].source).is_absolute()
    with pytest.raises(CatalogError, match="two objects are named 'box'"):
        resolve_objects([str(folder), str(folder / "box.stl")])
    with pytest.raises(CatalogError, match="neither a built-in object"):
        resolve_objects(["no_such_thing"])
    with pytest.raises(CatalogError, match="'mug', which is not an object here"):
        resolve_objects(["sphere"], {"mug": ObjectOptions()})
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(CatalogError, match="a folder without meshes"):
        resolve_objects([str(empty)])


def test_options_file_is_checked_key_by_key(tmp_path):
    good = tmp_path / "o.toml"
    good.write_text("[shoe]\nscale = 0.001\ncandidates = 12000\napproach = true\n")
    assert read_object_options(good) == {
        "shoe": ObjectOptions(scale=0.001, candidates=12000, approach=True)
    }
    js = tmp_path / "o.json"
    js.write_text(json.dumps({"mug": {"aim": "surface"}}))
    assert read_object_options(js)["mug"].aim == "surface"
    for text, message in [
        ("[shoe]\nsize = 3\n", "shoe.size: unknown option"),
        ('[shoe]\ncandidates = "many"\n', "shoe.candidates: expected int"),
        ("[shoe]\ncandidates = true\n", "shoe.candidates: expected int"),
        ("[shoe]\nscale = -1.0\n", "shoe.scale: must be positive"),
        ("shoe = 3\n", "shoe: expected a table"),
        ("[shoe\n", "cannot read the options file"),
    ]:
        good.write_text(text)
        with pytest.raises(CatalogError, match=message):
            read_object_options(good)


def test_bad_mesh_fails_alone_and_bad_input_exits_2(tmp_path, capsys):
    broken = tmp_path / "broken.stl"
    broken.write_text("solid nothing\nendsolid nothing\n")
    out = tmp_path / "cat"
    code = main(
        [
            "catalog",
            str(broken),
            "--hand",
            "barrett",
            "--out",
            str(out),
            "--no-ray",
            "--workers",
            "1",
            "--no-progress",
            *SIZES,
        ]
    )
    err = capsys.readouterr().err
    assert code == 1
    entry = load_index(out)["objects"][0]
    assert entry["status"] == "failed" and "broken" in entry["error"]
    assert "graspgmm catalog: broken: failed:" in err
    # A 2 mm sphere: the generator finds a few pinches, too few to fit; the entry says why.
    (tmp_path / "tiny.json").write_text(json.dumps({"sphere": {"scale": 0.02}}))
    args = ["--no-ray", "--workers", "1", "--no-progress", *SIZES]
    opts = ["--options", str(tmp_path / "tiny.json")]
    assert main(["catalog", "sphere", "--hand", "barrett", "--out", str(out), *opts, *args]) == 1
    tiny = {e["name"]: e for e in load_index(out)["objects"]}["sphere"]
    assert tiny["status"] == "failed" and "too small or too large" in tiny["error"], tiny
    capsys.readouterr()
    assert main(["catalog", "nothing_here", "--hand", "barrett", "--out", str(out)]) == 2
    assert "neither a built-in object" in capsys.readouterr().err
    (tmp_path / "other.json").write_text("{}")
    with pytest.raises(CatalogError, match="not a catalogue index"):
        load_index(tmp_path / "other.json")
    (out / "catalog.json").write_text(json.dumps({"format": "graspgmm-catalog-1", "hand": "x"}))
    code = main(["catalog", "sphere", "--hand", "barrett", "--out", str(out), "--no-ray"])
    assert code == 2 and "a catalogue of hand 'x'" in capsys.readouterr().err


def test_unreachable_cluster_exits_3_in_seconds(tmp_path, capsys):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "cat"
    args = ["catalog", "sphere", "--hand", "barrett", "--out", str(out), "--no-progress"]
    t0 = time.perf_counter()
    assert main([*args, "--ray-address", f"127.0.0.1:{port}"]) == 3
    assert time.perf_counter() - t0 < 60  # not the minutes ray.init would retry for
    err = capsys.readouterr().err
    assert f"cannot reach the Ray cluster at 127.0.0.1:{port}" in err and "\n" not in err.strip()
