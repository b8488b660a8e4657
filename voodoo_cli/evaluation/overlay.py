"""Drawing the tracked body model over camera images with OpenCV (`voodoo render`).

Projection: fixed-frame points go into the camera's optical frame through inv(camera2fixed), then
through the pinhole K and distortion D (cv2.projectPoints; cv2.fisheye for "equidistant"). A limb is
drawn as the silhouette of its degenerate cylinder: the body is the convex hull of its two end
ellipses (the half-axes vary linearly in between, paper section 4), and a perspective projection
keeps convex hulls, so the hull of the projected ellipse samples is the limb's outline. Its two end
ellipses are drawn on top; joints as circles joined by skeleton lines. All images here are BGR uint8
(OpenCV's order); drawing changes only the pixels the model covers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from voodoo_cli.ingest.types import CameraIntrinsics

__all__ = [
    "Camera",
    "assign_points_to_limbs",
    "colourise_depth",
    "draw_features",
    "draw_label",
    "draw_model",
    "draw_points",
    "draw_truth",
    "limb_colour",
    "limb_rings_fixed",
    "project_points",
]

# H-Anim skeleton: each joint's parent, with fallbacks for bodies that do not define every joint.
_SKELETON_PARENTS: dict[str, tuple[str, ...]] = {
    "sacroiliac": ("humanoid_root",),
    "vl5": ("sacroiliac", "humanoid_root"),
    "skullbase": ("vl5", "sacroiliac", "humanoid_root"),
    "l_shoulder": ("vl5", "skullbase", "humanoid_root"),
    "r_shoulder": ("vl5", "skullbase", "humanoid_root"),
    "l_elbow": ("l_shoulder",),
    "r_elbow": ("r_shoulder",),
    "l_radiocarpal": ("l_elbow",),
    "r_radiocarpal": ("r_elbow",),
    "l_hip": ("sacroiliac", "humanoid_root"),
    "r_hip": ("sacroiliac", "humanoid_root"),
    "l_knee": ("l_hip",),
    "r_knee": ("r_hip",),
    "l_talocrural": ("l_knee",),
    "r_talocrural": ("r_knee",),
    "l_metatarsophalangeal_2": ("l_talocrural",),
    "r_metatarsophalangeal_2": ("r_talocrural",),
}

# BGR colours: the person's left side blue, right side red, the trunk green, like most mocap viewers.
_LEFT, _RIGHT, _CENTRE, _OTHER = (230, 140, 40), (50, 60, 230), (60, 190, 60), (0, 200, 230)
UNASSIGNED_BGR = (170, 170, 170)
JOINT_BGR = (255, 255, 255)
TRUTH_BGR = (255, 255, 255)  # the truth skeleton: white, thin, hollow joints (the model's are filled)
FEATURE_BGR = (0, 255, 255)


@dataclass(frozen=True)
class Camera:
    """A pinhole camera for drawing: its calibration and its pose (optical frame -> fixed frame)."""

    intrinsics: CameraIntrinsics
    camera2fixed: np.ndarray


def limb_colour(name: str) -> tuple[int, int, int]:
    """BGR colour of a limb or joint by its side."""
    if name.startswith("l_"):
        return _LEFT
    if name.startswith("r_"):
        return _RIGHT
    if name in ("torso", "head", "pelvis", "neck") or "torso" in name or "head" in name:
        return _CENTRE
    return _OTHER


def project_points(points_fixed_xyz: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (N, 2) float of fixed-frame points (N, 3), and (N,) bool "in front of the
    camera" (at least 1 cm ahead); uv of points behind the camera are NaN."""
    import cv2

    points = np.asarray(points_fixed_xyz, dtype=np.float64).reshape(-1, 3)
    fixed2camera = np.linalg.inv(camera.camera2fixed)
    p_cam = points @ fixed2camera[:3, :3].T + fixed2camera[:3, 3]
    in_front = p_cam[:, 2] > 0.01
    uv = np.full((points.shape[0], 2), np.nan)
    if not in_front.any():
        return uv, in_front
    K = np.asarray(camera.intrinsics.K, dtype=np.float64)
    D = np.asarray(camera.intrinsics.D, dtype=np.float64).ravel()
    zero = np.zeros(3)
    ahead = p_cam[in_front].reshape(-1, 1, 3)
    if camera.intrinsics.distortion_model == "equidistant" and D.size >= 4:
        projected, _ = cv2.fisheye.projectPoints(ahead, zero, zero, K, D[:4])
    else:
        projected, _ = cv2.projectPoints(ahead, zero, zero, K, D if D.size else None)
    uv[in_front] = projected.reshape(-1, 2)
    return uv, in_front


