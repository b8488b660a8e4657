"""Rigid transforms as 4x4 matrices and their JSON spelling (`position_m` + `orientation_wxyz`).

`A2B` is the (4, 4) homogeneous transform taking coordinates in frame A to frame B (docs/contracts.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["invert", "make_transform", "pose_from_json", "pose_to_json", "quat_wxyz_from_matrix", "rotation_about"]


def make_transform(R: np.ndarray | None = None, t: Any = (0.0, 0.0, 0.0)) -> np.ndarray:
    """(4, 4) transform from a (3, 3) rotation (identity if None) and a (3,) translation in metres."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=float)
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid (..., 4, 4) transform (batched), without a general matrix inverse."""
    out = np.zeros_like(T)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def rotation_about(axis: Any, angle_rad: float) -> np.ndarray:
    """(3, 3) rotation by `angle_rad` about the unit vector `axis`."""
    axis = np.asarray(axis, dtype=float)
    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle_rad).as_matrix()


def quat_wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of a (3, 3) rotation."""
    q = np.roll(Rotation.from_matrix(R).as_quat(), 1)
    return -q if q[0] < 0 else q


def pose_from_json(obj: dict[str, Any]) -> np.ndarray:
    """(4, 4) transform from `{"position_m": [x, y, z], "orientation_wxyz": [w, x, y, z]}`."""
    w, x, y, z = (float(v) for v in obj.get("orientation_wxyz", (1.0, 0.0, 0.0, 0.0)))
    R = Rotation.from_quat([x, y, z, w]).as_matrix()  # scipy normalises the quaternion
    return make_transform(R, obj.get("position_m", (0.0, 0.0, 0.0)))


def _clean(values: np.ndarray, digits: int) -> list[float]:
    return [round(float(v), digits) + 0.0 for v in values]  # + 0.0 turns -0.0 into 0.0


def pose_to_json(T: np.ndarray, digits: int = 6) -> dict[str, list[float]]:
    """The JSON spelling of a (4, 4) transform."""
    return {
        "position_m": _clean(T[:3, 3], digits),
        "orientation_wxyz": _clean(quat_wxyz_from_matrix(T[:3, :3]), 7),
    }
