"""Small stand-ins for ingest, sensors, model and tracker, so the pipeline is tested on its own.

They follow the real interfaces (voodoo_cli/ingest/types.py, sensors/types.py, tracking/types.py)
and are installed with `install(monkeypatch)`. They live at module level so that a forked pool
worker sees them too.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from voodoo_cli.errors import LogFormatError, NoSensorDataError
from voodoo_cli.ingest.types import DepthObservation, Frame, LogInventory, Problem, SensorSource
from voodoo_cli.sensors.types import Measurements
from voodoo_cli.tracking.settings import Ensemble, Refine, Smoothing
from voodoo_cli.tracking.types import STAGES, STEP_STAGES, FrameResult, FrameTiming, StepTiming

LIMBS = ("torso", "head")
JOINTS = ("humanoid_root", "skullbase")
FAKE_MAGIC = b"FAKELOG"  # a fake log file: this magic, then the number of frames, e.g. b"FAKELOG 5"


def write_fake_log(
    path: Path, frames: int = 5, *, crash_at: int | None = None, truncate_at: int | None = None, slow_s: float = 0.0
) -> Path:
    """A file the fake reader accepts: FAKELOG <frames> [crash=<i>] [truncate=<i>] [slow=<s per frame>]."""
    text = f"FAKELOG {frames}"
    if slow_s:
        text += f" slow={slow_s}"
    if crash_at is not None:
        text += f" crash={crash_at}"
    if truncate_at is not None:
        text += f" truncate={truncate_at}"
    path.write_bytes(text.encode())
    return path


class FakeBody:
    joint_names = JOINTS
    limb_names = LIMBS

    def to_json(self):
        return {
            "format": "voodoo-body-model", "version": 1, "name": "fake",
            "limbs": [{"name": n} for n in LIMBS], "joints": [{"name": "neck"}],
        }


@dataclass(frozen=True)
class FakeTrackerSettings:
    max_icp_steps: int = 3
    extra: dict = field(default_factory=dict)
    smoothing: Smoothing = field(default_factory=Smoothing)  # off: the fake frames are written as tracked
    refine: Refine = field(default_factory=Refine)  # off: the fake frames are written as they come
    ensemble: Ensemble = field(default_factory=Ensemble)  # off: one tracker

    def to_json(self):
        return {"max_icp_steps": self.max_icp_steps, **self.extra}

    def replace(self, overrides):
        """As `TrackerSettings.replace`, for the keys the fakes know: "ensemble.enabled", else `extra`."""
        extra, ensemble = dict(self.extra), self.ensemble
        for key, value in overrides.items():
            if key == "ensemble.enabled":
                ensemble = Ensemble(bool(value), ensemble.members)
            else:
                extra[key] = value
        return dataclasses.replace(self, extra=extra, ensemble=ensemble)


def fake_load_body_model(path=None):
    return FakeBody()


def fake_load_settings(path=None, overrides=None):
    overrides = dict(overrides or {})
    ensemble = Ensemble(**overrides.pop("ensemble", {}))
    steps = int(overrides.pop("max_icp_steps", 3))
    if steps < 1:
        from voodoo_cli.errors import ConfigError

        raise ConfigError(f"at /max_icp_steps: {steps} is less than the minimum of 1")
    return FakeTrackerSettings(max_icp_steps=steps, extra=overrides, ensemble=ensemble)


class CrashInTheMiddle(RuntimeError):
    pass


class FakeReader:
    def __init__(self, path: Path, n: int, crash_at: int | None, truncate_at: int | None, fixed_frame: str | None,
                 slow_s: float = 0.0):
        self.path = path
        self.slow_s = slow_s
        self.n = n
        self.crash_at = crash_at
        self.truncate_at = truncate_at
        self.problems: list[Problem] = []
        self.fixed = fixed_frame or "base_link"
        self.inventory = LogInventory(
            path=str(path), start_ns=0, end_ns=n * 10**8, channels=(),
            sensors=(SensorSource("tof", "/tof/points", "sensor_msgs/msg/PointCloud2", "tof"),
                     SensorSource("laser", "/scan", "sensor_msgs/msg/LaserScan", "laser")),
            tf_frames=("base_link",), fixed_frame=self.fixed,
        )

    def expected_frames(self) -> int:
        return self.n

    def frames(self):
        rng = np.random.default_rng(0)
        for i in range(self.n):
            if self.crash_at is not None and i == self.crash_at:
                raise CrashInTheMiddle(f"fake crash at frame {i}")
            if self.truncate_at is not None and i == self.truncate_at:
                self.problems.append(Problem(str(self.path), f"truncated after frame {i - 1}", "error"))
                return
            if self.slow_s:
                time.sleep(self.slow_s)
            points = rng.normal(size=(50 + i, 3))
            depth = DepthObservation("tof", "tof", 10**8 * i, points, np.eye(4))
            yield Frame(index=i, stamp_ns=10**8 * i + 1_000, fixed_frame=self.fixed, depth=depth)


def fake_open_log(path, *, tof_topic=None, camera_topic=None, laser_topic=None, fixed_frame=None, up=None,
                  start_ns=None, end_ns=None):
    path = Path(path)
    data = path.read_bytes()
    if not data.startswith(FAKE_MAGIC):
        raise LogFormatError("not an MCAP file (bad magic)", path=path)
    words = data.decode().split()
    n = int(words[1])
    if n == 0:
        raise NoSensorDataError("no depth channel", path=path)
    opts = dict(w.split("=") for w in words[2:])
    crash = int(opts["crash"]) if "crash" in opts else None
    trunc = int(opts["truncate"]) if "truncate" in opts else None
    return FakeReader(path, n, crash, trunc, fixed_frame, float(opts.get("slow", 0.0)))


def fake_build_measurements(frame, settings, sensors):
    pts = frame.depth.points_fixed_xyz if "tof" in sensors else np.zeros((0, 3))
    n = len(pts)
    counts = {"tof": n} if "tof" in sensors else {}
    if "laser" in sensors:
        counts["laser"] = 7
    return Measurements(points_xyz=pts, point_weights=np.ones(n), point_sensor=np.zeros(n, np.int16),
                        sensor_names=("tof",), counts=counts)


class FakeTracker:
    def __init__(self, body, settings, up_fixed=(0.0, 0.0, 1.0), clock=None):
        self.settings = settings
        self.frames = 0
        self.init_seen = []
        self.starts_out_of_view = 0  # `Tracker`'s count of frames lost for a start mostly outside the view

    def track(self, stamp_ns, measurements, init=None):
        self.init_seen.append(init is not None)
        steps = self.settings.max_icp_steps
        T = np.eye(4)
        # (an ensemble's member says in its settings where it puts the model and how well each frame fits)
        T[:3, 3] = [0.1 * self.frames, float(self.settings.extra.get("y_m", 0.0)), 1.0]
        residuals = self.settings.extra.get("residuals_m")
        residual = 0.01 if residuals is None else residuals[self.frames]
        self.frames += 1
        step_rows = tuple(
            StepTiming(step=s, n_measurements=measurements.n_points, n_measured_correspondences=measurements.n_points,
                       n_artificial_correspondences=4, error_m=0.01 / (s + 1),
                       seconds={k: 1e-4 for k in STEP_STAGES})
            for s in range(steps)
        )
        seconds = {k: 1e-4 for k in STAGES}
        seconds["total"] = 2e-3
        return FrameResult(
            stamp_ns=stamp_ns, status="lost" if self.frames == 2 else "tracking", icp_steps=steps,
            residual_m=residual, inlier_ratio=0.9,
            limb2fixed={n: T for n in LIMBS},
            shapes={n: (np.array([0.1, 0.1]), np.array([0.1, 0.1]), 0.5) for n in LIMBS},
            joints_xyz={j: T[:3, 3] for j in JOINTS},
            timing=FrameTiming(measurements.n_points, measurements.n_points, measurements.n_points,
                               measurements.n_points, seconds),
            steps=step_rows,
        )


def install(monkeypatch, *, fake_ingest: bool = True) -> None:
    """Put the fakes where the pipeline looks for the real pieces (keep the real ingest and sensors
    with `fake_ingest=False`)."""
    import voodoo_cli.model
    import voodoo_cli.pipeline as pipeline
    import voodoo_cli.tracking

    monkeypatch.setattr(voodoo_cli.model, "load_body_model", fake_load_body_model, raising=False)
    monkeypatch.setattr(voodoo_cli.tracking, "load_settings", fake_load_settings, raising=False)
    monkeypatch.setattr(pipeline, "_make_tracker", lambda body, settings, up, clock: FakeTracker(body, settings))
    if fake_ingest:
        monkeypatch.setattr(
            pipeline, "_open_log",
            lambda path, options, start_ns, end_ns: fake_open_log(
                path, fixed_frame=options.fixed_frame, start_ns=start_ns, end_ns=end_ns),
        )
        monkeypatch.setattr(pipeline, "_build_measurements", fake_build_measurements)
