"""Front / back relabelling of a posed body (a depth sensor hardly tells a person's front from their back).

A body whose left and right limbs mirror each other, and whose limbs' cross-sections are centred
ellipses, has the same surface when (1) every `l_*` limb takes the pose of its `r_*` partner and vice
versa and (2) every limb turns 180 degrees about its own axis (the limb frame's z). Only the labels
change: what was the front is the back, the left is the right. The tracker uses this when the motion
says the person faces the other way (`Tracker._check_heading`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["mirror_limbs", "turn_around"]

_HALF_TURN_Z = np.diag([-1.0, -1.0, 1.0, 1.0])  # 180 degrees about the limb frame's z axis


def _partner(name: str) -> str:
    for a, b in (("l_", "r_"), ("r_", "l_")):
        if name.startswith(a):
            return b + name[len(a) :]
    return name


def mirror_limbs(names: tuple[str, ...]) -> np.ndarray:
    """(L,) index of each limb's left/right partner (itself for unpaired limbs or a missing partner)."""
    index = {n: i for i, n in enumerate(names)}
    return np.array([index.get(_partner(n), i) for i, n in enumerate(names)], dtype=np.intp)


def turn_around(limb2fixed: np.ndarray, mirror: np.ndarray) -> np.ndarray:
    """(L, 4, 4) poses with front and back exchanged (see the module docstring); surfaces unchanged."""
    return limb2fixed[mirror] @ _HALF_TURN_Z
