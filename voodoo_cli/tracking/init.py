"""Automatic initialisation: find the person, place the standing rest model at a chosen heading.

The person is the largest person-sized cluster of points above the floor (the floor is the lowest points
along `up`) and within range of the sensor, which sits roughly at the fixed frame's origin. Clusters are
connected components of an occupancy grid (scipy.ndimage.label), so the cost is linear in the points.

Which way the person faces is not known from the cluster alone (a person in profile and one facing the
sensor give clusters of similar size): `place_body` places the model at any heading (`yaw_rad`, relative
to facing the sensor) and the tracker tries several headings, keeping the best fit (`tracker.py`,
`fit_quality.py`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from voodoo_cli.model.body import BodyModel
from voodoo_cli.tracking.fit_quality import FieldOfView
from voodoo_cli.tracking.settings import Init
from voodoo_cli.tracking.stature import expected_stature, head_top

__all__ = [
    "Person",
    "Placement",
    "bend_forward",
    "estimate_floor",
    "find_people",
    "find_person",
    "heading_hypotheses",
    "horizontal_basis",
    "place_body",
]

# a plausible (partly seen) person: spans at least this much along `up`, reaches at least this high above
# the floor (a bowing person still does; furniture such as chairs, bins, boxes and cabinets does not) and is
# at most this wide horizontally (arms stretched out included)
_PERSON_SPAN = (0.5, 2.4)
_PERSON_MIN_TOP = 1.0
_PERSON_WIDTH = 1.9
# the floor estimate is trusted (to stand the model on and to measure the person's height against) when this
# many points lie within _FLOOR_BAND of it, spread over at least _FLOOR_SPREAD metres
_FLOOR_MIN_POINTS = 100
_FLOOR_BAND = 0.04
_FLOOR_SPREAD = 1.0
_EDGE_RAD = np.deg2rad(1.0)  # a cluster this close to the view's side is cut off by it


def horizontal_basis(up: np.ndarray) -> np.ndarray:
    """(3, 3) rows: two horizontal unit vectors and `up`."""
    up = up / np.linalg.norm(up)
    helper = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(up, helper)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(up, e1), up])


@dataclass(frozen=True)
class Person:
    """The person's cluster (K, 3) fixed frame, the floor height along `up` and whether the floor was seen
    well enough to stand on (many points at that height over a wide area)."""

    points_xyz: np.ndarray
    floor: float
    floor_seen: bool
    at_view_edge: bool = False  # the cluster reaches the side of the sensor's view: the person is cut off
    top: float | None = None  # the top of the head along `up` (`stature.head_top`); None: not measured
    top_cut: bool = False  # ... which the view's upper edge cut off: `top` is a lower bound


def _floor_of(local: np.ndarray) -> tuple[float, bool]:
    """Floor height and whether it was seen, from points (N, 3) whose last column is the height."""
    # the lowest 1 % of the points, refined to the median of the points just above that (the 1st percentile
    # alone sits a couple of centimetres under the floor: range noise)
    low = float(np.percentile(local[:, 2], 1.0))
    floor = float(np.median(local[local[:, 2] < low + 2 * _FLOOR_BAND, 2]))
    on_floor = local[np.abs(local[:, 2] - floor) < _FLOOR_BAND, :2]
    seen = bool(len(on_floor) >= _FLOOR_MIN_POINTS and np.max(np.ptp(on_floor, axis=0), initial=0.0) >= _FLOOR_SPREAD)
    return floor, seen


def estimate_floor(points_xyz: np.ndarray, up: np.ndarray) -> tuple[float, bool]:
    """Floor height along `up` from points (N, 3), and whether the floor itself was seen (many points at
    that height spread over a wide area) rather than just the lowest part of something."""
    return _floor_of(points_xyz @ horizontal_basis(np.asarray(up, dtype=float)).T)


def find_person(
    points_xyz: np.ndarray,
    up: np.ndarray,
    init: Init,
    near_xyz: np.ndarray | None = None,
    field: FieldOfView | None = None,
) -> Person | None:
    """The person's cluster among points (N, 3), or None if none is found.

    `near_xyz` (3,): where the person was last seen; among person-sized clusters the one nearest to it
    wins (else the largest). `field`: the sensor's field of view, when the caller has it (else it is
    found from the points).
    """
    people = find_people(points_xyz, up, init, near_xyz, field, most=1)
    return people[0] if people else None


def find_people(
    points_xyz: np.ndarray,
    up: np.ndarray,
    init: Init,
    near_xyz: np.ndarray | None = None,
    field: FieldOfView | None = None,
    most: int = 1,
) -> list[Person]:
    """Up to `most` person-sized clusters among points (N, 3), best first as `find_person` ranks them
    (nearest to `near_xyz`, else the largest); empty if none is found."""
    if len(points_xyz) < init.min_cluster_points:
        return []
    B = horizontal_basis(np.asarray(up, dtype=float))
    local = points_xyz @ B.T  # (N, 3): horizontal, horizontal, height
    floor, floor_seen = _floor_of(local)
    keep = (local[:, 2] > floor + init.floor_margin_m) & (np.hypot(local[:, 0], local[:, 1]) < init.max_range_m)
    pts, loc = points_xyz[keep], local[keep]
    if len(pts) < init.min_cluster_points:
        return []
    cell = np.floor((loc - loc.min(axis=0)) / init.voxel_m).astype(np.int64)
    grid = np.zeros(cell.max(axis=0) + 1, dtype=bool)
    grid[tuple(cell.T)] = True
    labels, n = ndimage.label(grid, structure=np.ones((3, 3, 3), dtype=bool))
    point_label = labels[tuple(cell.T)]
    counts = np.bincount(point_label, minlength=n + 1)
    counts[0] = 0
    near = None if near_xyz is None else (np.asarray(near_xyz, dtype=float) @ B.T)[:2]
    ranked: list[tuple[float, int]] = []
    for lab in np.argsort(counts)[::-1][: min(n, 20)]:  # the 20 largest clusters, not the points
        if counts[lab] < init.min_cluster_points:
            break
        c = loc[point_label == lab]
        span = c[:, 2].max() - c[:, 2].min()
        top = np.percentile(c[:, 2], 99.0) - floor
        width = np.max(np.ptp(c[:, :2], axis=0))
        if not (_PERSON_SPAN[0] <= span <= _PERSON_SPAN[1] and top >= _PERSON_MIN_TOP and width <= _PERSON_WIDTH):
            continue
        key = -counts[lab] if near is None else np.linalg.norm(np.median(c[:, :2], axis=0) - near)
        ranked.append((float(key), int(lab)))
    if not ranked:
        return []
    # the view's sides: the extreme azimuths of all points (walls fill a room's view); a 360-degree sensor
    # has none
    field = FieldOfView.of_points(points_xyz.T, B) if field is None else field
    people = []
    for _, lab in sorted(ranked, key=lambda r: r[0])[: max(1, most)]:  # (stable: ties keep the size order)
        chosen = point_label == lab
        at_edge = field is not None and field.at_side(pts[chosen].T, B, _EDGE_RAD)
        head = head_top(pts[chosen], B, None if field is None else np.asarray(field.origin_xyz),
                        None if field is None else field.elevation_rad[1], init.top_edge_pixels,
                        scene_xyz=points_xyz)  # fmt: skip
        people.append(Person(pts[chosen], floor, floor_seen, at_edge, head.height, head.cut))
    return people


@dataclass(frozen=True)
class Placement:
    body: BodyModel  # possibly scaled to the person's height
    body2fixed: np.ndarray  # (4, 4)
    limb2fixed: np.ndarray  # (L, 4, 4) rest pose placed


def heading_hypotheses(init: Init) -> np.ndarray:
    """Headings (rad) to try, relative to facing the sensor: one for `toward_sensor` / `principal_axis`,
    `init.yaw_hypotheses` evenly spread over the full turn for `hypotheses` (facing the sensor first)."""
    if init.yaw != "hypotheses" or init.yaw_hypotheses <= 1:
        return np.zeros(1)
    return np.arange(init.yaw_hypotheses) * (2.0 * np.pi / init.yaw_hypotheses)


def place_body(
    body: BodyModel,
    cluster_xyz: np.ndarray,
    floor: float,
    up: np.ndarray,
    init: Init,
    *,
    yaw_rad: float = 0.0,
    floor_seen: bool = False,
    scale: bool = True,
    top: float | None = None,
    top_cut: bool = False,
) -> Placement:
    """The standing rest model at the cluster, turned `yaw_rad` (to its left) from facing the sensor (at the
    origin), feet on the floor.

    The body is scaled to the cluster's height above the floor (`scale_to_height`) when its feet reach the
    floor or the floor itself was seen (`floor_seen`: a standing person's feet are on it even when the
    sensor's view is cut off above them); `scale` False keeps the body as it is (a re-initialisation).
    `top`: the head's top along `up` (`Person.top`; None: the cluster's 99.5th percentile); `top_cut`: the
    view cut the head off, so the height is the expected stature of an adult at least that tall
    (`init.stature_prior_m`, `stature.expected_stature`).
    """
    B = horizontal_basis(np.asarray(up, dtype=float))
    local = cluster_xyz @ B.T
    centre = np.median(local[:, :2], axis=0)
    bottom, top_percentile = np.percentile(local[:, 2], [0.5, 99.5])
    top = top_percentile if top is None else float(top)
    toward = -centre / max(np.linalg.norm(centre), 1e-9)  # horizontal direction to the sensor
    if init.yaw == "principal_axis":
        # the shoulder line is the main horizontal axis of a frontal view; face across it, to the sensor
        cov = np.cov((local[:, :2] - centre).T)
        major = np.linalg.eigh(cov)[1][:, -1]
        across = np.array([-major[1], major[0]])
        toward = across if across @ toward >= 0 else -across
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    forward = np.array([c * toward[0] - s * toward[1], s * toward[0] + c * toward[1]])
    on_floor = bottom - floor < 0.25 or floor_seen
    factor = 1.0
    if scale and init.scale_to_height and on_floor:
        stature = top - floor
        if top_cut and init.stature_prior_m is not None:
            stature = expected_stature(stature, *init.stature_prior_m)
        factor = float(np.clip(stature / body.height_m(), init.min_scale, init.max_scale))
    body = body.scaled(factor) if factor != 1.0 else body
    root = body.limb(body.root)
    # the sensor sees the near side: the body's axis lies about the torso's radius along the view direction
    # behind the median point (the support distance of the torso's ellipse in that direction)
    a = float(max(root.bottom_radii_m[0], root.top_radii_m[0]))
    b = float(max(root.bottom_radii_m[1], root.top_radii_m[1]))
    depth = float(np.hypot(a * c, b * s))
    xy = centre - toward * depth
    height = floor if on_floor else top - body.height_m()
    x_axis = forward[0] * B[0] + forward[1] * B[1]
    z_axis = B[2]
    body2fixed = np.eye(4)
    body2fixed[:3, :3] = np.column_stack([x_axis, np.cross(z_axis, x_axis), z_axis])
    body2fixed[:3, 3] = xy[0] * B[0] + xy[1] * B[1] + height * B[2]
    rest = body.rest_limb2body()
    limb2fixed = np.stack([body2fixed @ rest[n] for n in body.limb_names])
    return Placement(body=body, body2fixed=body2fixed, limb2fixed=limb2fixed)


def bend_forward(body: BodyModel, body2fixed: np.ndarray, pitch_rad: float) -> np.ndarray:
    """The rest pose placed at `body2fixed` with the upper body bowed forward by `pitch_rad`: (L, 4, 4).

    The root turns about its own origin (the hips' height) around the body's left axis; the limbs hanging
    from its upper half keep their own direction when they hang down (arms: gravity) and turn with it when
    they point up (head). The limbs attached to its lower half (legs) stay. Which child is which comes from
    the rest pose, so any tree with a root-centred trunk works.
    """
    rest = body.rest_limb2body()
    names = body.limb_names
    root = body.limb(body.root)
    origin = rest[body.root][:3, 3]
    c, s = np.cos(pitch_rad), np.sin(pitch_rad)
    turn = np.eye(4)
    turn[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]  # about +y: +z tips towards +x (forward)
    turn[:3, 3] = origin - turn[:3, :3] @ origin
    parent = {n: body.limb(n).parent for n in names}

    def branch(name: str) -> str | None:
        """The child of the root whose subtree holds `name` (None for the root)."""
        while parent[name] is not None and parent[name] != body.root:
            name = parent[name]
        return None if parent[name] is None else name

    upper_z = origin[2] + 0.5 * root.length_m
    out = []
    for n in names:  # (a loop over limbs, not points)
        top = branch(n)
        if top is None:
            out.append(body2fixed @ turn @ rest[n])
        elif rest[top][2, 3] < upper_z:
            out.append(body2fixed @ rest[n])
        elif rest[top][2, 2] > 0.0:
            out.append(body2fixed @ turn @ rest[n])
        else:
            moved = rest[n].copy()
            moved[:3, 3] += (turn @ rest[top])[:3, 3] - rest[top][:3, 3]
            out.append(body2fixed @ moved)
    return np.stack(out)
