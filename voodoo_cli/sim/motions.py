"""Motions: H-Anim LOA 1 joint positions of the subject as a function of time.

A `Motion` gives joint positions `(T, 16, 3)` (order `HANIM_JOINTS`) in its **motion frame**:
REP-103 like the body frame (+x the way the person faces at t = 0, +z up, floor at z = 0), origin
at the centre of the person's path. `place_motion` puts it in front of the robot: rotated so that the
person faces the robot (-x of base_link) turned by `yaw_deg`, moved `distance_m` along +x, and
displaced by the scripted events.

Built-in motions are the paper's two sequences and a walk:
- `bow`: a deep bow, the trunk pitching about the hips to 70 degrees and back (5 s per bow);
- `wave`: the right arm raised above the shoulder and waved at 1.6 Hz (the hand at up to about 3 m/s);
- `walk`: walking to and fro across the robot's view at 0.8 m/s (about 5 cm per frame at 15 Hz),
  turning on the spot at each end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from voodoo_cli.sim.options import SimEvent
from voodoo_cli.sim.skeleton import HANIM_JOINTS, JOINT_INDEX, rest_skeleton

__all__ = [
    "LEAVE_RAMP_S",
    "BowMotion",
    "Motion",
    "PlacedMotion",
    "SampledMotion",
    "WalkMotion",
    "WaveMotion",
    "builtin_motion",
    "place_motion",
]

J = JOINT_INDEX
LEAVE_RAMP_S = 0.6  # a `leave` event's quick sidestep out of view (and back) takes this long


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _rotate_about(points: np.ndarray, pivot: np.ndarray, axis_xyz, angles_rad: np.ndarray) -> np.ndarray:
    """Rotate points (T, K, 3) about the axis through `pivot` ((T, 3) or (3,)) by `angles_rad` (T,)."""
    axis = np.asarray(axis_xyz, float)
    axis = axis / np.linalg.norm(axis)
    R = Rotation.from_rotvec(angles_rad[:, None] * axis).as_matrix().reshape(-1, 3, 3)
    pivot = np.broadcast_to(pivot, (len(angles_rad), 3))
    return np.einsum("tij,tkj->tki", R, points - pivot[:, None, :]) + pivot[:, None, :]


class Motion:
    """Joint positions over time in the motion frame. `natural_duration_s` None: any duration."""

    name: str
    height_m: float
    natural_duration_s: float | None = None
    default_yaw_deg: float = 0.0

    def joints(self, t_s: np.ndarray) -> np.ndarray:
        """Joint positions (T, 16, 3), metres, at times `t_s` (T,) seconds from the start."""
        raise NotImplementedError


def _sway(t_s: np.ndarray, scale: float) -> np.ndarray:
    """A standing person's slow postural sway (T, 3): about 1 cm, not periodic over a log."""
    return scale * np.stack(
        [0.010 * np.sin(2 * np.pi * 0.23 * t_s), 0.007 * np.sin(2 * np.pi * 0.31 * t_s + 1.0), 0.0 * t_s], 1
    )


def _apply_sway(P: np.ndarray, sway: np.ndarray) -> np.ndarray:
    """Shift everything above the ankles by `sway` (T, 3); knees half (the feet stay planted)."""
    weights = np.ones(len(HANIM_JOINTS))
    weights[[J["l_talocrural"], J["r_talocrural"]]] = 0.0
    weights[[J["l_knee"], J["r_knee"]]] = 0.5
    return P + sway[:, None, :] * weights[None, :, None]


