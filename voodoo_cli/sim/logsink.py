"""Write the simulated sensor messages with the mcap writers, in ROS 2 or Foxglove encoding.

`Ros2Sink` uses `mcap_ros2.writer.Writer` with the `.msg` definitions of `sim/msgdefs.py` (CDR);
`FoxgloveSink` uses `mcap_protobuf.writer.Writer` with `foxglove_schemas_protobuf`. Both write the
ground truth channel of docs/contracts.md (`/voodoo/ground_truth`, JSON with a JSON Schema) through
the same underlying `mcap.writer.Writer`, because the typed writers only know their own encoding.
Chunks are always compressed (zstd or lz4).
"""

from __future__ import annotations

import json
from collections import Counter
from importlib import resources
from typing import IO, Any

import numpy as np

from voodoo_cli.ingest.msgdefs import ros2_msgdef
from voodoo_cli.sim.rig import CameraModel, LaserModel, StaticTransform

__all__ = ["TOPICS", "TRUTH_SCHEMA_NAME", "TRUTH_TOPIC", "FoxgloveSink", "LogSink", "Ros2Sink", "open_sink"]

TRUTH_TOPIC = "/voodoo/ground_truth"
TRUTH_SCHEMA_NAME = "voodoo.GroundTruth"
TOPICS = {
    "depth_image": "/tof/depth/image_raw",
    "depth_info": "/tof/depth/camera_info",
    "points": "/tof/points",
    "color_compressed": "/camera/color/image_raw/compressed",
    "color_raw": "/camera/color/image_raw",
    "color_info": "/camera/color/camera_info",
    "scan": "/scan",
    "tf_static": "/tf_static",
}


def _compression(name: str):
    from mcap.writer import CompressionType

    return {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}[name]


def _truth_schema_bytes() -> bytes:
    return resources.files("voodoo_cli.schemas").joinpath("ground-truth.schema.json").read_bytes()


class LogSink:
    """Common part: message counts per topic and the JSON ground-truth channel on the raw writer."""

    def __init__(self, raw_writer) -> None:
        self._raw = raw_writer
        self.counts: Counter[str] = Counter()
        self._truth_channel: int | None = None

    def write_truth(self, log_ns: int, truth: dict[str, Any]) -> None:
        if self._truth_channel is None:
            schema_id = self._raw.register_schema(TRUTH_SCHEMA_NAME, "jsonschema", _truth_schema_bytes())
            self._truth_channel = self._raw.register_channel(TRUTH_TOPIC, "json", schema_id)
        data = json.dumps(truth, separators=(",", ":")).encode()
        self._raw.add_message(self._truth_channel, log_time=log_ns, data=data, publish_time=log_ns,
                              sequence=self.counts[TRUTH_TOPIC])
        self.counts[TRUTH_TOPIC] += 1

    def finish(self) -> None:
        raise NotImplementedError


