"""Front / back relabelling of a posed body (a depth sensor hardly tells a person's front from their back).

A body whose left and right limbs mirror each other, and whose limbs' cross-sections are centred
ellipses, has the same surface when (1) every `l_*` limb takes the pose of its `r_*` partner and vice
versa and (2) every limb turns 180 degrees about its own axis (the limb frame's z). Only the labels
change: what was the front is the back, the left is the right. The tracker uses this when the motion
says the person faces the other way (`Tracker._check_heading`).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "FACE_BELOW_CROWN_HEAD_LENGTHS", "FACE_TOP_HEAD_LENGTHS", "crown_height", "face_ray", "face_seen", "mirror_limbs",
    "turn_around",
]  # fmt: skip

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


# A face's skin reaches up to the hairline, well above the skull base (simulated heads, top edge over the
# true skull base: +8.3 to +12.5 cm facing the camera; a real forehead's hairline lies 10-14 cm over the ear
# lobes); seen past a head turned away, the skin is the nape below the hair (-3.2 to +0.9 cm). Skin whose
# top edge is not at least this share of the head limb's length (6.6 cm of the default 27.5) above the
# skull base is no face. Measured from the skull base, not from the face point: that point is where a face
# blob's centroid lies (mid-face, since 2026-12-15), 4.5 cm below the eye line it used to be on, and a
# threshold over it let the nape of a walker facing away pass for a face.
FACE_TOP_HEAD_LENGTHS = 0.24
# ... and a face's blob reaches well above its own centroid: from the mouth to the hairline, 9-14 cm on the
# simulator's subjects seen from the front (its top edge against its centroid, at the blob's range); what
# a camera sees of a head turned away (the nape, an ear past the hair) is a small blob, 3-4 cm from its
# centroid to its top. At least this share of the head limb's length (5.5 cm of the default 27.5).
FACE_EXTENT_HEAD_LENGTHS = 0.2
# ... but not much more than a face's: a skin-coloured wall or poster behind the head joins the face's blob
# where the depth gate has grown the head's depth over it (the colour and depth captures apart in time), and
# such a blob reached 0.69-0.89 head lengths above its centroid (walk-B's poster, meredith_walk_across-N)
# where faces seen from the front reach 0.31-0.49, at most 0.64 over 9 logs; the merged blob is no evidence
# of where the face is, and it turned correctly tracked walkers around.
FACE_MAX_EXTENT_HEAD_LENGTHS = 0.65
# ... and a face's top edge is near the crown the depth sensor sees: the hairline is a few centimetres below
# it, the nape's top (below the hair at the back) most of a head below. Over the simulator's subjects the top
# edge of faces seen from the front to the side lay -9 (the crown above the depth image) to +7.3 cm below
# the highest depth point over the head (wave, bow, walk logs), the napes of a 1.93 m walker at 4 m who
# turned away 10.3-13.2 cm. The test against the model's skull base above alone let those napes pass once
# the model had sunk 13 cm in a turn, and the walker was turned round for 1.4 s (walk-A of the second seed
# set: 24 frames 300 mm off). At most this share of the head limb's length (9.6 cm of the default 27.5).
FACE_BELOW_CROWN_HEAD_LENGTHS = 0.35
_CROWN_RADIUS_M = 0.15  # the column over the face point the crown is looked for in (a head is 19 cm wide)
_CROWN_SPAN_M = 0.4  # ... within this height of the face point (no shoulder, no raised hand above the head)
_CROWN_MIN_POINTS = 10  # fewer points there: no crown (2D only, or the head outside the depth image)
_CROWN_PERCENTILE = 98.0  # the highest points but the few noisiest


def crown_height(points_fixed: np.ndarray, face_xyz: np.ndarray, up: np.ndarray) -> float | None:
    """Height along `up` (3,, unit) of the top of the head the depth points (3, N) show over the face point
    `face_xyz` (3,): a high percentile of the points within `_CROWN_RADIUS_M` of the vertical through it and
    `_CROWN_SPAN_M` of its height; None with fewer than `_CROWN_MIN_POINTS` there. Fixed frame, metres."""
    if not points_fixed.shape[1]:
        return None
    rel = points_fixed - face_xyz[:, None]
    height = up @ rel
    across = np.linalg.norm(rel - np.outer(up, height), axis=0)
    near = (across <= _CROWN_RADIUS_M) & (np.abs(height) <= _CROWN_SPAN_M)
    if np.count_nonzero(near) < _CROWN_MIN_POINTS:
        return None
    return float(up @ face_xyz + np.percentile(height[near], _CROWN_PERCENTILE))


def face_seen(face_xyz: np.ndarray, origins: np.ndarray, *args, **kwargs) -> np.ndarray | None:
    """The origin (3,) of the ray `face_ray` picks, or None (same arguments)."""
    i = face_ray(face_xyz, origins, *args, **kwargs)
    return None if i is None else origins[i]


def face_ray(
    face_xyz: np.ndarray,
    origins: np.ndarray,
    dirs: np.ndarray,
    features: tuple[str, ...],
    ranges: np.ndarray | None,
    gate_m: float,
    range_tolerance_m: float,
    head_up: np.ndarray | None = None,
    head_length_m: float = 0.0,
    tops: np.ndarray | None = None,
    skullbase_xyz: np.ndarray | None = None,
    crown_m: float | None = None,
    up: np.ndarray | None = None,
) -> int | None:
    """The index (into the M rays) of the face or skin ray passing within `gate_m` of the face point
    `face_xyz` (3,) nearest to it, or None. A skin blob where the head is means the face is what the
    camera sees there (the back of a head shows hair); where the blob's range was measured it must agree
    with the point's. `origins`, `dirs` (M, 3), `ranges` (M,) NaN where unknown.

    With the head's axis `head_up` (3,, unit), `head_length_m` and `tops` (M, 3), the directions through
    the blobs' top edges, the top edge (at the blob's measured range, else at the face point's distance)
    must lie `FACE_TOP_HEAD_LENGTHS` head lengths above `skullbase_xyz` (3,; None: the face point) along
    that axis, and `FACE_EXTENT_HEAD_LENGTHS` to `FACE_MAX_EXTENT_HEAD_LENGTHS` from the blob's centroid: a
    nape or an ear seen past a head turned away is skin too, below the hair and small, and a blob reaching
    further up is a face merged with skin-coloured background. With `crown_m` (the top of the head along `up`
    (3,, unit) as the depth shows it, `crown_height`), the top edge must also lie no more than
    `FACE_BELOW_CROWN_HEAD_LENGTHS` head lengths below it: a nape passes the skull-base test of a model sunk
    in a turn, not this one."""
    rows = np.array([f in ("skin", "face") for f in features], dtype=bool)
    if not rows.any():
        return None
    o, d = origins[rows], dirs[rows]
    v = face_xyz[None, :] - o
    along = np.einsum("mk,mk->m", v, d)
    dist = np.linalg.norm(v - np.maximum(along, 0.0)[:, None] * d, axis=1)
    ok = (along > 0.0) & (dist <= gate_m)
    r = None if ranges is None else np.asarray(ranges, dtype=float).reshape(-1)[rows]
    if r is not None:
        ok &= ~np.isfinite(r) | (np.abs(along - r) <= range_tolerance_m)
    if head_up is not None and head_length_m > 0.0 and tops is not None and len(tops) == len(features):
        depth = along if r is None else np.where(np.isfinite(r), r, along)
        top = o + depth[:, None] * np.asarray(tops, dtype=float)[rows]  # (M', 3) the blobs' top edges
        base = face_xyz if skullbase_xyz is None else np.asarray(skullbase_xyz, dtype=float)
        rise = (top - base[None, :]) @ np.asarray(head_up, dtype=float)
        ok &= rise >= FACE_TOP_HEAD_LENGTHS * head_length_m
        extent = np.linalg.norm(top - (o + depth[:, None] * d), axis=1)  # (M',) centroid to top edge
        ok &= extent >= FACE_EXTENT_HEAD_LENGTHS * head_length_m
        ok &= extent <= FACE_MAX_EXTENT_HEAD_LENGTHS * head_length_m
        if crown_m is not None and up is not None:
            ok &= crown_m - top @ np.asarray(up, dtype=float) <= FACE_BELOW_CROWN_HEAD_LENGTHS * head_length_m
    if not ok.any():
        return None
    return int(np.flatnonzero(rows)[int(np.argmin(np.where(ok, dist, np.inf)))])
