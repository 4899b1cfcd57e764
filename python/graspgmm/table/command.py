"""``graspgmm table``'s command line: its options, and the handler that runs the table and
writes its files."""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

import graspgmm
from graspgmm.argtypes import (
    add_workers,
    fraction,
    k_range,
    nonneg_int,
    positive_float,
    positive_int,
)
from graspgmm.pipeline import STEPS
from graspgmm.selection import (
    DEFAULT_LANDING_QUERIES,
    DEFAULT_SUCCESS_K_RANGE,
    DEFAULT_SUCCESS_K_STEP,
    DEFAULT_SUCCESS_QUERIES,
)
from graspgmm.table.markdown import (
    HANDS_PAGE,
    TABLE_I_PAGE,
    check_markers,
    docs_page,
    render_page,
    render_readme,
    splice,
)
from graspgmm.table.options import (
    DEFAULT_LIFT_QUERIES,
    DEFAULT_QUERIES,
    TableOptions,
    repo_root,
)
from graspgmm.table.records import write_records
from graspgmm.table.rows import DEFAULT_STARTS, TableError, resolve_rows
from graspgmm.table.run import build_table

__all__ = ["add_arguments", "options_from_args", "run_cli", "write_outputs"]


def write_outputs(out_dir: str | os.PathLike, results: Sequence, opts: TableOptions) -> list[Path]:
    """Write ``results.md`` (the whole results page), ``readme.md`` (the README's result
    table), ``table.csv`` and ``table.json`` into ``out_dir``."""
    from graspgmm.outputs import write_text

    out = Path(out_dir)
    write_text(out / "results.md", render_page(results, opts))
    write_text(out / "readme.md", render_readme(results, opts) + "\n")
    return [out / "results.md", out / "readme.md", *write_records(out, results, opts)]


def _components(text: str) -> str:
    if text in ("success", "auto", "cv", "bic") or (text.isdigit() and int(text) > 0):
        return text
    raise argparse.ArgumentTypeError(f"expected success, auto, cv, bic or K > 0, got {text!r}")


