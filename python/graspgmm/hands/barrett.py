"""The Barrett BH8-282 hand: its hand file is ``data/barrett.toml`` (kinematics, ranges, the
TorqueSwitch closing program and their sources are described there)."""

from __future__ import annotations

__all__ = ["DISTAL_RATIO"]

#: Distal joint angle per radian of proximal joint while the clutch is engaged (125 / 93.75 - 1),
#: the second rate of each finger's first closing stage in ``barrett.toml``.
DISTAL_RATIO = 125.0 / 93.75 - 1.0
