"""H-Anim LOA 1 joint names and the rest skeleton the built-in motions start from.

Joint positions are arrays `(..., 16, 3)` in the order of `HANIM_JOINTS`. The rest skeleton is in
the body frame of docs/contracts.md (REP-103: +x the way the person faces, +y their left, +z up,
origin on the floor between the feet). Its proportions are the H-Anim 1.1 LOA 1 default joint
centres (Web3D DiamondMan, 1.75 m tall), made left/right symmetric and scaled to the subject.
"""

from __future__ import annotations

import numpy as np

__all__ = ["HANIM_JOINTS", "JOINT_INDEX", "rest_skeleton"]

HANIM_JOINTS: tuple[str, ...] = (
    "humanoid_root", "sacroiliac",
    "l_hip", "l_knee", "l_talocrural",
    "r_hip", "r_knee", "r_talocrural",
    "vl5", "skullbase",
    "l_shoulder", "l_elbow", "l_radiocarpal",
    "r_shoulder", "r_elbow", "r_radiocarpal",
)  # fmt: skip
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(HANIM_JOINTS)}

# DiamondMan joint centres (H-Anim frame converted to the body frame: x = Z_h, y = X_h, z = Y_h),
# left/right averaged; skull tip at 1.7504 m. The arms hang 4 degrees away from the thighs.
_REST_175: dict[str, tuple[float, float, float]] = {
    "humanoid_root": (0.028, 0.0, 0.824),
    "sacroiliac": (0.002, 0.0, 0.915),
    "l_hip": (0.0, 0.096, 0.914),
    "l_knee": (0.031, 0.100, 0.489),
    "l_talocrural": (-0.040, 0.105, 0.068),
    "vl5": (-0.078, 0.0, 1.057),
    "skullbase": (0.024, 0.0, 1.621),
    "l_shoulder": (-0.036, 0.197, 1.439),
    "l_elbow": (-0.065, 0.218, 1.138),
    "l_radiocarpal": (-0.055, 0.237, 0.869),
}
_DIAMONDMAN_HEIGHT_M = 1.7504


def rest_skeleton(height_m: float) -> np.ndarray:
    """Rest joint positions (16, 3) in the body frame for a subject `height_m` tall (skull tip)."""
    out = np.empty((len(HANIM_JOINTS), 3))
    for name, index in JOINT_INDEX.items():
        if name.startswith("r_"):
            x, y, z = _REST_175["l_" + name[2:]]
            out[index] = (x, -y, z)
        else:
            out[index] = _REST_175[name]
    return out * (height_m / _DIAMONDMAN_HEIGHT_M)
