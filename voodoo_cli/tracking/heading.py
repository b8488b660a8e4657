"""Front / back relabelling of a posed body (a depth sensor hardly tells a person's front from their back).

A body whose left and right limbs mirror each other, and whose limbs' cross-sections are centred
ellipses, has the same surface when (1) every `l_*` limb takes the pose of its `r_*` partner and vice
versa and (2) every limb turns 180 degrees about its own axis (the limb frame's z). Only the labels
change: what was the front is the back, the left is the right. The tracker uses this when the motion
says the person faces the other way (`Tracker._check_heading`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["FACE_TOP_HEAD_LENGTHS", "face_ray", "face_seen", "mirror_limbs", "turn_around"]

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
    further up is a face merged with skin-coloured background."""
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
    if not ok.any():
        return None
    return int(np.flatnonzero(rows)[int(np.argmin(np.where(ok, dist, np.inf)))])