@dataclass
class BowMotion(Motion):
    """A deep bow every `period_s` seconds: trunk pitch up to `depth_deg` about the hip axis."""

    height_m: float = 1.75
    depth_deg: float = 70.0
    period_s: float = 5.0
    name: str = "bow"

    def pitch_rad(self, t_s: np.ndarray) -> np.ndarray:
        # stand 0.8 s, bend 1.5 s, hold 0.6 s, rise 1.5 s, stand; repeat.
        tau = np.mod(t_s, self.period_s) / self.period_s * 5.0
        down = _smoothstep((tau - 0.8) / 1.5)
        up = _smoothstep((tau - 2.9) / 1.5)
        return np.radians(self.depth_deg) * (down - up)

    def joints(self, t_s):
        t_s = np.asarray(t_s, float)
        s = self.height_m / 1.75
        P = np.repeat(rest_skeleton(self.height_m)[None], len(t_s), axis=0)
        theta = self.pitch_rad(t_s)
        pivot = 0.5 * (P[0, J["l_hip"]] + P[0, J["r_hip"]])
        trunk = [J[n] for n in ("humanoid_root", "sacroiliac", "vl5", "skullbase", "l_shoulder", "l_elbow",
                                "l_radiocarpal", "r_shoulder", "r_elbow", "r_radiocarpal")]
        P[:, trunk] = _rotate_about(P[:, trunk], pivot, (0, 1, 0), theta)
        # The arms hang towards the floor: they swing back by half the trunk's pitch about the shoulders.
        for side in ("l", "r"):
            arm = [J[f"{side}_elbow"], J[f"{side}_radiocarpal"]]
            P[:, arm] = _rotate_about(P[:, arm], P[:, J[f"{side}_shoulder"]], (0, 1, 0), -0.55 * theta)
        # The hips move back to keep the centre of mass over the feet; the ankles stay planted.
        shift = np.zeros((len(t_s), 3))
        shift[:, 0] = -0.11 * s * np.sin(theta)
        return _apply_sway(P, shift + _sway(t_s, s))


@dataclass
class WaveMotion(Motion):
    """Right arm raised above the shoulder and waved at `wave_hz`, the left arm hanging."""

    height_m: float = 1.75
    duration_s: float = 10.0
    wave_hz: float = 1.6
    name: str = "wave"

    def _blend(self, t_s: np.ndarray) -> np.ndarray:
        raise_up = _smoothstep((t_s - 0.6) / 0.8)
        if self.duration_s >= 4.0:
            return raise_up * (1.0 - _smoothstep((t_s - (self.duration_s - 1.3)) / 0.8))
        return raise_up

    def joints(self, t_s):
        t_s = np.asarray(t_s, float)
        s = self.height_m / 1.75
        P = np.repeat(rest_skeleton(self.height_m)[None], len(t_s), axis=0)
        rest = P[0]
        shoulder = rest[J["r_shoulder"]]
        l_upper = np.linalg.norm(rest[J["r_elbow"]] - shoulder)
        l_fore = np.linalg.norm(rest[J["r_radiocarpal"]] - rest[J["r_elbow"]])
        b = self._blend(t_s)
        wave = np.sin(2 * np.pi * self.wave_hz * t_s)
        # Abduction alpha of the upper arm from hanging, and the forearm's further angle beta, in the
        # frontal plane (toward the person's right = -y); both oscillate while waving.
        alpha = np.radians(4.0) + b * (np.radians(118.0) + np.radians(10.0) * wave)
        beta = b * (np.radians(25.0) + np.radians(25.0) * wave)
        lean = 0.08 + 0.22 * b  # the waving arm is held a little in front of the body

        def direction(angle: np.ndarray) -> np.ndarray:
            d = np.stack([lean * np.ones_like(angle), -np.sin(angle), -np.cos(angle)], 1)
            return d / np.linalg.norm(d, axis=1, keepdims=True)

        elbow = shoulder + l_upper * direction(alpha)
        P[:, J["r_elbow"]] = elbow
        P[:, J["r_radiocarpal"]] = elbow + l_fore * direction(alpha + beta)
        return _apply_sway(P, _sway(t_s, s))