def _ros_time(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


class Ros2Sink(LogSink):
    """ROS 2 CDR messages (sensor_msgs, tf2_msgs) as `ros2 bag record` would store them."""

    def __init__(self, stream: IO[bytes], compression: str) -> None:
        from mcap_ros2.writer import Writer

        self._writer = Writer(stream, compression=_compression(compression))
        # The ROS 2 writer wraps an mcap.writer.Writer; the JSON truth channel goes on it directly.
        super().__init__(self._writer._writer)
        self._schemas: dict[str, Any] = {}

    def _write(self, topic: str, datatype: str, message: dict, stamp_ns: int, log_ns: int) -> None:
        schema = self._schemas.get(datatype)
        if schema is None:
            schema = self._schemas[datatype] = self._writer.register_msgdef(datatype, ros2_msgdef(datatype))
        self._writer.write_message(topic, schema, message, log_time=log_ns, publish_time=stamp_ns,
                                   sequence=self.counts[topic])
        self.counts[topic] += 1

    @staticmethod
    def _header(stamp_ns: int, frame_id: str) -> dict:
        return {"stamp": _ros_time(stamp_ns), "frame_id": frame_id}

    def write_tf_static(self, stamp_ns: int, log_ns: int, transforms: tuple[StaticTransform, ...]) -> None:
        items = []
        for tf in transforms:
            x, y, z = tf.translation_xyz
            qx, qy, qz, qw = tf.q_xyzw
            items.append({"header": self._header(stamp_ns, tf.parent_frame), "child_frame_id": tf.child_frame,
                          "transform": {"translation": {"x": x, "y": y, "z": z},
                                        "rotation": {"x": qx, "y": qy, "z": qz, "w": qw}}})
        self._write(TOPICS["tf_static"], "tf2_msgs/msg/TFMessage", {"transforms": items}, stamp_ns, log_ns)

    def write_camera_info(self, topic: str, camera: CameraModel, stamp_ns: int, log_ns: int) -> None:
        message = {
            "header": self._header(stamp_ns, camera.frame_id), "height": camera.height, "width": camera.width,
            "distortion_model": "plumb_bob", "d": [0.0] * 5, "k": camera.K.ravel().tolist(),
            "r": np.eye(3).ravel().tolist(), "p": camera.P.ravel().tolist(), "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
        }
        self._write(topic, "sensor_msgs/msg/CameraInfo", message, stamp_ns, log_ns)

    def write_image(self, topic: str, frame_id: str, image: np.ndarray, encoding: str, stamp_ns: int,
                    log_ns: int) -> None:
        height, width = image.shape[:2]
        message = {"header": self._header(stamp_ns, frame_id), "height": height, "width": width,
                   "encoding": encoding, "is_bigendian": 0, "step": image.strides[0],
                   "data": np.ascontiguousarray(image).astype(image.dtype.newbyteorder("<"), copy=False).tobytes()}
        self._write(topic, "sensor_msgs/msg/Image", message, stamp_ns, log_ns)

    def write_compressed(self, topic: str, frame_id: str, fmt: str, data: bytes, stamp_ns: int, log_ns: int) -> None:
        message = {"header": self._header(stamp_ns, frame_id), "format": fmt, "data": data}
        self._write(topic, "sensor_msgs/msg/CompressedImage", message, stamp_ns, log_ns)

    def write_points(self, topic: str, frame_id: str, xyzi: np.ndarray, stamp_ns: int, log_ns: int) -> None:
        """An organized cloud: `xyzi` (H, W, 4) float32 x, y, z, intensity; NaN xyz where invalid."""
        height, width = xyzi.shape[:2]
        fields = [{"name": n, "offset": 4 * k, "datatype": 7, "count": 1} for k, n in enumerate("xyz")]
        fields.append({"name": "intensity", "offset": 12, "datatype": 7, "count": 1})
        message = {"header": self._header(stamp_ns, frame_id), "height": height, "width": width, "fields": fields,
                   "is_bigendian": False, "point_step": 16, "row_step": 16 * width,
                   "data": np.ascontiguousarray(xyzi, dtype="<f4").tobytes(), "is_dense": False}
        self._write(topic, "sensor_msgs/msg/PointCloud2", message, stamp_ns, log_ns)

    def write_scan(self, laser: LaserModel, ranges: np.ndarray, intensities: np.ndarray, scan_time_s: float,
                   stamp_ns: int, log_ns: int) -> None:
        angles = laser.angles_rad
        message = {"header": self._header(stamp_ns, laser.frame_id), "angle_min": float(angles[0]),
                   "angle_max": float(angles[-1]), "angle_increment": float(angles[1] - angles[0]),
                   "time_increment": float(laser.scan_period_s / 720.0), "scan_time": float(scan_time_s),
                   "range_min": laser.range_min_m, "range_max": laser.range_max_m,
                   "ranges": ranges.tolist(), "intensities": intensities.tolist()}
        self._write(TOPICS["scan"], "sensor_msgs/msg/LaserScan", message, stamp_ns, log_ns)

    def finish(self) -> None:
        self._writer.finish()


class FoxgloveSink(LogSink):
    """Foxglove protobuf messages (foxglove.RawImage, CompressedImage, CameraCalibration, PointCloud,
    LaserScan, FrameTransforms), as the Foxglove SDK writes them."""

    def __init__(self, stream: IO[bytes], compression: str) -> None:
        from mcap_protobuf.writer import Writer

        self._writer = Writer(stream, compression=_compression(compression))
        # The protobuf writer wraps an mcap.writer.Writer; the JSON truth channel goes on it directly.
        super().__init__(self._writer._writer)

    def _write(self, topic: str, message, stamp_ns: int, log_ns: int) -> None:
        self._writer.write_message(topic, message, log_time=log_ns, publish_time=stamp_ns,
                                   sequence=self.counts[topic])
        self.counts[topic] += 1

    @staticmethod
    def _stamp(message, stamp_ns: int) -> None:
        message.timestamp.FromNanoseconds(stamp_ns)

    def write_tf_static(self, stamp_ns: int, log_ns: int, transforms: tuple[StaticTransform, ...]) -> None:
        from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

        message = FrameTransforms()
        for tf in transforms:
            item = message.transforms.add()
            self._stamp(item, stamp_ns)
            item.parent_frame_id, item.child_frame_id = tf.parent_frame, tf.child_frame
            item.translation.x, item.translation.y, item.translation.z = tf.translation_xyz
            item.rotation.x, item.rotation.y, item.rotation.z, item.rotation.w = tf.q_xyzw
        self._write(TOPICS["tf_static"], message, stamp_ns, log_ns)

    def write_camera_info(self, topic: str, camera: CameraModel, stamp_ns: int, log_ns: int) -> None:
        from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration

        message = CameraCalibration(frame_id=camera.frame_id, width=camera.width, height=camera.height,
                                    distortion_model="plumb_bob", D=[0.0] * 5, K=camera.K.ravel().tolist(),
                                    R=np.eye(3).ravel().tolist(), P=camera.P.ravel().tolist())
        self._stamp(message, stamp_ns)
        self._write(topic, message, stamp_ns, log_ns)

    def write_image(self, topic: str, frame_id: str, image: np.ndarray, encoding: str, stamp_ns: int,
                    log_ns: int) -> None:
        from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

        height, width = image.shape[:2]
        data = np.ascontiguousarray(image).astype(image.dtype.newbyteorder("<"), copy=False).tobytes()
        message = RawImage(frame_id=frame_id, width=width, height=height, encoding=encoding,
                           step=image.strides[0], data=data)
        self._stamp(message, stamp_ns)
        self._write(topic, message, stamp_ns, log_ns)

    def write_compressed(self, topic: str, frame_id: str, fmt: str, data: bytes, stamp_ns: int, log_ns: int) -> None:
        from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

        message = CompressedImage(frame_id=frame_id, format=fmt, data=data)
        self._stamp(message, stamp_ns)
        self._write(topic, message, stamp_ns, log_ns)

    def write_points(self, topic: str, frame_id: str, xyzi: np.ndarray, stamp_ns: int, log_ns: int) -> None:
        """foxglove.PointCloud has no rows: only the valid points are written (x, y, z, intensity float32)."""
        from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
        from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud

        flat = xyzi.reshape(-1, 4)
        flat = flat[np.isfinite(flat[:, 2])]
        f32 = PackedElementField.NumericType.FLOAT32
        fields = [PackedElementField(name=n, offset=4 * k, type=f32) for k, n in enumerate(("x", "y", "z",
                                                                                              "intensity"))]
        message = PointCloud(frame_id=frame_id, point_stride=16, fields=fields,
                             data=np.ascontiguousarray(flat, dtype="<f4").tobytes())
        message.pose.orientation.w = 1.0
        self._stamp(message, stamp_ns)
        self._write(topic, message, stamp_ns, log_ns)

    def write_scan(self, laser: LaserModel, ranges: np.ndarray, intensities: np.ndarray, scan_time_s: float,
                   stamp_ns: int, log_ns: int) -> None:
        from foxglove_schemas_protobuf.LaserScan_pb2 import LaserScan

        message = LaserScan(frame_id=laser.frame_id, start_angle=float(laser.angles_rad[0]),
                            end_angle=float(laser.angles_rad[-1]), ranges=ranges.tolist(),
                            intensities=intensities.tolist())
        message.pose.orientation.w = 1.0
        self._stamp(message, stamp_ns)
        self._write(TOPICS["scan"], message, stamp_ns, log_ns)

    def finish(self) -> None:
        self._writer.finish()


def open_sink(encoding: str, stream: IO[bytes], compression: str) -> Ros2Sink | FoxgloveSink:
    """The sink for `encoding` (`ros2` or `foxglove`) writing to the binary `stream`."""
    return {"ros2": Ros2Sink, "foxglove": FoxgloveSink}[encoding](stream, compression)
