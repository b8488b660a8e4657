"""`simulate_log`: render a moving person into an MCAP log with ground truth.

The log holds what a robot's recorder would: a ToF camera (16UC1 depth image + CameraInfo, or a
point cloud), a colour camera (JPEG/PNG CompressedImage or rgb8 Image + CameraInfo), a laser scan,
the static transforms, and the ground truth channel `/voodoo/ground_truth` (docs/contracts.md).
Each sensor runs at its own rate and phase; header stamps are the simulated capture times (with a
little jitter), log times the stamps plus a transport latency, as a recorder on the robot sees them.
Messages are written in log-time order and rendered one at a time: memory hardly grows with the
log's length (the schedule and the joint positions, 200 bytes per message).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from voodoo_cli.errors import ConfigError
from voodoo_cli.outputs.atomic import atomic_output
from voodoo_cli.sim.body import body_primitives
from voodoo_cli.sim.logsink import TOPICS, LogSink, open_sink
from voodoo_cli.sim.motions import LEAVE_RAMP_S, Motion, PlacedMotion, builtin_motion, place_motion
from voodoo_cli.sim.options import SimOptions, SimSummary
from voodoo_cli.sim.render import (
    StaticView,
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

        motion: Motion = bvh_motion(options.bvh_path, options.height_m, options.bvh_scale, options.bvh_fps,
                                    in_place=options.in_place)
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


@dataclass
class _Renderer:
    """Everything that stays fixed while a log is rendered, and one method per sensor message."""

    options: SimOptions
    rig: Rig
    sink: LogSink
    height_m: float
    room_count: int
    tof_view: StaticView
    cam_view: StaticView
    laser_view: StaticView
    albedo: np.ndarray
    nir: np.ndarray
    background_rgb: np.ndarray
    rngs: dict[str, np.random.Generator]

    @classmethod
    def build(cls, options: SimOptions, rig: Rig, sink: LogSink, placed: PlacedMotion, height_m: float) -> _Renderer:
        room = room_primitives()
        # The room is static and the robot stands still: each sensor's view of the room is cast once.
        tof_view = static_view(room, rig.tof.origin_base, rig.tof.rays_base(), rig.tof)
        cam_view = static_view(room, rig.camera.origin_base, rig.camera.rays_base(), rig.camera)
        laser_view = static_view(room, rig.laser.origin_base, rig.laser.rays_base(), None)
        # The person's parts come in a fixed order (BODY_PART_NAMES): one material table serves all frames.
        probe = body_primitives(placed.joints_base(np.zeros(1))[0], height_m, options.girth_scale)
        albedo, nir = material_table([p.material for p in room] + [p.material for p in probe])
        rngs = {kind: np.random.default_rng([options.seed, k + 1]) for k, kind in enumerate(("tof", "camera", "laser"))}
        return cls(options, rig, sink, height_m, len(room), tof_view, cam_view, laser_view, albedo, nir,
                   shade_rgb(cam_view, albedo), rngs)

    def tof(self, joints_xyz: np.ndarray, stamp_ns: int, log_ns: int) -> None:
        body = body_primitives(joints_xyz, self.height_m, self.options.girth_scale)
        frame = tof_measure(self.tof_view, cast_view(self.tof_view, body, self.room_count), self.nir,
                            self.rngs["tof"], self.options.noise_scale)
        tof = self.rig.tof
        if self.options.depth_format == "image":
            self.sink.write_image(TOPICS["depth_image"], tof.frame_id, frame.depth_mm_u16, "16UC1", stamp_ns, log_ns)
            self.sink.write_camera_info(TOPICS["depth_info"], tof, stamp_ns, log_ns)
            return
        xyz = frame.range_m[..., None] * tof.rays_optical()
        xyz[frame.range_m <= 0.0] = np.nan
        intensity = np.minimum(frame.amplitude * 4000.0, 65535.0)  # in the range of SwissRanger amplitudes
        xyzi = np.concatenate([xyz, intensity[..., None]], axis=-1).astype(np.float32)
        self.sink.write_points(TOPICS["points"], tof.frame_id, xyzi, stamp_ns, log_ns)

    def camera(self, joints_xyz: np.ndarray, stamp_ns: int, log_ns: int) -> None:
        body = body_primitives(joints_xyz, self.height_m, self.options.girth_scale)
        rgb = color_measure(cast_view(self.cam_view, body, self.room_count), self.albedo, self.background_rgb,
                            self.room_count, self.rngs["camera"], self.options.noise_scale)
        camera, fmt = self.rig.camera, self.options.color_format
        if fmt == "raw":
            self.sink.write_image(TOPICS["color_raw"], camera.frame_id, rgb, "rgb8", stamp_ns, log_ns)
        else:
            data = _encode_color(rgb, fmt, self.options.jpeg_quality)
            self.sink.write_compressed(TOPICS["color_compressed"], camera.frame_id, fmt, data, stamp_ns, log_ns)
        self.sink.write_camera_info(TOPICS["color_info"], camera, stamp_ns, log_ns)

    def laser(self, joints_xyz: np.ndarray, stamp_ns: int, log_ns: int) -> None:
        body = body_primitives(joints_xyz, self.height_m, self.options.girth_scale)
        ranges, intensities = laser_measure(self.rig.laser, cast_view(self.laser_view, body, self.room_count),
                                            self.nir, self.rngs["laser"], self.options.noise_scale)
        self.sink.write_scan(self.rig.laser, ranges, intensities, 1.0 / self.options.laser_rate_hz, stamp_ns, log_ns)


def simulate_log(out_path: str | Path, options: SimOptions) -> SimSummary:
    """Render the motion of `options` into the MCAP log `out_path` (written atomically); see the module doc."""
    options.check()
    out_path = Path(out_path)
    motion, duration_s = build_motion(options)
    if duration_s <= 1.0 / options.tof_rate_hz:
        raise ConfigError(f"--duration {duration_s:g} s is shorter than one ToF frame at {options.tof_rate_hz:g} Hz")
    placed = place_motion(motion, options.yaw_deg, options.distance_m, options.events, CAMERA_HFOV_DEG)
    rig = make_rig(tuple(options.tof_resolution))
    height_m = float(motion.height_m)

    start_ns = int(options.start_time_ns)
    timing_rng = np.random.default_rng([options.seed, 0])
    schedules = {
        "tof": sensor_schedule("tof", options.tof_rate_hz, duration_s, start_ns, timing_rng),
        "camera": sensor_schedule("camera", options.camera_rate_hz, duration_s, start_ns, timing_rng),
        "laser": sensor_schedule("laser", options.laser_rate_hz, duration_s, start_ns, timing_rng),
    }
    # Joint positions at every capture time (16 x 3 floats per message: small even for long logs).
    joints = {kind: placed.joints_base(s.t_s) for kind, s in schedules.items()}
    # Every message in log-time order: the truth at the depth stamp, each sensor at stamp + latency.
    queue = [(int(s.log_ns[i]), _KIND_ORDER[kind], i, kind) for kind, s in schedules.items() for i in range(len(s.t_s))]
    queue += [(int(s), _KIND_ORDER["truth"], i, "truth") for i, s in enumerate(schedules["tof"].stamp_ns)]
    heapq.heapify(queue)

    subject = {"height_m": round(height_m, 4), "girth_scale": options.girth_scale, "motion": options.motion_name,
               "yaw_deg": placed.yaw_deg, "distance_m": placed.distance_m}
    tof = schedules["tof"]
    with atomic_output(out_path, "wb") as stream:
        sink = open_sink(options.encoding, stream, options.compression)
        renderer = _Renderer.build(options, rig, sink, placed, height_m)
        sink.write_tf_static(start_ns, start_ns, rig.transforms)
        while queue:
            log_ns, _, i, kind = heapq.heappop(queue)
            if kind == "truth":
                P = joints["tof"][i]
                sink.write_truth(log_ns, {
                    "timestamp_ns": int(tof.stamp_ns[i]), "frame_id": FIXED_FRAME, "frame": i,
                    "joints": {name: [round(float(v), 5) for v in P[k]] for k, name in enumerate(HANIM_JOINTS)},
                    "subject": subject,
                    "tof_visible_fraction": round(_visible_fraction(rig, P), 4),
                    "events": _active_events(placed, float(tof.t_s[i]), float(tof.t_s[i - 1]) if i else -1.0),
                    "seed": options.seed,
                })
            else:
                getattr(renderer, kind)(joints[kind][i], int(schedules[kind].stamp_ns[i]), log_ns)
        sink.finish()
        counts = dict(sink.counts)
    end_ns = max((int(s.log_ns[-1]) for s in schedules.values() if len(s.log_ns)), default=start_ns)
    return SimSummary(
        out_path=out_path, duration_s=float(duration_s), size_bytes=out_path.stat().st_size, message_counts=counts,
        motion=options.motion_name, height_m=height_m, girth_scale=options.girth_scale, encoding=options.encoding,
        seed=options.seed, start_ns=start_ns, end_ns=end_ns,
    )
