"""Bad input to every subcommand: exit 2, one line on stderr, no traceback, nothing written.

Each case runs ``graspgmm.cli.main`` in a fresh output folder and compares the folder's
contents before and after; one case runs through a real ``python -m graspgmm`` process. The
output paths are checked before any work, so none of these runs generates, fits or evaluates.
"""

from __future__ import annotations

import os
import pickle
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import graspgmm
from graspgmm import cli, outputs
from graspgmm.dataset import (
    ARRAYS,
    FORMAT_VERSION,
    HAND_COLUMNS,
    DatasetError,
    GraspDataset,
    GraspRecord,
)
from graspgmm.extras import EXTRAS, MissingExtraError, require

REPO = Path(__file__).resolve().parents[1]


def _barrett_grasps(n: int, hand: str = "barrett") -> GraspDataset:
    """``n`` Barrett-shaped grasps on a 9 cm shell (random but valid), metadata naming ``hand``."""
    rng = np.random.default_rng(3)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    quat = Rotation.random(n, random_state=4).as_quat()
    spread = rng.uniform(0.5, 2.5, n)
    recs = [
        GraspRecord(
            hand_pose=np.r_[0.09 * d[i], quat[i]],
            joints=spread[i : i + 1],
            joint_angles=np.r_[spread[i], np.zeros(7)],
            contact_points=np.zeros((3, 3)),
            contact_normals=np.tile([0.0, 0, 1], (3, 1)),
            epsilon=0.1,
            quality_q=0.01,
        )
        for i in range(n)
    ]
    meta = {
        "format_version": FORMAT_VERSION,
        "hand": "barrett",
        "object": "sphere",
        "object_source": "builtin:sphere",
        "scale": 1.0,
        "seed": 0,
        "output_joints": ["bh_f1_spread"],
    }
    ds = GraspDataset.from_records(recs, meta, 1, 8)
    # The check is what is under test: mislabel the dataset after it.
    ds.metadata = dict(meta, hand=hand)
    return ds


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """Input files shared by the cases: a dataset, its model, and broken files."""
    d = tmp_path_factory.mktemp("inputs")
    data = d / "data.npz"
    _barrett_grasps(80).save(data)
    model = d / "model.json"
    argv = ["fit", str(data), "--out", str(model), "--components", "2", "--no-geometry"]
    assert cli.main([*argv, "--no-progress"]) == 0
    (d / "binary.json").write_bytes(np.random.default_rng(0).bytes(3000))
    (d / "random.npz").write_bytes(np.random.default_rng(1).bytes(3000))
    np.save(d / "array.npy", np.zeros(3))
    os.replace(d / "array.npy", d / "array.npz")
    mislabelled = d / "icub_named.npz"
    _barrett_grasps(40, hand="icub").save(mislabelled)
    return {
        "data": data,
        "model": model,
        "binary": d / "binary.json",
        "random": d / "random.npz",
        "array": d / "array.npz",
        "icub_named": mislabelled,
    }


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


