"""``graspgmm demo``: the whole method on one bundled object, end to end, in a few minutes.

1. generate Barrett grasps on a built-in object with the lattice generator (PyBullet);
2. fit the grasp model (EM; K by the success of planned grasps in the simulator on held-out
   queries, as ``graspgmm fit`` does by default) and save it;
3. plan random hand poses with the Rust planner, single calls and a batch;
4. execute a few planned grasps in the simulator and render them;
5. write ``report.md`` with the figures.

Every stage is the library's own code path (the same as ``graspgmm generate``/``fit``); the demo
only chooses small sizes and writes the report. It runs through
:func:`graspgmm.pipeline.run_pipeline`, so re-running it into the same folder reuses the
finished dataset and model.
"""

from __future__ import annotations

import argparse
import os
import re
import time
from pathlib import Path

import numpy as np

import graspgmm

DEFAULT_OBJECT = "ashtray"


def _render_pairs(scene, hand, queries, batch, indices, path: Path) -> list[dict]:
    """Initial pose (open hand) beside the planned grasp after closing, one row per query."""
    import matplotlib.image

    from graspgmm import quality
    from graspgmm.sim.render import render_grasp

    size = 260
    rows = []
    grid = np.full((len(indices) * size, 2 * size, 3), 255, np.uint8)
    lo, hi = hand.output_limits()
    for r, i in enumerate(indices):
        open_q = hand.pregrasp_joints(np.clip(batch.joints[i], lo, hi))
        grid[r * size : (r + 1) * size, :size] = render_grasp(scene, queries[i], open_q, size)
        clearance = scene.place(batch.hand_pose[i], open_q)
        closed = scene.close_fingers()
        contacts = scene.contacts()
        eps = quality.ferrari_canny_l1(
            contacts.points,
            contacts.normals,
            scene.obj.center_of_mass,
            scene.obj.characteristic_radius,
        )
        grid[r * size : (r + 1) * size, size:] = render_grasp(
            scene, batch.hand_pose[i], closed, size
        )
        rows.append({"query": int(i), "clearance_mm": 1e3 * clearance, "epsilon": float(eps)})
    matplotlib.image.imsave(path, grid)
    return rows


