"""PNG renders of grasps with PyBullet's CPU renderer (ER_TINY_RENDERER, no display needed)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pybullet as pb
from scipy.spatial.transform import Rotation

from graspgmm.dataset import GraspDataset
from graspgmm.sim.scene import Scene

__all__ = ["render_grasp", "render_grasps"]


def render_grasp(
    scene: Scene, pose: np.ndarray, joints: np.ndarray, size: int = 320, view: float = 0.0
) -> np.ndarray:
    """Render one grasp.

    Parameters
    ----------
    scene : Scene
    pose : ndarray, shape (7,)
        Palm pose, object frame.
    joints : ndarray, shape (n_all,)
        Joint angles.
    size : int
        Image side (pixels).
    view : float
        Camera azimuth offset (radians) around the approach axis.

    Returns
    -------
    ndarray of uint8, shape (size, size, 3)
    """
    scene.set_palm_pose(pose)
    scene.set_joints(scene.hand.check_joints(joints))
    obj = scene.obj
    # Frame hand and object together: aim between the palm and the object's centre.
    target = 0.5 * (obj.center_of_mass + np.asarray(pose[:3]))
    approach = Rotation.from_quat(pose[3:]).apply([0, 0, 1.0])
    side = np.cross(approach, [0, 0, 1.0])
    if np.linalg.norm(side) < 1e-3:
        side = np.array([1.0, 0, 0])
    side /= np.linalg.norm(side)
    # Look across the approach direction, a little from above, so that the fingers show.
    side = Rotation.from_rotvec(approach * view).apply(side)
    dist = 1.5 * obj.characteristic_radius + 0.3
    eye = target + dist * (0.8 * side - 0.45 * approach + 0.35 * np.array([0, 0, 1.0]))
    return render_view(scene, eye, target, np.array([0, 0, 1.0]), size, fov=45.0, far=5.0)


def render_view(
    scene: Scene,
    eye: np.ndarray,
    target: np.ndarray,
    up: np.ndarray,
    size: int,
    fov: float = 45.0,
    far: float = 5.0,
) -> np.ndarray:
    """The scene as it stands, seen from ``eye`` looking at ``target`` (CPU renderer).

    Returns
    -------
    ndarray of uint8, shape (size, size, 3)
    """
    viewm = pb.computeViewMatrix(
        list(map(float, eye)),
        list(map(float, target)),
        list(map(float, up)),
        physicsClientId=scene.client,
    )
    proj = pb.computeProjectionMatrixFOV(fov, 1.0, 0.01, far, physicsClientId=scene.client)
    _, _, rgba, _, _ = pb.getCameraImage(
        size,
        size,
        viewm,
        proj,
        renderer=pb.ER_TINY_RENDERER,
        lightDirection=[1, 1, 2],
        shadow=0,
        physicsClientId=scene.client,
    )
    return np.asarray(rgba, dtype=np.uint8).reshape(size, size, 4)[:, :, :3]


def render_grasps(
    scene: Scene,
    dataset: GraspDataset,
    out_path: str | os.PathLike,
    indices: list[int] | None = None,
    size: int = 280,
    columns: int = 3,
) -> Path:
    """Render a handful of dataset grasps into one PNG grid.

    Parameters
    ----------
    scene : Scene
        Scene with the dataset's hand and object.
    dataset : GraspDataset
    out_path : path
        PNG file to write.
    indices : list of int, optional
        Grasps to show (default: six spread over the dataset).
    size, columns : int
        Tile size in pixels and tiles per row.

    Returns
    -------
    Path
    """
    import matplotlib.image

    if len(dataset) == 0:
        raise ValueError("the dataset holds no grasps to render")
    if indices is None:
        indices = sorted({int(i) for i in np.linspace(0, len(dataset) - 1, min(6, len(dataset)))})
    tiles = [
        render_grasp(scene, dataset.hand_pose[i], dataset.joint_angles[i], size) for i in indices
    ]
    rows = -(-len(tiles) // columns)
    grid = np.full((rows * size, columns * size, 3), 255, np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, columns)
        grid[r * size : (r + 1) * size, c * size : (c + 1) * size] = t
    out = Path(out_path)
    matplotlib.image.imsave(out, grid)
    return out