def limb_rings_fixed(limb: dict, samples: int = 32) -> np.ndarray:
    """(2, samples, 3) points on the bottom (z = 0) and top (z = length) ellipses of a limb, in the
    fixed frame, from a pose-sequence limb record (position_m, orientation_wxyz, radii, length)."""
    from scipy.spatial.transform import Rotation

    angle = np.linspace(0.0, 2.0 * np.pi, samples, endpoint=False)
    rings = np.empty((2, samples, 3))
    for k, (radii, z) in enumerate(((limb["bottom_radii_m"], 0.0), (limb["top_radii_m"], limb["length_m"]))):
        rings[k, :, 0] = radii[0] * np.cos(angle)
        rings[k, :, 1] = radii[1] * np.sin(angle)
        rings[k, :, 2] = z
    w, x, y, z = limb["orientation_wxyz"]
    R = Rotation.from_quat([x, y, z, w]).as_matrix()
    return rings @ R.T + np.asarray(limb["position_m"], dtype=float)


def _blend(image: np.ndarray, mask: np.ndarray, colour: tuple[int, int, int], alpha: float) -> None:
    """Alpha-blend `colour` into `image` where `mask` is set (in place; other pixels untouched)."""
    region = mask.astype(bool)
    if region.any():
        mixed = image[region].astype(np.float32) * (1.0 - alpha) + np.float32(colour) * alpha
        image[region] = np.clip(np.rint(mixed), 0, 255).astype(np.uint8)


def _pts(uv: np.ndarray) -> np.ndarray:
    return np.rint(uv).astype(np.int32).reshape(-1, 1, 2)


def _finite_pixels(uv: np.ndarray, shape: tuple[int, ...]) -> bool:
    # cv2 drawing takes int32; very far projections (grazing angles) would overflow.
    limit = 8 * max(shape[:2])
    return bool(np.all(np.isfinite(uv)) and np.all(np.abs(uv) < limit))


def draw_model(
    image: np.ndarray,
    limbs: dict[str, dict],
    joints_xyz: dict[str, np.ndarray],
    camera: Camera,
    *,
    alpha: float = 0.35,
    scale: float = 1.0,
) -> np.ndarray:
    """Draw every limb's silhouette and end ellipses, then the skeleton and joints, over `image`
    (BGR (H, W, 3) uint8, modified in place and returned). Limbs partly behind the camera are skipped.
    `limbs` are pose-sequence limb records; `joints_xyz` joint name -> (3,) fixed frame."""
    import cv2

    thickness = max(1, round(scale))
    for name, limb in limbs.items():
        rings = limb_rings_fixed(limb)
        uv, in_front = project_points(rings.reshape(-1, 3), camera)
        if not in_front.all() or not _finite_pixels(uv, image.shape):
            continue
        colour = limb_colour(name)
        hull = cv2.convexHull(_pts(uv))
        mask = np.zeros(image.shape[:2], np.uint8)
        cv2.fillConvexPoly(mask, hull, 255)
        _blend(image, mask, colour, alpha)
        cv2.polylines(image, [hull], True, colour, thickness, cv2.LINE_AA)
        for ring in uv.reshape(2, -1, 2):
            cv2.polylines(image, [_pts(ring)], True, colour, thickness, cv2.LINE_AA)
    names = list(joints_xyz)
    if not names:
        return image
    uv, in_front = project_points(np.array([joints_xyz[n] for n in names]), camera)
    where = {n: uv[i] for i, n in enumerate(names) if in_front[i] and _finite_pixels(uv[i], image.shape)}
    for child, parents in _SKELETON_PARENTS.items():
        parent = next((p for p in parents if p in where), None)
        if child in where and parent is not None:
            a, b = (tuple(int(v) for v in np.rint(where[n])) for n in (parent, child))
            cv2.line(image, a, b, limb_colour(child), thickness + 1, cv2.LINE_AA)
    radius = max(3, round(4 * scale))
    for name, p in where.items():
        centre = tuple(int(v) for v in np.rint(p))
        cv2.circle(image, centre, radius, limb_colour(name), -1, cv2.LINE_AA)
        cv2.circle(image, centre, radius, JOINT_BGR, 1, cv2.LINE_AA)
    return image


