"""Render a few verified iCub grasps per object to PNG (docs/img/icub_<object>.png).

Usage::

    PYTHONPATH=python python scripts/render_icub.py DATASET.npz [DATASET.npz ...] [--out docs/img]

Each dataset comes from ``graspgmm generate --hand icub`` (or ``benches/bench_icub.py --keep``;
its unverified starts are skipped). The camera lies in the plane of the three fingertip
contacts, looking across the thumb-to-fingers axis, so that the thumb and the index/middle
tips touch the object's outline on opposite sides (the generic :mod:`graspgmm.render` camera
looks across the approach direction, where the small iCub hand often hides its fingertips).
"""

import argparse
from pathlib import Path

import matplotlib.image
import numpy as np

from graspgmm.dataset import GraspDataset
from graspgmm.generation.optimization import ICubOptimizationTask
from graspgmm.sim.render import render_view


def render_contacts_view(scene, pose, joints, points, size):
    """One tile: the grasp seen in the contact plane across the thumb axis; (size, size, 3)."""
    scene.set_palm_pose(pose)
    scene.set_joints(joints)
    target = points.mean(axis=0)
    normal = np.cross(points[1] - points[0], points[2] - points[0])
    normal /= np.linalg.norm(normal)
    axis = points[0] - 0.5 * (points[1] + points[2])  # thumb against index/middle
    look = np.cross(normal, axis)
    look /= np.linalg.norm(look)
    if look @ (pose[:3] - target) > 0:  # from the side away from the palm
        look = -look
    up = normal
    eye = target + 0.2 * look
    return render_view(scene, eye, target, up, size, fov=40.0, far=2.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("datasets", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=Path("docs/img"))
    ap.add_argument("--n", type=int, default=6, help="grasps per object")
    ap.add_argument("--size", type=int, default=200, help="tile size (pixels)")
    args = ap.parse_args()
    for path in args.datasets:
        ds = GraspDataset.load(path)
        spec = ds.metadata["object"]
        keep = np.arange(len(ds))
        if "verified" in ds.extras:
            keep = keep[ds.extras["verified"] == 1]
        if len(keep) == 0:
            raise SystemExit(f"{path}: no verified grasps to render")
        # one grasp per distinct optimum (torque objective to 3 digits), most frequent first:
        # starts often reach copies of the same optimum
        obj_val = np.round(ds.extras["objective"][keep], 3)
        _, first, counts = np.unique(obj_val, return_index=True, return_counts=True)
        pick = keep[first[np.argsort(-counts, kind="stable")][: args.n]]
        task = ICubOptimizationTask(spec if spec in ("cylinder", "cuboid") else f"sq:{spec}")
        scene = task.scene
        tiles = []
        for i in pick:
            pts, _ = ds.contacts(int(i))
            tiles.append(
                render_contacts_view(scene, ds.hand_pose[i], ds.joint_angles[i], pts, args.size)
            )
        cols = 3
        rows = -(-len(tiles) // cols)
        grid = np.full((rows * args.size, cols * args.size, 3), 255, np.uint8)
        for k, t in enumerate(tiles):
            r, c = divmod(k, cols)
            grid[r * args.size : (r + 1) * args.size, c * args.size : (c + 1) * args.size] = t
        args.out.mkdir(parents=True, exist_ok=True)
        out = args.out / f"icub_{ds.metadata['object']}.png"
        matplotlib.image.imsave(out, grid)
        print(f"{out}: grasps {pick.tolist()} of {path}")


if __name__ == "__main__":
    main()
