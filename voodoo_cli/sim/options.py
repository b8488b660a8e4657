"""What `voodoo simulate` is asked to render, and what it reports back.

`SimOptions` carries every choice of the simulator (the command line only maps its options onto
it); `SimSummary` is what `simulate_log` returns. Events (`leave`, `jump`) script the situations a
tracker must recover from: the person leaving the field of view and coming back, or jumping
sideways between two frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from voodoo_cli.errors import ConfigError

__all__ = [
    "BUILTIN_MOTIONS",
    "SimEvent",
    "SimOptions",
    "SimSummary",
    "parse_event",
    "parse_resolution",
]

BUILTIN_MOTIONS = ("bow", "wave", "walk")
ENCODINGS = ("ros2", "foxglove")
DEPTH_FORMATS = ("image", "cloud")
COLOR_FORMATS = ("jpeg", "png", "raw")
COMPRESSIONS = ("zstd", "lz4")
TOF_RESOLUTIONS = ((176, 144), (160, 124))


@dataclass(frozen=True)
class SimEvent:
    """A scripted disturbance of the motion.

    kind `leave`: between `start_s` and `end_s` the person steps sideways out of both cameras'
    fields of view (about 0.5 s out, out of view, about 0.5 s back). kind `jump`: at `start_s` the
    person is displaced instantly by `offset_xy_m` (base_link x, y) and stays there.
    """

    kind: str
    start_s: float
    end_s: float | None = None
    offset_xy_m: tuple[float, float] = (0.0, 0.0)

    def describe(self) -> str:
        if self.kind == "leave":
            return f"leave:{self.start_s:g}-{self.end_s:g}"
        return f"jump:{self.start_s:g}:{self.offset_xy_m[0]:g},{self.offset_xy_m[1]:g}"


def parse_event(text: str) -> SimEvent:
    """Parse `leave:T0-T1`, `jump:T:DY` (sideways, metres) or `jump:T:DX,DY` (base_link metres)."""
    kind, _, rest = text.strip().partition(":")
    try:
        if kind == "leave":
            t0, t1 = (float(v) for v in rest.split("-", 1))
            if not 0.0 <= t0 < t1:
                raise ValueError
            return SimEvent("leave", t0, t1)
        if kind == "jump":
            t_text, offset_text = rest.split(":", 1)
            values = [float(v) for v in offset_text.split(",")]
            if len(values) == 1:
                offset = (0.0, values[0])
            elif len(values) == 2:
                offset = (values[0], values[1])
            else:
                raise ValueError
            t = float(t_text)
            if t < 0.0:
                raise ValueError
            return SimEvent("jump", t, None, offset)
    except ValueError:
        pass
    raise ConfigError(
        f"--event {text!r}: expected leave:T0-T1 (0 <= T0 < T1, seconds), jump:T:DY or jump:T:DX,DY (metres)"
    )


def parse_resolution(text: str) -> tuple[int, int]:
    """`176x144` -> (176, 144); only the two ToF resolutions the simulator models are accepted."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        width, height = -1, -1
    if (width, height) not in TOF_RESOLUTIONS:
        known = ", ".join(f"{w}x{h}" for w, h in TOF_RESOLUTIONS)
        raise ConfigError(f"--tof-resolution {text!r}: expected one of {known}")
    return width, height