def _hand_file(text: str) -> str:
    """``--hand``: a hand file's absolute path (its content is checked when the table runs)."""
    from graspgmm.hands import hand_ref, is_hand_file

    if not is_hand_file(text):
        raise argparse.ArgumentTypeError(f"expected a hand file (.toml or .json), got {text!r}")
    return hand_ref(text)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``graspgmm table``."""
    p.add_argument(
        "--out",
        type=Path,
        default=Path("table-out"),
        metavar="DIR",
        help="working folder: data/, models/, eval/, state/, results.md, table.csv, "
        "table.json (default table-out; created if missing, its parent must exist); a rerun "
        "resumes from it",
    )
    p.add_argument(
        "--rows",
        default="all",
        metavar="LIST",
        help="comma-separated rows or groups: all (default), table (Table I's six), "
        "icub, barrett (built-in objects), graspit (the Barrett's GraspIt! rows), panda, pr2, "
        "grippers (both grippers' rows), a row name such as barrett_shoe, or "
        "<hand>_<built-in object> (hand barrett, icub, panda or pr2)",
    )
    p.add_argument(
        "--hand",
        action="append",
        default=[],
        type=_hand_file,
        metavar="FILE",
        help="a hand file (docs/hand-format.md) whose rows --rows may name as "
        "<its name>_<built-in object>, e.g. my_gripper_shoe; repeatable",
    )
    p.add_argument(
        "--queries",
        type=positive_int,
        default=DEFAULT_QUERIES,
        help=f"evaluation queries per row (default {DEFAULT_QUERIES})",
    )
    p.add_argument(
        "--starts",
        type=positive_int,
        default=None,
        help=f"IPOPT starts per iCub row (default {DEFAULT_STARTS})",
    )
    p.add_argument(
        "--candidates",
        type=positive_int,
        default=None,
        metavar="N",
        help="lattice candidates for every Barrett row, the Barrett generator's size "
        "knob (default: per row, 4,000-20,000)",
    )
    p.add_argument(
        "--candidates-scale",
        type=positive_float,
        default=1.0,
        metavar="F",
        help="factor on the rows' default candidates (default 1)",
    )
    p.add_argument(
        "--components",
        type=_components,
        default="success",
        metavar="success|auto|cv|bic|K",
        help="K rule (default success: every K of the sweep is evaluated in the "
        "simulator on --success-queries queries and the best kept)",
    )
    p.add_argument(
        "--success-queries",
        type=positive_int,
        default=DEFAULT_SUCCESS_QUERIES,
        help=f"queries per K with --components success (default {DEFAULT_SUCCESS_QUERIES})",
    )
    p.add_argument(
        "--landing-queries",
        type=nonneg_int,
        default=DEFAULT_LANDING_QUERIES,
        metavar="N",
        help="with --components success: queries per round of the landing pruning (the "
        "components whose planned grasps succeed less than 80%% of the time are dropped; "
        f"default {DEFAULT_LANDING_QUERIES}, 0: off)",
    )
    p.add_argument(
        "--lift-prune-queries",
        type=nonneg_int,
        default=None,
        metavar="N",
        help="with --components success: after the landing pruning, lift-test the planned "
        "grasps of N more held-out queries and drop the components whose grasps hold less "
        "often than --lift-min-hold (default: the row's hand file's [fit] "
        "lift_prune_queries, 600 for the Barrett and 200 for the iCub, whose lift test is "
        "3-4 times slower; 0: off)",
    )
    p.add_argument(
        "--lift-min-hold",
        type=fraction,
        default=None,
        metavar="F",
        help="with --components success: the share of a component's planned grasps that must "
        "hold in the lift pruning (default: 0.5 on the Barrett rows, 0.75 on the iCub rows)",
    )
    p.add_argument(
        "--lift-rounds",
        type=positive_int,
        default=None,
        metavar="N",
        help="with --components success: the lift pruning's most rounds, each on fresh "
        "queries and run only while the previous one dropped components (default: 1 on the "
        "Barrett rows, 2 on the iCub rows)",
    )
    p.add_argument(
        "--k-range",
        type=k_range,
        default=DEFAULT_SUCCESS_K_RANGE,
        metavar="LO:HI",
        help="sweep range of the K choice (default 10:160)",
    )
    p.add_argument(
        "--k-step",
        type=positive_int,
        default=DEFAULT_SUCCESS_K_STEP,
        help="sweep step (default 10)",
    )
    p.add_argument(
        "--encoding",
        choices=graspgmm.ENCODINGS,
        default="rot6",
        help="orientation encoding (default rot6)",
    )
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of every step (default 0)")
    p.add_argument(
        "--sigma",
        type=positive_float,
        default=None,
        help="planner threshold (default: with --components success, chosen by success at "
        "the chosen K and stored in the model; else 1)",
    )
    p.add_argument(
        "--lift-queries",
        type=nonneg_int,
        default=DEFAULT_LIFT_QUERIES,
        help=f"lift-tested queries per evaluation (default {DEFAULT_LIFT_QUERIES}; "
        "≈ 0.5 s each per method)",
    )
    p.add_argument(
        "--validated-baseline",
        action="store_true",
        help="the checked evaluation also judges the nearest validated training grasp "
        "(graspgmm evaluate --validated-baseline; about 24 executions per training grasp)",
    )
    p.add_argument(
        "--trust-samples",
        type=nonneg_int,
        default=0,
        metavar="N",
        help="last step of each fit: per-component trust radii from N grasps per component and "
        "radius (graspgmm fit --trust-samples; default 0: off, one sigma)",
    )
    add_workers(p, "worker processes for every step")
    p.add_argument(
        "--graspit-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="folder of the GraspIt! STL files (ashtray.stl, shoe.stl, airplane_p51.stl); "
        "without it the GraspIt! rows are skipped with a note",
    )
    p.add_argument(
        "--write-docs",
        action="store_true",
        help=f"write the results page whole from this run (docs/{TABLE_I_PAGE.file} when a row "
        f"is of the paper's hands, else docs/{HANDS_PAGE.file}) and splice the README's "
        "result table from it",
    )
    p.add_argument(
        "--docs",
        type=Path,
        default=None,
        metavar="FILE",
        help="the results page --write-docs writes (default: the repository's "
        f"docs/{TABLE_I_PAGE.file} or docs/{HANDS_PAGE.file}, by the rows)",
    )
    p.add_argument(
        "--readme",
        type=Path,
        default=None,
        metavar="FILE",
        help="the README --write-docs splices the result table into, between "
        f"{TABLE_I_PAGE.begin} and {TABLE_I_PAGE.end} (or {HANDS_PAGE.begin} and "
        f"{HANDS_PAGE.end}; default: the repository's README.md)",
    )
    p.add_argument(
        "--report-only",
        action="store_true",
        help="run no step: write the table from what --out already holds",
    )
    p.add_argument(
        "--rerun",
        type=_rerun,
        default=(),
        metavar="STEP",
        help="run STEP again in every selected row even when its output is up to date, and "
        "every step after it (steps: " + ", ".join(STEPS) + "; e.g. --rerun evaluate "
        "re-measures both evaluations with the installed code after an upgrade, from the "
        "folder's datasets and models); finished steps are otherwise skipped whatever the "
        "code version",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def _rerun(text: str) -> tuple[str, ...]:
    steps = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [s for s in steps if s not in STEPS]
    if bad or not steps:
        raise argparse.ArgumentTypeError(f"expected steps among {', '.join(STEPS)}, got {text!r}")
    return steps


def options_from_args(args: argparse.Namespace) -> TableOptions:
    """:class:`TableOptions` from the parsed CLI options."""
    return TableOptions(
        queries=args.queries,
        starts=args.starts,
        candidates=args.candidates,
        candidates_scale=args.candidates_scale,
        components=args.components,
        success_queries=args.success_queries,
        landing_queries=args.landing_queries,
        lift_prune_queries=args.lift_prune_queries,
        lift_min_hold=args.lift_min_hold,
        lift_rounds=args.lift_rounds,
        k_range=tuple(args.k_range),
        k_step=args.k_step,
        encoding=args.encoding,
        seed=args.seed,
        sigma=args.sigma,
        lift_queries=args.lift_queries,
        validated_baseline=args.validated_baseline,
        trust_samples=args.trust_samples,
        workers=args.workers,
        graspit_dir=args.graspit_dir,
        progress=not args.no_progress,
        report_only=args.report_only,
        rerun=tuple(args.rerun),
    )


def run_cli(args: argparse.Namespace) -> int:
    """The ``graspgmm table`` handler: exit 0, or 1 when a selected row could not run.

    The working folder and, with ``--write-docs``, the docs files are checked before any row
    runs."""
    from graspgmm.hands import BUILTIN_HANDS, get_hand
    from graspgmm.outputs import check_dir, check_file, write_text

    hands = {}
    for ref in args.hand:
        hand = get_hand(ref)  # a bad file: HandFileError, one line and exit 2
        if hand.name in BUILTIN_HANDS or hand.name in hands:
            raise TableError(f"--hand {ref}: its name {hand.name!r} is taken; rename the hand")
        hands[hand.name] = hand.ref
    rows = resolve_rows(args.rows, hands)
    opts = options_from_args(args)
    check_dir(args.out, "table folder")
    doc = readme = None
    if args.write_docs:
        page = docs_page(rows)
        doc = args.docs if args.docs is not None else repo_root() / "docs" / page.file
        readme = args.readme if args.readme is not None else repo_root() / "README.md"
        check_file(doc, "docs file")
        check_file(readme, "README")
        if not readme.is_file():
            raise TableError(f"{readme} not found (--readme)")
        check_markers(readme, page.begin, page.end)
    results = build_table(args.out, rows, opts)
    written = write_outputs(args.out, results, opts)
    if doc is not None:
        write_text(doc, (Path(args.out) / "results.md").read_text())
        splice(readme, (Path(args.out) / "readme.md").read_text(), page.begin, page.end)
        written += [doc, readme]
    for r in results:
        s = r.summary
        runs = ", ".join(f"{x.step} {x.status}" for x in r.logs)
        line = (
            f"{r.row.name}: success {_pct(s['success_rate'])}, K = {s['components']} ({runs})"
            if s
            else f"{r.row.name}: {r.note}"
        )
        print(line)
    print("wrote " + ", ".join(str(w) for w in written))
    return 1 if any(r.note.startswith("failed") for r in results) else 0


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f}%"
