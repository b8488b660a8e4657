"""2D feature rays and pre-assigned points as correspondences (paper 5.1 / 5.2 "Addition of 2d measurements").

A ray from a 2D feature (skin-colour blob, keypoint) contains the feature: the closest point on the ray
to the limb's reference point is the data point, the reference point the model point. Unlabelled
"skin" candidates (paper 3.1: all skin-candidate regions are handed on) are associated with the face or
a hand by the ray's distance to their reference points (each feature takes at most its nearest
candidate), "hand" with the nearer hand; rays farther than the gate from their point are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from voodoo_cli.model.body import BodyModel

__all__ = ["FeatureTable", "associate_rays", "feature_table", "ray_targets"]

SKIN_TARGETS = ("face", "l_hand", "r_hand")
HAND_TARGETS = ("l_hand", "r_hand")


@dataclass(frozen=True)
class FeatureTable:
    """Reference points a ray or labelled point can attach to: name -> (limb index, (3,) in limb frame)."""

    names: tuple[str, ...]
    limb: np.ndarray  # (F,)
    point_limb: np.ndarray  # (3, F)
    default_weight: np.ndarray  # (F,) weight of a ray whose sensor gave none (NaN): face / hand weight


def feature_table(body: BodyModel, face_weight: float, hand_weight: float) -> FeatureTable:
    idx = body.limb_index()
    points = dict(body.hanim_joints)
    points.update(body.features)  # feature names win over joint names
    names = tuple(points)
    # the face has its own weight; hands and any other attachment point (H-Anim joints) the hand weight
    weights = [face_weight if n == "face" else hand_weight for n in names]
    return FeatureTable(
        names=names,
        limb=np.array([idx[points[n].limb] for n in names], dtype=np.intp),
        point_limb=np.array([points[n].position_m for n in names], dtype=float).T.reshape(3, -1),
        default_weight=np.array(weights, dtype=float),
    )


def _ray_point_distance(origins: np.ndarray, dirs: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(M, F) distance from each ray (M, 3) to each point (F, 3); only the forward half-line counts."""
    v = points[None, :, :] - origins[:, None, :]
    s = np.maximum(np.einsum("mfk,mk->mf", v, dirs), 0.0)
    return np.linalg.norm(v - s[:, :, None] * dirs[:, None, :], axis=2)


def associate_rays(
    table: FeatureTable,
    ref_fixed: np.ndarray,
    origins: np.ndarray,
    dirs: np.ndarray,
    features: tuple[str, ...],
    weights: np.ndarray,
    gate_m: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which reference point each ray attaches to.

    `ref_fixed` (F, 3) the table's points in the fixed frame now. Returns (ray index (R,), feature
    index (R,), weight (R,)) of the rays kept.
    """
    m = len(features)
    if m == 0 or not table.names:
        return np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros(0)
    dist = _ray_point_distance(origins, dirs, ref_fixed)
    pos = {n: i for i, n in enumerate(table.names)}
    skin_cols = [pos[n] for n in SKIN_TARGETS if n in pos]
    hand_cols = [pos[n] for n in HAND_TARGETS if n in pos]
    target = np.full(m, -1, dtype=np.intp)
    for i, name in enumerate(features):
        if name in pos:
            target[i] = pos[name]
        elif name == "hand" and hand_cols:
            target[i] = hand_cols[int(np.argmin(dist[i, hand_cols]))]
    # skin candidates: every feature takes its nearest candidate, each candidate serves one feature
    skin = np.array([f == "skin" for f in features])
    if skin.any() and skin_cols:
        free = skin.copy()
        order = sorted(skin_cols, key=lambda c: float(np.min(np.where(skin, dist[:, c], np.inf))))
        for c in order:
            d = np.where(free, dist[:, c], np.inf)
            i = int(np.argmin(d))
            if np.isfinite(d[i]):
                target[i] = c
                free[i] = False
    kept = np.flatnonzero(target >= 0)
    kept = kept[dist[kept, target[kept]] <= gate_m]
    feat = target[kept]
    w = np.where(np.isfinite(weights[kept]), weights[kept], table.default_weight[feat])
    return kept, feat, w


def ray_targets(ref_fixed: np.ndarray, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """(R, 3) closest points on rays (R, 3) to their reference points (R, 3), forward half-line only."""
    s = np.maximum(np.einsum("rk,rk->r", ref_fixed - origins, dirs), 0.0)
    return origins + s[:, None] * dirs
