"""Ingest: MCAP sensor logs (ROS 1, ROS 2, Foxglove) to tracking frames in the fixed frame.

`open_log(path)` gives a `LogReader`: `inventory` (channels, chosen sensors, TF frames, fixed frame),
`frames()` (one `Frame` per depth message, streaming), `truth()` (ground-truth joints), `problems`.
`inspect_log(path)` gives the inventory only. See docs/ingest.md for the choices made.
"""

from voodoo_cli.ingest.channels import parse_up
from voodoo_cli.ingest.reader import LogReader, inspect_log, open_log
from voodoo_cli.ingest.tf import TfTree, matrix_from_xyz_xyzw
from voodoo_cli.ingest.types import (
    CameraIntrinsics,
    ChannelInfo,
    ColorObservation,
    DepthObservation,
    Frame,
    Keypoint2D,
    LaserObservation,
    LogInventory,
    Problem,
    SensorSource,
    TruthFrame,
)

__all__ = [
    "CameraIntrinsics",
    "ChannelInfo",
    "ColorObservation",
    "DepthObservation",
    "Frame",
    "Keypoint2D",
    "LaserObservation",
    "LogInventory",
    "LogReader",
    "Problem",
    "SensorSource",
    "TfTree",
    "TruthFrame",
    "inspect_log",
    "matrix_from_xyz_xyzw",
    "open_log",
    "parse_up",
]
