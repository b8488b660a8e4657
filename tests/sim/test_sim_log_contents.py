"""A simulated log is an ordinary MCAP log: readable with the plain mcap reader and the decoder
factories, in both encodings and all formats, with the ground-truth channel of docs/contracts.md."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np
import pytest
from mcap.reader import make_reader
from sim_testlib import color_image, depth_image_m, frame_id, make_log, read_messages, stamp_ns

from voodoo_cli.validation import schema_errors

SCHEMAS = {
    "ros2": {
        "/tof/depth/image_raw": "sensor_msgs/msg/Image",
        "/tof/depth/camera_info": "sensor_msgs/msg/CameraInfo",
        "/camera/color/image_raw/compressed": "sensor_msgs/msg/CompressedImage",
        "/camera/color/camera_info": "sensor_msgs/msg/CameraInfo",
        "/scan": "sensor_msgs/msg/LaserScan",
        "/tf_static": "tf2_msgs/msg/TFMessage",
        "/voodoo/ground_truth": "voodoo.GroundTruth",
    },
    "foxglove": {
        "/tof/depth/image_raw": "foxglove.RawImage",
        "/tof/depth/camera_info": "foxglove.CameraCalibration",
        "/camera/color/image_raw/compressed": "foxglove.CompressedImage",
        "/camera/color/camera_info": "foxglove.CameraCalibration",
        "/scan": "foxglove.LaserScan",
        "/tf_static": "foxglove.FrameTransforms",
        "/voodoo/ground_truth": "voodoo.GroundTruth",
    },
}
ENCODINGS = {"ros2": ("cdr", "ros2msg"), "foxglove": ("protobuf", "protobuf")}


@pytest.mark.parametrize("encoding", ["ros2", "foxglove"])
def test_default_log_has_every_channel_with_its_schema(encoding):
    messages = read_messages(make_log(encoding=encoding))
    assert {topic: m[0].schema_name for topic, m in messages.items()} == SCHEMAS[encoding]
    message_encoding, schema_encoding = ENCODINGS[encoding]
    for topic, items in messages.items():
        if topic != "/voodoo/ground_truth":
            assert (items[0].message_encoding, items[0].schema_encoding) == (message_encoding, schema_encoding)
    # 1.5 s at 8 Hz ToF, 6 Hz colour, 12 Hz laser
    assert len(messages["/tof/depth/image_raw"]) == len(messages["/voodoo/ground_truth"]) == 12
    assert len(messages["/tof/depth/camera_info"]) == 12
    assert len(messages["/camera/color/image_raw/compressed"]) == 9
    assert len(messages["/scan"]) == 18
    assert len(messages["/tf_static"]) == 1


@pytest.mark.parametrize("encoding", ["ros2", "foxglove"])
def test_messages_decode_to_plausible_sensor_data(encoding):
    messages = read_messages(make_log(encoding=encoding))
    depth = messages["/tof/depth/image_raw"][0].decoded
    assert (depth.width, depth.height, depth.encoding) == (176, 144, "16UC1")
    assert frame_id(depth) == "tof_optical_frame"
    d = depth_image_m(depth)
    valid = d[d > 0]
    assert 0.5 <= valid.min() and valid.max() <= 7.5
    assert 0.8 < (d > 0).mean() < 0.999  # dropouts exist but are a minority
    rgb = color_image(messages["/camera/color/image_raw/compressed"][0].decoded)
    assert rgb.shape == (480, 640, 3)
    scan = messages["/scan"][0].decoded
    assert len(scan.ranges) == 361
    if encoding == "ros2":
        assert scan.angle_min == pytest.approx(-np.pi / 2) and scan.angle_max == pytest.approx(np.pi / 2)
        assert scan.angle_increment == pytest.approx(np.radians(0.5))
    else:
        assert scan.start_angle == pytest.approx(-np.pi / 2) and scan.end_angle == pytest.approx(np.pi / 2)
    frames = {tf.child_frame_id for tf in messages["/tf_static"][0].decoded.transforms}
    assert frames == {"tof_link", "tof_optical_frame", "camera_link", "camera_color_optical_frame", "laser_link"}


@pytest.mark.parametrize("encoding", ["ros2", "foxglove"])
def test_stamps_are_capture_times_and_log_times_follow_them(encoding):
    messages = read_messages(make_log(encoding=encoding))
    for topic in ("/tof/depth/image_raw", "/camera/color/image_raw/compressed", "/scan"):
        stamps = np.array([stamp_ns(m.decoded) for m in messages[topic]])
        logs = np.array([m.log_time for m in messages[topic]])
        latency = logs - stamps
        assert np.all(np.diff(stamps) > 0)
        assert np.all(latency > 0) and np.all(latency < 60_000_000)  # a few ms of transport
        period = np.diff(stamps)
        assert period.std() > 0  # capture jitter, not a perfect clock
        assert stamps[0] >= 1_700_000_000 * 10**9  # a plausible epoch
    truth = messages["/voodoo/ground_truth"]
    depth_stamps = [stamp_ns(m.decoded) for m in messages["/tof/depth/image_raw"]]
    assert [m.decoded["timestamp_ns"] for m in truth] == depth_stamps
    assert [m.log_time for m in truth] == depth_stamps  # log time of truth = the depth frame's stamp


def test_ground_truth_channel_follows_the_contract():
    path = make_log()
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    channel = next(c for c in summary.channels.values() if c.topic == "/voodoo/ground_truth")
    schema = summary.schemas[channel.schema_id]
    assert (channel.message_encoding, schema.encoding, schema.name) == ("json", "jsonschema", "voodoo.GroundTruth")
    shipped = resources.files("voodoo_cli.schemas").joinpath("ground-truth.schema.json").read_bytes()
    assert schema.data == shipped
    for message in read_messages(path)["/voodoo/ground_truth"]:
        truth = message.decoded
        assert schema_errors(truth, "ground-truth") == []
        assert truth["frame_id"] == "base_link"
        assert truth["subject"] == {"height_m": 1.75, "girth_scale": 1.0, "motion": "wave", "yaw_deg": 0.0,
                                    "distance_m": 2.8}
        assert len(truth["joints"]) == 16


def test_ground_truth_schema_rejects_broken_messages():
    good = json.loads(next(iter(read_messages(make_log())["/voodoo/ground_truth"])).data)
    assert schema_errors(good, "ground-truth") == []
    bad = dict(good, joints=dict(good["joints"], l_knee=[1.0, 2.0]))
    assert schema_errors(bad, "ground-truth")
    bad = dict(good, joints=dict(good["joints"], nose=[0.0, 0.0, 0.0]))
    assert schema_errors(bad, "ground-truth")
    bad = {k: v for k, v in good.items() if k != "subject"}
    assert schema_errors(bad, "ground-truth")


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_chunks_are_compressed(compression):
    with open(make_log(compression=compression, duration_s=0.5), "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.chunk_indexes
    assert {c.compression for c in summary.chunk_indexes} == {compression}
    compressed = sum(c.compressed_size for c in summary.chunk_indexes)
    assert compressed < sum(c.uncompressed_size for c in summary.chunk_indexes)


@pytest.mark.parametrize("encoding", ["ros2", "foxglove"])
def test_point_cloud_depth_format(encoding):
    messages = read_messages(make_log(encoding=encoding, depth_format="cloud", duration_s=0.5))
    assert "/tof/depth/image_raw" not in messages and "/tof/depth/camera_info" not in messages
    cloud = messages["/tof/points"][0].decoded
    names = [f.name for f in cloud.fields]
    assert names == ["x", "y", "z", "intensity"]
    if encoding == "ros2":
        assert messages["/tof/points"][0].schema_name == "sensor_msgs/msg/PointCloud2"
        assert (cloud.height, cloud.width, cloud.point_step) == (144, 176, 16)
        xyz = np.frombuffer(cloud.data, "<f4").reshape(-1, 4)[:, :3]
        assert np.isnan(xyz[:, 2]).any()  # organized: invalid pixels are NaN
    else:
        assert messages["/tof/points"][0].schema_name == "foxglove.PointCloud"
        assert cloud.point_stride == 16 and all(f.type == 7 for f in cloud.fields)  # FLOAT32
        xyz = np.frombuffer(cloud.data, "<f4").reshape(-1, 4)[:, :3]
    z = xyz[np.isfinite(xyz[:, 2]), 2]
    assert 0.5 <= z.min() and z.max() <= 7.5


@pytest.mark.parametrize(("color_format", "topic", "schema"), [
    ("png", "/camera/color/image_raw/compressed", "sensor_msgs/msg/CompressedImage"),
    ("raw", "/camera/color/image_raw", "sensor_msgs/msg/Image"),
])
def test_color_formats(color_format, topic, schema):
    messages = read_messages(make_log(color_format=color_format, duration_s=0.5))
    message = messages[topic][0]
    assert message.schema_name == schema
    if color_format == "png":
        assert message.decoded.format == "png"
    else:
        assert message.decoded.encoding == "rgb8"
    assert color_image(message.decoded).shape == (480, 640, 3)


def test_small_tof_resolution():
    messages = read_messages(make_log(tof_resolution=(160, 124), duration_s=0.5))
    depth = messages["/tof/depth/image_raw"][0].decoded
    info = messages["/tof/depth/camera_info"][0].decoded
    assert (depth.width, depth.height) == (info.width, info.height) == (160, 124)
    # same field of view: about 43.6 degrees across
    assert np.degrees(2 * np.arctan(80 / info.k[0])) == pytest.approx(43.6, abs=0.1)


def test_ingest_reads_the_simulated_log():
    ingest = pytest.importorskip("voodoo_cli.ingest", reason="the ingest package is not available")
    if not hasattr(ingest, "open_log"):
        pytest.skip("voodoo_cli.ingest.open_log does not exist yet")
    reader = ingest.open_log(make_log())
    frames = list(reader.frames())
    assert len(frames) == 12
    assert reader.inventory.fixed_frame == "base_link"
