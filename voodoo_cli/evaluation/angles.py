"""Arm joint angles from H-Anim joint positions: what tells "arms down", "hands on hips" and "arms out"
apart in a pose sequence without ground truth.

Per side (`l`, `r`), in degrees:

- `elbow_flexion`: angle between the upper arm (shoulder -> elbow) and the forearm (elbow -> wrist);
  0 = straight arm.
- `shoulder_elevation`: angle between the upper arm and the trunk's downward axis; 0 = hanging arm,
  90 = horizontal, whatever the direction.
- `shoulder_abduction`: the same angle within the frontal plane (trunk axis x shoulder line), signed
  positive away from the body's midline; forward/backward swing does not count.
- `forearm_outward`: elevation of the forearm out of the sagittal plane, signed positive away from the
  midline (arcsin of the lateral component of the unit forearm): negative when the hand points in
  towards the hip (hands on hips), positive when it points out (arms out, gesturing).
- `wrist_hip_m` (metres): distance from the wrist to the hip of the same side.

The trunk's axis runs from `sacroiliac` (else `humanoid_root`) up to `vl5` (else `skullbase`); the
lateral axis (towards the person's left) is `r_shoulder -> l_shoulder` made orthogonal to it.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = ["ANGLE_NAMES", "arm_angles"]

ANGLE_NAMES = ("elbow_flexion", "shoulder_elevation", "shoulder_abduction", "forearm_outward", "wrist_hip_m")


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else np.full(3, np.nan)


def _angle_deg(u: np.ndarray, v: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(_unit(u), _unit(v)), -1.0, 1.0))))


def _first(joints: Mapping[str, np.ndarray], *names: str) -> np.ndarray:
    for name in names:
        if name in joints:
            return np.asarray(joints[name], dtype=float)
    raise KeyError(f"none of the joints {', '.join(names)} in the pose (have: {', '.join(joints)})")


def arm_angles(joints_xyz: Mapping[str, np.ndarray]) -> dict[str, float]:
    """`{"l_elbow_flexion": deg, ..., "r_wrist_hip_m": m}` from joint name -> (3,) positions (any frame).

    `KeyError` when a needed joint is missing (shoulders, elbows, wrists, hips and a trunk pair).
    """
    bottom = _first(joints_xyz, "sacroiliac", "humanoid_root")
    top = _first(joints_xyz, "vl5", "skullbase")
    up = _unit(top - bottom)
    down = -up
    shoulder_line = _first(joints_xyz, "l_shoulder") - _first(joints_xyz, "r_shoulder")
    left = _unit(shoulder_line - np.dot(shoulder_line, up) * up)
    out: dict[str, float] = {}
    for side, outward in (("l", left), ("r", -left)):
        shoulder = _first(joints_xyz, f"{side}_shoulder")
        elbow = _first(joints_xyz, f"{side}_elbow")
        wrist = _first(joints_xyz, f"{side}_radiocarpal")
        hip = _first(joints_xyz, f"{side}_hip")
        upper = elbow - shoulder
        fore = wrist - elbow
        out[f"{side}_elbow_flexion"] = _angle_deg(upper, fore)
        out[f"{side}_shoulder_elevation"] = _angle_deg(upper, down)
        # frontal plane: components along down and outward only
        out[f"{side}_shoulder_abduction"] = float(np.degrees(np.arctan2(np.dot(upper, outward), np.dot(upper, down))))
        out[f"{side}_forearm_outward"] = float(np.degrees(np.arcsin(np.clip(np.dot(_unit(fore), outward), -1, 1))))
        out[f"{side}_wrist_hip_m"] = float(np.linalg.norm(wrist - hip))
    return out