@dataclass
class WalkMotion(Motion):
    """Walking to and fro along the motion frame's x axis, `half_length_m` each side of the origin."""

    height_m: float = 1.75
    speed_mps: float = 0.8
    half_length_m: float = 1.0
    duration_s: float = 10.0
    turn_s: float = 1.2
    name: str = "walk"
    default_yaw_deg: float = 90.0

    def __post_init__(self) -> None:
        self._grid = self._path()

    def _path(self) -> dict[str, np.ndarray]:
        """Position along the path, heading and travelled distance on a 1 ms grid over the duration."""
        dt = 0.001
        pieces_t, pieces_u, pieces_h = [np.array([0.0])], [np.array([0.0])], [np.array([0.0])]
        t, u, heading, goal = 0.0, 0.0, 0.0, self.half_length_m
        while t <= self.duration_s + 1.0:
            # walk from u to goal: a speed profile with 0.5 s ramps at both ends
            length = abs(goal - u)
            n = max(int(np.ceil((length / self.speed_mps + 0.5) / dt)), 2)
            x = np.linspace(0.0, 1.0, n)
            ramp = min(0.5 / (length / self.speed_mps + 0.5), 0.5)
            w = np.minimum(1.0, np.minimum(x / ramp, (1.0 - x) / ramp))
            w = _smoothstep(w)
            cum = np.cumsum(w)
            cum = (cum - cum[0]) / (cum[-1] - cum[0])
            seg_t = t + np.linspace(0.0, (n - 1) * dt, n)
            pieces_t.append(seg_t[1:])
            pieces_u.append((u + (goal - u) * cum)[1:])
            pieces_h.append(np.full(n - 1, heading))
            t, u = seg_t[-1], goal
            # turn on the spot by half a turn
            m = int(self.turn_s / dt)
            x = np.linspace(0.0, 1.0, m)
            pieces_t.append(t + np.linspace(dt, self.turn_s, m))
            pieces_u.append(np.full(m, u))
            pieces_h.append(heading + np.pi * _smoothstep(x))
            t, heading, goal = t + self.turn_s, heading + np.pi, -goal
        grid_t = np.concatenate(pieces_t)
        grid_u = np.concatenate(pieces_u)
        travelled = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(grid_u)))])
        speed = np.gradient(travelled, grid_t)
        return {"t": grid_t, "u": grid_u, "heading": np.concatenate(pieces_h), "travelled": travelled,
                "speed": speed}

    def joints(self, t_s):
        t_s = np.asarray(t_s, float)
        g = self._grid
        u = np.interp(t_s, g["t"], g["u"])
        heading = np.interp(t_s, g["t"], g["heading"])
        travelled = np.interp(t_s, g["t"], g["travelled"])
        amp = np.clip(np.interp(t_s, g["t"], g["speed"]) / self.speed_mps, 0.0, 1.0)
        rest = rest_skeleton(self.height_m)
        s = self.height_m / 1.75
        P = np.repeat(rest[None], len(t_s), axis=0)
        leg_m = np.linalg.norm(rest[J["l_knee"]] - rest[J["l_hip"]]) + np.linalg.norm(
            rest[J["l_talocrural"]] - rest[J["l_knee"]])
        # Cadence and stride: a gait cycle of 0.75 Hz at 0.7 m/s, the hip swing chosen so that a
        # stride (two steps) matches the distance travelled in a cycle.
        cycle_hz = 0.75 * np.sqrt(self.speed_mps / 0.7)
        stride_m = self.speed_mps / cycle_hz
        hip_amp = np.arcsin(min(stride_m / (4.0 * leg_m), 0.6))
        phase = 2.0 * np.pi * travelled / stride_m
        for side, offset in (("l", 0.0), ("r", np.pi)):
            hip, knee, ankle = J[f"{side}_hip"], J[f"{side}_knee"], J[f"{side}_talocrural"]
            l_thigh = np.linalg.norm(rest[knee] - rest[hip])
            l_shin = np.linalg.norm(rest[ankle] - rest[knee])
            swing = amp * hip_amp * np.sin(phase + offset)
            # the knee flexes (up to 55 deg) while the leg swings forward, straight at heel strike
            flex = amp * np.radians(55.0) * np.maximum(0.0, np.cos(phase + offset)) ** 1.5
            thigh = np.stack([np.sin(swing), np.zeros_like(swing), -np.cos(swing)], 1)
            shin = np.stack([np.sin(swing - flex), np.zeros_like(swing), -np.cos(swing - flex)], 1)
            P[:, knee] = rest[hip] + l_thigh * thigh + (rest[knee] - rest[hip]) * [0, 1, 0]
            P[:, ankle] = P[:, knee] + l_shin * shin + (rest[ankle] - rest[knee]) * [0, 1, 0]
            # the arm swings against the leg of its side
            shoulder, elbow, wrist = J[f"{side}_shoulder"], J[f"{side}_elbow"], J[f"{side}_radiocarpal"]
            l_upper = np.linalg.norm(rest[elbow] - rest[shoulder])
            l_fore = np.linalg.norm(rest[wrist] - rest[elbow])
            arm = -0.8 * swing
            side_y = 1.0 if side == "l" else -1.0
            upper = np.stack([np.sin(arm), np.full_like(arm, 0.07 * side_y), -np.cos(arm)], 1)
            fore = np.stack([np.sin(arm + 0.3), np.full_like(arm, 0.07 * side_y), -np.cos(arm + 0.3)], 1)
            P[:, elbow] = rest[shoulder] + l_upper * upper / np.linalg.norm(upper, axis=1, keepdims=True)
            P[:, wrist] = P[:, elbow] + l_fore * fore / np.linalg.norm(fore, axis=1, keepdims=True)
        # Keep the lower ankle at its standing height: the pelvis rises and falls by itself.
        lowest = np.minimum(P[:, J["l_talocrural"], 2], P[:, J["r_talocrural"], 2])
        P[:, :, 2] += (rest[J["l_talocrural"], 2] - lowest)[:, None]
        P[:, :, 1] += (0.015 * s * amp * np.sin(phase))[:, None]  # lateral sway over the stance foot
        # Heading and position along the path.
        R = Rotation.from_rotvec(heading[:, None] * np.array([0.0, 0.0, 1.0])).as_matrix().reshape(-1, 3, 3)
        P = np.einsum("tij,tkj->tki", R, P)
        P[:, :, 0] += u[:, None]
        return P