def draw_truth(
    image: np.ndarray, joints_xyz: dict[str, np.ndarray], camera: Camera, *, scale: float = 1.0
) -> np.ndarray:
    """Draw a ground-truth skeleton (joint name -> (3,) fixed frame) over `image` (BGR (H, W, 3) uint8,
    modified in place and returned): white bones and hollow joint rings, so that the model's filled,
    coloured joints stay readable on top of or beside it. Joints behind the camera are left out."""
    import cv2

    names = list(joints_xyz)
    if not names:
        return image
    uv, in_front = project_points(np.array([joints_xyz[n] for n in names], dtype=float), camera)
    where = {n: uv[i] for i, n in enumerate(names) if in_front[i] and _finite_pixels(uv[i], image.shape)}
    thickness = max(1, round(scale))
    for child, parents in _SKELETON_PARENTS.items():
        parent = next((p for p in parents if p in where), None)
        if child in where and parent is not None:
            a, b = (tuple(int(v) for v in np.rint(where[n])) for n in (parent, child))
            cv2.line(image, a, b, TRUTH_BGR, thickness, cv2.LINE_AA)
    radius = max(4, round(6 * scale))
    for p in where.values():
        cv2.circle(image, tuple(int(v) for v in np.rint(p)), radius, TRUTH_BGR, thickness, cv2.LINE_AA)
    return image


def assign_points_to_limbs(
    points_fixed_xyz: np.ndarray, limbs: dict[str, dict], max_distance_m: float = 0.08
) -> np.ndarray:
    """(N,) index into `list(limbs)` of the limb whose surface is nearest to each point, -1 when none
    is within `max_distance_m`. The distance is approximate (to a circular cone of the mean half-axes)
    and is for colouring only; the tracker's own assignment lives in voodoo_cli/tracking."""
    from scipy.spatial.transform import Rotation

    points = np.asarray(points_fixed_xyz, dtype=float).reshape(-1, 3)
    best = np.full(points.shape[0], np.inf)
    index = np.full(points.shape[0], -1, dtype=np.int64)
    for k, limb in enumerate(limbs.values()):
        w, x, y, z = limb["orientation_wxyz"]
        R = Rotation.from_quat([x, y, z, w]).as_matrix()
        local = (points - np.asarray(limb["position_m"], dtype=float)) @ R  # fixed -> limb frame
        length = float(limb["length_m"])
        t = np.clip(local[:, 2] / length, 0.0, 1.0)
        radius = (1 - t) * np.mean(limb["bottom_radii_m"]) + t * np.mean(limb["top_radii_m"])
        radial = np.hypot(local[:, 0], local[:, 1]) - radius
        axial = np.maximum(0.0, np.maximum(-local[:, 2], local[:, 2] - length))
        # Beside the limb: distance to the surface; beyond an end: to the rim of that end's disc.
        distance = np.where(axial > 0, np.hypot(np.maximum(radial, 0.0), axial), np.abs(radial))
        closer = distance < best
        best[closer] = distance[closer]
        index[closer] = k
    index[best > max_distance_m] = -1
    return index


