"""How well a fitted model lies on the measured person, without ground truth: the distance from the
depth points assigned to the model to the model's surface.

For real logs (no joint ground truth) a good fit is one whose limbs' surfaces pass through the person's
points. A point is *assigned* by the tracker's own rule (paper 5.2): it lies inside the bounding box
of some limb enlarged by `limb_box_enlargement_m`, and its distance to that limb's surface is within
the tracker's correspondence gate `max_distance_m`; it is assigned to the nearest such limb. Distances
are exact point-to-surface distances of the degenerate cylinders (`tracking.closest_point`), measured
at the frame's final pose. Defaults are read from the tracker settings stored in the poses header, so
the figure uses the same gates the tracker did.

The median (not the mean) is the headline figure: it says where the bulk of the person's points lie,
and background points that happen to fall inside an enlarged box (a wall behind a hand) cannot move it
much while they are a minority.

That figure only looks from the data to the model: a limb that hangs in the air beside the person has
no points assigned and does not raise it. So the other direction is measured too (*model support*):
points sampled on every limb's surface are projected into the organized depth image; a sample whose
pixel measures about the sample's own depth (within `support_tolerance_m`) is *supported*, one whose
pixel sees farther (the background through where the model claims a body) is a *free-space violation*,
one whose pixel sees nearer is occluded (the back of a limb, or a limb behind another) and not counted.
`support_pct` = supported / (supported + violations).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from voodoo_cli.errors import InputError
from voodoo_cli.evaluation.metrics import match_by_time
from voodoo_cli.outputs.poses import PoseFrame, read_pose_sequence
from voodoo_cli.tracking.closest_point import closest_point_on_limbs

__all__ = [
    "DEFAULT_LIMB_BOX_ENLARGEMENT_M",
    "DEFAULT_MAX_DISTANCE_M",
    "FrameSurfaceFit",
    "LimbFit",
    "limb_arrays",
    "model_support",
    "surface_distances",
    "surface_fit",
    "surface_fit_log",
]

DEFAULT_LIMB_BOX_ENLARGEMENT_M = 0.1  # the shipped tracker settings' limb_boxes.enlargement_m
DEFAULT_MAX_DISTANCE_M = 0.15  # ... and closest_point.max_distance_m
SUPPORT_TOLERANCE_M = 0.05  # a sample is on the data within this depth difference (real noise ~1-3 cm)
_RING_SAMPLES = 24  # surface samples per limb: directions around the axis x heights along it
_HEIGHT_SAMPLES = 10
_CHUNK = 200_000  # (point, limb) pairs per closest-point call: bounds the temporary arrays


@dataclass(frozen=True)
class LimbFit:
    """The points assigned to one limb and their distances to its surface (millimetres)."""

    n_points: int
    median_mm: float
    mean_mm: float
    support_pct: float = float("nan")


@dataclass(frozen=True)
class FrameSurfaceFit:
    """Surface fit of one frame: statistics of the assigned points' distances to the model surface."""

    frame: int  # the pose frame index
    t_ns: int
    status: str
    n_points: int  # depth points of the frame
    n_assigned: int  # of those, assigned to a limb
    median_mm: float
    mean_mm: float
    p90_mm: float
    within_3cm_pct: float  # of the assigned points
    per_limb: dict[str, LimbFit]
    support_pct: float = float("nan")  # model surface samples on the data, of those not occluded

    def to_dict(self) -> dict[str, Any]:
        return {
            "frame": self.frame,
            "t_ns": self.t_ns,
            "status": self.status,
            "n_points": self.n_points,
            "n_assigned": self.n_assigned,
            "median_mm": self.median_mm,
            "mean_mm": self.mean_mm,
            "p90_mm": self.p90_mm,
            "within_3cm_pct": self.within_3cm_pct,
            "support_pct": self.support_pct,
            "per_limb": {k: {"n": v.n_points, "median_mm": v.median_mm, "mean_mm": v.mean_mm,
                             "support_pct": v.support_pct} for k, v in self.per_limb.items()},
        }  # fmt: skip


