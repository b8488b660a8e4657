"""`simulate_log`: render a moving person into an MCAP log with ground truth.

The log holds what a robot's recorder would: a ToF camera (16UC1 depth image + CameraInfo, or a
point cloud), a colour camera (JPEG/PNG CompressedImage or rgb8 Image + CameraInfo), a laser scan,
the static transforms, and the ground truth channel `/voodoo/ground_truth` (docs/contracts.md).
Each sensor runs at its own rate and phase; header stamps are the simulated capture times (with a
little jitter), log times the stamps plus a transport latency, as a recorder on the robot sees them.
Messages are written in log-time order, rendered one at a time, so memory does not grow with the
log's length.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from voodoo_cli.errors import ConfigError
from voodoo_cli.outputs.atomic import atomic_output
from voodoo_cli.sim.body import BODY_PART_NAMES, body_primitives
from voodoo_cli.sim.logsink import TOPICS, open_sink
from voodoo_cli.sim.motions import Motion, PlacedMotion, builtin_motion, place_motion
from voodoo_cli.sim.options import SimOptions, SimSummary
from voodoo_cli.sim.render import (
    cast_view,
    color_measure,
    laser_measure,
    material_table,
    shade_rgb,
    static_view,
    tof_measure,
)
from voodoo_cli.sim.rig import CAMERA_HFOV_DEG, Rig, make_rig
from voodoo_cli.sim.scene import room_primitives
from voodoo_cli.sim.skeleton import HANIM_JOINTS

__all__ = ["SensorSchedule", "build_motion", "sensor_schedule", "simulate_log"]

DEFAULT_DURATION_S = 10.0
DEFAULT_HEIGHT_M = 1.75
FIXED_FRAME = "base_link"
LEAVE_RAMP_S = 0.6

# Per sensor: (phase of the first capture s, stamp jitter sd s, mean latency s, latency sd s)
_TIMING = {
    "tof": (0.013, 0.0004, 0.006, 0.001),
    "camera": (0.021, 0.0010, 0.028, 0.004),
    "laser": (0.004, 0.0001, 0.0025, 0.0005),
}
# Order of kinds when two messages share a log time: truth first, then the sensors.
_KIND_ORDER = {"truth": 0, "tof": 1, "camera": 2, "laser": 3}


@dataclass(frozen=True)
class SensorSchedule:
    """Capture times of one sensor: `t_s` (N,) seconds from the log start, `stamp_ns` and `log_ns` (N,) int."""

    t_s: np.ndarray
    stamp_ns: np.ndarray
    log_ns: np.ndarray


def sensor_schedule(sensor: str, rate_hz: float, duration_s: float, start_ns: int,
                    rng: np.random.Generator) -> SensorSchedule:
    """Stamps every 1/rate from the sensor's phase with jitter; log time = stamp + latency (> 0)."""
    phase, jitter_sd, latency, latency_sd = _TIMING[sensor]
    nominal = phase + np.arange(int(np.floor((duration_s - phase) * rate_hz)) + 1) / rate_hz
    nominal = nominal[nominal < duration_s]
    t_s = np.maximum(nominal + rng.normal(0.0, jitter_sd, nominal.shape), 0.0)
    t_s = np.maximum.accumulate(t_s)  # a driver never stamps backwards
    stamp_ns = start_ns + np.round(t_s * 1e9).astype(np.int64)
    delay = np.maximum(rng.normal(latency, latency_sd, nominal.shape), 0.0005)
    log_ns = stamp_ns + np.round(delay * 1e9).astype(np.int64)
    return SensorSchedule(t_s, stamp_ns, log_ns)


