"""The records ingest hands on: decoded sensor observations, already in the fixed frame.

Ingest knows nothing of the body model. A `Frame` is built for every depth message; the nearest
colour image and the laser scans within half a frame period are attached. All times are integer
nanoseconds (header stamp, falling back to the MCAP log time); all lengths are metres.

Naming: `A2B` is the 4x4 homogeneous transform that takes coordinates in frame A to frame B, so
`sensor2fixed @ [x, y, z, 1]` maps a point measured by the sensor into the fixed frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "CameraIntrinsics",
    "ChannelInfo",
    "ColorObservation",
    "DepthObservation",
    "Frame",
    "Keypoint2D",
    "LaserObservation",
    "LogInventory",
    "Problem",
    "SensorSource",
    "TruthFrame",
]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole calibration of one camera (ROS CameraInfo / foxglove.CameraCalibration).

    `K` is the 3x3 matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in pixels; `D` the distortion
    coefficients of `distortion_model` ("plumb_bob", "rational_polynomial", "equidistant" or "").
    Image axes follow the optical convention: +x right, +y down, +z along the viewing direction.
    """

    width: int
    height: int
    K: np.ndarray
    D: np.ndarray
    distortion_model: str = "plumb_bob"


@dataclass(frozen=True)
class DepthObservation:
    """One depth message (point cloud or depth image) turned into valid 3D points.

    `points_fixed_xyz` (N, 3) float64, metres in the fixed frame; invalid points (NaN, inf,
    zero depth, out of range) are already dropped. `pixel_uv` (N, 2) int32 holds the image
    column/row of each point when the source is organized (a depth image or an organized cloud),
    else None. `image_shape` is (height, width) of the organized source, else None.
    """

    sensor_id: str
    frame_id: str
    stamp_ns: int
    points_fixed_xyz: np.ndarray
    sensor2fixed: np.ndarray
    pixel_uv: np.ndarray | None = None
    image_shape: tuple[int, int] | None = None
    intrinsics: CameraIntrinsics | None = None


@dataclass(frozen=True)
class ColorObservation:
    """One colour image, decoded to RGB, with its calibration and pose.

    `image_rgb` (H, W, 3) uint8 in RGB order (mono8 is replicated to three channels);
    `camera2fixed` maps the camera's optical frame into the fixed frame.
    """

    sensor_id: str
    frame_id: str
    stamp_ns: int
    image_rgb: np.ndarray
    intrinsics: CameraIntrinsics
    camera2fixed: np.ndarray


@dataclass(frozen=True)
class LaserObservation:
    """One laser scan: the valid beams' end points. `points_fixed_xyz` (N, 3) metres, fixed frame."""

    sensor_id: str
    frame_id: str
    stamp_ns: int
    points_fixed_xyz: np.ndarray
    sensor2fixed: np.ndarray


@dataclass(frozen=True)
class Keypoint2D:
    """A 2D image feature recorded in the log by an external detector (e.g. a face or hand detector).

    `label` is an H-Anim joint name or one of "face", "l_hand", "r_hand", "hand"; `uv` pixel
    coordinates in the image of the camera described by `intrinsics` / `camera2fixed`.
    """

    sensor_id: str
    stamp_ns: int
    label: str
    uv: tuple[float, float]
    confidence: float
    intrinsics: CameraIntrinsics
    camera2fixed: np.ndarray


@dataclass(frozen=True)
class Frame:
    """Everything the sensors saw around one depth message, in the fixed frame."""

    index: int
    stamp_ns: int
    fixed_frame: str
    depth: DepthObservation
    color: ColorObservation | None = None
    lasers: tuple[LaserObservation, ...] = ()
    keypoints: tuple[Keypoint2D, ...] = ()
    # Unit "up" (against gravity) in the fixed frame: +z for a ROS body frame such as base_link;
    # -y when the fixed frame is a camera optical frame (a log without TF); `--up` overrides.
    up_fixed: tuple[float, float, float] = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class TruthFrame:
    """Ground-truth joint positions (from a simulated log's truth channel or a truth file).

    `joints_xyz` maps an H-Anim LOA 1 joint name to (x, y, z) metres in `frame_id`.
    """

    stamp_ns: int
    frame_id: str
    joints_xyz: dict[str, tuple[float, float, float]]


@dataclass(frozen=True)
class Problem:
    """Something wrong found while reading a log; reading went on where it could."""

    path: str
    message: str
    severity: str = "warning"  # "warning" (data skipped) or "error" (reading stopped early)

    def __str__(self) -> str:
        return f"{self.path}: {self.message}"


@dataclass(frozen=True)
class ChannelInfo:
    """One MCAP channel as `voodoo info` shows it."""

    topic: str
    schema_name: str
    schema_encoding: str
    message_encoding: str
    message_count: int
    rate_hz: float | None


@dataclass(frozen=True)
class SensorSource:
    """The channel chosen for one sensor role ("tof", "camera", "laser", "truth", ...)."""

    role: str
    topic: str
    schema_name: str
    frame_id: str | None
    alternatives: tuple[str, ...] = ()  # other topics of the same sensor that were not used
    # Added by ingest: what the source is ("depth image 16UC1 176x144", "point cloud 640x480 organized",
    # "compressed jpeg") and the calibration channel paired with an image source.
    detail: str = ""
    calibration_topic: str | None = None


@dataclass(frozen=True)
class LogInventory:
    """What a log holds, read from its summary (and /tf_static), without decoding every message."""

    path: str
    start_ns: int
    end_ns: int
    channels: tuple[ChannelInfo, ...]
    sensors: tuple[SensorSource, ...]
    tf_frames: tuple[str, ...]
    fixed_frame: str | None
    problems: tuple[Problem, ...] = field(default=())
    # Added by ingest: the MCAP profile ("ros2", "ros1", ""), whether the file's index was usable (False:
    # read record by record), the up direction in the fixed frame, and notes on choices made (why a
    # channel was not used, how the fixed frame was chosen).
    profile: str = ""
    indexed: bool = True
    up_fixed: tuple[float, float, float] | None = None
    notes: tuple[str, ...] = ()
    message_count: int = 0

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9