#: (id, argv with {out} for the output folder and {name} for an input, text the error holds).
#: In {out}, ``a_file`` is a file and ``a_dir`` a folder before every run.
CASES = [
    # generate: a folder as the dataset, missing or non-folder parents (today: after the run,
    # or a traceback)
    (
        "generate-out-is-dir",
        "generate --hand barrett --object sphere --candidates 3 --out {out}/a_dir",
        "is a folder",
    ),
    (
        "generate-parent-missing",
        "generate --hand barrett --object sphere --candidates 3 --out {out}/no/x.npz",
        "does not exist",
    ),
    (
        "generate-parent-is-file",
        "generate --hand barrett --object sphere --candidates 3 --out {out}/a_file/x.npz",
        "is not a folder",
    ),
    (
        "generate-parts-is-file",
        "generate --hand barrett --object sphere --candidates 3 --out {out}/a_file_parts",
        "parts folder",
    ),
    (
        "generate-negative-friction",
        "generate --hand barrett --object sphere --candidates 3 --out {out}/x.npz --mu -1",
        "friction -1",
    ),
    # fit
    ("fit-out-is-dir", "fit {data} --out {out}/a_dir --components 2", "is a folder"),
    (
        "fit-parent-missing",
        "fit {data} --out {out}/nonexistent/x/m.json --components 2",
        "does not exist",
    ),
    (
        "fit-plots-is-file",
        "fit {data} --out {out}/m.json --components 2 --plots {out}/a_file",
        "not a folder",
    ),
    (
        "fit-train-set-is-dir",
        "fit {data} --out {out}/a_dir_train.json --components 2 --min-quality-quantile 0.5",
        "is a folder",
    ),
    ("fit-random-bytes", "fit {random} --out {out}/m.json", "not an npz file"),
    ("fit-npy-as-npz", "fit {array} --out {out}/m.json", "not an npz file"),
    (
        "fit-hand-mismatch",
        "fit {icub_named} --out {out}/m.json --components 2 --no-geometry",
        "'icub' hand",
    ),
    ("fit-negative-seed", "fit {data} --out {out}/m.json --seed -1", "integer >= 0"),
    # evaluate
    ("evaluate-binary-model", "evaluate {binary} --dataset {data}", "binary.json"),
    (
        "evaluate-out-is-file",
        "evaluate {model} --dataset {data} --queries 2 --workers 1 --out {out}/a_file",
        "not a folder",
    ),
    (
        "evaluate-out-parent-missing",
        "evaluate {model} --dataset {data} --queries 2 --workers 1 --out {out}/no/rep",
        "does not exist",
    ),
    ("evaluate-max-attempts-17", "evaluate {model} --max-attempts 17", "1..16"),
    ("evaluate-max-attempts-0", "evaluate {model} --max-attempts 0", "1..16"),
    # table
    (
        "table-out-is-file",
        "table --out {out}/a_file --rows barrett_sphere --report-only",
        "not a folder",
    ),
    ("table-parent-missing", "table --out {out}/no/t --rows barrett_sphere", "does not exist"),
    (
        "table-docs-is-dir",
        "table --out {out}/t --rows barrett_sphere --write-docs --docs {out}/a_dir",
        "is a folder",
    ),
    # demo
    ("demo-out-is-file", "demo --out {out}/a_file", "not a folder"),
    ("demo-parent-missing", "demo --out {out}/no/demo", "does not exist"),
    ("demo-bad-size", "demo --out {out}/demo --candidates 0", "positive"),
    # bench
    ("bench-negative-seed", "bench --seed -1", "integer >= 0"),
    ("bench-bad-batch", "bench --batch x", "positive integer"),
]


def _argv(template: str, out: Path, inputs: dict[str, Path]) -> list[str]:
    names = {k: str(v) for k, v in inputs.items()}
    return template.format(out=out, **names).split()


