"""Synthetic data for the tracker tests: pose a body model, render what a depth camera would see.

Posing: child2fixed = parent2fixed @ anchor2parent @ R(rotvec) @ inv(anchor2child), i.e. joint rotations
in the joint's anchor frame (hinge axis = anchor x). Rendering: dense surface samples projected into a
pinhole camera, nearest sample per pixel (self-occlusion: a one-sided view like a ToF camera's).
"""

from __future__ import annotations

import numpy as np

from voodoo_cli.model.body import BodyModel
from voodoo_cli.model.transforms import invert, make_transform, rotation_about
from voodoo_cli.sensors.types import Measurements

# The synthetic person is the tracker's own model at its own size. Its head is a flat-topped cylinder, whose
# highest pixel row lies within a pitch of the top where a round head's lies 1-3 pitches under it
# (`tracking/stature.py`): the height read would be 1 % too tall, and some depth-only starts of a person
# built of the model's own cylinders turn back to front on such a difference. Tests that do not test the
# height reading keep the body's size.
SAME_SIZE = {"init.scale_to_height": False}
CAMERA_XYZ = np.array([0.0, 0.0, 1.2])  # looking along +x from 1.2 m above the floor (z = 0)


def facing_camera(distance_m: float = 2.5, lateral_m: float = 0.0, yaw_rad: float = 0.0) -> np.ndarray:
    """body2fixed of a person standing `distance_m` in front of the camera, facing it."""
    R = rotation_about([0, 0, 1], np.pi + yaw_rad)
    return make_transform(R, [distance_m, lateral_m, 0.0])


def pose_body(
    body: BodyModel, body2fixed: np.ndarray, rotvecs: dict[str, np.ndarray] | None = None
) -> dict[str, np.ndarray]:
    """limb2fixed for joint rotations `rotvecs` (joint name -> (3,) rotation vector in its anchor frame)."""
    rotvecs = rotvecs or {}
    rest = body.rest_limb2body()
    by_child = {j.child_limb: j for j in body.joints if body.limb(j.child_limb).parent == j.parent_limb}
    out: dict[str, np.ndarray] = {}
    for limb in body.limbs:
        if limb.parent is None:
            out[limb.name] = body2fixed @ rest[limb.name]
            continue
        j = by_child[limb.name]
        rv = np.asarray(rotvecs.get(j.name, np.zeros(3)), dtype=float)
        R = rotation_about(rv, np.linalg.norm(rv)) if np.linalg.norm(rv) > 0 else np.eye(3)
        out[limb.name] = out[limb.parent] @ j.anchor2parent @ make_transform(R) @ invert(j.anchor2child)
    return out


def random_rotvecs(body: BodyModel, rng: np.random.Generator, scale: float = 1.0) -> dict[str, np.ndarray]:
    """Plausible random joint rotations of the default human (rotation vectors in the anchor frames).

    Shoulder anchors are body-aligned (x forward, y left, z up); elbow, hip and knee anchors have x along
    the body's left axis, so their flexion is a rotation about anchor x. Limbs never swing into the body.
    """
    u = rng.uniform
    out = {}
    for side, sign in (("l", 1.0), ("r", -1.0)):
        out[f"{side}_shoulder"] = np.array([sign * u(0.05, 0.8), u(-1.0, 0.3), u(-0.3, 0.3)])  # abduct, flex, twist
        out[f"{side}_elbow"] = np.array([u(-1.3, 0.0), 0.0, 0.0])  # forearm forward
        out[f"{side}_hip"] = np.array([u(-0.6, 0.2), sign * u(0.0, 0.1), u(-0.1, 0.1)])
        out[f"{side}_knee"] = np.array([u(0.0, 1.0), 0.0, 0.0])  # shank backward
    out["neck"] = np.array([u(-0.3, 0.3), u(-0.2, 0.2), u(-0.3, 0.3)])
    return {k: v * scale for k, v in out.items() if k in {j.name for j in body.joints}}