def build_motion(options: SimOptions) -> tuple[Motion, float]:
    """The motion the options ask for, and the log duration in seconds."""
    if options.bvh_path is not None:
        from voodoo_cli.sim.bvh import bvh_motion

        motion: Motion = bvh_motion(options.bvh_path, options.height_m, options.bvh_scale, options.bvh_fps)
        natural = motion.natural_duration_s or DEFAULT_DURATION_S
        duration = natural if options.duration_s is None else min(options.duration_s, natural)
        return motion, duration
    duration = DEFAULT_DURATION_S if options.duration_s is None else options.duration_s
    height = DEFAULT_HEIGHT_M if options.height_m is None else options.height_m
    return builtin_motion(options.motion, height, duration, options.distance_m), duration


def _active_events(placed: PlacedMotion, t_s: float, previous_t_s: float) -> list[str]:
    active = []
    for event in placed.events:
        if event.kind == "leave" and event.start_s - LEAVE_RAMP_S <= t_s <= event.end_s + LEAVE_RAMP_S:
            active.append("leave")
        if event.kind == "jump" and previous_t_s < event.start_s <= t_s:
            active.append("jump")
    return active


def _visible_fraction(rig: Rig, joints_xyz: np.ndarray) -> float:
    uv, z = rig.tof.project(joints_xyz)
    inside = (z > 0.5) & (uv[:, 0] >= 0) & (uv[:, 0] < rig.tof.width) & (uv[:, 1] >= 0) & (uv[:, 1] < rig.tof.height)
    return float(inside.mean())


def _encode_color(rgb: np.ndarray, fmt: str, jpeg_quality: int) -> bytes:
    import cv2

    bgr = np.ascontiguousarray(rgb[..., ::-1])
    if fmt == "jpeg":
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    else:
        ok, buf = cv2.imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise RuntimeError(f"OpenCV could not encode a {fmt} image")
    return buf.tobytes()


