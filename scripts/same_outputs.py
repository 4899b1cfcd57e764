"""Same seeds, same outputs: run two small rows end to end and compare two such runs.

A restructuring of the package must not change what it computes. This script runs the command
line on one Barrett row and one iCub row at small sizes (generate, fit with K chosen by simulated
success, evaluate with the lift test) and writes every output into one folder; ``compare`` then
checks two folders file by file.

    python scripts/same_outputs.py run OUT            # this checkout, as installed
    python scripts/same_outputs.py run OUT --pythonpath OTHER/python
    python scripts/same_outputs.py compare A B        # exit 1 and name what differs
    python scripts/same_outputs.py check BASE_REV     # both in one go (git worktree of BASE_REV)

Datasets and models must be byte-identical. Evaluation JSON is compared after removing the
wall-clock fields (:data:`WALL_CLOCK_KEYS`), which no two runs share, with the paths into each
run's folder made relative. Model files may differ in
their declared format version alone when ``--format-bump`` is given (a format bump changes that
field and nothing else).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# Keys whose values are measured times (timing_stats and per-step seconds).
WALL_CLOCK_KEYS = frozenset(
    {
        "plan_time_us",
        "plan_time_ns",
        "time_us",
        "timing",
        "plan_timing",
        "core_timing",
        "seconds",
        "wall_seconds",
        "elapsed_s",
        "fit_seconds",
        "sweep_seconds",
        "success_seconds",
    }
)
VERSION_KEYS = ("schema_version", "format_version", "manifest_version")

# (name, generate args, fit args, evaluate args): small sizes, every step seeded.
ROWS = (
    (
        "barrett_cylinder",
        "--hand barrett --object cylinder --candidates 300 --seed 3",
        "--components success --k-range 2:6 --k-step 2 --success-queries 30 "
        "--landing-queries 60 --lift-prune-queries 20 --seed 1",
        "--queries 80 --seed 5 --lift-queries 8",
    ),
    (
        "icub_cylinder",
        "--hand icub --object cylinder --candidates 240 --seed 2",
        "--components 3 --encoding axis_angle --seed 1",
        "--queries 24 --seed 5 --lift-queries 3",
    ),
)


def _graspgmm(args: str, env: dict, stdout=None) -> None:
    cmd = [sys.executable, "-m", "graspgmm", *args.split()]
    print("+ graspgmm", args, flush=True)
    subprocess.run(cmd, env=env, check=True, stdout=stdout, cwd=env.get("SAME_OUTPUTS_CWD"))


def run(
    out: Path,
    pythonpath: str | None,
    workers: int,
    rows: tuple[str, ...] = (),
    reuse_data: bool = False,
) -> None:
    """Write the dataset, model and evaluation JSON of every row (or of ``rows``) into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath + os.pathsep + env.get("PYTHONPATH", "")
        env["SAME_OUTPUTS_CWD"] = str(Path(pythonpath).parent)
    common = f"--workers {workers} --no-progress"
    for name, gen, fit, ev in ROWS:
        if rows and name not in rows:
            continue
        data, model = out / f"{name}.npz", out / f"{name}.json"
        if not (reuse_data and data.is_file()):
            _graspgmm(f"generate {gen} {common} --out {data}", env)
        _graspgmm(f"fit {data} {fit} {common} --out {model}", env)
        with open(out / f"{name}.eval.json", "w") as f:
            _graspgmm(f"evaluate {model} {ev} {common} --json", env, stdout=f)


def _strip(x, drop_versions: bool, folder: str = ""):
    """``x`` without wall-clock fields (and version fields), with paths into the run's folder
    made relative: two runs write into two folders."""
    if isinstance(x, str) and folder and x.startswith(folder):
        return x[len(folder) :]
    if isinstance(x, dict):
        return {
            k: _strip(v, drop_versions, folder)
            for k, v in x.items()
            if k not in WALL_CLOCK_KEYS
            and not k.endswith(("_seconds", "_us", "_ns"))
            and not (drop_versions and k in VERSION_KEYS)
        }
    if isinstance(x, list):
        return [_strip(v, drop_versions, folder) for v in x]
    return x


def compare(a: Path, b: Path, format_bump: bool) -> list[str]:
    """The names of the outputs that differ between runs ``a`` and ``b``."""
    diffs = []
    for name, *_ in ROWS:
        for suffix in (".npz", ".json", ".eval.json"):
            fa, fb = a / f"{name}{suffix}", b / f"{name}{suffix}"
            if not fa.is_file() or not fb.is_file():
                diffs.append(f"{name}{suffix}: missing")
                continue
            if suffix == ".npz":
                same = fa.read_bytes() == fb.read_bytes()
            elif suffix == ".json" and not format_bump:
                same = fa.read_bytes() == fb.read_bytes()
            else:
                bump = format_bump and suffix == ".json"
                ja = _strip(json.loads(fa.read_text()), bump, str(a))
                jb = _strip(json.loads(fb.read_text()), bump, str(b))
                same = ja == jb
            if not same:
                diffs.append(f"{name}{suffix}: differs")
    return diffs


def check(base: str, workers: int, format_bump: bool) -> int:
    """Run ``base`` (a git revision) and this checkout, then compare."""
    tmp = Path(tempfile.mkdtemp(prefix="same-outputs-"))
    tree = tmp / "base"
    subprocess.run(
        ["git", "-C", str(REPO), "worktree", "add", "--detach", str(tree), base], check=True
    )
    try:
        target = os.environ.get("CARGO_TARGET_DIR", str(REPO / "target" / "same-outputs"))
        subprocess.run(
            ["cargo", "build", "--release", "-p", "pygrasp", "--target-dir", target],
            cwd=tree,
            check=True,
        )
        shutil.copy(
            Path(target) / "release" / "lib_core.so", tree / "python/graspgmm/_core.abi3.so"
        )
        run(tmp / "a", str(tree / "python"), workers)
        run(tmp / "b", None, workers)
        diffs = compare(tmp / "a", tmp / "b", format_bump)
    finally:
        subprocess.run(
            ["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)], check=False
        )
    for d in diffs:
        print(d)
    print("same outputs" if not diffs else f"{len(diffs)} outputs differ ({tmp})")
    return 1 if diffs else 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("out", type=Path)
    r.add_argument("--pythonpath", default=None)
    r.add_argument("--rows", default="", help="comma-separated row names (default: all)")
    r.add_argument("--reuse-data", action="store_true", help="keep the datasets a run left in OUT")
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    k = sub.add_parser("check")
    k.add_argument("base")
    for q in (r, k):
        q.add_argument("--workers", type=int, default=2)
    for q in (c, k):
        q.add_argument("--format-bump", action="store_true")
    args = p.parse_args()
    if args.cmd == "run":
        rows = tuple(filter(None, args.rows.split(",")))
        run(args.out, args.pythonpath, args.workers, rows, args.reuse_data)
        return 0
    if args.cmd == "compare":
        diffs = compare(args.a, args.b, args.format_bump)
        for d in diffs:
            print(d)
        print("same outputs" if not diffs else f"{len(diffs)} outputs differ")
        return 1 if diffs else 0
    return check(args.base, args.workers, args.format_bump)


if __name__ == "__main__":
    sys.exit(main())