@dataclass
class SampledMotion(Motion):
    """Joint positions sampled at `fps` (F, 16, 3) in the motion frame, linearly interpolated in time."""

    samples: np.ndarray
    fps: float
    name: str
    height_m: float

    def __post_init__(self) -> None:
        self.natural_duration_s = (len(self.samples) - 1) / self.fps

    def joints(self, t_s):
        t_s = np.asarray(t_s, float)
        x = np.clip(t_s * self.fps, 0.0, len(self.samples) - 1)
        i0 = np.minimum(np.floor(x).astype(int), len(self.samples) - 2)
        w = (x - i0)[:, None, None]
        return (1.0 - w) * self.samples[i0] + w * self.samples[i0 + 1]


def builtin_motion(name: str, height_m: float, duration_s: float, distance_m: float) -> Motion:
    """The built-in motion `name` for a subject `height_m` tall, planned for `duration_s`."""
    if name == "bow":
        # whole bows of about 5 s each (the paper's 15 s sequence: three); a short log shows part of one
        period = duration_s / max(1.0, round(duration_s / 5.0)) if duration_s >= 4.0 else 5.0
        return BowMotion(height_m=height_m, period_s=period)
    if name == "wave":
        return WaveMotion(height_m=height_m, duration_s=duration_s)
    # Walk across roughly the ToF's field of view at that distance (its half-width is 0.4 x distance).
    half = float(np.clip(0.28 * distance_m, 0.5, 1.3))
    return WalkMotion(height_m=height_m, duration_s=duration_s, half_length_m=half)


@dataclass(frozen=True)
class PlacedMotion:
    """A motion placed in base_link in front of the robot, with scripted events applied."""

    motion: Motion
    yaw_deg: float
    distance_m: float
    events: tuple[SimEvent, ...]
    leave_offset_m: float

    def offset_xy(self, t_s: np.ndarray) -> np.ndarray:
        """Displacement (T, 2) in base_link x, y caused by the events at times `t_s`."""
        out = np.zeros((len(t_s), 2))
        for event in self.events:
            if event.kind == "jump":
                out += (t_s >= event.start_s)[:, None] * np.asarray(event.offset_xy_m)
            else:
                # leave: a quick sidestep out before start_s, out of view in [start_s, end_s], back after
                ramp = LEAVE_RAMP_S
                out_frac = _smoothstep((t_s - (event.start_s - ramp)) / ramp)
                back = _smoothstep((t_s - event.end_s) / ramp)
                out[:, 1] += self.leave_offset_m * (out_frac - back)
        return out

    def joints_base(self, t_s: np.ndarray) -> np.ndarray:
        """Joint positions (T, 16, 3) in base_link at times `t_s` (T,) seconds from the log start."""
        t_s = np.asarray(t_s, float)
        P = self.motion.joints(t_s)
        # facing the robot = motion-frame +x turned to base_link -x, then turned by the yaw
        R = Rotation.from_euler("z", np.radians(self.yaw_deg) + np.pi).as_matrix()
        P = P @ R.T
        P[:, :, 0] += self.distance_m
        P[:, :, :2] += self.offset_xy(t_s)[:, None, :]
        return P


def place_motion(motion: Motion, yaw_deg: float | None, distance_m: float, events: tuple[SimEvent, ...],
                 camera_hfov_deg: float) -> PlacedMotion:
    """Place `motion` in front of the robot; a `leave` steps far enough sideways to clear the colour camera."""
    yaw = motion.default_yaw_deg if yaw_deg is None else yaw_deg
    leave = min(distance_m * np.tan(np.radians(camera_hfov_deg) / 2.0) + 0.8, 3.4)
    return PlacedMotion(motion, float(yaw), float(distance_m), tuple(events), float(leave))
