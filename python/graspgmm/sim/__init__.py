"""The PyBullet side: the scene, the judge that scores a grasp in it, the lift test and renders.

Generation and evaluation both judge grasps here, with the same code.
"""
