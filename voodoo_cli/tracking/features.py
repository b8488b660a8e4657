"""2D feature rays and pre-assigned points as correspondences (paper 5.1 / 5.2 "Addition of 2d measurements").

A ray from a 2D feature (skin-colour blob, keypoint) contains the feature: the closest point on the ray
to the limb's reference point is the data point, the reference point the model point.

Association (paper 3.1: all skin-candidate regions are handed on, the tracker chooses):

- a ray labelled with a reference point's name ("face", "l_hand", an H-Anim joint) attaches to it;
  "hand" to the nearer hand;
- unlabelled "skin" candidates are matched one to one with the face and the hands not already served
  by a labelled ray (Hungarian assignment, `scipy.optimize.linear_sum_assignment`), the cost of a pair
  being the ray's distance to the reference point at the current poses;
- every pair is gated: the ray must pass within `gate_m` of the point, and when the depth sensor measured
  the blob's range along its ray, that range must agree with the point's within `range_tolerance_m`
  (a skin-coloured poster or box behind the person is seen by the ToF camera where it is: far away);
- a candidate whose range is known and agrees is preferred to one whose range is unknown (outside the
  depth camera's view): the unknown one costs `gate_m` more, so it only wins when no measured candidate
  passes the gate. Without depth (`--sensors camera`) all are unknown and the cost is the distance alone.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from voodoo_cli.model.body import BodyModel
from voodoo_cli.sensors.types import Measurements

__all__ = [
    "FeatureTable",
    "associate_rays",
    "depth_only",
    "feature_table",
    "ray_targets",
    "sensor_limb_rows",
    "without_points",
    "without_rays",
]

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


def _ray_point_geometry(origins: np.ndarray, dirs: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(M, F) distance from each ray (M, 3) to each point (F, 3), forward half-line only, and (M, F) the
    point's position along the ray (metres from the origin; negative = behind the camera)."""
    v = points[None, :, :] - origins[:, None, :]
    along = np.einsum("mfk,mk->mf", v, dirs)
    s = np.maximum(along, 0.0)
    return np.linalg.norm(v - s[:, :, None] * dirs[:, None, :], axis=2), along