def simulate_log(out_path: str | Path, options: SimOptions) -> SimSummary:
    """Render the motion of `options` into the MCAP log `out_path` (written atomically); see the module doc."""
    options.check()
    out_path = Path(out_path)
    motion, duration_s = build_motion(options)
    placed = place_motion(motion, options.yaw_deg, options.distance_m, options.events, CAMERA_HFOV_DEG)
    rig = make_rig(tuple(options.tof_resolution))
    room = room_primitives()
    height_m = float(motion.height_m)
    if duration_s <= 1.0 / options.tof_rate_hz:
        raise ConfigError(f"--duration {duration_s:g} s is shorter than one ToF frame at {options.tof_rate_hz:g} Hz")

    # Static views of the room, cast once per sensor.
    tof_view = static_view(room, rig.tof.origin_base, rig.tof.rays_base(), rig.tof)
    cam_view = static_view(room, rig.camera.origin_base, rig.camera.rays_base(), rig.camera)
    laser_view = static_view(room, rig.laser.origin_base, rig.laser.rays_base(), None)
    tof_rays_optical = rig.tof.rays_optical()
    probe = body_primitives(placed.joints_base(np.zeros(1))[0], height_m, options.girth_scale)
    assert [p.name for p in probe] == list(BODY_PART_NAMES)
    albedo, nir = material_table([p.material for p in room] + [p.material for p in probe])
    first_body_id = len(room)
    background_rgb = shade_rgb(cam_view, albedo)

    start_ns = int(options.start_time_ns)
    timing_rng = np.random.default_rng([options.seed, 0])
    schedules = {
        "tof": sensor_schedule("tof", options.tof_rate_hz, duration_s, start_ns, timing_rng),
        "camera": sensor_schedule("camera", options.camera_rate_hz, duration_s, start_ns, timing_rng),
        "laser": sensor_schedule("laser", options.laser_rate_hz, duration_s, start_ns, timing_rng),
    }
    joints = {kind: placed.joints_base(s.t_s) for kind, s in schedules.items()}
    rngs = {kind: np.random.default_rng([options.seed, k + 1]) for k, kind in enumerate(("tof", "camera", "laser"))}
    queue = [(int(s.log_ns[i]), _KIND_ORDER[kind], i, kind) for kind, s in schedules.items() for i in range(len(s.t_s))]
    queue += [(int(s), _KIND_ORDER["truth"], i, "truth") for i, s in enumerate(schedules["tof"].stamp_ns)]
    heapq.heapify(queue)

    subject = {"height_m": round(height_m, 4), "girth_scale": options.girth_scale, "motion": options.motion_name,
               "yaw_deg": placed.yaw_deg, "distance_m": placed.distance_m}
    with atomic_output(out_path, "wb") as stream:
        sink = open_sink(options.encoding, stream, options.compression)
        sink.write_tf_static(start_ns, start_ns, rig.transforms)
        while queue:
            log_ns, _, i, kind = heapq.heappop(queue)
            if kind == "truth":
                tof = schedules["tof"]
                P = joints["tof"][i]
                truth = {
                    "timestamp_ns": int(tof.stamp_ns[i]), "frame_id": FIXED_FRAME, "frame": i,
                    "joints": {name: [round(float(v), 5) for v in P[k]] for k, name in enumerate(HANIM_JOINTS)},
                    "subject": subject,
                    "tof_visible_fraction": round(_visible_fraction(rig, P), 4),
                    "events": _active_events(placed, float(tof.t_s[i]), float(tof.t_s[i - 1]) if i else -1.0),
                    "seed": options.seed,
                }
                sink.write_truth(log_ns, truth)
                continue
            schedule = schedules[kind]
            stamp_ns = int(schedule.stamp_ns[i])
            body = body_primitives(joints[kind][i], height_m, options.girth_scale)
            if kind == "tof":
                frame = tof_measure(tof_view, cast_view(tof_view, body, first_body_id), nir, rngs["tof"],
                                    options.noise_scale)
                if options.depth_format == "image":
                    sink.write_image(TOPICS["depth_image"], rig.tof.frame_id, frame.depth_mm_u16, "16UC1",
                                     stamp_ns, log_ns)
                    sink.write_camera_info(TOPICS["depth_info"], rig.tof, stamp_ns, log_ns)
                else:
                    xyz = frame.range_m[..., None] * tof_rays_optical
                    valid = frame.range_m > 0.0
                    xyz[~valid] = np.nan
                    intensity = np.minimum(frame.amplitude * 4000.0, 65535.0)
                    xyzi = np.concatenate([xyz, intensity[..., None]], axis=-1).astype(np.float32)
                    sink.write_points(TOPICS["points"], rig.tof.frame_id, xyzi, stamp_ns, log_ns)
            elif kind == "camera":
                rgb = color_measure(cast_view(cam_view, body, first_body_id), albedo, background_rgb, first_body_id,
                                    rngs["camera"], options.noise_scale)
                if options.color_format == "raw":
                    sink.write_image(TOPICS["color_raw"], rig.camera.frame_id, rgb, "rgb8", stamp_ns, log_ns)
                else:
                    data = _encode_color(rgb, options.color_format, options.jpeg_quality)
                    sink.write_compressed(TOPICS["color_compressed"], rig.camera.frame_id, options.color_format,
                                          data, stamp_ns, log_ns)
                sink.write_camera_info(TOPICS["color_info"], rig.camera, stamp_ns, log_ns)
            else:
                ranges, intensities = laser_measure(rig.laser, cast_view(laser_view, body, first_body_id), nir,
                                                    rngs["laser"], options.noise_scale)
                sink.write_scan(rig.laser, ranges, intensities, 1.0 / options.laser_rate_hz, stamp_ns, log_ns)
        sink.finish()
        counts = dict(sink.counts)
    tof = schedules["tof"]
    return SimSummary(
        out_path=out_path, duration_s=float(duration_s), size_bytes=out_path.stat().st_size, message_counts=counts,
        motion=options.motion_name, height_m=height_m, girth_scale=options.girth_scale, encoding=options.encoding,
        seed=options.seed, start_ns=start_ns, end_ns=int(max(s.log_ns[-1] for s in schedules.values()) if len(tof.t_s)
                                                          else start_ns),
    )
