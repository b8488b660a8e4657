"""Laser scans: ROS (angle_min + i * increment, range limits) and Foxglove (start..end, both included)."""

from __future__ import annotations

import numpy as np

from voodoo_cli.ingest.decoders import normalise
from voodoo_cli.ingest.laser import scan_points


def test_ros_angles_and_invalid_beams() -> None:
    msg = {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "laser"}, "angle_min": -np.pi / 2,
           "angle_max": 99.0,  # informative only: ROS beams are angle_min + i * angle_increment
           "angle_increment": np.pi / 4, "time_increment": 0.0, "scan_time": 0.0, "range_min": 0.1,
           "range_max": 10.0, "ranges": [1.0, np.nan, np.inf, 0.05, 20.0, 2.0], "intensities": []}
    points = scan_points(normalise("cdr", "sensor_msgs/msg/LaserScan", msg, 0))
    np.testing.assert_allclose(points, [[0.0, -1.0, 0.0], [2 * np.cos(3 * np.pi / 4), 2 * np.sin(3 * np.pi / 4), 0]],
                               atol=1e-12)


def test_foxglove_beams_span_start_to_end_inclusive() -> None:
    msg = {"timestamp": {"sec": 1, "nsec": 0}, "frame_id": "laser", "start_angle": 0.0, "end_angle": np.pi,
           "ranges": [1.0, 1.0, 1.0, 0.0, float("nan")]}
    points = scan_points(normalise("json", "foxglove.LaserScan", msg, 0))
    # 5 beams over [0, pi] -> steps of pi/4; the zero and NaN ranges are no returns.
    np.testing.assert_allclose(points, [[1, 0, 0], [np.cos(np.pi / 4), np.sin(np.pi / 4), 0], [0, 1, 0]], atol=1e-12)


def test_foxglove_scan_pose_is_applied() -> None:
    msg = {"timestamp": {"sec": 1, "nsec": 0}, "frame_id": "base", "start_angle": 0.0, "end_angle": 0.0,
           "ranges": [2.0], "pose": {"position": {"x": 1.0, "y": 0.0, "z": 0.5},
                                      "orientation": {"x": 0.0, "y": 0.0, "z": np.sin(np.pi / 4),
                                                      "w": np.cos(np.pi / 4)}}}
    np.testing.assert_allclose(scan_points(normalise("json", "foxglove.LaserScan", msg, 0)), [[1.0, 2.0, 0.5]],
                               atol=1e-12)
