"""Point filters before the ICP loop (paper 5.2): whole-body box, per-limb boxes, downsampling.

Points are structure-of-arrays (3, N) in the fixed frame. Limb poses are stacked (L, 4, 4) in the
body's limb order; limb shapes (L, 5) = [a0, b0, a1, b1, length].
"""

from __future__ import annotations

import numpy as np

from voodoo_cli.tracking.closest_point import closest_point_on_limbs

__all__ = [
    "OVERLAP_POLICIES",
    "PointGroups",
    "assign_to_limbs",
    "body_box_mask",
    "candidate_pairs",
    "downsample",
    "limb_box_corners",
    "resolve_overlap",
]


def limb_box_corners(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tight boxes in the limb frames: lower (L, 3) and upper (L, 3) corners."""
    ax = np.maximum(params[:, 0], params[:, 2])
    by = np.maximum(params[:, 1], params[:, 3])
    zero = np.zeros_like(ax)
    return np.stack([-ax, -by, zero], axis=1), np.stack([ax, by, params[:, 4]], axis=1)


def body_box_mask(points: np.ndarray, limb2fixed: np.ndarray, params: np.ndarray, enlargement_m: float) -> np.ndarray:
    """(N,) bool: points (3, N) inside the axis-aligned box around all limb boxes, enlarged on every side."""
    lo, hi = limb_box_corners(params)
    # the 8 corners of every limb box, in the fixed frame
    pick = np.array([[i >> k & 1 for k in range(3)] for i in range(8)], dtype=bool)  # (8, 3)
    corners = np.where(pick[None], hi[:, None, :], lo[:, None, :])  # (L, 8, 3)
    world = np.einsum("lij,lkj->lki", limb2fixed[:, :3, :3], corners) + limb2fixed[:, None, :3, 3]
    box_lo = world.reshape(-1, 3).min(axis=0) - enlargement_m
    box_hi = world.reshape(-1, 3).max(axis=0) + enlargement_m
    return np.all((points >= box_lo[:, None]) & (points <= box_hi[:, None]), axis=0)


def _to_limb_frames(points: np.ndarray, limb2fixed: np.ndarray) -> np.ndarray:
    """(L, 3, N): every point in every limb frame."""
    Rt = np.swapaxes(limb2fixed[:, :3, :3], 1, 2)
    return Rt @ points[None] - (Rt @ limb2fixed[:, :3, 3:4])


class PointGroups:
    """Rows grouped by the point they belong to (a point in several limb boxes has several rows).

    Built once per frame from `point_index` (K,); `group_min` then costs one sort-free reduction.
    """

    def __init__(self, point_index: np.ndarray) -> None:
        self.order = np.argsort(point_index, kind="stable")
        sorted_pid = point_index[self.order]
        first = np.concatenate([[True], sorted_pid[1:] != sorted_pid[:-1]]) if sorted_pid.size else np.zeros(0, bool)
        self.starts = np.flatnonzero(first)
        group_sorted = np.cumsum(first) - 1
        self.group = np.empty_like(group_sorted)
        self.group[self.order] = group_sorted  # row -> its point's group

    def group_min(self, values: np.ndarray) -> np.ndarray:
        """(K,) the smallest of `values` (K,) over each row's group."""
        if values.size == 0:
            return values
        return np.minimum.reduceat(values[self.order], self.starts)[self.group]

    def nearest_limb(self, dist: np.ndarray, limb: np.ndarray) -> np.ndarray:
        """(K,) for each row, the limb of the nearest row of its point (the largest index on ties)."""
        if dist.size == 0:
            return limb
        best = self.group_min(dist)
        cand = np.where(dist <= best, limb, -1)
        return np.maximum.reduceat(cand[self.order], self.starts)[self.group]


def _shared(dist, limb, groups, adjacency, margin):
    return np.ones(dist.shape, dtype=bool)


def _exclusive(dist, limb, groups, adjacency, margin):
    return limb == groups.nearest_limb(dist, limb)  # one limb per point, also on ties


def _adjacent(dist, limb, groups, adjacency, margin):
    # the nearest limb keeps the point; another containing limb shares it only when it is adjacent to
    # the nearest (a knee point for thigh and shank, never for the other leg) and about as near
    nearest = groups.nearest_limb(dist, limb)
    return adjacency[limb, nearest] & (dist <= groups.group_min(dist) + margin)


# overlap policy (paper 5.2 "Assigning points to limb models") -> which (limb, point) rows are kept,
# given each row's distance to its limb's surface
OVERLAP_POLICIES = {"shared": _shared, "exclusive": _exclusive, "adjacent": _adjacent}


def resolve_overlap(
    dist: np.ndarray, limb: np.ndarray, groups: PointGroups, policy: str, adjacency: np.ndarray, margin_m: float
) -> np.ndarray:
    """(K,) bool: rows kept by the overlap policy (run at the frame's start and again in every ICP step)."""
    return OVERLAP_POLICIES[policy](dist, limb, groups, adjacency, margin_m)


def candidate_pairs(
    points: np.ndarray, limb2fixed: np.ndarray, params: np.ndarray, enlargement_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (limb, point) pair whose enlarged oriented limb box holds the point.

    `points` (3, N) fixed frame. Returns limb_index (K,), point_index (K,) sorted by limb then point,
    and the distance (K,) of the point to that limb's surface at the given poses.
    """
    q = _to_limb_frames(points, limb2fixed)
    lo, hi = limb_box_corners(params)
    inbox = np.all((q >= (lo - enlargement_m)[:, :, None]) & (q <= (hi + enlargement_m)[:, :, None]), axis=1)
    li, pi = np.nonzero(inbox)
    _, d, _ = closest_point_on_limbs(np.ascontiguousarray(q[li, :, pi].T), np.ascontiguousarray(params[li].T))
    return li, pi, d


def assign_to_limbs(
    points: np.ndarray,
    limb2fixed: np.ndarray,
    params: np.ndarray,
    enlargement_m: float,
    policy: str,
    adjacency: np.ndarray,
    share_margin_m: float = 0.03,
) -> tuple[np.ndarray, np.ndarray]:
    """Point-limb pairs from the enlarged limb boxes and the overlap policy ("nearest" = exact surface
    distance at the given poses). Returns (limb_index (K,), point_index (K,)) sorted by limb then point;
    a shared point appears once per limb."""
    li, pi, d = candidate_pairs(points, limb2fixed, params, enlargement_m)
    keep = resolve_overlap(d, li, PointGroups(pi), policy, adjacency, share_margin_m)
    return li[keep], pi[keep]


def downsample(limb_idx: np.ndarray, n_limbs: int, factor: float, min_points: int, max_points: int) -> np.ndarray:
    """(K,) bool: evenly strided selection per limb of pairs sorted by limb (deterministic).

    A limb with c pairs keeps min(c, max_points, max(min_points, round(factor * c))) of them.
    """
    counts = np.bincount(limb_idx, minlength=n_limbs)
    keep_n = np.minimum(np.minimum(counts, max_points), np.maximum(min_points, np.rint(factor * counts))).astype(
        np.int64
    )
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.arange(limb_idx.size) - starts[limb_idx]
    c = np.maximum(counts[limb_idx], 1)
    k = keep_n[limb_idx]
    # pair of rank r is kept when floor((r + 1) k / c) steps past floor(r k / c): exactly k per limb
    return ((rank + 1) * k) // c > (rank * k) // c
