"""``graspgmm view``: a live 3D page of a model's planner in the browser (:mod:`graspgmm.view`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from graspgmm.argtypes import port_number, positive_float

__all__ = ["HELP", "NEEDS", "add_arguments", "run"]

HELP = (
    "serve a live 3D page of a model: drag the hand and the object, watch the planned grasp "
    "(coloured by the geometry check), the plan's figures, sigma and the component means"
)
DESCRIPTION_TAIL = (
    ". The page is served with viser until Ctrl-C; from another machine, forward the port "
    "(ssh -L 8080:localhost:8080 HOST) and open http://localhost:8080. See docs/viewer.md."
)
NEEDS = ("view",)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``graspgmm view`` options."""
    p.add_argument("model", type=Path, help="model file with geometry (graspgmm fit)")
    p.add_argument(
        "--port", type=port_number, default=8080, help="TCP port (default 8080; 0: any free port)"
    )
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="interface to serve on (default 127.0.0.1, this machine only; 0.0.0.0: all)",
    )
    p.add_argument(
        "--sigma",
        type=positive_float,
        default=None,
        help="the planner's membership threshold (default: the model's planner_sigma, else 1)",
    )


def run(args: argparse.Namespace) -> int:
    """The ``graspgmm view`` handler: serves until Ctrl-C, then exits 0."""
    import signal
    import time

    from graspgmm.view import GraspViewer

    # Ctrl-C stops the server even when the parent started us with SIGINT ignored (a
    # background job of a script, or a test runner some library left ignoring it).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    viewer = GraspViewer(args.model, port=args.port, host=args.host, sigma=args.sigma)
    try:
        print(f"graspgmm view: serving {args.model} at {viewer.url} (Ctrl-C to stop)", flush=True)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
    return 0
