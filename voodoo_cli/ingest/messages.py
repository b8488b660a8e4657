"""Decoded messages in one shape whatever the ecosystem (ROS 1, ROS 2, Foxglove protobuf or JSON).

The decoders in `decoders.py` turn each library's decoded object into one of these; the numerics
(`pointcloud.py`, `images.py`, `laser.py`, `tf.py`) only ever see these. Payloads stay `bytes`
until a frame needs them, so that buffering a message costs its wire size, not its decoded size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from voodoo_cli.ingest.types import CameraIntrinsics

__all__ = [
    "CalibrationMessage",
    "CloudMessage",
    "CompressedImageMessage",
    "DecodeProblem",
    "FieldSpec",
    "ImageMessage",
    "ScanMessage",
    "TransformSample",
    "TransformsMessage",
]


class DecodeProblem(ValueError):
    """One message cannot be used (the reader records it as a warning and skips the message)."""


@dataclass(frozen=True)
class FieldSpec:
    """One field of a packed point record: byte `offset`, numpy `dtype` (byte order already applied)."""

    name: str
    offset: int
    dtype: np.dtype


@dataclass(frozen=True)
class CloudMessage:
    """A packed point cloud (sensor_msgs/PointCloud2 or foxglove.PointCloud).

    `height` is 1 for an unorganized cloud. Rows are `row_step` bytes apart, points `point_step`
    bytes apart inside a row. `cloud2frame` is the 4x4 pose of the cloud inside `frame_id`
    (foxglove.PointCloud has one; ROS clouds: None = identity).
    """

    stamp_ns: int
    frame_id: str
    width: int
    height: int
    point_step: int
    row_step: int
    fields: tuple[FieldSpec, ...]
    data: bytes
    cloud2frame: np.ndarray | None = None


@dataclass(frozen=True)
class ImageMessage:
    """An uncompressed image (sensor_msgs/Image or foxglove.RawImage): `step` bytes per row."""

    stamp_ns: int
    frame_id: str
    width: int
    height: int
    encoding: str
    step: int
    is_bigendian: bool
    data: bytes


@dataclass(frozen=True)
class CompressedImageMessage:
    """A compressed image (sensor_msgs/CompressedImage or foxglove.CompressedImage)."""

    stamp_ns: int
    frame_id: str
    format: str
    data: bytes


@dataclass(frozen=True)
class CalibrationMessage:
    """A camera calibration (sensor_msgs/CameraInfo or foxglove.CameraCalibration)."""

    stamp_ns: int
    frame_id: str
    intrinsics: CameraIntrinsics


@dataclass(frozen=True)
class ScanMessage:
    """A planar laser scan: beam `angles_rad` (N,) and `ranges_m` (N,) in the scan plane z = 0.

    Beams outside `[range_min_m, range_max_m]` are invalid; `scan2frame` is the pose of the scan
    inside `frame_id` (foxglove.LaserScan has one; ROS scans: None = identity).
    """

    stamp_ns: int
    frame_id: str
    angles_rad: np.ndarray
    ranges_m: np.ndarray
    range_min_m: float
    range_max_m: float
    scan2frame: np.ndarray | None = None


@dataclass(frozen=True)
class TransformSample:
    """`child2parent` at `stamp_ns`: translation (3,) metres, rotation quaternion (4,) in xyzw order."""

    stamp_ns: int
    parent: str
    child: str
    translation_xyz: tuple[float, float, float]
    rotation_xyzw: tuple[float, float, float, float]


@dataclass(frozen=True)
class TransformsMessage:
    """All transforms of one TF / FrameTransform(s) message."""

    transforms: tuple[TransformSample, ...]
