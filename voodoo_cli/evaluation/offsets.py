"""The constant part of each joint's error: its mean offset in the true body's own frame (`voodoo eval`).

A joint that is off by the same amount in every frame says that the model's proportions, or the ground
truth's idea of where that joint lies (a motion-capture skeleton's shoulder is not the model's), differ
from the person's; the rest of its error comes and goes with the tracking. Both are reported: the offset
per joint and the error left once it is taken away (docs/eval.md "Constant offsets").

The offset is taken in the truth's body frame at each frame, so that a person who turns keeps one offset:
"up" is the sequence's mean direction from the true hips' middle to the true skull base (else the
shoulders' middle; else the poses' +z): the poses' fixed frame is z-up on a robot, but a log without TF
gives them in the depth camera's own frame (docs/contracts.md). "Left" runs from the right hip to the left
one, levelled; "forward" = left x up. When a matched frame's truth has no hips (or they stand one above the
other), the poses' own frame is used for every frame instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["BODY_FRAME", "JointOffsets", "body_rotations", "constant_offsets", "sequence_up"]

BODY_FRAME = "body"  # the offsets' frame when the truth's hips give one (forward, left, up)
_MIN_HIP_SPAN_M = 0.02  # levelled hip-to-hip distance below which a frame has no "left"


@dataclass(frozen=True)
class JointOffsets:
    """Per joint: the mean of estimate minus truth (mm, along `axes` of `frame`) over the matched frames
    where both exist, and the mean error left after subtracting it; pooled: that error over every pair."""

    frame: str  # BODY_FRAME or the poses' frame_id
    axes: tuple[str, str, str]
    offset_mm: dict[str, tuple[float, float, float]]
    without_offset_mm: dict[str, float]
    mean_without_offset_mm: float


def sequence_up(l_hip_xyz: np.ndarray, r_hip_xyz: np.ndarray, *tops_xyz: np.ndarray) -> np.ndarray:
    """(3,) unit "up" of a sequence: the mean direction from the hips' middle to the first of `tops_xyz`
    (each (M, 3), NaN where missing) that any frame has; +z when none does. Hips (M, 3) each."""
    hips = 0.5 * (np.asarray(l_hip_xyz, float) + np.asarray(r_hip_xyz, float))
    for top in tops_xyz:
        trunk = np.asarray(top, float) - hips
        trunk = trunk[np.all(np.isfinite(trunk), axis=1)]
        norms = np.linalg.norm(trunk, axis=1)
        trunk = trunk[norms > 1e-6] / norms[norms > 1e-6, None]
        if trunk.size and np.linalg.norm(trunk.mean(axis=0)) > 1e-6:
            mean = trunk.mean(axis=0)
            return mean / np.linalg.norm(mean)
    return np.array([0.0, 0.0, 1.0])


def body_rotations(l_hip_xyz: np.ndarray, r_hip_xyz: np.ndarray, up: np.ndarray) -> np.ndarray | None:
    """(M, 3, 3) rotations whose rows are the body's forward, left and up axes in the poses' frame, from the
    true hips (M, 3) each and the sequence's `up` (3,) unit; None when a frame has no usable hips (NaN, or
    less than 2 cm apart across `up`)."""
    up = np.asarray(up, float)
    left = np.asarray(l_hip_xyz, float) - np.asarray(r_hip_xyz, float)
    left = left - (left @ up)[:, None] * up
    span = np.linalg.norm(left, axis=1)
    if left.shape[0] == 0 or not np.all(np.isfinite(span)) or np.any(span < _MIN_HIP_SPAN_M):
        return None
    left /= span[:, None]
    ups = np.broadcast_to(up, left.shape)
    forward = np.cross(left, ups)
    return np.stack([forward, left, ups], axis=1)


def constant_offsets(deltas_mm: np.ndarray, joints: tuple[str, ...], rotations: np.ndarray | None,
                     frame_id: str) -> JointOffsets:  # fmt: skip
    """The offsets of `deltas_mm` (M, J, 3; estimate minus truth in the poses' frame, NaN where missing),
    turned into the body frame by `rotations` (M, 3, 3; `body_rotations`) or left in `frame_id` (None)."""
    if rotations is None:
        local, frame, axes = deltas_mm, frame_id, ("x", "y", "z")
    else:
        local, frame, axes = np.einsum("mij,mkj->mki", rotations, deltas_mm), BODY_FRAME, ("forward", "left", "up")
    present = np.all(np.isfinite(local), axis=2)  # (M, J)
    counts = present.sum(axis=0)
    sums = np.where(present[..., None], local, 0.0).sum(axis=0)
    offset = np.where(counts[:, None] > 0, sums / np.maximum(counts, 1)[:, None], np.nan)  # (J, 3)
    left_over = np.linalg.norm(local - offset[None], axis=2)  # (M, J), NaN where missing
    per_joint = {}
    for j, name in enumerate(joints):
        e = left_over[present[:, j], j]
        per_joint[name] = float(e.mean()) if e.size else math.nan
    pooled = left_over[present]
    return JointOffsets(
        frame=frame,
        axes=axes,
        offset_mm={name: tuple(float(v) for v in offset[j]) for j, name in enumerate(joints)},
        without_offset_mm=per_joint,
        mean_without_offset_mm=float(pooled.mean()) if pooled.size else math.nan,
    )
