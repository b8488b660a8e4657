"""Anatomical limits of the joints (DESIGN.md 8; docs/tracker.md, the loop's hinge, swing and bend limits,
and "Elbows bent backwards"): the hinge and swing limits after every ICP step, the bend limits on each
tracked frame's start pose.

The elastic bands keep the limbs together but say nothing about how far a joint may turn: the data alone
bent knees forwards, swung a thigh out level with the hip onto a box beside the person, and carried
forearms bent backwards on from frame to frame. Three kinds:

- hinge limits (`flexion_range_rad` of a hinge): the child's turn about the hinge line, relative to the
  rest pose, is clipped; a knee bends backwards only.
- swing limits (`swing_range_rad`): the direction of a hanging child's axis in its parent's limb frame,
  as an angle forward of straight down and an angle outward (away from the body's middle), is clipped;
  a thigh neither swings out past 60 degrees nor across the other leg past 30.
- bend limits (`bend_back_max_rad`): a child may not bend backwards off its parent's axis by more than
  this; "backwards" is the grandparent's forward direction carried along by the parent's swing from its
  rest direction. An elbow bends forwards, or sideways with the upper arm turned in or out, but never
  back; the parent's own roll cannot say which way is forward, since a cylinder looks the same turned
  about its axis, so the upper arm's swing from the torso says it. Applied where a tracked frame starts
  (the prediction), not in the ICP steps: limited in every step, a forearm fought the points wrongly
  assigned to it, and the fight turned the upper arm and the torso (the 18 logs, every frame: 53.0 -> 66.6 mm).

A limb past a limit is turned back onto it about the parent's anchor point (the joint). Only that limb
moves: its children follow through their bands in the next steps, as they follow any other change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from voodoo_cli.errors import ConfigError
from voodoo_cli.model.body import BodyModel

__all__ = [
    "BendLimits", "GapLimits", "HingeLimits", "SwingLimits", "bend_forward", "hinge_flexions", "limit_bends",
    "limit_gaps", "limit_hinges", "limit_swings", "turn_hinges",
]  # fmt: skip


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


def hinge_flexions(T: np.ndarray, limits: HingeLimits) -> tuple[np.ndarray, np.ndarray]:
    """Each hinge's parent anchor frame (H, 4, 4) at the poses T (L, 4, 4) and its flexion (H,) rad: the
    child's turn about the hinge line (the anchor's x) relative to the parent."""
    Fp = T[limits.parent] @ limits.anchor2parent
    Fc = T[limits.child] @ limits.anchor2child
    Rrel = np.swapaxes(Fp[:, :3, :3], 1, 2) @ Fc[:, :3, :3]
    return Fp, np.arctan2(Rrel[:, 2, 1] - Rrel[:, 1, 2], Rrel[:, 1, 1] + Rrel[:, 2, 2])


def turn_hinges(T: np.ndarray, limits: HingeLimits, hinges: np.ndarray, anchors: np.ndarray, delta: np.ndarray) -> None:
    """Turn the children of `hinges` (K,) by `delta` (K,) rad about their hinge lines through the parent
    anchors `anchors` (K, 4, 4) (in place on the poses T (L, 4, 4); the children's own children stay)."""
    c, s = np.cos(delta), np.sin(delta)
    Rx = np.zeros((hinges.size, 4, 4))
    Rx[:, 0, 0] = 1.0
    Rx[:, 1, 1], Rx[:, 1, 2], Rx[:, 2, 1], Rx[:, 2, 2] = c, -s, s, c
    Rx[:, 3, 3] = 1.0
    T[limits.child[hinges]] = anchors @ Rx @ np.linalg.inv(anchors) @ T[limits.child[hinges]]


def limit_hinges(T: np.ndarray, limits: HingeLimits | None) -> None:
    """Keep every limited hinge's flexion in range (in place on poses T (L, 4, 4)): a child turned past a
    limit about the hinge line is turned back onto it about the line through the parent's anchor. Other
    rotation components are left to the bands."""
    if limits is None:
        return
    Fp, theta = hinge_flexions(T, limits)
    delta = np.clip(theta, limits.lo, limits.hi) - theta
    out = np.flatnonzero(np.abs(delta) > 1e-9)
    if out.size == 0:
        return
    turn_hinges(T, limits, out, Fp[out], delta[out])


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
    _turn_onto(T, limits.child[out], limits.parent[out], limits.pivot_parent[out], Rp[out], axis[out], allowed)


def _turn_onto(T: np.ndarray, child: np.ndarray, parent: np.ndarray, pivot_parent: np.ndarray, R_ref: np.ndarray,
               axis: np.ndarray, allowed: np.ndarray) -> None:
    """Turn limbs `child` (K,) of poses T (L, 4, 4), in place, by the smallest rotation taking their unit
    `axis` (K, 3) onto `allowed` (K, 3), both in reference frames with rotations `R_ref` (K, 3, 3), about
    their joint points (`pivot_parent` (K, 3) in the frames of limbs `parent` (K,))."""
    turn = np.cross(axis, allowed)
    angle = np.arctan2(np.linalg.norm(turn, axis=1), np.einsum("ki,ki->k", axis, allowed))
    unit = turn / np.maximum(np.linalg.norm(turn, axis=1, keepdims=True), 1e-12)
    R_fixed = R_ref @ Rotation.from_rotvec(unit * angle[:, None]).as_matrix() @ np.swapaxes(R_ref, 1, 2)
    pivot = np.einsum("kij,kj->ki", T[parent, :3, :3], pivot_parent) + T[parent, :3, 3]
    T[child, :3, :3] = R_fixed @ T[child, :3, :3]
    T[child, :3, 3] = np.einsum("kij,kj->ki", R_fixed, T[child, :3, 3] - pivot) + pivot


# Past this swing of the parent from its rest direction (135 degrees: an upper arm raised above the
# shoulder) the carried-along forward direction turns fast with small changes of the swing and means
# little; the bend is left free there.
_BEND_MAX_SWING_COS = -0.7


@dataclass(frozen=True)
class BendLimits:
    """Joints with a bend limit: grandparent, parent, child (B,) limb indices; the parent's rest axis and
    the forward direction across it (B, 3), both unit, in the grandparent's frame; the joint point in the
    parent's frame (B, 3); the limit as a sine (B,): the child's axis may lead backwards by at most it."""

    grand: np.ndarray
    parent: np.ndarray
    child: np.ndarray
    rest_axis: np.ndarray
    rest_forward: np.ndarray
    pivot_parent: np.ndarray
    min_forward: np.ndarray

    @staticmethod
    def of(body: BodyModel) -> BendLimits | None:
        idx = body.limb_index()
        parent_of = {b.name: b.parent for b in body.limbs}
        js = [j for j in body.joints if j.bend_back_max_rad is not None and parent_of[j.parent_limb] is not None]
        if not js:
            return None
        rest = body.rest_limb2body()
        grand = [parent_of[j.parent_limb] for j in js]
        axis = np.stack([rest[g][:3, :3].T @ rest[j.parent_limb][:3, 2] for g, j in zip(grand, js)])
        forward = np.array([1.0, 0.0, 0.0]) - axis[:, :1] * axis  # the grandparent's x across the rest axis
        forward /= np.maximum(np.linalg.norm(forward, axis=1, keepdims=True), 1e-12)
        return BendLimits(
            grand=np.array([idx[g] for g in grand], dtype=np.intp),
            parent=np.array([idx[j.parent_limb] for j in js], dtype=np.intp),
            child=np.array([idx[j.child_limb] for j in js], dtype=np.intp),
            rest_axis=axis,
            rest_forward=forward,
            pivot_parent=np.stack([j.anchor2parent[:3, 3] for j in js]),
            min_forward=-np.sin(np.array([j.bend_back_max_rad for j in js])),
        )


def bend_forward(T: np.ndarray, limits: BendLimits) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward (B, 3), child axis (B, 3), usable (B,) bool), both unit vectors in the grandparent's frame,
    for poses T (L, 4, 4): the rest forward direction turned by the parent's swing (the smallest rotation
    from its rest axis to its axis now), and the child's axis; usable is False where the swing is too
    large for the forward direction to mean anything."""
    Rg = T[limits.grand, :3, :3]
    axis = np.einsum("bji,bj->bi", Rg, T[limits.parent, :3, 2])  # the parent's z in the grandparent's frame
    child = np.einsum("bji,bj->bi", Rg, T[limits.child, :3, 2])
    u, w = limits.rest_axis, limits.rest_forward
    c = np.cross(u, axis)
    cos = np.einsum("bi,bi->b", u, axis)
    usable = cos > _BEND_MAX_SWING_COS
    # Rodrigues for the rotation taking u onto axis: R w = w + c x w + c x (c x w) / (1 + cos)
    cw = np.cross(c, w)
    forward = w + cw + np.cross(c, cw) / np.maximum(1.0 + cos, 1e-6)[:, None]
    forward /= np.maximum(np.linalg.norm(forward, axis=1, keepdims=True), 1e-12)
    return forward, child, usable


def limit_bends(T: np.ndarray, limits: BendLimits | None) -> None:
    """Keep every bend-limited child from bending backwards past its limit (in place on poses T (L, 4, 4)):
    a child leading backwards too far turns, by the smallest rotation about its joint point, onto the
    limit (its sideways and along-axis parts kept in proportion)."""
    if limits is None:
        return
    forward, child, usable = bend_forward(T, limits)
    lead = np.einsum("bi,bi->b", forward, child)
    out = np.flatnonzero(usable & (lead < limits.min_forward))
    if out.size == 0:
        return
    m = limits.min_forward[out]
    across = child[out] - lead[out, None] * forward[out]  # the child's axis without its backward part
    across /= np.maximum(np.linalg.norm(across, axis=1, keepdims=True), 1e-12)
    allowed = m[:, None] * forward[out] + np.sqrt(1.0 - m * m)[:, None] * across
    _turn_onto(T, limits.child[out], limits.parent[out], limits.pivot_parent[out], T[limits.grand[out], :3, :3],
               child[out], allowed)  # fmt: skip


@dataclass(frozen=True)
class GapLimits:
    """Joints whose band points may part by at most `max_gap_m`: parent, child (G,) limb indices, parents
    before their children; the joint point (the anchor's origin) in the parent's and the child's frame
    (G, 4) homogeneous; `moves` (G, L) bool, the child and every limb that hangs on it."""

    parent: np.ndarray
    child: np.ndarray
    joint_parent: np.ndarray
    joint_child: np.ndarray
    moves: np.ndarray
    max_gap_m: float

    @staticmethod
    def of(body: BodyModel, max_gap_m: float, limbs: tuple[str, ...] = ()) -> GapLimits | None:
        """The limits for children `limbs` (names; empty: every limb with a parent); None when `max_gap_m`
        is 0 or no such joint exists."""
        idx = body.limb_index()
        unknown = sorted(set(limbs) - set(idx))
        if unknown:  # (also with the limit off: a misspelt name would wait until someone turns it on)
            raise ConfigError(f"tracker.joints.gap_limbs: body model {body.name!r} has no limb {', '.join(unknown)}")
        if max_gap_m <= 0:
            return None
        parent_of = {b.name: b.parent for b in body.limbs}
        js = [j for j in body.joints
              if parent_of[j.child_limb] == j.parent_limb and (not limbs or j.child_limb in limbs)]  # fmt: skip
        if not js:
            return None
        depth = {}
        for b in body.limbs:  # parents come first in a body file (model/body.py checks the tree)
            depth[b.name] = 0 if b.parent is None else depth[b.parent] + 1
        js.sort(key=lambda j: depth[j.child_limb])
        moves = np.zeros((len(js), len(body.limbs)), dtype=bool)
        for k, j in enumerate(js):
            moves[k, body.subtree(idx[j.child_limb])] = True
        return GapLimits(
            parent=np.array([idx[j.parent_limb] for j in js], dtype=np.intp),
            child=np.array([idx[j.child_limb] for j in js], dtype=np.intp),
            joint_parent=np.stack([j.anchor2parent[:, 3] for j in js]),
            joint_child=np.stack([j.anchor2child[:, 3] for j in js]),
            moves=moves,
            max_gap_m=float(max_gap_m),
        )


def limit_gaps(T: np.ndarray, limits: GapLimits | None) -> None:
    """Keep every limited joint's two points within `max_gap_m` (in place on poses T (L, 4, 4)): a child
    farther from its parent's joint point is moved along the gap, with the limbs that hang on it, to that
    distance; parents first, so a moved arm's forearm is judged where the arm took it. Nothing turns."""
    if limits is None:
        return
    for k in range(limits.child.size):
        on_parent = T[limits.parent[k]] @ limits.joint_parent[k]
        on_child = T[limits.child[k]] @ limits.joint_child[k]
        gap = on_parent[:3] - on_child[:3]
        distance = float(np.linalg.norm(gap))
        if distance > limits.max_gap_m:
            T[limits.moves[k], :3, 3] += gap * (1.0 - limits.max_gap_m / distance)