def run_demo(
    out_dir: str | Path = "demo-out",
    *,
    object_name: str = DEFAULT_OBJECT,
    candidates: int = 6000,
    queries: int = 2000,
    seed: int = 0,
    workers: int | None = None,
    progress: bool = True,
    components: str = "success",
    success_queries: int = 150,
) -> Path:
    """Run the demo and return the path of the report.

    Parameters
    ----------
    out_dir : path
        Folder for the dataset, model, figures and ``report.md``.
    object_name : str
        Built-in object, or a mesh file in metres (see :func:`graspgmm.objects.load_object`);
        the files are named after the object's name (a file's stem).
    candidates, queries : int
        Lattice candidates to simulate, random hand poses to plan.
    seed : int
        Seed of every stage.
    workers : int, optional
        Generator processes, and the success rule's (default: all cores).
    components : str
        ``"success"`` (default: K = 10..60 step 10, each K's planned grasps executed on
        ``success_queries`` held-out queries, the geometry check on) or a likelihood rule of
        :func:`graspgmm.fitting.em.choose_k` (K = 5..60 step 5).
    success_queries : int
        Queries per K with the success rule.

    The model carries the hand and object geometry, as ``graspgmm fit``'s does, so that its
    planner checks its placements (``Grasp.collision_free``, ``clearance``).

    Raises
    ------
    graspgmm.outputs.OutputPathError
        When ``out_dir`` is a file or its parent folder does not exist (checked first).
    """
    import os

    from scipy.spatial.transform import Rotation

    from graspgmm.dataset import GraspDataset
    from graspgmm.evaluation.queries import sample_queries
    from graspgmm.fitting.plots import plot_slice, plot_sweep
    from graspgmm.generation.tasks import GenerationSpec
    from graspgmm.hands import get_hand
    from graspgmm.objects import load_object
    from graspgmm.outputs import check_dir, make_dir, write_text
    from graspgmm.pipeline import FitSettings, PipelinePaths, run_pipeline
    from graspgmm.selection import SUCCESS_SEED
    from graspgmm.sim.scene import Scene

    out = check_dir(out_dir, "demo folder")
    t0 = time.perf_counter()
    obj = load_object(object_name)
    make_dir(out)
    # A mesh path's stem, with anything a file name should not hold replaced.
    label = re.sub(r"[^A-Za-z0-9_.-]", "_", obj.name) or "object"
    data_path = out / f"barrett_{label}.npz"
    model_path = out / "model.json"
    success = components == "success"
    workers = workers or os.cpu_count() or 1
    fit_settings = FitSettings(
        components=components,
        k_range=(10, 60) if success else (5, 60),
        k_step=10 if success else 5,
        seed=seed,
        success_queries=success_queries,
        success_seed=seed + SUCCESS_SEED,
        geometry=True,  # as `graspgmm fit`: the planner checks its placements
        workers=workers,
        progress=progress,
    )
    plots = [out / "k_sweep.png", out / "model_slice.png"]
    result = run_pipeline(
        f"barrett_{label}",
        GenerationSpec("barrett", object_name),
        candidates,
        PipelinePaths(data_path, model_path, out / "state"),
        fit_settings=fit_settings,
        seed=seed,
        workers=workers,
        # The plots need the sweep, which only a fit in this run holds.
        rerun=() if all(p.is_file() for p in plots) else ("fit",),
        quiet=False,
    )
    ds = GraspDataset.load(data_path)
    t_gen = result.logs[0].seconds or 0.0
    info = result.fit
    k, rule = info["k"], info["rule"]
    scores = {int(kk): v for kk, v in info.get("scores", {}).items()}
    model = graspgmm.GmmModel.load(model_path)
    if result.fit_result is not None:
        plot_sweep(result.fit_result.sweep, plots[0], k)
        plot_slice(model, result.fit_result.features, plots[1])
    t_fit = result.logs[1].seconds or 0.0

    planner = graspgmm.Planner.load(model_path)
    hand = get_hand("barrett")
    q, _ = sample_queries(obj, queries, seed)
    identity = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    batch = planner.plan_batch(q, identity)
    times = []
    for pose in q:
        s = time.perf_counter_ns()
        planner.plan(pose, identity)
        times.append((time.perf_counter_ns() - s) / 1e3)
    times = np.asarray(times)
    moved = np.linalg.norm(batch.hand_pose[:, :3] - q[:, :3], axis=1)
    turned = (
        Rotation.from_quat(batch.hand_pose[:, 3:]).inv() * Rotation.from_quat(q[:, 3:])
    ).magnitude()

    with Scene(hand, obj) as scene:
        shown = _render_pairs(scene, hand, q, batch, [0, 1, 2, 3], out / "planned_grasps.png")
        from graspgmm.sim.render import render_grasps

        render_grasps(scene, ds, out / "training_grasps.png")

    report = out / "report.md"
    lines = [
        f"# graspgmm demo: Barrett hand, {obj.name}",
        "",
        f"Seed {seed}. Total time {time.perf_counter() - t0:.0f} s.",
        "",
        "## 1. Training grasps (lattice in PyBullet)",
        "",
        f"{len(ds)} force-closure grasps from {candidates} candidates "
        f"({len(ds) / candidates:.1%}) in {t_gen:.0f} s. Dataset: `{data_path.name}`.",
        "",
        "![training grasps](training_grasps.png)",
        "",
        "## 2. Model (EM with k-means initialization)",
        "",
        f"K = {k} (rule `{rule}`), encoding `{info['encoding']}`, fitted in {t_fit:.0f} s. "
        f"Model: `{model_path.name}`."
        + (
            f" K was chosen by the success of each K's planned grasps (geometry check on) in "
            f"the simulator on {success_queries} held-out queries (seed {seed + SUCCESS_SEED}); "
            f"the likelihood rule `auto` would pick K = {info.get('k_auto')}."
            if success
            else ""
        ),
        "",
        *(
            ["| K | success |", "|---|---|"]
            + [f"| {kk} | {v:.1%} |" for kk, v in sorted(scores.items())]
            + [""]
            if success
            else []
        ),
        "![BIC and cross-validation](k_sweep.png)",
        "",
        "![a slice of the model](model_slice.png)",
        "",
        "## 3. Planning",
        "",
        f"{queries} random hand poses 3–50 cm from the surface, orientation uniform on SO(3) "
        "(the evaluation's query sampler).",
        "",
        "| figure | value |",
        "|---|---|",
        f"| projected onto a component | {batch.projected.mean():.1%} |",
        f"| plan time through Python, median / p99 / max (µs) | {np.median(times):.2f} / "
        f"{np.percentile(times, 99):.2f} / {times.max():.1f} |",
        f"| hand motion, median position / rotation | {1e3 * np.median(moved):.0f} mm / "
        f"{np.degrees(np.median(turned)):.0f}° |",
        "",
        "Four queries: the initial pose (left) and the planned grasp after the fingers close "
        "(right).",
        "",
        "![planned grasps](planned_grasps.png)",
        "",
        "| query | clearance at placement (mm) | Ferrari–Canny ε |",
        "|---|---|---|",
        *[f"| {r['query']} | {r['clearance_mm']:.1f} | {r['epsilon']:.4f} |" for r in shown],
        "",
    ]
    write_text(report, "\n".join(lines))
    return report


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``graspgmm demo``."""
    from graspgmm.argtypes import nonneg_int, port_number, positive_int
    from graspgmm.moving import DEFAULT_TRIALS, MOTIONS

    p.add_argument(
        "--out",
        default="demo-out",
        help="output folder (default: demo-out; created if missing, its parent must exist)",
    )
    p.add_argument(
        "--object",
        default=DEFAULT_OBJECT,
        metavar="NAME|PATH",
        help="built-in object (default: ashtray) or a mesh file in metres",
    )
    p.add_argument("--candidates", type=int, default=6000, help="lattice candidates (default 6000)")
    p.add_argument("--queries", type=int, default=2000, help="random hand poses to plan")
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of every stage")
    p.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        help="simulator processes (default: all cores)",
    )
    p.add_argument(
        "--components",
        default="success",
        choices=("success", "auto", "cv", "bic"),
        help="K rule (default success, as graspgmm fit)",
    )
    p.add_argument(
        "--success-queries",
        type=int,
        default=150,
        help="success rule: held-out queries per K (default 150)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    g = p.add_argument_group(
        "moving object (--moving)",
        "grasp a moving object, replanning at 1 kHz against 10 Hz and one plan "
        "(docs/moving-demo.md)",
    )
    g.add_argument(
        "--moving",
        action="store_true",
        help="run the moving-object demo (fits OUT/model.json first when it is missing and "
        "no --model is given); writes moving.md, moving.json, moving.gif and two PNGs to OUT",
    )
    g.add_argument(
        "--motion",
        default="conveyor",
        choices=MOTIONS,
        help="object motion: a straight line, or a translation with a tumbling rotation "
        "(default conveyor)",
    )
    g.add_argument(
        "--trials",
        type=positive_int,
        default=None,
        help=f"trials, each run by the three strategies (default {DEFAULT_TRIALS})",
    )
    g.add_argument(
        "--model",
        default=None,
        metavar="PATH",
        help="model to plan with (with geometry, its dataset next to it; default OUT/model.json)",
    )
    g.add_argument(
        "--view",
        action="store_true",
        help="show the trials live in the browser (graspgmm view's page, paced to real time); "
        "needs the view extra",
    )
    g.add_argument(
        "--port",
        type=port_number,
        default=8080,
        help="--view: the page's port (default 8080; 0: any free port)",
    )


def _run_demo_from(args: argparse.Namespace) -> Path:
    """:func:`run_demo` with the command line's options."""
    return run_demo(
        args.out,
        object_name=args.object,
        candidates=args.candidates,
        queries=args.queries,
        seed=args.seed,
        workers=args.workers,
        progress=not args.no_progress,
        components=args.components,
        success_queries=args.success_queries,
    )


