"""Renders come from the CPU renderer and show the hand and the object."""

import numpy as np

from graspgmm.hands import barrett_hand
from graspgmm.objects import load_object
from graspgmm.sim.render import render_grasp
from graspgmm.sim.scene import Scene


def test_render_shows_hand_and_object():
    hand = barrett_hand()
    with Scene(hand, load_object("sphere")) as scene:
        pose = np.r_[0, 0, 0.085, 1.0, 0, 0, 0]
        scene.place(pose, hand.pregrasp_joints([0.0]))
        q = scene.close_fingers()
        img = render_grasp(scene, pose, q, size=96)
    assert img.shape == (96, 96, 3) and img.dtype == np.uint8
    background = np.all(img > 240, axis=2)
    assert 0.05 < 1 - background.mean() < 0.95  # something drawn, not everything
    # The object's tan colour and the hand's grey both appear.
    tan = (img[..., 0].astype(int) - img[..., 2] > 40).mean()
    grey = (np.abs(img[..., 0].astype(int) - img[..., 2]) < 10) & (img[..., 0] < 200)
    assert tan > 0.005 and grey.mean() > 0.005
