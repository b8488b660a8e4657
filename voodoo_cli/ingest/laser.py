"""Laser scans to the end points of their valid beams, in the scan's frame (vectorised)."""

from __future__ import annotations

import numpy as np

from voodoo_cli.ingest.messages import ScanMessage

__all__ = ["scan_points"]


def scan_points(msg: ScanMessage) -> np.ndarray:
    """(N, 3) float64 end points in `msg.frame_id`, metres; beams that are NaN, inf or outside
    `[range_min_m, range_max_m]` are dropped (ROS LaserScan semantics; the scan plane is z = 0)."""
    ranges = msg.ranges_m
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(ranges) & (ranges >= msg.range_min_m) & (ranges <= msg.range_max_m)
    r, angle = ranges[valid], msg.angles_rad[valid]
    points = np.column_stack([r * np.cos(angle), r * np.sin(angle), np.zeros_like(r)])
    if msg.scan2frame is not None:
        points = points @ msg.scan2frame[:3, :3].T + msg.scan2frame[:3, 3]
    return points