def _run_moving(args: argparse.Namespace) -> int:
    """``graspgmm demo --moving``: the model from ``--model`` or OUT, fitted first when neither
    exists, then :func:`graspgmm.moving.run_moving`."""
    from graspgmm.moving import DEFAULT_TRIALS, MovingDemoError, load_moving_model, run_moving

    if args.view:
        from graspgmm.extras import require

        require("view", what="graspgmm demo --moving --view")  # before a fit that takes minutes
    out = Path(args.out)
    model = Path(args.model) if args.model is not None else out / "model.json"
    if args.model is not None and not model.is_file():
        raise MovingDemoError(f"model file {model} does not exist")
    if model.is_file():
        load_moving_model(model)  # a bad model fails now, not after the demo
    else:
        _run_demo_from(args)
    viewer = None
    if args.view:
        from graspgmm.view import GraspViewer

        viewer = GraspViewer(model, port=args.port)
        print(f"watch the trials at {viewer.url}", flush=True)
    try:
        report = run_moving(
            out,
            model,
            motion=args.motion,
            trials=DEFAULT_TRIALS if args.trials is None else args.trials,
            seed=args.seed,
            workers=args.workers or os.cpu_count() or 1,
            progress=not args.no_progress,
            on_tick=None if viewer is None else follow_in_viewer(viewer),
        )
    finally:
        if viewer is not None:
            viewer.close()
    print(f"report: {report}")
    return 0


