"""Finding an arm or a leg again while tracking: which limb chains left points unexplained.

Six ICP steps a frame follow a limb that moves a few centimetres between frames. A leg lifted in a march
or a hop moves 20 cm a frame at 15 Hz (CMU 131_01: the knee rises 40 cm in two frames): its points land
beyond the closest-point distance of the hanging model thigh, the torso takes some, the rest are dropped,
and the model leg stays down until the person's leg comes back to it. What such a frame leaves behind is
visible: points of the person's cluster that no limb surface explains, within reach of the chain that
lost them. `chains_to_search` counts those per chain; the tracker then starts that chain from the
postures of `limb_postures.py`, fits each for a few ICP steps and keeps the one that explains the view
best (`Tracker._search_limbs`, scored like the initialisation's hypotheses). Right after a
(re)initialisation, when there is no velocity to predict from, many unexplained points may also mean the
whole person moved farther than the closest-point distance: the tracker then also tries the whole body
moved toward them.
"""

from __future__ import annotations

import numpy as np

from voodoo_cli.tracking.boxes import candidate_pairs
from voodoo_cli.tracking.closest_point import closest_point_on_limbs

__all__ = ["chains_to_search", "surface_distances", "unexplained_points"]


def surface_distances(point_fixed: np.ndarray, limb2fixed: np.ndarray, params: np.ndarray) -> np.ndarray:
    """(K,) distance in metres from one point (3,) of the fixed frame to the surface of each of K limbs at
    the poses (K, 4, 4) with sizes `params` (K, 5); 0 for a point inside a limb's solid."""
    R = limb2fixed[:, :3, :3]
    q = np.einsum("kji,kj->ik", R, point_fixed[None, :] - limb2fixed[:, :3, 3])  # (3, K) in each limb frame
    _, dist, _ = closest_point_on_limbs(q, params.T)
    a0, b0, a1, b1, length = params.T
    t = np.clip(q[2] / np.maximum(length, 1e-9), 0.0, 1.0)
    a, b = a0 + t * (a1 - a0), b0 + t * (b1 - b0)
    inside = (q[2] >= 0.0) & (q[2] <= length) & ((q[0] / a) ** 2 + (q[1] / b) ** 2 <= 1.0)
    return np.where(inside, 0.0, dist)


def unexplained_points(cluster: np.ndarray, limb2fixed: np.ndarray, params: np.ndarray, tau_m: float) -> np.ndarray:
    """(3, U) the points of `cluster` (3, K) farther than `tau_m` from every limb surface of the poses
    (L, 4, 4) (`params` (L, 5), as in `fit_quality.fit_score`)."""
    if not cluster.shape[1]:
        return cluster
    _, pi, _ = candidate_pairs(cluster, limb2fixed, params, tau_m)
    explained = np.zeros(cluster.shape[1], dtype=bool)
    explained[pi] = True
    return cluster[:, ~explained]


def chains_to_search(
    unexplained: np.ndarray,
    limb2fixed: np.ndarray,
    chain_limbs: dict[tuple[str, str], tuple[int, int]],
    reach_m: dict[tuple[str, str], float],
    min_points: float,
    point_weight: float = 1.0,
) -> list[tuple[str, str]]:
    """The chains (kind, side) with at least `min_points` unexplained points (3, U) within their reach
    (`reach_m`: upper plus lower limb length) of their proximal joint (the upper limb's origin, poses
    (L, 4, 4)), most points first. Each point counts `point_weight` (the cluster's subsampling stride).
    A point may count for several chains: a lifted knee in front of the hips is within reach of both."""
    if not unexplained.shape[1]:
        return []
    counts = {}
    for key, (upper, _lower) in chain_limbs.items():
        joint = limb2fixed[upper, :3, 3]
        near = np.count_nonzero(np.linalg.norm(unexplained - joint[:, None], axis=0) <= reach_m[key])
        if near * point_weight >= min_points:
            counts[key] = near
    return sorted(counts, key=lambda k: -counts[k])
