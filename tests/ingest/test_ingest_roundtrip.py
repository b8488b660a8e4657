"""Round trips through the real mcap writers: every schema family, ROS 2 cdr, Foxglove protobuf and JSON, ROS 1."""

from __future__ import annotations

import json

import numpy as np
import pytest
from ingest_builders import (
    COLOR_RGB,
    MS,
    PADDED,
    T0,
    depth_m,
    depth_stamp,
    expected_laser_base,
    optical_points,
    optical_to_base,
    write_foxglove_json_scene,
    write_foxglove_protobuf_scene,
    write_ros1_cloud_log,
    write_ros2_scene,
)

from voodoo_cli.errors import ConfigError
from voodoo_cli.ingest import Frame, inspect_log, open_log


def _check_depth(frame: Frame, *, atol: float) -> None:
    expected = optical_to_base(optical_points(depth_m(frame.index))[0])
    np.testing.assert_allclose(frame.depth.points_fixed_xyz, expected, atol=atol)
    assert frame.depth.points_fixed_xyz.dtype == np.float64
    assert frame.fixed_frame == "base_link" and frame.up_fixed == (0.0, 0.0, 1.0)


def _check_color(frame: Frame, *, tolerance: int) -> None:
    color = frame.color
    assert color is not None and color.image_rgb.shape == (6, 8, 3)
    assert np.abs(color.image_rgb[3, 3].astype(int) - COLOR_RGB).max() <= tolerance
    assert color.image_rgb[0].mean() <= 2 * tolerance  # the dark first row is on top (JPEG bleeds a little)
    assert color.stamp_ns == frame.stamp_ns + 10 * MS
    np.testing.assert_allclose(color.camera2fixed @ [0, 0, 1, 1], [1.1, 0, 1.2, 1], atol=1e-12)


@pytest.mark.parametrize("depth,color", [("image16", "rgb8"), ("image32", "bgr8"), ("cloud", "jpeg"),
                                         ("image16", "png"), ("cloud", "mono8")])
def test_ros2_cdr_scene(tmp_path, depth: str, color: str) -> None:
    scene = write_ros2_scene(tmp_path / "scene.mcap", depth=depth, color=color)
    reader = open_log(scene.path)
    frames = list(reader.frames())
    assert [f.stamp_ns for f in frames] == list(scene.depth_stamps)
    assert reader.expected_frames() == len(frames) == 5
    for frame in frames:
        _check_depth(frame, atol=1e-3 if depth == "image16" else 1e-6)
        if color == "mono8":
            assert frame.color is not None and np.ptp(frame.color.image_rgb[3, 3]) == 0
        else:
            _check_color(frame, tolerance=12 if color == "jpeg" else 0)
        assert frame.depth.sensor_id == "tof" and frame.depth.image_shape == (6, 8)
        assert frame.depth.pixel_uv.shape == (46, 2)
        # lasers within half a frame period (50 ms): the scans at -45 ms and +5 ms around each frame
        assert [obs.stamp_ns - frame.stamp_ns for obs in frame.lasers] == [-45 * MS, 5 * MS]
        for obs in frame.lasers:
            assert obs.sensor_id == "laser"
            np.testing.assert_allclose(obs.points_fixed_xyz, expected_laser_base(), atol=1e-6)
    assert reader.problems == []


def test_foxglove_protobuf_depth_image_scene(tmp_path) -> None:
    scene = write_foxglove_protobuf_scene(tmp_path / "fox.mcap")
    reader = open_log(scene.path)
    assert {s.role: s.schema_name for s in reader.inventory.sensors} == {
        "tof": "foxglove.RawImage", "camera": "foxglove.CompressedImage", "laser": "foxglove.LaserScan"}
    frames = list(reader.frames())
    assert len(frames) == 5
    for frame in frames:
        _check_depth(frame, atol=1e-3)
        _check_color(frame, tolerance=12)
        # foxglove.LaserScan: 7 beams from -0.5 to 1.0 inclusive; ranges 1, 2, 3.5, 3 are returns
        angles = np.linspace(-0.5, 1.0, 7)[[0, 1, 5, 6]]
        r = np.array([1.0, 2.0, 3.5, 3.0])
        expected = np.column_stack([r * np.cos(angles) + 0.2, r * np.sin(angles), np.full(4, 0.3)])
        np.testing.assert_allclose(frame.lasers[-1].points_fixed_xyz, expected, atol=1e-6)
    assert reader.problems == []


def test_foxglove_protobuf_point_cloud_with_pose(tmp_path) -> None:
    scene = write_foxglove_protobuf_scene(tmp_path / "fox_cloud.mcap", depth="cloud", cloud_pose_z=0.5)
    frames = list(open_log(scene.path).frames())
    assert len(frames) == 5
    for frame in frames:
        _check_depth(frame, atol=1e-6)
        assert frame.depth.pixel_uv is None


