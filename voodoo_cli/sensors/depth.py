"""Depth points: ToF or stereo, the flying-pixel filter, the range median and the optional range weighting.

Ingest has already dropped invalid points and moved the rest into the fixed frame; what is left here
is the sensor model (paper section 6): which weight a point gets, and removing the "flying pixels"
that ToF cameras (mixed pixels at depth discontinuities) and stereo (smeared disparities at object
borders) produce between a person and the background. Those points float in the air beside a limb
and pull it off its surface, so they are removed before the tracker sees them. What remains is noisy
along each pixel's viewing ray; a median over each pixel's image neighbours takes most of it out.
"""

from __future__ import annotations

import numpy as np

from voodoo_cli.ingest.types import ColorObservation, DepthObservation
from voodoo_cli.sensors.settings import DepthSettings, FlyingPixelSettings, RangeWeighting

__all__ = [
    "depth_kind",
    "flying_pixel_mask",
    "median_range_points",
    "projected_depth_image",
    "range_weight_factors",
    "registered_depth_image",
]

# The 8 image neighbours as (dv, du); entry k and entry k + 4 are opposite each other.
_OFFSETS_VU = np.array([(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1)], dtype=np.intp)


def depth_kind(depth: DepthObservation, settings: DepthSettings) -> str:
    """"tof" or "stereo": the setting, or with "auto" stereo when the sensor id (topic) or frame id says so."""
    if settings.kind != "auto":
        return settings.kind
    names = f"{depth.sensor_id} {depth.frame_id}".lower()
    return "stereo" if "stereo" in names else "tof"