def surface_points(body: BodyModel, limb2fixed: dict[str, np.ndarray], density: int = 1) -> np.ndarray:
    """(N, 3) samples all around every limb."""
    pts = []
    for limb in body.limbs:
        s = limb.surface_samples(36 * density, 24 * density, 4 * density)
        T = limb2fixed[limb.name]
        pts.append(s @ T[:3, :3].T + T[:3, 3])
    return np.concatenate(pts)


def render(
    body: BodyModel,
    limb2fixed: dict[str, np.ndarray],
    *,
    width: int = 176,
    height: int = 144,
    fov_deg: float = 50.0,
    noise_m: float = 0.0,
    rng: np.random.Generator | None = None,
    camera_xyz: np.ndarray = CAMERA_XYZ,
) -> np.ndarray:
    """(N, 3) fixed-frame points a depth camera at `camera_xyz` looking along +x sees of the body."""
    pts = surface_points(body, limb2fixed, density=4)
    depth, u, v, ok = _pixels(pts, width, height, fov_deg, camera_xyz)
    pix = (v * width + u)[ok]
    d = depth[ok]
    order = np.lexsort((d, pix))
    first = np.concatenate([[True], pix[order][1:] != pix[order][:-1]])
    seen = pts[ok][order[first]]
    if noise_m > 0:
        rng = rng or np.random.default_rng(0)
        ray = seen - camera_xyz
        ray /= np.linalg.norm(ray, axis=1, keepdims=True)
        seen = seen + ray * rng.normal(0.0, noise_m, (len(seen), 1))  # ToF noise is along the ray
    return seen


def _pixels(points_xyz: np.ndarray, width: int, height: int, fov_deg: float,
            camera_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Depth (N,), pixel column and row (N,) int and (N,) bool inside the image of points (N, 3) fixed frame."""
    rel = points_xyz - camera_xyz
    depth = rel[:, 0]
    f = 0.5 * width / np.tan(np.radians(fov_deg) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.floor(width / 2 - f * rel[:, 1] / depth)
        v = np.floor(height / 2 - f * rel[:, 2] / depth)
    ok = (depth > 0.1) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    return depth, np.where(ok, u, -1).astype(int), np.where(ok, v, -1).astype(int), ok


def in_image(points_xyz: np.ndarray, width: int = 176, height: int = 144, fov_deg: float = 50.0,
             camera_xyz: np.ndarray = CAMERA_XYZ) -> np.ndarray:  # fmt: skip
    """(N,) bool: points (N, 3) fixed frame that `render`'s camera has in its image (scenery cut to its view)."""
    return _pixels(points_xyz, width, height, fov_deg, camera_xyz)[3]


def measurements(points_xyz: np.ndarray, **extra) -> Measurements:
    """Depth points of the synthetic camera at `CAMERA_XYZ` (its position is the viewpoint of a one-sided
    view, `closest_point.visible_side`)."""
    n = len(points_xyz)
    extra.setdefault("viewpoint_xyz", CAMERA_XYZ.copy())
    return Measurements(
        points_xyz=np.asarray(points_xyz, dtype=float),
        point_weights=np.ones(n),
        point_sensor=np.zeros(n, np.int16),
        sensor_names=("tof",),
        counts={"tof": n},
        **extra,
    )


def perturb(
    limb2fixed: dict[str, np.ndarray], rng: np.random.Generator, trans_m: float, rot_rad: float
) -> dict[str, np.ndarray]:
    """The same pose moved rigidly by a random translation and rotation about the root's origin."""
    root = next(iter(limb2fixed.values()))
    centre = root[:3, 3]
    axis = rng.normal(size=3)
    R = rotation_about(axis, rot_rad)
    d = rng.normal(size=3)
    d *= trans_m / np.linalg.norm(d)
    M = make_transform(None, centre + d) @ make_transform(R) @ make_transform(None, -centre)
    return {n: M @ T for n, T in limb2fixed.items()}


def joint_errors(body: BodyModel, a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> dict[str, float]:
    ja, jb = body.joints_xyz(a), body.joints_xyz(b)
    return {n: float(np.linalg.norm(ja[n] - jb[n])) for n in ja}
