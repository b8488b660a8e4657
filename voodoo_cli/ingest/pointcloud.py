"""Packed point clouds (sensor_msgs/PointCloud2, foxglove.PointCloud) to valid 3D points, vectorised.

The bytes are viewed, not copied, through a numpy structured dtype built from the message's own
field list (offsets, types, byte order) with `itemsize = point_step` and row stride `row_step`, so
any field order, padding inside a point or at a row's end, and big-endian data decode the same way.
A point is valid when x, y and z are finite and not all zero (drivers mark "no return" either way).
"""

from __future__ import annotations

import numpy as np

from voodoo_cli.ingest.messages import CloudMessage, DecodeProblem

__all__ = ["cloud_points"]


def _xyz_dtype(msg: CloudMessage) -> np.dtype:
    by_name = {field.name: field for field in msg.fields}
    missing = [axis for axis in "xyz" if axis not in by_name]
    if missing:
        names = ", ".join(sorted(by_name)) or "none"
        raise DecodeProblem(f"point cloud has no numeric field {'/'.join(missing)} (fields: {names})")
    fields = [by_name[axis] for axis in "xyz"]
    for field in fields:
        if field.offset < 0 or field.offset + field.dtype.itemsize > msg.point_step:
            raise DecodeProblem(f"field {field.name} at offset {field.offset} ({field.dtype.itemsize} bytes) "
                                f"does not fit in point_step {msg.point_step}")
    return np.dtype({"names": ["x", "y", "z"], "formats": [field.dtype for field in fields],
                     "offsets": [field.offset for field in fields], "itemsize": msg.point_step})


def cloud_points(msg: CloudMessage) -> tuple[np.ndarray, np.ndarray | None, tuple[int, int] | None]:
    """Valid points of `msg` in its frame: (points_xyz (N, 3) float64 metres, pixel_uv (N, 2) int32 or None,
    image_shape (height, width) or None). `pixel_uv`/`image_shape` are set for organized clouds (height > 1).

    Raises DecodeProblem when the data is shorter than declared or x/y/z are missing.
    """
    if msg.width == 0 or msg.height == 0:
        return np.zeros((0, 3)), None, None
    if msg.point_step <= 0:
        raise DecodeProblem(f"point_step is {msg.point_step}")
    if msg.row_step < msg.width * msg.point_step:
        raise DecodeProblem(f"row_step {msg.row_step} is less than width*point_step "
                            f"{msg.width}*{msg.point_step}")
    expected = msg.height * msg.row_step
    # The last row's padding may be cut off; anything shorter than the last point's end is not.
    needed = (msg.height - 1) * msg.row_step + msg.width * msg.point_step
    if len(msg.data) < needed:
        raise DecodeProblem(f"data is {len(msg.data)} bytes, expected {expected} "
                            f"(height*row_step = {msg.height}*{msg.row_step})")
    dtype = _xyz_dtype(msg)
    records = np.ndarray(shape=(msg.height, msg.width), dtype=dtype, buffer=msg.data,
                         strides=(msg.row_step, msg.point_step))
    xyz = np.stack([records["x"], records["y"], records["z"]], axis=-1).astype(np.float64)
    valid = np.isfinite(xyz).all(axis=-1) & (xyz != 0.0).any(axis=-1)
    points = xyz[valid]
    if msg.cloud2frame is not None:
        points = points @ msg.cloud2frame[:3, :3].T + msg.cloud2frame[:3, 3]
    if msg.height == 1:
        return points, None, None
    rows, cols = np.nonzero(valid)
    pixel_uv = np.stack([cols, rows], axis=-1).astype(np.int32)
    return points, pixel_uv, (msg.height, msg.width)
