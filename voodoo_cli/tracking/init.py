"""Automatic initialisation: find the person, place the standing rest model facing the sensor.

The person is the largest person-sized cluster of points above the floor (the floor is the lowest points
along `up`) and within range of the sensor, which sits roughly at the fixed frame's origin. Clusters are
connected components of an occupancy grid (scipy.ndimage.label), so the cost is linear in the points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from voodoo_cli.model.body import BodyModel
from voodoo_cli.tracking.settings import Init

__all__ = ["Placement", "find_person", "place_body"]

_PERSON_HEIGHT = (0.4, 2.4)  # metres spanned along `up` by a plausible (partly seen) person
_PERSON_WIDTH = 1.6  # largest horizontal extent


def _basis(up: np.ndarray) -> np.ndarray:
    """(3, 3) rows: two horizontal unit vectors and `up`."""
    up = up / np.linalg.norm(up)
    helper = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(up, helper)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(up, e1), up])


def find_person(points_xyz: np.ndarray, up: np.ndarray, init: Init) -> tuple[np.ndarray, float] | None:
    """Points (K, 3) of the person's cluster and the floor height along `up`, or None if none is found."""
    if len(points_xyz) < init.min_cluster_points:
        return None
    B = _basis(np.asarray(up, dtype=float))
    local = points_xyz @ B.T  # (N, 3): horizontal, horizontal, height
    floor = float(np.percentile(local[:, 2], 1.0))
    keep = (local[:, 2] > floor + init.floor_margin_m) & (np.hypot(local[:, 0], local[:, 1]) < init.max_range_m)
    pts, loc = points_xyz[keep], local[keep]
    if len(pts) < init.min_cluster_points:
        return None
    cell = np.floor((loc - loc.min(axis=0)) / init.voxel_m).astype(np.int64)
    grid = np.zeros(cell.max(axis=0) + 1, dtype=bool)
    grid[tuple(cell.T)] = True
    labels, n = ndimage.label(grid, structure=np.ones((3, 3, 3), dtype=bool))
    point_label = labels[tuple(cell.T)]
    counts = np.bincount(point_label, minlength=n + 1)
    counts[0] = 0
    best, best_count = 0, 0
    fallback = int(np.argmax(counts))
    for lab in np.argsort(counts)[::-1][: min(n, 20)]:  # the 20 largest clusters, not the points
        if counts[lab] < init.min_cluster_points:
            break
        c = loc[point_label == lab]
        height = c[:, 2].max() - c[:, 2].min()
        width = np.max(c[:, :2].max(axis=0) - c[:, :2].min(axis=0))
        if _PERSON_HEIGHT[0] <= height <= _PERSON_HEIGHT[1] and width <= _PERSON_WIDTH and counts[lab] > best_count:
            best, best_count = int(lab), int(counts[lab])
    chosen = best if best_count else fallback
    if counts[chosen] < init.min_cluster_points:
        return None
    return pts[point_label == chosen], floor


@dataclass(frozen=True)
class Placement:
    body: BodyModel  # possibly scaled to the person's height
    body2fixed: np.ndarray  # (4, 4)
    limb2fixed: np.ndarray  # (L, 4, 4) rest pose placed


def place_body(body: BodyModel, cluster_xyz: np.ndarray, floor: float, up: np.ndarray, init: Init) -> Placement:
    """The standing rest model at the cluster, facing the sensor (at the origin), feet on the floor."""
    B = _basis(np.asarray(up, dtype=float))
    local = cluster_xyz @ B.T
    centre = np.median(local[:, :2], axis=0)
    bottom, top = np.percentile(local[:, 2], [0.5, 99.5])
    toward = -centre / max(np.linalg.norm(centre), 1e-9)  # horizontal direction to the sensor
    if init.yaw == "principal_axis":
        # the shoulder line is the main horizontal axis of a frontal view; face across it, to the sensor
        cov = np.cov((local[:, :2] - centre).T)
        major = np.linalg.eigh(cov)[1][:, -1]
        across = np.array([-major[1], major[0]])
        toward = across if across @ toward >= 0 else -across
    feet_seen = bottom - floor < 0.25
    scale = 1.0
    if init.scale_to_height and feet_seen:
        scale = float(np.clip((top - floor) / body.height_m(), init.min_scale, init.max_scale))
    body = body.scaled(scale) if scale != 1.0 else body
    root = body.limb(body.root)
    depth = float(max(root.bottom_radii_m[0], root.top_radii_m[0]))
    # the sensor sees the front: the body's axis lies about a torso half-depth behind the median point
    xy = centre - toward * depth
    height = floor if feet_seen else top - body.height_m()
    x_axis = toward[0] * B[0] + toward[1] * B[1]
    z_axis = B[2]
    body2fixed = np.eye(4)
    body2fixed[:3, :3] = np.column_stack([x_axis, np.cross(z_axis, x_axis), z_axis])
    body2fixed[:3, 3] = xy[0] * B[0] + xy[1] * B[1] + height * B[2]
    rest = body.rest_limb2body()
    limb2fixed = np.stack([body2fixed @ rest[n] for n in body.limb_names])
    return Placement(body=body, body2fixed=body2fixed, limb2fixed=limb2fixed)