def _pixel_angle_rad(rays: np.ndarray, u: np.ndarray, v: np.ndarray) -> float:
    """Median angle between the viewing rays of horizontally adjacent pixels (the angular pixel
    pitch), from up to ~1000 pairs that are neighbours in the point list (raster order); 0 if none."""
    pair = np.flatnonzero((v[1:] == v[:-1]) & (u[1:] - u[:-1] == 1))
    if pair.size == 0:
        return 0.0
    pair = pair[:: max(1, pair.size // 500)]
    a, b = rays[pair], rays[pair + 1]
    cos = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    return float(np.median(np.arccos(np.clip(cos, -1.0, 1.0))))


def _rays_in_image(
    points_fixed_xyz: np.ndarray, pixel_uv: np.ndarray, image_shape: tuple[int, int], sensor_origin_xyz: np.ndarray
) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The points inside the image of an organized source, as the range filters use them.

    Returns (inside, u, v, rays, ranges): `inside` (N,) bool, or None when every point is inside; `u`, `v`
    (M,) column and row of those points; `rays` (M, 3) metres from `sensor_origin_xyz` to each; `ranges`
    (M,) their lengths. Ingest never gives points outside the image; the filters leave such points alone.
    """
    height, width = image_shape
    u = pixel_uv[:, 0].astype(np.intp)
    v = pixel_uv[:, 1].astype(np.intp)
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
    xyz = np.asarray(points_fixed_xyz, dtype=np.float64)
    if inside.all():
        inside = None
    else:
        u, v, xyz = u[inside], v[inside], xyz[inside]
    rays = xyz - np.asarray(sensor_origin_xyz, dtype=np.float64)
    return inside, u, v, rays, np.sqrt(np.einsum("ij,ij->i", rays, rays))


def flying_pixel_mask(
    points_fixed_xyz: np.ndarray,
    pixel_uv: np.ndarray,
    image_shape: tuple[int, int],
    sensor_origin_xyz: np.ndarray,
    settings: FlyingPixelSettings,
) -> np.ndarray:
    """Keep-mask (N,) bool of the points that are not flying pixels.

    `points_fixed_xyz` (N, 3) metres, `pixel_uv` (N, 2) int column/row in an organized source of
    `image_shape` (height, width), `sensor_origin_xyz` (3,) the sensor centre in the same frame.

    For each point and each of its 8 image neighbours, the segment to the neighbour is a *depth
    jump* when it makes less than `min_angle_deg` with the point's viewing ray (a real surface
    seen that steeply is rare; a mixed pixel between a person and the wall behind lies on such a
    segment to both). A point is dropped when two opposite neighbours are both jumps (it hangs
    between two surfaces, or is a one-pixel spike), or when fewer than `min_support` neighbours are
    not jumps (isolated). Points on a real silhouette keep their support on the object's side.
    The angle test is independent of resolution and range, unlike a fixed depth-difference limit.

    With range r, range difference dr to a neighbour and angular pixel pitch delta (estimated from
    the data, so no calibration is needed), tan(angle) ~ r * delta / |dr|: the test runs on a
    scalar range image, a few operations per pixel and neighbour.
    """
    n = points_fixed_xyz.shape[0]
    keep = np.ones(n, dtype=bool)
    if n == 0:
        return keep
    height, width = image_shape
    inside, u, v, rays, rng = _rays_in_image(points_fixed_xyz, pixel_uv, image_shape, sensor_origin_xyz)
    delta = _pixel_angle_rad(rays, u, v)
    # A one-pixel NaN border keeps every shifted slice in bounds; NaN compares false both ways,
    # so a missing neighbour is neither smooth nor a jump.
    grid = np.full((height + 2, width + 2), np.nan, dtype=np.float32)
    grid[v + 1, u + 1] = rng
    centre = grid[1:-1, 1:-1]
    # |dr| <= r * delta * cot(min angle): smooth; diagonal neighbours are sqrt(2) pitches away.
    limit = centre * np.float32(delta / np.tan(np.deg2rad(settings.min_angle_deg)))
    limit_diag = limit * np.float32(np.sqrt(2.0))
    smooth = np.zeros((8, height, width), dtype=bool)
    jump = np.zeros((8, height, width), dtype=bool)
    for k, (dv, du) in enumerate(_OFFSETS_VU.tolist()):  # 8 shifted slices, each vectorised over the image
        diff = np.abs(grid[1 + dv : height + 1 + dv, 1 + du : width + 1 + du] - centre)
        lim = limit_diag if dv and du else limit
        np.less_equal(diff, lim, out=smooth[k])
        np.greater(diff, lim, out=jump[k])
    straddle = (jump[:4] & jump[4:]).any(axis=0)
    support = smooth.view(np.uint8).sum(axis=0, dtype=np.uint8)
    keep_grid = ~straddle & (support >= settings.min_support)
    if inside is None:
        return keep_grid[v, u]
    keep[inside] = keep_grid[v, u]  # points outside the image are kept
    return keep


def median_range_points(
    points_fixed_xyz: np.ndarray,
    pixel_uv: np.ndarray,
    image_shape: tuple[int, int],
    sensor_origin_xyz: np.ndarray,
    kernel_px: int = 3,
) -> np.ndarray:
    """(N, 3) metres: each point moved along its viewing ray to the median range of the points in its
    `kernel_px` x `kernel_px` image window (3 or 5; itself included; pixels without a point do not count).

    `points_fixed_xyz` (N, 3) metres, `pixel_uv` (N, 2) int column/row in an organized source of
    `image_shape` (height, width), `sensor_origin_xyz` (3,) the sensor centre in the same frame. An
    even count takes the mean of the two middle ranges; points outside the image stay as they are.

    Why: ToF and stereo noise lies along the ray (the simulator's SwissRanger model: sigma 3.5 cm at
    4 m), and an ICP fit's orthogonal distances against it are biased. A slanted surface comes out
    turned toward the line of sight (a person at 4 m by 17 degrees in the simulator; 1 degree without
    sensor noise). The median of 9 ranges has about 0.4 times the noise of one. Unlike a mean it
    keeps a depth edge where it is: a pixel takes the range of the side most of its window lies on,
    so a limb in front of the torso keeps its own range up to its border.
    """
    import cv2

    if kernel_px not in (3, 5):
        raise ValueError(f"kernel_px must be 3 or 5, got {kernel_px}")
    xyz = np.asarray(points_fixed_xyz, dtype=np.float64)
    if xyz.shape[0] == 0:
        return xyz.copy()
    height, width = image_shape
    inside, u, v, rays, rng = _rays_in_image(xyz, pixel_uv, image_shape, sensor_origin_xyz)
    origin = np.asarray(sensor_origin_xyz, dtype=np.float64)
    pixel = v * width + u  # flat index: one gather per image instead of a 2D fancy index
    image = np.zeros(height * width, dtype=np.float32)
    image[pixel] = rng
    seen = np.zeros(height * width, dtype=np.uint8)
    seen[pixel] = 1
    image, seen = image.reshape(height, width), seen.reshape(height, width)
    # Where every pixel of the window has a point, OpenCV's median filter is the answer; the
    # image border counts as empty, so border pixels take the other path.
    full = cv2.erode(seen, np.ones((kernel_px, kernel_px), np.uint8), borderType=cv2.BORDER_CONSTANT,
                     borderValue=0).ravel()[pixel]
    median = cv2.medianBlur(image, kernel_px).ravel()[pixel]
    part = np.flatnonzero(full == 0)
    if part.size:
        # The windows with empty pixels (holes, dropped flying pixels, the image border): the
        # median of the ranges there; NaN marks an empty pixel and sorts behind every range.
        half = kernel_px // 2
        padded = np.full((height + 2 * half, width + 2 * half), np.nan, dtype=np.float32)
        padded[half:-half, half:-half] = np.where(seen.astype(bool), image, np.nan)
        window = np.stack([padded[v[part] + dv, u[part] + du] for dv, du in np.ndindex(kernel_px, kernel_px)], 1)
        window.sort(axis=1)
        count = np.isfinite(window).sum(axis=1)  # >= 1: the point itself
        rows = np.arange(part.size)
        median[part] = 0.5 * (window[rows, (count - 1) // 2] + window[rows, count // 2])
    moved = rays * (median / np.maximum(rng, 1e-9))[:, None]
    moved += origin
    if inside is None:
        return moved
    out = xyz.copy()  # points outside the image stay as they are
    out[inside] = moved
    return out


def range_weight_factors(
    points_fixed_xyz: np.ndarray, sensor_origin_xyz: np.ndarray, settings: RangeWeighting
) -> np.ndarray:
    """(N,) factors clip((reference_range_m / range) ** exponent, min_factor, max_factor).

    ToF and stereo noise grows with range (ToF roughly linearly at a constant reflectivity, stereo
    quadratically), and a least-squares weight is 1 / sigma^2: exponent 2 for ToF, 4 for stereo.
    """
    rng = np.linalg.norm(points_fixed_xyz - np.asarray(sensor_origin_xyz, dtype=np.float64), axis=1)
    with np.errstate(divide="ignore"):
        factor = (settings.reference_range_m / np.maximum(rng, 1e-6)) ** settings.exponent
    return np.clip(factor, settings.min_factor, settings.max_factor)


def registered_depth_image(depth: DepthObservation, color: ColorObservation) -> np.ndarray | None:
    """(H, W) float32 depth along the colour camera's optical axis, metres (NaN = no point), when
    the depth source is registered to the colour image (organized, same size, same frame id, as
    an RGB-D camera's `depth_registered` topic); else None."""
    height, width = color.image_rgb.shape[:2]
    if depth.pixel_uv is None or depth.image_shape != (height, width) or depth.frame_id != color.frame_id:
        return None
    camera2fixed = np.asarray(color.camera2fixed, dtype=np.float64)
    # z in the optical frame = (p - camera centre) . (camera's optical axis in the fixed frame)
    z = (np.asarray(depth.points_fixed_xyz) - camera2fixed[:3, 3]) @ camera2fixed[:3, 2]
    u, v = depth.pixel_uv[:, 0], depth.pixel_uv[:, 1]
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
    image = np.full((height, width), np.nan, dtype=np.float32)
    image[v[inside], u[inside]] = z[inside]
    return image


def projected_depth_image(depth: DepthObservation, color: ColorObservation, motion_m: float = 0.0) -> np.ndarray:
    """(H, W) float32 depth along the colour camera's optical axis (NaN = not seen) from a depth
    source that is *not* registered to it (a ToF camera beside the colour camera).

    The depth points are projected with the colour calibration (OpenCV, distortion included); where
    several fall on one pixel the nearest wins, and a minimum filter as large as one depth pixel's
    footprint in the colour image closes the gaps between the sparse projections (the nearer
    surface grows by up to half a footprint, so a face keeps its own depth at its border).

    `motion_m`: how far the scene may have moved between the depth and the colour capture (the
    stamps' difference times a top speed, docs/sensors.md); the near surfaces grow by that much more
    (in pixels at the range of the nearest 5 % of the points), so that a fast hand the colour camera
    sees a few pixels beside where the depth camera saw it keeps its depth instead of the wall's.
    """
    import cv2

    height, width = color.image_rgb.shape[:2]
    image = np.full((height, width), np.inf, dtype=np.float32)
    fixed2camera = np.linalg.inv(np.asarray(color.camera2fixed, dtype=np.float64))
    pts = np.asarray(depth.points_fixed_xyz, dtype=np.float64) @ fixed2camera[:3, :3].T + fixed2camera[:3, 3]
    pts = np.compress(pts[:, 2] > 0.05, pts, axis=0)
    if pts.shape[0] == 0:
        return np.full((height, width), np.nan, dtype=np.float32)
    intr = color.intrinsics
    K = np.asarray(intr.K, dtype=np.float64).reshape(3, 3)
    D = np.asarray(intr.D, dtype=np.float64).ravel()
    if np.any(D) and (intr.distortion_model or "").lower() not in ("equidistant", "fisheye", "kannala_brandt"):
        uv, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)
        uv = uv.reshape(-1, 2)
    else:  # pinhole (a fisheye colour camera is rare here; its distortion is ignored for the gate)
        x, y = pts[:, 0] / pts[:, 2], pts[:, 1] / pts[:, 2]
        uv = np.column_stack([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]])
    if (intr.width, intr.height) != (width, height) and intr.width > 0 and intr.height > 0:
        uv = (uv + 0.5) * np.array([width / intr.width, height / intr.height]) - 0.5
    u = np.rint(uv[:, 0]).astype(np.intp)
    v = np.rint(uv[:, 1]).astype(np.intp)
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
    # z-buffer: the nearest point of those falling on one pixel (unbuffered minimum on the flat image).
    np.minimum.at(image.ravel(), np.compress(inside, v * width + u), np.compress(inside, pts[:, 2]).astype(np.float32))
    # One depth pixel's footprint in colour pixels: colour focal length x the depth pixel pitch.
    pitch = 0.0
    if depth.intrinsics is not None and depth.intrinsics.K[0][0] > 0:
        pitch = 1.0 / float(depth.intrinsics.K[0][0])
    elif depth.pixel_uv is not None:
        pitch = _pixel_angle_rad(np.asarray(depth.points_fixed_xyz) - np.asarray(depth.sensor2fixed)[:3, 3],
                                 depth.pixel_uv[:, 0], depth.pixel_uv[:, 1])
    footprint = K[0, 0] * pitch if pitch > 0 else 5.0
    if motion_m > 0:
        near_z = max(float(np.percentile(pts[:, 2], 5.0)), 0.3)
        footprint += 2.0 * K[0, 0] * motion_m / near_z  # grows by motion on every side
    size = int(np.clip(np.ceil(footprint) + 1, 1, 25))
    if size > 1:
        image = cv2.erode(image, cv2.getStructuringElement(cv2.MORPH_RECT, (size, size)))
    image[~np.isfinite(image)] = np.nan
    return image