def draw_points(
    image: np.ndarray, points_fixed_xyz: np.ndarray, camera: Camera, colours_bgr: np.ndarray, *, alpha: float = 1.0
) -> int:
    """Mark each point's projected pixel with its colour (N, 3) uint8, blended by `alpha`: 2x2 dots for
    sparse points (a ToF cloud), single pixels when there are about as many points as pixels (a depth
    image registered to the colour camera). Returns how many points landed in the image."""
    uv, in_front = project_points(points_fixed_xyz, camera)
    h, w = image.shape[:2]
    keep = in_front & np.isfinite(uv).all(axis=1)
    px = np.rint(uv[keep]).astype(np.int64)  # integer pixel coordinates are pixel centres
    colours = np.asarray(colours_bgr, dtype=np.uint8).reshape(-1, 3)[keep]
    inside = (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
    px, colours = px[inside], colours[inside]
    offsets = ((0, 0),) if px.shape[0] > h * w / 16 else ((0, 0), (1, 0), (0, 1), (1, 1))
    for du, dv in offsets:
        u = np.minimum(px[:, 0] + du, w - 1)
        v = np.minimum(px[:, 1] + dv, h - 1)
        if alpha >= 1.0:
            image[v, u] = colours
        else:
            mixed = image[v, u].astype(np.float32) * (1.0 - alpha) + colours.astype(np.float32) * alpha
            image[v, u] = np.clip(np.rint(mixed), 0, 255).astype(np.uint8)
    return int(px.shape[0])


def draw_features(
    image: np.ndarray,
    centres_uv: np.ndarray,
    blob_boxes: list[tuple[int, int, int, int]],
    features_fixed: dict[str, np.ndarray],
    camera: Camera,
    links: list[tuple[int, str]] = (),
) -> None:
    """2D features (paper section 5.1, Fig. 6): skin blobs (box and centre) and keypoints (centre), the
    model's feature reference points (face, hands; diamonds), and a line from each feature to the
    reference point it pulled on (`links`: centre index, feature name); a centre without a line pulled
    on nothing (gated out). Rays through the camera centre project to points."""
    import cv2

    for x, y, bw, bh in blob_boxes:
        if bw > 0 and bh > 0:
            cv2.rectangle(image, (int(x), int(y)), (int(x + bw), int(y + bh)), FEATURE_BGR, 1)
    feature_uv: dict[str, np.ndarray] = {}
    if features_fixed:
        names = list(features_fixed)
        uv, in_front = project_points(np.array([features_fixed[n] for n in names]), camera)
        feature_uv = {n: p for n, p, ok in zip(names, uv, in_front)
                      if ok and np.isfinite(p).all() and _finite_pixels(p, image.shape)}  # fmt: skip
    for p in feature_uv.values():
        cv2.drawMarker(image, tuple(int(v) for v in np.rint(p)), FEATURE_BGR, cv2.MARKER_DIAMOND, 12, 2)
    centres = np.asarray(centres_uv, dtype=float).reshape(-1, 2)
    for c in centres:
        if np.isfinite(c).all() and _finite_pixels(c, image.shape):
            cv2.drawMarker(image, tuple(int(v) for v in np.rint(c)), FEATURE_BGR, cv2.MARKER_CROSS, 14, 2)
    for i, name in links:
        if 0 <= i < len(centres) and name in feature_uv and np.isfinite(centres[i]).all():
            start = tuple(int(v) for v in np.rint(centres[i]))
            cv2.line(image, start, tuple(int(v) for v in np.rint(feature_uv[name])), FEATURE_BGR, 1, cv2.LINE_AA)


def colourise_depth(depth_m: np.ndarray) -> np.ndarray:
    """(H, W) depth in metres (NaN / 0 invalid) -> BGR image: near red .. far blue (turbo colour map
    over the 2nd..98th percentile of the valid depths), invalid pixels black."""
    import cv2

    valid = np.isfinite(depth_m) & (depth_m > 0)
    out = np.zeros((*depth_m.shape, 3), np.uint8)
    if not valid.any():
        return out
    near, far = np.percentile(depth_m[valid], [2, 98])
    span = max(float(far - near), 1e-6)
    level = np.zeros(depth_m.shape, np.uint8)
    level[valid] = np.clip(255.0 * (far - depth_m[valid]) / span, 0, 255).astype(np.uint8)
    coloured = cv2.applyColorMap(level, cv2.COLORMAP_TURBO)
    out[valid] = coloured[valid]
    return out


def draw_label(image: np.ndarray, text: str) -> None:
    """`text` in the top-left corner on a dark box."""
    import cv2

    scale = max(0.4, image.shape[1] / 1280)
    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    cv2.rectangle(image, (0, 0), (tw + 8, th + base + 8), (0, 0, 0), -1)
    cv2.putText(image, text, (4, th + 4), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)