def follow_in_viewer(viewer, realtime: bool = True):
    """An ``on_tick`` callback of :func:`graspgmm.moving.run_moving` that shows each episode on a
    :class:`graspgmm.view.GraspViewer`: the object, the hand as the query (the page re-plans
    from it, as the 1 kHz strategy does), and the strategy's current target as a second hand.

    With ``realtime`` it sleeps so that an episode's simulated time runs at wall-clock speed
    (the loop itself runs faster than real time). The judged states after the episodes are
    skipped: the page shows the approach, the report the verdicts.
    """
    from graspgmm.view import GHOST_COLOR

    start = {"wall": 0.0, "key": None}

    def on_tick(state: dict) -> None:
        if state.get("judged"):
            return
        key = (state["trial"], state["strategy"])
        now = time.perf_counter()
        if key != start["key"]:
            start.update(wall=now - state["t"], key=key)
        elif realtime:
            time.sleep(max(0.0, start["wall"] + state["t"] - now))
        viewer.set_object_pose(state["object_pose"], replan=False)
        viewer.set_query(state["hand_pose"])
        viewer.show_hand("target", state["grasp_pose"], state["joints"], GHOST_COLOR, 0.5)

    return on_tick


def run_cli(args: argparse.Namespace) -> int:
    """The ``graspgmm demo`` handler: checks the sizes and the output folder, then runs."""
    from graspgmm.outputs import check_dir

    if args.candidates < 1 or args.queries < 1 or args.success_queries < 1:
        raise ValueError("--candidates, --queries and --success-queries must be positive")
    check_dir(args.out, "demo folder")
    if args.moving:
        return _run_moving(args)
    if args.model is not None or args.trials is not None or args.view:
        raise ValueError("--model, --trials and --view belong to --moving")
    report = _run_demo_from(args)
    print(f"report: {report}")
    return 0
