"""Anatomical limits of the joints, applied after every ICP step (DESIGN.md 8; docs/tracker.md "hinge
and swing limits").

The elastic bands keep the limbs together but say nothing about how far a joint may turn: the data alone
bent knees forwards and swung a thigh out level with the hip onto a box beside the person. Two kinds:

- hinge limits (`flexion_range_rad` of a hinge): the child's turn about the hinge line, relative to the
  rest pose, is clipped; a knee bends backwards only.
- swing limits (`swing_range_rad`): the direction of a hanging child's axis in its parent's limb frame,
  as an angle forward of straight down and an angle outward (away from the body's middle), is clipped;
  a thigh neither swings out past 60 degrees nor across the other leg past 30.

A limb past a limit is turned back onto it about the parent's anchor point (the joint). Only that limb
moves: its children follow through their bands in the next steps, as they follow any other change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from voodoo_cli.model.body import BodyModel

__all__ = ["HingeLimits", "SwingLimits", "limit_hinges", "limit_swings"]


@dataclass(frozen=True)
class HingeLimits:
    """Hinge joints with a flexion range: parent (H,), child (H,) limb indices, the anchor in the parent's and
    the child's frames (H, 4, 4) turned so that the hinge line is the anchor's x, and the range lo, hi (H,)."""

    parent: np.ndarray
    child: np.ndarray
    anchor2parent: np.ndarray
    anchor2child: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @staticmethod
    def of(body: BodyModel) -> HingeLimits | None:
        idx = body.limb_index()
        js = [j for j in body.joints if j.flexion_range_rad is not None and j.kind == "hinge"]
        if not js:
            return None
        y_to_x = np.eye(4)
        y_to_x[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]  # the line along y: turn y to x
        turn = [np.eye(4) if j.half_axes_m[0] > 0 else y_to_x for j in js]
        return HingeLimits(
            parent=np.array([idx[j.parent_limb] for j in js], dtype=np.intp),
            child=np.array([idx[j.child_limb] for j in js], dtype=np.intp),
            anchor2parent=np.stack([j.anchor2parent @ q for j, q in zip(js, turn)]),
            anchor2child=np.stack([j.anchor2child @ q for j, q in zip(js, turn)]),
            lo=np.array([j.flexion_range_rad[0] for j in js]),
            hi=np.array([j.flexion_range_rad[1] for j in js]),
        )


def limit_hinges(T: np.ndarray, limits: HingeLimits | None) -> None:
    """Keep every limited hinge's flexion in range (in place on poses T (L, 4, 4)): a child turned past a
    limit about the hinge line is turned back onto it about the line through the parent's anchor. Other
    rotation components are left to the bands."""
    if limits is None:
        return
    Fp = T[limits.parent] @ limits.anchor2parent
    Fc = T[limits.child] @ limits.anchor2child
    Rrel = np.swapaxes(Fp[:, :3, :3], 1, 2) @ Fc[:, :3, :3]
    theta = np.arctan2(Rrel[:, 2, 1] - Rrel[:, 1, 2], Rrel[:, 1, 1] + Rrel[:, 2, 2])  # turn about the line (x)
    delta = np.clip(theta, limits.lo, limits.hi) - theta
    out = np.flatnonzero(np.abs(delta) > 1e-9)
    if out.size == 0:
        return
    c, s = np.cos(delta[out]), np.sin(delta[out])
    Rx = np.zeros((out.size, 4, 4))
    Rx[:, 0, 0] = 1.0
    Rx[:, 1, 1], Rx[:, 1, 2], Rx[:, 2, 1], Rx[:, 2, 2] = c, -s, s, c
    Rx[:, 3, 3] = 1.0
    F = Fp[out]
    T[limits.child[out]] = F @ Rx @ np.linalg.inv(F) @ T[limits.child[out]]


@dataclass(frozen=True)
class SwingLimits:
    """Joints with a swing range: parent, child (S,) limb indices, the joint point in the parent's frame
    (S, 3), the side (S,) +1 left / -1 right of the parent's middle, and the ranges forward_lo/hi and
    outward_lo/hi (S,) radians (`Joint.swing_range_rad`)."""

    parent: np.ndarray
    child: np.ndarray
    pivot_parent: np.ndarray
    side: np.ndarray
    forward_lo: np.ndarray
    forward_hi: np.ndarray
    outward_lo: np.ndarray
    outward_hi: np.ndarray

    @staticmethod
    def of(body: BodyModel) -> SwingLimits | None:
        idx = body.limb_index()
        js = [j for j in body.joints if j.swing_range_rad is not None]
        if not js:
            return None
        return SwingLimits(
            parent=np.array([idx[j.parent_limb] for j in js], dtype=np.intp),
            child=np.array([idx[j.child_limb] for j in js], dtype=np.intp),
            pivot_parent=np.stack([j.anchor2parent[:3, 3] for j in js]),
            side=np.array([1.0 if j.anchor2parent[1, 3] >= 0.0 else -1.0 for j in js]),
            forward_lo=np.array([j.swing_range_rad[0][0] for j in js]),
            forward_hi=np.array([j.swing_range_rad[0][1] for j in js]),
            outward_lo=np.array([j.swing_range_rad[1][0] for j in js]),
            outward_hi=np.array([j.swing_range_rad[1][1] for j in js]),
        )


def swing_angles(axis_parent: np.ndarray, side: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(forward, outward) radians (S,) of unit child axes `axis_parent` (S, 3) in their parent's frames."""
    outward = np.arcsin(np.clip(side * axis_parent[:, 1], -1.0, 1.0))
    forward = np.arctan2(axis_parent[:, 0], -axis_parent[:, 2])
    return forward, outward


def limit_swings(T: np.ndarray, limits: SwingLimits | None) -> None:
    """Keep every swing-limited child's axis in range (in place on poses T (L, 4, 4)): a child past a limit
    turns, by the smallest rotation about the joint point, onto the nearest allowed direction (each angle
    clipped)."""
    if limits is None:
        return
    Rp = T[limits.parent, :3, :3]
    axis = np.einsum("sji,sj->si", Rp, T[limits.child, :3, 2])  # the child's z in the parent frame
    forward, outward = swing_angles(axis, limits.side)
    f = np.clip(forward, limits.forward_lo, limits.forward_hi)
    o = np.clip(outward, limits.outward_lo, limits.outward_hi)
    out = np.flatnonzero((np.abs(f - forward) > 1e-9) | (np.abs(o - outward) > 1e-9))
    if out.size == 0:
        return
    f, o = f[out], o[out]
    allowed = np.column_stack([np.cos(o) * np.sin(f), limits.side[out] * np.sin(o), -np.cos(o) * np.cos(f)])
    # the smallest rotation from the axis to the allowed direction, in the parent frame, then in the fixed one
    turn = np.cross(axis[out], allowed)
    angle = np.arctan2(np.linalg.norm(turn, axis=1), np.einsum("si,si->s", axis[out], allowed))
    unit = turn / np.maximum(np.linalg.norm(turn, axis=1, keepdims=True), 1e-12)
    R_parent = Rotation.from_rotvec(unit * angle[:, None]).as_matrix()
    R_fixed = Rp[out] @ R_parent @ np.swapaxes(Rp[out], 1, 2)
    pivot = np.einsum("sij,sj->si", Rp[out], limits.pivot_parent[out]) + T[limits.parent[out], :3, 3]
    child = limits.child[out]
    T[child, :3, :3] = R_fixed @ T[child, :3, :3]
    T[child, :3, 3] = np.einsum("sij,sj->si", R_fixed, T[child, :3, 3] - pivot) + pivot
