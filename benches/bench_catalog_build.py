"""Building a catalogue on Ray: `python benches/bench_catalog_build.py [OBJECTS...] --hand HAND
[--cpus 1,2] [catalogue options]`.

Builds the same catalogue (``graspgmm catalog``, fresh folder each time) on a local Ray of each
``--cpus`` size. Prints each object's wall time per stage (generate, fit, evaluate, from the
pipeline's manifests) and the fit's by phase (the EM sweep, K by success, K and σ, the landing
and lift prunings, σ again); then the catalogue's wall time, its throughput in objects per hour
and the speed-up of each size over the first. Options after ``--`` go to ``graspgmm catalog``
(sizes, seeds); the default is a reduced run that takes minutes, not the README's defaults.

On a cluster: start it (docs/catalog.md), then pass ``-- --ray-address HEAD:6379`` and one
``--cpus`` value (it is only the label: the cluster's CPUs are what Ray uses).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: A reduced run: minutes on two cores.
DEFAULT_CATALOG_ARGS = [
    "--candidates",
    "600",
    "--queries",
    "200",
    "--lift-queries",
    "20",
    "--success-queries",
    "100",
    "--k-range",
    "4:12",
    "--landing-queries",
    "200",
    "--lift-prune-queries",
    "0",
]
STAGES = ("generate", "fit", "evaluate_checked")


#: The fit's phases (``graspgmm.pipeline.fit``'s ``seconds_by_phase``).
PHASES = ("sweep", "k_success", "k_sigma", "landing", "lift", "sigma_again")


def _stage_seconds(out: Path, name: str) -> tuple[dict[str, float], dict[str, float]]:
    times, phases = {}, {}
    for stage in STAGES:
        manifest = out / "state" / f"{name}.{stage}.json"
        record = json.loads(manifest.read_text()) if manifest.is_file() else {}
        times[stage] = record.get("seconds", 0.0)
        if stage == "fit":
            phases = record.get("fit", {}).get("seconds_by_phase", {})
    return times, phases


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("objects", nargs="*", default=["sphere", "cylinder", "cuboid", "ashtray"])
    p.add_argument("--hand", default="barrett")
    p.add_argument("--cpus", default="1,2", help="local Ray sizes, comma-separated")
    p.add_argument("--keep", type=Path, default=None, help="build here instead of a temp folder")
    args, extra = p.parse_known_args()
    extra = [a for a in extra if a != "--"] or DEFAULT_CATALOG_ARGS
    root = args.keep or Path(tempfile.mkdtemp(prefix="graspgmm-catalog-build-"))
    rows = []
    for cpus in [int(c) for c in args.cpus.split(",")]:
        out = root / f"cpus{cpus}"
        cmd = [
            sys.executable,
            *("-m", "graspgmm", "catalog", *args.objects, "--hand", args.hand),
            *("--out", str(out), "--num-cpus", str(cpus), "--parallel-objects", str(cpus)),
            "--no-progress",
            *extra,
        ]
        t0 = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if done.returncode != 0:
            sys.exit(f"catalog on {cpus} CPUs failed ({done.returncode}): {done.stderr[-800:]}")
        print(f"\n## {cpus} CPU(s): {wall:.0f} s, {len(args.objects) / wall * 3600:.1f} objects/h")
        print(f"{'object':<16}" + "".join(f"{s:>17}" for s in STAGES))
        fits = []
        for name in args.objects:
            t, phases = _stage_seconds(out, Path(name).stem)
            print(f"{Path(name).stem:<16}" + "".join(f"{t[s]:>16.1f}s" for s in STAGES))
            fits.append((Path(name).stem, phases))
        print(f"{'fit phases':<16}" + "".join(f"{p:>12}" for p in PHASES))
        for stem, phases in fits:
            cells = "".join(f"{phases.get(p, 0.0):>11.1f}s" for p in PHASES)
            print(f"{stem:<16}{cells}")
        rows.append((cpus, wall))
    base_cpus, base = rows[0]
    print("\ncpus  wall (s)  objects/h  speed-up")
    for cpus, wall in rows:
        rate = len(args.objects) / wall * 3600
        print(f"{cpus:<6}{wall:>8.0f}{rate:>11.1f}{base / wall:>9.2f}x (vs {base_cpus})")


if __name__ == "__main__":
    main()