def test_foxglove_json_scene(tmp_path) -> None:
    scene = write_foxglove_json_scene(tmp_path / "fox.json.mcap")
    reader = open_log(scene.path)
    assert {c.message_encoding for c in reader.inventory.channels} == {"json"}
    frames = list(reader.frames())
    assert len(frames) == 3
    for frame in frames:
        _check_depth(frame, atol=1e-6)
        _check_color(frame, tolerance=0)
        (scan,) = frame.lasers
        angles = np.array([-0.5, 0.0, 0.5])
        expected = np.column_stack([[1, 2, 3] * np.cos(angles) + 0.2, [1, 2, 3] * np.sin(angles), np.full(3, 0.3)])
        np.testing.assert_allclose(scan.points_fixed_xyz, expected, atol=1e-12)


def test_ros1_point_cloud(tmp_path) -> None:
    scene = write_ros1_cloud_log(tmp_path / "ros1.mcap", layout=PADDED)
    reader = open_log(scene.path)
    assert reader.inventory.profile == "ros1"
    assert reader.inventory.fixed_frame == "tof_link"
    frames = list(reader.frames())
    assert [f.stamp_ns for f in frames] == list(scene.depth_stamps)
    for frame in frames:
        np.testing.assert_allclose(frame.depth.points_fixed_xyz, optical_points(depth_m(frame.index))[0], atol=1e-6)
        np.testing.assert_array_equal(frame.depth.sensor2fixed, np.eye(4))


def test_one_source_per_sensor_and_alternatives(tmp_path) -> None:
    scene = write_ros2_scene(tmp_path / "both.mcap", depth="both", color="both")
    inventory = inspect_log(scene.path)
    sensors = {s.role: s for s in inventory.sensors}
    assert sensors["tof"].topic == "/camera/depth/image_raw"
    assert sensors["tof"].alternatives == ("/camera/depth/points",)
    assert sensors["tof"].calibration_topic == "/camera/depth/camera_info"
    assert sensors["camera"].topic == "/camera/color/image_raw"
    assert sensors["camera"].alternatives == ("/camera/color/image_raw/compressed",)
    frames = list(open_log(scene.path).frames())
    assert len(frames) == 5  # one frame per depth message of the chosen source only


def test_topic_overrides(tmp_path) -> None:
    scene = write_ros2_scene(tmp_path / "both.mcap", depth="both", color="both")
    reader = open_log(scene.path, tof_topic="/camera/depth/points", camera_topic="/camera/color/image_raw/compressed")
    sensors = {s.role: s.topic for s in reader.inventory.sensors}
    assert sensors["tof"] == "/camera/depth/points"
    assert sensors["camera"] == "/camera/color/image_raw/compressed"
    frame = next(iter(reader.frames()))
    _check_depth(frame, atol=1e-6)
    with pytest.raises(ConfigError, match="--tof-topic /nope: no such topic"):
        open_log(scene.path, tof_topic="/nope")
    with pytest.raises(ConfigError, match="--laser-topic /camera/depth/points: a sensor_msgs/msg/PointCloud2"):
        open_log(scene.path, laser_topic="/camera/depth/points")


def test_fixed_frame_and_up_overrides(tmp_path) -> None:
    scene = write_ros2_scene(tmp_path / "scene.mcap")
    reader = open_log(scene.path, fixed_frame="camera_optical_frame")
    frame = next(iter(reader.frames()))
    assert frame.fixed_frame == "camera_optical_frame" and frame.up_fixed == (0.0, -1.0, 0.0)
    np.testing.assert_allclose(frame.depth.points_fixed_xyz, optical_points(depth_m(0))[0], atol=1e-3)
    assert next(iter(open_log(scene.path, up="-x").frames())).up_fixed == (-1.0, 0.0, 0.0)
    with pytest.raises(ConfigError, match="--frame map: not a frame of this log"):
        open_log(scene.path, fixed_frame="map")
    with pytest.raises(ConfigError, match="--up 'sideways'"):
        open_log(scene.path, up="sideways")


def test_depth_image_without_tf_is_an_optical_frame(tmp_path) -> None:
    scene = write_ros2_scene(tmp_path / "notf.mcap", tf=False, laser=False)
    reader = open_log(scene.path)
    assert reader.inventory.fixed_frame == "camera_optical_frame"
    assert reader.inventory.tf_frames == ()
    frame = next(iter(reader.frames()))
    assert frame.up_fixed == (0.0, -1.0, 0.0)


def test_ground_truth_channel(tmp_path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "truth.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        schema = writer.register_schema("voodoo.GroundTruth", "jsonschema", b"{}")
        channel = writer.register_channel("/voodoo/ground_truth", "json", schema)
        for i in range(4):
            body = {"timestamp_ns": depth_stamp(i), "frame_id": "base_link",
                    "joints": {"skullbase": [1.0, 0.0, 1.6 + i], "humanoid_root": [1.0, 0.0, 0.9]},
                    "subject": {"height_m": 1.75, "girth_scale": 1.0, "motion": "wave"}}
            writer.add_message(channel, depth_stamp(i), json.dumps(body).encode(), depth_stamp(i))
        writer.finish()
    reader = open_log(path, start_ns=depth_stamp(1))
    truth = list(reader.truth())
    assert [t.stamp_ns for t in truth] == [depth_stamp(i) for i in (1, 2, 3)]
    assert truth[0].frame_id == "base_link" and truth[0].joints_xyz["skullbase"] == (1.0, 0.0, 2.6)
    assert any(s.role == "truth" for s in reader.inventory.sensors)
    assert T0 == depth_stamp(0)