@dataclass(frozen=True)
class SimOptions:
    """Everything the simulator renders. Lengths in metres, angles in degrees, rates in Hz.

    `motion` is one of `bow`, `wave`, `walk`, or ignored when `bvh_path` is set. `duration_s` None
    means 10 s for the built-in motions and the whole file for a BVH. `height_m` None means 1.75 m
    for the built-ins and the BVH subject's own size. `yaw_deg` is the person's heading relative to
    facing the robot (None: 0, or 90 for `walk`, which walks across the robot's view).
    `bvh_scale` None: guessed from the skeleton's size (m, cm, mm, inch, CMU units); `bvh_fps`
    None: from the file's Frame Time. `in_place` (BVH only): take the subject's travel away, a
    treadmill walk that stays at `distance_m`.
    """

    motion: str = "wave"
    bvh_path: Path | None = None
    bvh_scale: float | None = None
    bvh_fps: float | None = None
    in_place: bool = False
    duration_s: float | None = None
    encoding: str = "ros2"
    depth_format: str = "image"
    tof_resolution: tuple[int, int] = (176, 144)
    tof_rate_hz: float = 15.0
    camera_rate_hz: float = 15.0
    laser_rate_hz: float = 25.0
    color_format: str = "jpeg"
    jpeg_quality: int = 80
    height_m: float | None = None
    girth_scale: float = 1.0
    distance_m: float = 2.8
    yaw_deg: float | None = None
    seed: int = 0
    noise_scale: float = 1.0
    events: tuple[SimEvent, ...] = field(default_factory=tuple)
    compression: str = "zstd"
    start_time_ns: int = 1_718_000_000_000_000_000

    def check(self) -> None:
        """Raise ConfigError naming the option when a value is outside what the simulator models."""
        res = "x".join(str(v) for v in self.tof_resolution)
        checks = [  # (ok, option and value, what is expected)
            (self.bvh_path is not None or self.motion in BUILTIN_MOTIONS, f"--motion {self.motion!r}",
             f"one of {', '.join(BUILTIN_MOTIONS)}"),
            (self.encoding in ENCODINGS, f"--encoding {self.encoding!r}", "ros2 or foxglove"),
            (self.depth_format in DEPTH_FORMATS, f"--depth-format {self.depth_format!r}", "image or cloud"),
            (self.color_format in COLOR_FORMATS, f"--color-format {self.color_format!r}", "jpeg, png or raw"),
            (self.compression in COMPRESSIONS, f"--compression {self.compression!r}", "zstd or lz4"),
            (tuple(self.tof_resolution) in TOF_RESOLUTIONS, f"--tof-resolution {res}", "176x144 or 160x124"),
            (self.duration_s is None or 0.0 < self.duration_s <= 3600.0, f"--duration {self.duration_s}",
             "0 < S <= 3600 s"),
            (1.0 <= self.tof_rate_hz <= 60.0, f"--tof-rate {self.tof_rate_hz}", "1..60 Hz"),
            (1.0 <= self.camera_rate_hz <= 60.0, f"--camera-rate {self.camera_rate_hz}", "1..60 Hz"),
            (1.0 <= self.laser_rate_hz <= 100.0, f"--laser-rate {self.laser_rate_hz}", "1..100 Hz"),
            (1 <= self.jpeg_quality <= 100, f"--jpeg-quality {self.jpeg_quality}", "1..100"),
            (self.height_m is None or 1.0 <= self.height_m <= 2.3, f"--height {self.height_m}", "1.0..2.3 m"),
            (0.5 <= self.girth_scale <= 2.0, f"--girth {self.girth_scale}", "0.5..2.0"),
            (1.0 <= self.distance_m <= 6.0, f"--distance {self.distance_m}", "1.0..6.0 m (the room and the ToF range)"),
            (0.0 <= self.noise_scale <= 10.0, f"--noise {self.noise_scale}", "0..10"),
            (self.bvh_scale is None or self.bvh_scale > 0.0, f"--bvh-scale {self.bvh_scale}", "> 0"),
            (self.bvh_fps is None or self.bvh_fps > 0.0, f"--bvh-fps {self.bvh_fps}", "> 0"),
            (not self.in_place or self.bvh_path is not None, "--in-place", "--bvh (the built-in motions "
             "already stay in view)"),
        ]
        for ok, given, expected in checks:
            if not ok:
                raise ConfigError(f"{given}: expected {expected}")

    @property
    def motion_name(self) -> str:
        return f"bvh:{self.bvh_path.name}" if self.bvh_path is not None else self.motion


@dataclass(frozen=True)
class SimSummary:
    """What `simulate_log` wrote: the file, its length, message counts per topic, the subject."""

    out_path: Path
    duration_s: float
    size_bytes: int
    message_counts: dict[str, int]
    motion: str
    height_m: float
    girth_scale: float
    encoding: str
    seed: int
    start_ns: int
    end_ns: int

    def lines(self) -> list[str]:
        """A short human-readable report, one fact per line."""
        out = [
            f"wrote {self.out_path} ({self.size_bytes / 1e6:.2f} MB, {self.duration_s:.2f} s, {self.encoding})",
            f"subject: motion {self.motion}, height {self.height_m:.2f} m, girth x{self.girth_scale:g}, "
            f"seed {self.seed}",
        ]
        out += [f"  {topic}: {count} messages" for topic, count in sorted(self.message_counts.items())]
        return out