def limb_arrays(limbs: dict[str, dict[str, Any]]) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Limb names, poses (L, 4, 4) limb2fixed and shapes (L, 5) [a0, b0, a1, b1, length] from the
    `limbs` object of a pose frame (`docs/contracts.md`)."""
    from scipy.spatial.transform import Rotation

    names = list(limbs)
    poses = np.tile(np.eye(4), (len(names), 1, 1))
    params = np.empty((len(names), 5))
    for k, name in enumerate(names):
        limb = limbs[name]
        w, x, y, z = limb["orientation_wxyz"]
        poses[k, :3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
        poses[k, :3, 3] = limb["position_m"]
        params[k] = [*limb["bottom_radii_m"], *limb["top_radii_m"], limb["length_m"]]
    return names, poses, params


def surface_distances(
    points_fixed_xyz: np.ndarray,
    limb2fixed: np.ndarray,
    params: np.ndarray,
    *,
    limb_box_enlargement_m: float = DEFAULT_LIMB_BOX_ENLARGEMENT_M,
    max_distance_m: float = DEFAULT_MAX_DISTANCE_M,
) -> tuple[np.ndarray, np.ndarray]:
    """Distance (N,) metres of each point (N, 3) to the surface of the limb it is assigned to, and that
    limb's index (N,) into the L limbs (-1 and NaN for points assigned to none).

    Candidates are the (point, limb) pairs whose point lies in the limb's box (limb frame: |x| <= max
    a + e, |y| <= max b + e, -e <= z <= length + e); each point takes its nearest candidate surface
    when that is within `max_distance_m`.
    """
    points = np.asarray(points_fixed_xyz, dtype=float).reshape(-1, 3)
    n = points.shape[0]
    best = np.full(n, np.inf)
    owner = np.full(n, -1, dtype=np.int64)
    e = float(limb_box_enlargement_m)
    finite = np.all(np.isfinite(points), axis=1)
    for k in range(limb2fixed.shape[0]):
        R = limb2fixed[k, :3, :3]
        local = (points - limb2fixed[k, :3, 3]) @ R  # fixed -> limb frame (row vectors: p R = R^T p)
        a0, b0, a1, b1, length = params[k]
        inside = (
            finite
            & (np.abs(local[:, 0]) <= max(a0, a1) + e)
            & (np.abs(local[:, 1]) <= max(b0, b1) + e)
            & (local[:, 2] >= -e)
            & (local[:, 2] <= length + e)
        )
        rows = np.flatnonzero(inside)
        for start in range(0, rows.size, _CHUNK):
            chunk = rows[start : start + _CHUNK]
            q = np.ascontiguousarray(local[chunk].T)
            shape = np.repeat(params[k][:, None], chunk.size, axis=1)
            _, dist, _ = closest_point_on_limbs(q, shape)
            closer = dist < best[chunk]
            best[chunk[closer]] = dist[closer]
            owner[chunk[closer]] = k
    far = best > max_distance_m
    owner[far] = -1
    best[far] = np.nan
    return best, owner


def _stats(distance_m: np.ndarray) -> tuple[float, float, float, float]:
    """median, mean, 90th percentile (mm) and % within 3 cm of finite distances; NaNs when none."""
    d = distance_m[np.isfinite(distance_m)] * 1e3
    if d.size == 0:
        return float("nan"), float("nan"), float("nan"), float("nan")
    return float(np.median(d)), float(d.mean()), float(np.percentile(d, 90)), 100.0 * float(np.mean(d <= 30.0))


def limb_surface_samples(limb2fixed: np.ndarray, params: np.ndarray) -> np.ndarray:
    """(L, S, 3) points on the side surface of every limb, in the fixed frame (S = rings x heights)."""
    t = np.linspace(0.0, 2 * np.pi, _RING_SAMPLES, endpoint=False)
    h = (np.arange(_HEIGHT_SAMPLES) + 0.5) / _HEIGHT_SAMPLES
    tt, hh = (g.ravel() for g in np.meshgrid(t, h))
    a = params[:, 0:1] + (params[:, 2:3] - params[:, 0:1]) * hh  # (L, S)
    b = params[:, 1:2] + (params[:, 3:4] - params[:, 1:2]) * hh
    local = np.stack([a * np.cos(tt), b * np.sin(tt), params[:, 4:5] * hh], axis=-1)  # (L, S, 3)
    return np.einsum("lij,lsj->lsi", limb2fixed[:, :3, :3], local) + limb2fixed[:, None, :3, 3]


def model_support(
    depth_z_m: np.ndarray,
    camera,
    limb2fixed: np.ndarray,
    params: np.ndarray,
    tolerance_m: float = SUPPORT_TOLERANCE_M,
) -> tuple[np.ndarray, np.ndarray]:
    """Supported and violating surface samples per limb, (L,) counts each.

    `depth_z_m` (H, W) optical-axis depth in metres (NaN = no data) of the organized depth image,
    `camera` its `overlay.Camera` (intrinsics, sensor2fixed). Samples outside the image or on pixels
    without data are not counted.
    """
    from voodoo_cli.evaluation.overlay import project_points

    samples = limb_surface_samples(limb2fixed, params)
    n_limbs, n_samples, _ = samples.shape
    flat = samples.reshape(-1, 3)
    uv, in_front = project_points(flat, camera)
    fixed2camera = np.linalg.inv(camera.camera2fixed)
    z = flat @ fixed2camera[2, :3] + fixed2camera[2, 3]
    h, w = depth_z_m.shape
    col = np.where(in_front, np.round(np.nan_to_num(uv[:, 0], nan=-1.0)), -1).astype(np.int64)
    row = np.where(in_front, np.round(np.nan_to_num(uv[:, 1], nan=-1.0)), -1).astype(np.int64)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    measured = np.full(flat.shape[0], np.nan)
    measured[inside] = depth_z_m[row[inside], col[inside]]
    diff = measured - z  # > 0: the sensor sees past the sample
    supported = (np.abs(diff) <= tolerance_m).reshape(n_limbs, n_samples).sum(axis=1)
    violated = (diff > tolerance_m).reshape(n_limbs, n_samples).sum(axis=1)
    return supported, violated


def surface_fit(
    points_fixed_xyz: np.ndarray,
    pose: PoseFrame,
    *,
    limb_box_enlargement_m: float = DEFAULT_LIMB_BOX_ENLARGEMENT_M,
    max_distance_m: float = DEFAULT_MAX_DISTANCE_M,
    depth=None,
    support_tolerance_m: float = SUPPORT_TOLERANCE_M,
) -> FrameSurfaceFit:
    """Surface fit of one pose frame against its depth points (N, 3) in the poses' fixed frame.

    `depth` (an ingest `DepthObservation` of an organized, calibrated depth image) adds the model
    support figures; without it they are NaN.
    """
    names, limb2fixed, params = limb_arrays(pose.record["limbs"])
    supported = violated = np.zeros(len(names))
    if depth is not None and depth.intrinsics is not None:
        from voodoo_cli.evaluation.overlay import Camera
        from voodoo_cli.evaluation.render import depth_image

        depth_m = depth_image(depth)
        if depth_m is not None:
            supported, violated = model_support(
                depth_m, Camera(depth.intrinsics, depth.sensor2fixed), limb2fixed, params, support_tolerance_m
            )
    distance, owner = surface_distances(
        points_fixed_xyz, limb2fixed, params, limb_box_enlargement_m=limb_box_enlargement_m,
        max_distance_m=max_distance_m,
    )  # fmt: skip
    median, mean, p90, within = _stats(distance)
    per_limb = {}
    for k, name in enumerate(names):
        mine = distance[owner == k]
        m, mu, _, _ = _stats(mine)
        per_limb[name] = LimbFit(n_points=int(mine.size), median_mm=m, mean_mm=mu,
                                 support_pct=_pct(supported[k], supported[k] + violated[k]))  # fmt: skip
    return FrameSurfaceFit(
        frame=pose.index,
        t_ns=pose.t_ns,
        status=pose.status,
        n_points=int(np.asarray(points_fixed_xyz).reshape(-1, 3).shape[0]),
        n_assigned=int(np.count_nonzero(owner >= 0)),
        median_mm=median,
        mean_mm=mean,
        p90_mm=p90,
        within_3cm_pct=within,
        per_limb=per_limb,
        support_pct=_pct(float(np.sum(supported)), float(np.sum(supported) + np.sum(violated))),
    )


def _pct(part: float, whole: float) -> float:
    return 100.0 * float(part) / float(whole) if whole > 0 else float("nan")


def _gates(header: dict[str, Any]) -> tuple[float, float]:
    """(limb box enlargement, correspondence gate) from the tracker settings in a poses header."""
    settings = header.get("tracker_settings") or {}
    try:
        e = float(settings["limb_boxes"]["enlargement_m"])
    except (KeyError, TypeError, ValueError):
        e = DEFAULT_LIMB_BOX_ENLARGEMENT_M
    try:
        d = float(settings["closest_point"]["max_distance_m"])
    except (KeyError, TypeError, ValueError):
        d = DEFAULT_MAX_DISTANCE_M
    return e, d


def surface_fit_log(
    poses_path: str | os.PathLike[str],
    log_path: str | os.PathLike[str],
    *,
    limb_box_enlargement_m: float | None = None,
    max_distance_m: float | None = None,
) -> list[FrameSurfaceFit]:
    """Surface fit of every pose frame of `poses_path` against the depth points of the log it was
    tracked from (read with `voodoo_cli.ingest` in the poses' frame, matched by stamp within half the
    median frame period). The gates default to the tracker settings in the poses header.
    `InputError` when no pose frame has a log frame."""
    poses = read_pose_sequence(poses_path)
    if not poses.frames:
        raise InputError("has no frames", path=poses_path)
    e, d = _gates(poses.header)
    e = e if limb_box_enlargement_m is None else limb_box_enlargement_m
    d = d if max_distance_m is None else max_distance_m
    pose_t = poses.times_ns()
    period = float(np.median(np.diff(pose_t))) if pose_t.size > 1 else 0.0
    tolerance = max(int(period // 2), 1_000_000)
    out: dict[int, FrameSurfaceFit] = {}
    for frame in _log_frames(Path(log_path), poses.frame_id):
        hit = int(match_by_time(np.array([frame.stamp_ns]), pose_t, tolerance)[0])
        if hit < 0 or hit in out:
            continue
        out[hit] = surface_fit(
            frame.depth.points_fixed_xyz, poses.frames[hit], limb_box_enlargement_m=e, max_distance_m=d,
            depth=frame.depth,
        )  # fmt: skip
    if not out:
        raise InputError(f"no depth frame of the log has the stamp of a pose frame of {poses_path}", path=log_path)
    return [out[i] for i in sorted(out)]


def _log_frames(log_path: Path, fixed_frame: str) -> Iterator:
    from voodoo_cli.ingest import open_log

    with open_log(log_path, fixed_frame=fixed_frame) as log:
        yield from log.frames()
