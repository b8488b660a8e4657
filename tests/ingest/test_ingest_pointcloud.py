"""Packed point clouds: any field layout, padding, byte order, NaN points, organized or not."""

from __future__ import annotations

import numpy as np
import pytest
from ingest_builders import BIG, PADDED, XYZ, ZYX_DOUBLE, Layout, pack_points, ros_point_fields

from voodoo_cli.ingest.decoders import normalise
from voodoo_cli.ingest.messages import DecodeProblem
from voodoo_cli.ingest.pointcloud import cloud_points


def _ros2_msg(points: np.ndarray, layout: Layout) -> dict:
    data, row_step = pack_points(points, layout)
    return {"header": {"stamp": {"sec": 1, "nanosec": 5}, "frame_id": "tof"}, "height": points.shape[0],
            "width": points.shape[1], "fields": ros_point_fields(layout), "is_bigendian": layout.big_endian,
            "point_step": layout.point_step, "row_step": row_step, "data": data, "is_dense": False}


def _decode(points: np.ndarray, layout: Layout):
    msg = normalise("cdr", "sensor_msgs/msg/PointCloud2", _ros2_msg(points, layout), 0)
    return cloud_points(msg)


@pytest.mark.parametrize("layout", [XYZ, PADDED, ZYX_DOUBLE, BIG], ids=["xyz", "padded", "zyx-double", "big-endian"])
def test_layouts_decode_to_the_same_points(layout: Layout) -> None:
    rng = np.random.default_rng(3)
    points = rng.uniform(-3, 3, (4, 5, 3)).astype(np.float32).astype(np.float64)
    xyz, uv, shape = _decode(points, layout)
    assert shape == (4, 5)
    np.testing.assert_array_equal(xyz, points.reshape(-1, 3))
    assert xyz.dtype == np.float64
    np.testing.assert_array_equal(uv[:7], [[0, 0], [1, 0], [2, 0], [3, 0], [4, 0], [0, 1], [1, 1]])


def test_nan_and_zero_points_are_dropped_and_pixels_kept() -> None:
    points = np.ones((2, 3, 3))
    points[0, 1] = np.nan
    points[1, 2] = [np.inf, 0, 0]
    points[1, 0] = 0.0
    xyz, uv, shape = _decode(points, PADDED)
    assert len(xyz) == 3
    np.testing.assert_array_equal(uv, [[0, 0], [2, 0], [1, 1]])
    assert shape == (2, 3)


def test_unorganized_cloud_has_no_pixels() -> None:
    points = np.arange(30, dtype=np.float64).reshape(1, 10, 3) + 1
    xyz, uv, shape = _decode(points, XYZ)
    assert uv is None and shape is None
    np.testing.assert_array_equal(xyz, points[0])


def test_short_data_is_a_decode_problem_with_the_sizes() -> None:
    msg = _ros2_msg(np.ones((1, 100, 3)), XYZ)
    msg["data"] = msg["data"][:300]
    with pytest.raises(DecodeProblem, match=r"data is 300 bytes, expected 1200 \(height\*row_step = 1\*1200\)"):
        cloud_points(normalise("cdr", "sensor_msgs/msg/PointCloud2", msg, 0))


def test_missing_xyz_fields_are_named() -> None:
    layout = Layout((("x", "f4", 0), ("y", "f4", 4), ("intensity", "f4", 8)), 12)
    msg = _ros2_msg(np.ones((1, 2, 3)), layout)
    with pytest.raises(DecodeProblem, match="no numeric field z"):
        cloud_points(normalise("cdr", "sensor_msgs/msg/PointCloud2", msg, 0))


def test_foxglove_type_codes_differ_from_ros() -> None:
    # foxglove.PackedElementField: UINT8=1, INT8=2, ... FLOAT32=7, FLOAT64=8. A cloud whose x, y, z are INT16
    # (foxglove code 4; ROS code 4 would be UINT16) must read negative values as negative.
    values = np.array([[-3, 2, -1], [4, -5, 6]], dtype="<i2")
    msg = {"timestamp": {"sec": 1, "nsec": 0}, "frame_id": "tof", "point_stride": 6,
           "fields": [{"name": n, "offset": 2 * i, "type": 4} for i, n in enumerate("xyz")], "data": values.tobytes()}
    import base64

    msg["data"] = base64.b64encode(msg["data"]).decode()
    xyz, _, _ = cloud_points(normalise("json", "foxglove.PointCloud", msg, 0))
    np.testing.assert_array_equal(xyz, values.astype(np.float64))


def test_seeded_random_layouts_round_trip() -> None:
    """Property test: random field order, types, padding and byte order always give back the points."""
    rng = np.random.default_rng(11)
    types = ["f4", "f8"]
    for _ in range(40):
        kinds = [types[k] for k in rng.integers(0, 2, 3)]
        names = [*"xyz", "pad_a", "pad_b"]
        rng.shuffle(names)
        offset, fields = 0, []
        for name in names:
            kind = kinds["xyz".index(name)] if name in "xyz" else "u2"
            offset += int(rng.integers(0, 3))
            fields.append((name, kind, offset))
            offset += np.dtype(kind).itemsize
        layout = Layout(tuple(fields), offset + int(rng.integers(0, 5)), bool(rng.integers(0, 2)),
                        int(rng.integers(0, 9)))
        height, width = int(rng.integers(1, 4)), int(rng.integers(1, 6))
        points = rng.uniform(-5, 5, (height, width, 3)).astype(np.float32).astype(np.float64)
        xyz, _, _ = _decode(points, layout)
        np.testing.assert_array_equal(xyz, points.reshape(-1, 3))