def _run_main(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:  # argparse's usage errors
        return int(exc.code)


def _outdir(tmp_path: Path) -> Path:
    out = tmp_path / "out"
    out.mkdir()
    (out / "a_file").write_text("keep me\n")
    (out / "a_file_parts.parts").write_text("a file where the parts folder goes\n")
    (out / "a_dir").mkdir()
    (out / "a_dir_train.train.npz").mkdir()
    return out


@pytest.mark.parametrize("template, needle", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_each_subcommand_refuses_bad_input_in_one_line(
    template, needle, inputs, tmp_path, capsys, monkeypatch
):
    out = _outdir(tmp_path)
    before = _tree(out)
    monkeypatch.chdir(out)
    code = _run_main(_argv(template, out, inputs))
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    command = template.split()[0]
    assert lines[0].startswith(f"graspgmm {command}: error: "), err
    assert needle in lines[0]
    assert "Traceback" not in err
    assert _tree(out) == before
    assert (out / "a_file").read_text() == "keep me\n"


#: (subcommand argv, the module made unimportable, the extra the message names).
MISSING = [
    ("bench", "gmr", "bench"),
    ("generate --hand barrett --object sphere --candidates 3 --out {out}/x.npz", "pybullet", "sim"),
    ("generate --hand icub --object cuboid --starts 3 --out {out}/x.npz", "icub_models", "icub"),
    ("fit {data} --out {out}/m.json", "sklearn", "fit"),
    ("fit {data} --out {out}/m.json --no-geometry --components 2", "trimesh", "sim"),
    ("evaluate {model}", "pybullet", "sim"),
    ("evaluate {model}", "matplotlib", "fit"),
    ("table --out {out}/t", "sklearn", "fit"),
    ("demo --out {out}/d", "coacd", "sim"),
]


@pytest.mark.parametrize("template, module, extra", MISSING)
def test_a_missing_extra_is_named_with_its_pip_command(
    template, module, extra, inputs, tmp_path, capsys, monkeypatch
):
    out = _outdir(tmp_path)
    before = _tree(out)
    monkeypatch.setitem(sys.modules, module, None)
    code = _run_main(_argv(template, out, inputs))
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1, err
    assert f"pip install 'graspgmm[{extra}]'" in err
    assert "Traceback" not in err
    assert _tree(out) == before


def test_an_unexpected_error_keeps_its_traceback(monkeypatch, inputs, tmp_path):
    """A bug (here a KeyError inside the handler) is not dressed up as bad input."""
    import graspgmm.commands.fit as fit_command

    def broken(args):
        raise KeyError("a bug")

    monkeypatch.setattr(fit_command, "run", broken)
    with pytest.raises(KeyError, match="a bug"):
        cli.main(
            ["fit", str(inputs["data"]), "--out", str(tmp_path / "m.json"), "--components", "2"]
        )


def test_a_value_error_inside_a_dependency_is_a_bug(capsys):
    """A plain ValueError raised by numpy is not one of our checks: it keeps its traceback."""
    try:
        np.zeros(3).reshape(2)
    except ValueError as exc:
        assert cli.user_error(exc) is None
    try:
        raise ValueError("a check of ours")
    except ValueError as exc:
        assert cli.user_error(exc) is None  # raised in the tests, not in the package
    assert cli.user_error(DatasetError("x")) == "x"
    assert cli.user_error(graspgmm.ModelError("y")) == "y"
    assert cli.user_error(FileNotFoundError(2, "No such file", "m.json")).endswith("'m.json'")


def test_bad_input_through_a_real_process_is_one_line(inputs, tmp_path):
    out = _outdir(tmp_path)
    before = _tree(out)
    res = subprocess.run(
        [sys.executable, "-m", "graspgmm", "fit", str(inputs["data"]), "--out", str(out / "a_dir")],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and res.stderr.startswith("graspgmm fit: error: ")
    assert "is a folder" in res.stderr and "Traceback" not in res.stderr
    assert res.stdout == ""
    assert _tree(out) == before


def test_version_is_the_installed_one(capsys):
    from importlib import metadata

    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"graspgmm {metadata.version('graspgmm')}"


# ------------------------------------------------------------ extras


def test_require_names_the_extra_and_the_pip_command(monkeypatch):
    require("fit")  # installed here
    monkeypatch.setitem(sys.modules, "sklearn", None)
    with pytest.raises(MissingExtraError) as exc:
        require("fit", what="graspgmm fit")
    e = exc.value
    assert isinstance(e, ImportError) and e.name == "sklearn" and e.extra == "fit"
    assert str(e) == (
        "graspgmm fit needs scikit-learn, not installed (the 'fit' extra): "
        "pip install 'graspgmm[fit]'"
    )
    again = pickle.loads(pickle.dumps(e))
    assert type(again) is MissingExtraError and str(again) == str(e) and again.extra == "fit"
    monkeypatch.setitem(sys.modules, "gmr", None)
    with pytest.raises(MissingExtraError, match=r"^gmr is not installed .*graspgmm\[bench\]"):
        require("bench")
    require("bench", "scipy")  # only the modules named are checked
    with pytest.raises(KeyError):
        require("no-such-extra")
    assert set(EXTRAS) == {"sim", "fit", "icub", "bench", "view", "ray"}


_HEAVY = ("scipy", "sklearn", "pybullet", "trimesh", "matplotlib", "tqdm", "gmr")


def test_planning_imports_nothing_heavy(inputs):
    """A controller that only plans needs numpy and the core: none of the extras load."""
    code = f"""
import sys
import numpy as np
import graspgmm
planner = graspgmm.Planner.load({str(inputs["model"])!r})
grasp = planner.plan(np.array([0.1, 0, 0, 0, 0, 0, 1.0]), np.array([0, 0, 0, 0, 0, 0, 1.0]))
assert np.all(np.isfinite(grasp.hand_pose))
import graspgmm.extras, graspgmm.outputs, graspgmm.dataset, graspgmm.cli
print(",".join(m for m in {_HEAVY!r} if m in sys.modules))
"""
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == ""


def test_the_cli_runs_on_a_planning_only_install(tmp_path):
    """With every extra unimportable, --version works and each subcommand names its extra."""
    blocked = (
        "scipy",
        "sklearn",
        "pybullet",
        "trimesh",
        "matplotlib",
        "tqdm",
        "gmr",
        "coacd",
        "viser",
    )
    code = f"""
import sys
for m in {blocked!r}:
    sys.modules[m] = None
from graspgmm.cli import main
try:
    main(["--version"])
except SystemExit as exc:
    assert exc.code == 0
codes = [main(argv) for argv in (["bench"], ["evaluate", "m.json"], ["demo"], ["fit", "d.npz",
    "--out", "m.json"], ["generate", "--hand", "barrett", "--object", "sphere", "--candidates",
    "3", "--out", "x.npz"], ["table"], ["view", "m.json"])]
print(codes)
"""
    res = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines()[0].startswith("graspgmm ")
    assert res.stdout.splitlines()[1] == "[2, 2, 2, 2, 2, 2, 2]"
    errs = res.stderr.strip().splitlines()
    assert len(errs) == 7 and "Traceback" not in res.stderr
    extras = ("bench", "sim", "sim", "fit", "sim", "sim", "view")
    for line, extra in zip(errs, extras, strict=True):
        assert line.endswith(f"pip install 'graspgmm[{extra}]'"), line
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------ datasets and writers


def test_hand_columns_are_the_hands():
    from graspgmm.hands import get_hand

    for name, (outs, n_all) in HAND_COLUMNS.items():
        hand = get_hand(name)
        assert tuple(hand.output_joints) == outs and len(hand.joint_names) == n_all


def test_a_dataset_must_have_the_columns_of_the_hand_it_names(tmp_path):
    ds = _barrett_grasps(5)
    with pytest.raises(DatasetError, match="'icub' hand"):
        GraspDataset(**{k: getattr(ds, k) for k in ARRAYS}, metadata=_meta(ds, "icub"))
    # An unknown hand has nothing to check against.
    GraspDataset(**{k: getattr(ds, k) for k in ARRAYS}, metadata=_meta(ds, "other"))


def _meta(ds: GraspDataset, hand: str) -> dict:
    return dict(ds.metadata, hand=hand)


def test_atomic_path_removes_its_temp_file_on_failure(tmp_path):
    target = tmp_path / "f.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), outputs.atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp != target
        tmp.write_text("half")
        raise RuntimeError("the writer failed")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]
    # Two writers of one target get two temp files.
    with outputs.atomic_path(target) as a, outputs.atomic_path(target) as b:
        assert a != b
        a.write_text("a")
        b.write_text("b")
    assert target.read_text() == "a"  # the last rename wins
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]
    # The permissions of a plain write, not mkstemp's 0600.
    mask = os.umask(0o022)
    os.umask(mask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~mask


def test_dataset_save_goes_through_unique_temp_names(tmp_path, monkeypatch):
    """A failed save leaves neither a temp file nor a changed dataset."""
    ds = _barrett_grasps(5)
    path = tmp_path / "d.npz"
    ds.save(path)
    first = path.read_bytes()

    def failing_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="No space"):
        _barrett_grasps(7).save(path)
    monkeypatch.undo()
    assert path.read_bytes() == first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz"]
