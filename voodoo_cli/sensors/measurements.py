"""From one ingest `Frame` to the tracker's `Measurements` (paper sections 5.1 and 6).

- depth (ToF or stereo) -> free 3D points, flying pixels removed, each range the median of its image
  window, weight of the depth kind (optionally falling with range);
- laser scans -> free 3D points with the laser weight;
- colour image -> every skin-colour candidate blob as a ray, feature "skin", weight NaN (the
  tracker assigns it to the face or a hand and gives it that weight, paper 3.1);
- keypoints recorded in the log -> rays named by their label, face/hand/keypoint weight x confidence.

`sensors` selects what is fused (`--sensors tof,camera,laser`); "skin" and "keypoints" select the
two halves of "camera" alone.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

import numpy as np

from voodoo_cli.errors import ConfigError
from voodoo_cli.ingest.types import Frame, Keypoint2D
from voodoo_cli.sensors.depth import (
    depth_kind,
    flying_pixel_mask,
    median_range_points,
    projected_depth_image,
    range_weight_factors,
    registered_depth_image,
)
from voodoo_cli.sensors.rays import pixels_to_rays
from voodoo_cli.sensors.settings import SensorSettings
from voodoo_cli.sensors.skin import SkinBlob, chroma_crcb, detect_skin_blobs
from voodoo_cli.sensors.types import Measurements

__all__ = ["ALL_SENSORS", "DEFAULT_SENSORS", "build_measurements", "frame_skin_blobs", "parse_sensor_selection"]

DEFAULT_SENSORS: frozenset[str] = frozenset({"tof", "camera", "laser"})
ALL_SENSORS: frozenset[str] = DEFAULT_SENSORS | {"skin", "keypoints"}


def parse_sensor_selection(text: str | Iterable[str]) -> frozenset[str]:
    """"tof,camera" (or an iterable of names) -> frozenset; ConfigError naming any unknown name."""
    names = [n.strip().lower() for n in (text.split(",") if isinstance(text, str) else text)]
    names = [n for n in names if n]
    unknown = sorted(set(names) - ALL_SENSORS)
    if unknown:
        raise ConfigError(
            f"--sensors: unknown sensor {', '.join(map(repr, unknown))}; expected a comma-separated "
            f"subset of {', '.join(sorted(ALL_SENSORS))}"
        )
    if not names:
        raise ConfigError(f"--sensors: no sensor given; expected a subset of {', '.join(sorted(ALL_SENSORS))}")
    return frozenset(names)


def _keypoint_rays(
    keypoints: tuple[Keypoint2D, ...], settings: SensorSettings
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, ...], dict[str, int]]:
    """Rays of the recorded keypoints: (origins, directions, weights, features, counts by class)."""
    ks, w = settings.keypoints, settings.weights
    kept = [k for k in keypoints if k.confidence >= ks.min_confidence and np.all(np.isfinite(k.uv))]
    counts = {"face": 0, "hand": 0, "keypoint": 0}
    if not kept:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), (), counts
    face, hand = set(ks.face_labels), set(ks.hand_labels)
    classes = ["face" if k.label in face else "hand" if k.label in hand else "keypoint" for k in kept]
    class_weight = {"face": w.face, "hand": w.hand, "keypoint": w.keypoint}
    weights = np.array([class_weight[c] for c in classes])
    if ks.weight_by_confidence:
        weights *= np.array([min(1.0, k.confidence) for k in kept])
    for c in classes:
        counts[c] += 1
    # One undistortion call per camera (keypoints of one message share their calibration objects).
    groups: dict[tuple[int, int], list[int]] = {}
    for i, k in enumerate(kept):
        groups.setdefault((id(k.intrinsics), id(k.camera2fixed)), []).append(i)
    origins = np.zeros((len(kept), 3))
    directions = np.zeros((len(kept), 3))
    for members in groups.values():
        first = kept[members[0]]
        uv = np.array([kept[i].uv for i in members], dtype=np.float64)
        origins[members], directions[members] = pixels_to_rays(uv, first.intrinsics, first.camera2fixed)
    return origins, directions, weights, tuple(k.label for k in kept), counts


def frame_skin_blobs(frame: Frame, settings: SensorSettings, sensors: frozenset[str]) -> list[SkinBlob]:
    """The skin-colour blobs of the frame's colour image as the tracker gets them (largest first): gated by
    the depth when it is fused ("tof" in `sensors`), a separate depth camera's image projected into the
    colour camera first. [] without a colour image or with skin detection off."""
    color = frame.color
    if color is None or not settings.skin.enabled:
        return []
    gate = settings.skin.depth_gate
    skin_settings = settings.skin
    # Depth gates the segmentation only when depth is fused too: "--sensors camera" stays
    # the paper's purely 2D experiment (section 7, Fig. 6 row 3).
    use_gate = gate.enabled and "tof" in sensors
    depth_m = registered_depth_image(frame.depth, color) if use_gate else None
    if use_gate and depth_m is None and gate.project_unregistered and frame.depth.points_fixed_xyz.size:
        # A separate depth camera sees another field of view: what it does not see stays skin.
        # the two cameras are not triggered together: a hand moves between the captures
        motion_m = gate.max_speed_m_s * abs(color.stamp_ns - frame.depth.stamp_ns) * 1e-9
        depth_m = projected_depth_image(frame.depth, color, motion_m)
        lenient = dataclasses.replace(gate, drop_unknown=False)
        skin_settings = dataclasses.replace(skin_settings, depth_gate=lenient)
    K = np.asarray(color.intrinsics.K, dtype=np.float64)
    return detect_skin_blobs(color.image_rgb, skin_settings, depth_m, focal_px=float(np.sqrt(K[0, 0] * K[1, 1])))


def build_measurements(
    frame: Frame,
    settings: SensorSettings,
    sensors: frozenset[str] = DEFAULT_SENSORS,
    skin_blobs: list[SkinBlob] | None = None,
) -> Measurements:
    """All measurements of `frame` from the selected `sensors`, in the fixed frame; `skin_blobs`: the
    frame's `frame_skin_blobs`, when the caller has them already (found here otherwise).

    `counts` has "tof" (depth points, whether ToF or stereo) and "laser" when selected, and
    "skin", "face", "hand", "keypoint" (rays) when the camera is selected. `sensor_names` holds
    "tof" or "stereo" (the depth kind, which chose the weight) and "laser".
    """
    unknown = set(sensors) - ALL_SENSORS
    if unknown:
        raise ConfigError(f"unknown sensor(s) {sorted(unknown)}; expected a subset of {sorted(ALL_SENSORS)}")
    w = settings.weights
    point_blocks: list[np.ndarray] = []
    weight_blocks: list[np.ndarray] = []
    sensor_blocks: list[np.ndarray] = []
    sensor_names: list[str] = []
    counts: dict[str, int] = {}

    def add_points(name: str, xyz: np.ndarray, weights: np.ndarray) -> None:
        sensor_names.append(name)
        point_blocks.append(xyz)
        weight_blocks.append(weights)
        sensor_blocks.append(np.full(xyz.shape[0], len(sensor_names) - 1, dtype=np.int16))

    depth = frame.depth
    xyz = np.asarray(depth.points_fixed_xyz, dtype=np.float64).reshape(-1, 3)
    origin = np.asarray(depth.sensor2fixed, dtype=np.float64)[:3, 3]
    fp, rm = settings.depth.flying_pixels, settings.depth.range_median
    organized = depth.pixel_uv is not None and depth.image_shape is not None and xyz.shape[0] > 0
    pixel_uv = depth.pixel_uv
    if fp.enabled and organized:
        keep = flying_pixel_mask(xyz, pixel_uv, depth.image_shape, origin, fp)
        # np.compress: several times faster than boolean indexing of an (N, 3) array.
        xyz = np.compress(keep, xyz, axis=0)
        pixel_uv = np.compress(keep, pixel_uv, axis=0)
    if rm.enabled and organized:
        # after the flying pixels are gone, so that none of them enters a median
        xyz = median_range_points(xyz, pixel_uv, depth.image_shape, origin, rm.kernel_px)
    # Not fused: the tracker still needs a start pose (2D-only tracking, paper section 7 / Fig. 6 row 3)
    init_xyz = np.zeros((0, 3)) if "tof" in sensors else xyz
    if "tof" in sensors:
        kind = depth_kind(depth, settings.depth)
        weights = np.full(xyz.shape[0], w.stereo if kind == "stereo" else w.tof)
        if settings.depth.range_weighting.enabled:
            weights *= range_weight_factors(xyz, origin, settings.depth.range_weighting)
        add_points(kind, xyz, weights)
        counts["tof"] = int(xyz.shape[0])

    laser_plane = None
    if "laser" in sensors:
        scans = frame.lasers
        if settings.laser_scans == "nearest" and len(scans) > 1:
            # a moving leg is in another place in each scan (25 Hz against 15 Hz): the scan taken nearest
            # to the depth capture disagrees least with the depth points
            scans = (min(scans, key=lambda scan: abs(scan.stamp_ns - frame.depth.stamp_ns)),)
        blocks = [np.asarray(scan.points_fixed_xyz, dtype=np.float64).reshape(-1, 3) for scan in scans]
        xyz = np.concatenate(blocks) if blocks else np.zeros((0, 3))
        add_points("laser", xyz, np.full(xyz.shape[0], w.laser))
        counts["laser"] = int(xyz.shape[0])
        if scans:
            laser2fixed = np.asarray(scans[0].sensor2fixed, dtype=np.float64)
            laser_plane = np.stack([laser2fixed[:3, 3], laser2fixed[:3, 2]])  # a scan sweeps its frame's x-y plane

    ray_o: list[np.ndarray] = []
    ray_d: list[np.ndarray] = []
    ray_w: list[np.ndarray] = []
    ray_size: list[np.ndarray] = []
    ray_range: list[np.ndarray] = []
    ray_top: list[np.ndarray] = []
    ray_chroma: list[np.ndarray] = []
    features: list[str] = []
    use_skin = bool({"camera", "skin"} & sensors)
    use_keypoints = bool({"camera", "keypoints"} & sensors)
    if use_skin:
        n_skin = 0
        color = frame.color
        if color is not None and settings.skin.enabled:
            blobs = frame_skin_blobs(frame, settings, sensors) if skin_blobs is None else skin_blobs
            if blobs:
                # each blob's centroid, then the middle of its top edge (pixel centres: the top row's is y + 0)
                tops = [(b.centroid_uv[0], float(b.bbox_xywh[1])) for b in blobs]
                uv = np.array([b.centroid_uv for b in blobs] + tops)
                # A calibration for another resolution than the image (binning, a resized stream):
                # pixel centres scale as (u + 0.5) * factor - 0.5.
                img_h, img_w = color.image_rgb.shape[:2]
                if color.intrinsics.width > 0 and color.intrinsics.height > 0 and (
                    (color.intrinsics.width, color.intrinsics.height) != (img_w, img_h)
                ):
                    factor = np.array([color.intrinsics.width / img_w, color.intrinsics.height / img_h])
                    uv = (uv + 0.5) * factor - 0.5
                o, d = pixels_to_rays(uv, color.intrinsics, color.camera2fixed)
                o, d, top = o[: len(blobs)], d[: len(blobs)], d[len(blobs) :]
                ray_top.append(top)
                ray_o.append(o)
                ray_d.append(d)
                ray_w.append(np.full(len(blobs), np.nan))
                ray_size.append(np.array([b.area_px for b in blobs]))
                # depth along the optical axis -> range along each ray (the blob's surface point)
                axis = np.asarray(color.camera2fixed, dtype=np.float64)[:3, 2]
                ray_range.append(np.array([b.depth_m for b in blobs]) / np.maximum(d @ axis, 1e-6))
                ray_chroma.append(chroma_crcb(np.array([b.mean_rgb for b in blobs], dtype=float)))
                features.extend(["skin"] * len(blobs))
                n_skin = len(blobs)
        counts["skin"] = n_skin
    if use_keypoints:
        kp_counts = {"face": 0, "hand": 0, "keypoint": 0}
        if frame.keypoints and settings.keypoints.enabled:
            o, d, kw, labels, kp_counts = _keypoint_rays(frame.keypoints, settings)
            ray_o.append(o)
            ray_d.append(d)
            ray_top.append(d)
            ray_w.append(kw)
            ray_size.append(np.zeros(len(labels)))
            ray_range.append(np.full(len(labels), np.nan))
            ray_chroma.append(np.full((len(labels), 2), np.nan))
            features.extend(labels)
        counts.update(kp_counts)

    def cat(blocks: list[np.ndarray], shape: tuple[int, ...], dtype: type = np.float64) -> np.ndarray:
        return np.concatenate(blocks).astype(dtype, copy=False) if blocks else np.zeros(shape, dtype=dtype)

    return Measurements(
        points_xyz=cat(point_blocks, (0, 3)),
        point_weights=cat(weight_blocks, (0,)),
        point_sensor=cat(sensor_blocks, (0,), np.int16),
        sensor_names=tuple(sensor_names),
        ray_origins_xyz=cat(ray_o, (0, 3)),
        ray_directions_xyz=cat(ray_d, (0, 3)),
        ray_weights=cat(ray_w, (0,)),
        ray_features=tuple(features),
        ray_sizes_px=cat(ray_size, (0,)),
        ray_ranges_m=cat(ray_range, (0,)),
        ray_top_directions_xyz=cat(ray_top, (0, 3)),
        ray_chroma_crcb=cat(ray_chroma, (0, 2)),
        range_tolerance_m=settings.skin.depth_gate.range_tolerance_m,
        counts=counts,
        feature_weights={"face": w.face, "hand": w.hand},
        sensor_limbs={name: settings.sensor_limbs[name] for name in sensor_names if name in settings.sensor_limbs},
        init_points_xyz=init_xyz,
        viewpoint_xyz=np.asarray(frame.depth.sensor2fixed, dtype=float)[:3, 3].copy(),
        laser_plane_xyz=laser_plane,
    )