def _ray_point_distance(origins: np.ndarray, dirs: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(M, F) distance from each ray (M, 3) to each point (F, 3); only the forward half-line counts."""
    return _ray_point_geometry(origins, dirs, points)[0]


def _assign(cost: np.ndarray, feasible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one assignment of rows (candidates) to columns (features) of least total cost among the
    feasible pairs; returns (rows, cols) of the pairs kept."""
    from scipy.optimize import linear_sum_assignment

    if not feasible.any():
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    # an infeasible pair costs more than any feasible assignment can: the solver avoids it when it can,
    # and it is dropped afterwards when it cannot
    big = 1.0 + float(cost[feasible].sum()) * 2.0
    rows, cols = linear_sum_assignment(np.where(feasible, cost, big))
    ok = feasible[rows, cols]
    return rows[ok], cols[ok]


def associate_rays(
    table: FeatureTable,
    ref_fixed: np.ndarray,
    origins: np.ndarray,
    dirs: np.ndarray,
    features: tuple[str, ...],
    weights: np.ndarray,
    gate_m: float,
    ranges: np.ndarray | None = None,
    range_tolerance_m: float = 0.4,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which reference point each ray attaches to (module docstring).

    `ref_fixed` (F, 3) the table's points in the fixed frame now; `origins`, `dirs` (M, 3); `weights`
    (M,) (NaN = the feature's default weight); `ranges` (M,) the measured range along each ray to the
    blob's surface, NaN (or `ranges` None) where unknown. Returns (ray index (R,), feature index (R,),
    weight (R,)) of the rays kept.
    """
    m = len(features)
    if m == 0 or not table.names:
        return np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros(0)
    dist, along = _ray_point_geometry(origins, dirs, ref_fixed)
    rng = np.full(m, np.nan) if ranges is None else np.asarray(ranges, dtype=float).reshape(m)
    known = np.isfinite(rng)
    # the blob's surface is in front of the reference point (the centre of a hand or head) by a few cm
    # only; a poster on the wall behind is metres away along the same ray
    depth_ok = ~known[:, None] | (np.abs(along - rng[:, None]) <= range_tolerance_m)
    feasible = (dist <= gate_m) & depth_ok & (along > 0.0)
    pos = {n: i for i, n in enumerate(table.names)}
    hand_cols = [pos[n] for n in HAND_TARGETS if n in pos]
    target = np.full(m, -1, dtype=np.intp)
    for i, name in enumerate(features):
        if name in pos:
            target[i] = pos[name]
        elif name == "hand" and hand_cols:
            target[i] = hand_cols[int(np.argmin(dist[i, hand_cols]))]
    labelled = np.flatnonzero(target >= 0)
    labelled = labelled[feasible[labelled, target[labelled]]]
    # skin candidates: one to one with the face and the hands that no labelled ray serves
    served = set(target[labelled].tolist())
    skin_cols = np.array([pos[n] for n in SKIN_TARGETS if n in pos and pos[n] not in served], dtype=np.intp)
    skin_rows = np.flatnonzero(np.array([f == "skin" for f in features]))
    rays = [labelled]
    feats = [target[labelled]]
    if skin_rows.size and skin_cols.size:
        sub = np.ix_(skin_rows, skin_cols)
        cost = dist[sub] + np.where(known[skin_rows], 0.0, gate_m)[:, None]
        r, c = _assign(cost, feasible[sub])
        rays.append(skin_rows[r])
        feats.append(skin_cols[c])
    kept = np.concatenate(rays).astype(np.intp)
    feat = np.concatenate(feats).astype(np.intp)
    order = np.argsort(kept, kind="stable")
    kept, feat = kept[order], feat[order]
    w = np.where(np.isfinite(weights[kept]), weights[kept], table.default_weight[feat])
    return kept, feat, w


def ray_targets(ref_fixed: np.ndarray, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """(R, 3) closest points on rays (R, 3) to their reference points (R, 3), forward half-line only."""
    s = np.maximum(np.einsum("rk,rk->r", ref_fixed - origins, dirs), 0.0)
    return origins + s[:, None] * dirs


def sensor_limb_rows(
    sensor_names: tuple[str, ...],
    sensor_limbs: dict[str, tuple[str, ...]],
    limb_names: tuple[str, ...],
    point_sensor: np.ndarray,
    limb: np.ndarray,
) -> np.ndarray | None:
    """Which (limb, point) candidate rows a sensor's restriction allows (paper 5.1: the system decides
    which limb a free point belongs to; a laser at shin height can only see the lower legs).

    `point_sensor` (K,) index into `sensor_names` of each row's point, `limb` (K,) the row's limb. Returns
    (K,) bool, or None when no sensor is restricted (all rows stay). A restriction naming no limb of this
    body is ignored (another body model: the laser is free).
    """
    index = {n: i for i, n in enumerate(limb_names)}
    table = np.ones((len(sensor_names), len(limb_names)), dtype=bool)
    restricted = False
    for s, name in enumerate(sensor_names):
        allowed = [index[n] for n in sensor_limbs.get(name, ()) if n in index]
        if allowed:
            table[s] = False
            table[s, allowed] = True
            restricted = True
    if not restricted:
        return None
    return table[point_sensor, limb]


def depth_only(measurements: Measurements) -> Measurements:
    """`measurements` without the free points of restricted sensors (`sensor_limbs`: the laser), for the
    (re)initialisation: finding the person's cluster and scoring heading hypotheses is a matter of the
    depth camera's view, which a single plane of laser points at shin height only distorts. The same object
    when nothing is restricted."""
    restricted = [i for i, n in enumerate(measurements.sensor_names) if measurements.sensor_limbs.get(n)]
    if not restricted or not measurements.n_points:
        return measurements
    return without_points(measurements, np.isin(measurements.point_sensor, restricted))


def without_points(measurements: Measurements, drop: np.ndarray) -> Measurements:
    """`measurements` without the free points where `drop` (N,) bool is set (rays and the rest unchanged)."""
    keep = ~np.asarray(drop, dtype=bool)
    return replace(
        measurements,
        points_xyz=np.asarray(measurements.points_xyz)[keep],
        point_weights=np.asarray(measurements.point_weights)[keep],
        point_sensor=np.asarray(measurements.point_sensor)[keep],
    )


def without_rays(measurements: Measurements) -> Measurements:
    """`measurements` without their 2D feature rays: for fitting arm postures at the initialisation, which are
    scored by the depth fit alone, so that a hand is not drawn to a skin-coloured blob that is not a hand (a
    print on the shirt, another person's face) before the depth has placed the arm."""
    if not measurements.n_rays:
        return measurements
    return replace(
        measurements,
        ray_origins_xyz=np.zeros((0, 3)),
        ray_directions_xyz=np.zeros((0, 3)),
        ray_weights=np.zeros(0),
        ray_features=(),
        ray_sizes_px=np.zeros(0),
        ray_ranges_m=None if measurements.ray_ranges_m is None else np.zeros(0),
        ray_top_directions_xyz=None if measurements.ray_top_directions_xyz is None else np.zeros((0, 3)),
        ray_chroma_crcb=None if measurements.ray_chroma_crcb is None else np.zeros((0, 2)),
    )
