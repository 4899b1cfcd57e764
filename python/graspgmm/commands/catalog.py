"""``graspgmm catalog``: one validated model per object, on Ray (:mod:`graspgmm.catalog`)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from graspgmm.argtypes import add_workers, k_range, nonneg_int, positive_float, positive_int

__all__ = ["HELP", "NEEDS", "add_arguments", "run"]

HELP = "one validated model per object (generate, fit, evaluate), as Ray tasks, resumable"
#: Ray is checked in :func:`run` (``--no-ray`` runs without it).
NEEDS = ("sim", "fit")
#: Exit status when the Ray cluster cannot be joined or goes away midway.
EXIT_CLUSTER = 3
#: Exit status when some objects failed and the others finished.
EXIT_FAILED = 1


def _hand_ref(text: str) -> str:
    from graspgmm.hands import hand_ref

    return hand_ref(text)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``graspgmm catalog`` options."""
    p.description = (
        "Generate, fit and evaluate every object with the defaults of graspgmm generate, fit "
        "and evaluate, and write DIR/catalog.json (each object's model, mesh hash and "
        "headline figures; docs/catalog.md). Each object's chunks run as Ray tasks on a local "
        "Ray, or on a cluster with --ray-address. Killed runs resume: run the same command "
        "again. Exit status 1 when some objects failed (the others are done), 3 when the Ray "
        "cluster went away."
    )
    p.add_argument(
        "objects",
        nargs="+",
        metavar="OBJECT",
        help="built-in object name, mesh file, or folder of meshes (.stl .obj .ply .off .glb)",
    )
    p.add_argument(
        "--hand", required=True, type=_hand_ref, metavar="NAME|FILE", help="hand of every model"
    )
    p.add_argument(
        "--out", required=True, type=Path, metavar="DIR", help="catalogue folder (created)"
    )
    p.add_argument(
        "--scale", type=positive_float, default=1.0, help="mesh units to metres (default 1)"
    )
    p.add_argument(
        "--options",
        type=Path,
        default=None,
        metavar="FILE",
        help="per-object options, TOML or JSON: {name: {scale, candidates, approach, aim, mu, "
        "mass}}",
    )
    p.add_argument(
        "--candidates",
        type=positive_int,
        default=4000,
        help="lattice candidates (or IPOPT starts) per object (default 4000)",
    )
    p.add_argument(
        "--queries", type=positive_int, default=3000, help="evaluation queries (default 3000)"
    )
    p.add_argument("--lift-queries", type=nonneg_int, default=100, help="lift tests (default 100)")
    p.add_argument(
        "--success-queries",
        type=positive_int,
        default=None,
        help="the fit's queries per K (default: graspgmm fit's)",
    )
    p.add_argument(
        "--k-range", type=k_range, default=None, metavar="A:B", help="(default: graspgmm fit's)"
    )
    p.add_argument(
        "--landing-queries",
        type=nonneg_int,
        default=None,
        help="the fit's landing queries (default: graspgmm fit's)",
    )
    p.add_argument(
        "--lift-prune-queries",
        type=nonneg_int,
        default=None,
        help="the fit's lift-pruning queries (default: graspgmm fit's for the hand)",
    )
    p.add_argument("--seed", type=nonneg_int, default=0, help="run seed (default 0)")
    p.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDR",
        help="Ray cluster to join (default: $RAY_ADDRESS, else a local Ray on this machine)",
    )
    p.add_argument(
        "--num-cpus", type=positive_int, default=None, help="CPUs of the local Ray (default all)"
    )
    p.add_argument(
        "--no-ray",
        action="store_true",
        help="run in local processes (--workers) instead of Ray",
    )
    add_workers(p, "worker processes with --no-ray")
    p.add_argument(
        "--parallel-objects",
        type=positive_int,
        default=2,
        help="objects driven at once; their chunks share the cluster (default 2)",
    )
    p.add_argument("--json", action="store_true", help="print the index as JSON on stdout")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")


def _fit_settings(args: argparse.Namespace):
    """``graspgmm fit``'s settings at its defaults, with the catalogue's overrides."""
    from dataclasses import replace

    from graspgmm.commands import fit as fit_command

    argv = ["DATA", "--out", "MODEL", "--seed", str(args.seed)]
    if args.success_queries is not None:
        argv += ["--success-queries", str(args.success_queries)]
    if args.k_range is not None:
        argv += ["--k-range", f"{args.k_range[0]}:{args.k_range[1]}"]
    for option in ("landing_queries", "lift_prune_queries"):
        value = getattr(args, option)
        if value is not None:
            argv += ["--" + option.replace("_", "-"), str(value)]
    parser = argparse.ArgumentParser()
    fit_command.add_arguments(parser)
    fit_args = parser.parse_args(argv)
    settings = fit_command.settings_from_args(fit_args, args.hand)
    return replace(settings, workers=args.workers, progress=False)


def run(args: argparse.Namespace) -> int:
    """The ``graspgmm catalog`` handler."""
    from contextlib import nullcontext

    from graspgmm.catalog import (
        build_catalog,
        check_folder,
        read_object_options,
        resolve_objects,
    )
    from graspgmm.extras import require
    from graspgmm.hands import get_hand
    from graspgmm.outputs import check_dir
    from graspgmm.parallel import ClusterError, ray_tasks
    from graspgmm.pipeline import EvalSettings

    hand = get_hand(args.hand)
    if hand.defaults.extra:
        require(hand.defaults.extra)
    if not args.no_ray:
        require("ray", what="graspgmm catalog (or run it with --no-ray)")
    options = read_object_options(args.options) if args.options else {}
    objects = resolve_objects(args.objects, options)
    check_dir(args.out, "catalogue folder")
    check_folder(args.out, hand.name, args.seed)
    fit_settings = _fit_settings(args)
    evaluation = EvalSettings(
        queries=args.queries,
        seed=args.seed,
        lift_queries=min(args.lift_queries, args.queries),
        check_geometry=fit_settings.geometry,
        core_batch=False,
        workers=args.workers,
    )
    bars = _Bars(len(objects), enabled=not args.no_progress)
    backend = nullcontext() if args.no_ray else ray_tasks(args.ray_address, num_cpus=args.num_cpus)
    try:
        with backend:
            index = build_catalog(
                objects,
                args.hand,
                args.out,
                candidates=args.candidates,
                fit_settings=fit_settings,
                evaluation=evaluation,
                scale=args.scale,
                seed=args.seed,
                workers=args.workers,
                parallel_objects=args.parallel_objects,
                on_start=bars.start,
                on_step=bars.step,
                on_object=bars.end,
            )
    except ClusterError as exc:
        bars.close()
        index_file = args.out / "catalog.json"
        kept = (
            f"; finished objects are kept in {index_file}: run the same command again to resume"
            if index_file.is_file()
            else ""
        )
        print(f"graspgmm catalog: error: {exc}{kept}", file=sys.stderr)
        return EXIT_CLUSTER
    bars.close()
    if args.json:
        print(json.dumps(index, indent=2, sort_keys=True))
    else:
        _print_summary(index, args.out)
    failed = [e for e in index["objects"] if e["status"] != "done"]
    for e in failed:
        print(f"graspgmm catalog: {e['name']}: {e['status']}: {e['error']}", file=sys.stderr)
    return EXIT_FAILED if failed else 0


def _print_summary(index: dict, out: Path) -> None:
    head = f"{'object':<24}{'status':<9}{'K':>4}{'kept':>6}{'success':>9}{'robust':>8}{'lift':>8}"
    print(head)
    for e in index["objects"]:
        f = e.get("figures") or {}

        def pct(key: str, f: dict = f) -> str:
            v = f.get(key)
            return "-" if v is None else f"{v:.1%}"

        print(
            f"{e['name']:<24}{e['status']:<9}{f.get('k', '-')!s:>4}{f.get('components', '-')!s:>6}"
            f"{pct('success_rate'):>9}{pct('robust_success_rate'):>8}{pct('lift_rate'):>8}"
        )
    print(f"-> {out / 'catalog.json'}")


class _Bars:
    """One bar for the catalogue (objects done) and one per object being built (its steps)."""

    def __init__(self, n_objects: int, enabled: bool) -> None:
        import threading

        from tqdm import tqdm

        self.tqdm, self.enabled, self.lock = tqdm, enabled, threading.Lock()
        self.total = tqdm(
            total=n_objects, desc="catalogue", unit="object", disable=not enabled, position=0
        )
        self.objects: dict = {}  # object name -> its bar
        self.slots: dict[str, int] = {}  # object name -> its bar's line
        self.free: list[int] = []  # lines of the bars closed
        self.lines = 0

    def start(self, name: str, step: str) -> None:
        with self.lock:
            bar = self.objects.get(name)
            if bar is None:
                if not self.free:
                    self.lines += 1
                    self.free.append(self.lines)
                position = self.free.pop(0)
                bar = self.tqdm(
                    total=3,
                    unit="step",
                    disable=not self.enabled,
                    position=position,
                    leave=False,
                )
                self.objects[name], self.slots[name] = bar, position
            bar.set_description(f"{name}: {step}")

    def step(self, name: str, entry) -> None:
        with self.lock:
            bar = self.objects.get(name)
            if bar is not None:
                bar.update(1)

    def end(self, entry: dict) -> None:
        with self.lock:
            bar = self.objects.pop(entry["name"], None)
            if bar is not None:
                self.free.append(self.slots[entry["name"]])
                bar.close()
            self.total.update(1)
            self.total.set_postfix_str(f"last: {entry['name']} {entry['status']}")

    def close(self) -> None:
        with self.lock:
            for bar in self.objects.values():
                bar.close()
            self.total.close()
