"""Small MCAP logs for the ingest tests, written with the real mcap writers in every ecosystem.

A scene: a robot `base_link` with a camera (`camera_link` -> `camera_optical_frame`, the standard
optical rotation) and a laser. The depth sensor sees a tiny 8x6 image at known depths; colour is an
8x6 image of known colour; the laser has a known set of valid and invalid beams. `expected_*`
functions give what ingest must return, computed independently of ingest's code.
"""

from __future__ import annotations

import base64
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

T0 = 1_700_000_000_000_000_000
MS = 1_000_000

W, H = 8, 6
FX, FY, CX, CY = 4.0, 5.0, 3.5, 2.5
CAMERA_XYZ = (0.1, 0.0, 1.2)
OPTICAL_Q_XYZW = (-0.5, 0.5, -0.5, 0.5)  # camera_link -> optical: z forward = x, x right = -y, y down = -z
LASER_XYZ = (0.2, 0.0, 0.3)
LASER_ANGLE_MIN, LASER_INC = -0.5, 0.25
LASER_RANGES = [1.0, 2.0, float("nan"), float("inf"), 0.01, 50.0, 3.0]
LASER_RANGE_MIN, LASER_RANGE_MAX = 0.05, 30.0
COLOR_RGB = (200, 120, 40)


def depth_m(frame: int) -> np.ndarray:
    """(H, W) depth of frame `frame`, metres; NaN marks invalid pixels (two of them)."""
    depth = 2.0 + 0.01 * frame + 0.05 * np.arange(W)[None, :] + 0.02 * np.arange(H)[:, None]
    depth[0, 0] = np.nan
    depth[H - 1, W - 1] = np.nan
    return depth


def optical_points(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Valid pixels as points in the optical frame (N, 3) and their (u, v) (N, 2)."""
    v, u = np.nonzero(np.isfinite(depth))
    z = depth[v, u]
    return np.column_stack([(u - CX) / FX * z, (v - CY) / FY * z, z]), np.column_stack([u, v])


def optical_to_base(points: np.ndarray) -> np.ndarray:
    """Optical-frame points to base_link: x = z_opt, y = -x_opt, z = -y_opt, plus the camera offset."""
    return np.column_stack([points[:, 2], -points[:, 0], -points[:, 1]]) + np.asarray(CAMERA_XYZ)


def expected_laser_base() -> np.ndarray:
    r = np.asarray(LASER_RANGES)
    a = LASER_ANGLE_MIN + LASER_INC * np.arange(r.size)
    ok = np.isfinite(r) & (r >= LASER_RANGE_MIN) & (r <= LASER_RANGE_MAX)
    return np.column_stack([r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok]), np.zeros(ok.sum())]) + np.asarray(LASER_XYZ)


def color_image(encoding: str) -> np.ndarray:
    rgb = np.zeros((H, W, 3), dtype=np.uint8)
    rgb[:] = COLOR_RGB
    rgb[0, :] = (0, 0, 0)  # a dark first row, to check orientation
    if encoding == "bgr8":
        return rgb[:, :, ::-1].copy()
    if encoding == "mono8":
        return rgb[:, :, :1].copy()
    return rgb


# ----------------------------------------------------------------------------------------- packed clouds

_NP = {"f4": 7, "f8": 8, "u1": 2, "i1": 1, "u2": 4, "i2": 3, "u4": 6, "i4": 5}  # numpy -> ROS datatype code
_NP_FOXGLOVE = {"f4": 7, "f8": 8, "u1": 1, "i1": 2, "u2": 3, "i2": 4, "u4": 5, "i4": 6}


@dataclass(frozen=True)
class Layout:
    """A point layout: field (name, numpy type, offset), point_step, byte order, row padding bytes."""

    fields: tuple[tuple[str, str, int], ...]
    point_step: int
    big_endian: bool = False
    row_padding: int = 0


XYZ = Layout((("x", "f4", 0), ("y", "f4", 4), ("z", "f4", 8)), 12)
PADDED = Layout((("x", "f4", 0), ("y", "f4", 4), ("z", "f4", 8), ("intensity", "f4", 16)), 32, row_padding=7)
ZYX_DOUBLE = Layout((("rgb", "u4", 0), ("z", "f8", 4), ("y", "f8", 12), ("x", "f8", 20), ("ring", "u2", 28)), 31)
BIG = Layout((("x", "f4", 0), ("y", "f4", 4), ("z", "f4", 8), ("t", "u4", 12)), 16, big_endian=True)


def pack_points(points: np.ndarray, layout: Layout) -> tuple[bytes, int]:
    """Pack (H, W, 3) points with `layout`; returns (data, row_step). Other fields get arbitrary values."""
    height, width = points.shape[:2]
    order = ">" if layout.big_endian else "<"
    dtype = np.dtype({"names": [f[0] for f in layout.fields], "formats": [order + f[1] for f in layout.fields],
                      "offsets": [f[2] for f in layout.fields], "itemsize": layout.point_step})
    records = np.zeros((height, width), dtype=dtype)
    for axis, name in enumerate("xyz"):
        if name in dtype.names:
            records[name] = points[:, :, axis]
    for name, kind, _ in layout.fields:
        if name not in "xyz":
            records[name] = np.arange(height * width).reshape(height, width).astype(kind) % 200
    row_step = width * layout.point_step + layout.row_padding
    rows = bytearray()
    for row in range(height):
        rows += records[row].tobytes() + b"\xab" * layout.row_padding
    return bytes(rows), row_step


def ros_point_fields(layout: Layout) -> list[dict]:
    return [{"name": n, "offset": o, "datatype": _NP[k], "count": 1} for n, k, o in layout.fields]


# ----------------------------------------------------------------------------------------- ROS 2 (cdr)

def ros2_header(stamp_ns: int, frame: str) -> dict:
    return {"stamp": {"sec": stamp_ns // 1_000_000_000, "nanosec": stamp_ns % 1_000_000_000}, "frame_id": frame}


class Ros2Log:
    """A ROS 2 MCAP log: `write(topic, schema_name, message_dict, log_time_ns)`."""

    def __init__(self, path: Path, *, chunk_size: int = 1024 * 1024) -> None:
        from mcap_ros2.writer import Writer

        from voodoo_cli.ingest.msgdefs import ROS2_MSGDEFS

        self._stream = open(path, "wb")
        self._writer = Writer(self._stream, chunk_size=chunk_size)
        self._defs = ROS2_MSGDEFS
        self._schemas: dict[str, object] = {}

    def write(self, topic: str, schema_name: str, message: dict, log_time_ns: int) -> None:
        schema = self._schemas.get(schema_name)
        if schema is None:
            schema = self._schemas[schema_name] = self._writer.register_msgdef(schema_name, self._defs[schema_name])
        self._writer.write_message(topic, schema, message, log_time=log_time_ns, publish_time=log_time_ns)

    def close(self) -> None:
        self._writer.finish()
        self._stream.close()

    def __enter__(self) -> Ros2Log:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def ros2_cloud(stamp_ns: int, frame: str, points: np.ndarray, layout: Layout = XYZ) -> dict:
    data, row_step = pack_points(points, layout)
    return {"header": ros2_header(stamp_ns, frame), "height": points.shape[0], "width": points.shape[1],
            "fields": ros_point_fields(layout), "is_bigendian": layout.big_endian, "point_step": layout.point_step,
            "row_step": row_step, "data": data, "is_dense": False}


def ros2_image(stamp_ns: int, frame: str, array: np.ndarray, encoding: str, *, step_padding: int = 0) -> dict:
    height, width = array.shape[:2]
    row = array.reshape(height, -1).view(np.uint8).reshape(height, -1)
    padded = np.concatenate([row, np.full((height, step_padding), 7, np.uint8)], axis=1) if step_padding else row
    return {"header": ros2_header(stamp_ns, frame), "height": height, "width": width, "encoding": encoding,
            "is_bigendian": 0, "step": padded.shape[1], "data": padded.tobytes()}


def encode_image(rgb: np.ndarray, fmt: str) -> bytes:
    import cv2

    ok, buffer = cv2.imencode("." + ("jpg" if fmt == "jpeg" else fmt), np.ascontiguousarray(rgb[:, :, ::-1]))
    assert ok
    return buffer.tobytes()


def ros2_compressed(stamp_ns: int, frame: str, rgb: np.ndarray, fmt: str) -> dict:
    return {"header": ros2_header(stamp_ns, frame), "format": fmt, "data": encode_image(rgb, fmt)}


def ros2_camera_info(stamp_ns: int, frame: str, *, width: int = W, height: int = H, D: tuple = ()) -> dict:
    return {"header": ros2_header(stamp_ns, frame), "height": height, "width": width,
            "distortion_model": "plumb_bob", "d": list(D), "k": [FX, 0, CX, 0, FY, CY, 0, 0, 1],
            "r": [1, 0, 0, 0, 1, 0, 0, 0, 1], "p": [FX, 0, CX, 0, 0, FY, CY, 0, 0, 0, 1, 0],
            "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}}


def ros2_scan(stamp_ns: int, frame: str, ranges: list[float] = LASER_RANGES, *, angle_min: float = LASER_ANGLE_MIN,
              increment: float = LASER_INC) -> dict:
    return {"header": ros2_header(stamp_ns, frame), "angle_min": angle_min,
            "angle_max": angle_min + increment * (len(ranges) - 1), "angle_increment": increment,
            "time_increment": 0.0, "scan_time": 0.05, "range_min": LASER_RANGE_MIN, "range_max": LASER_RANGE_MAX,
            "ranges": list(ranges), "intensities": []}


def ros2_tf(transforms: list[tuple[int, str, str, tuple, tuple]]) -> dict:
    """transforms: (stamp_ns, parent, child, xyz, q_xyzw)."""
    return {"transforms": [
        {"header": ros2_header(stamp, parent), "child_frame_id": child,
         "transform": {"translation": dict(zip("xyz", xyz)), "rotation": dict(zip("xyzw", q))}}
        for stamp, parent, child, xyz, q in transforms]}


RIG = [("base_link", "camera_link", CAMERA_XYZ, (0.0, 0.0, 0.0, 1.0)),
       ("camera_link", "camera_optical_frame", (0.0, 0.0, 0.0), OPTICAL_Q_XYZW),
       ("base_link", "laser", LASER_XYZ, (0.0, 0.0, 0.0, 1.0))]


@dataclass(frozen=True)
class Scene:
    """How a scene log was written (for the assertions)."""

    path: Path
    frames: int
    depth_stamps: tuple[int, ...]
    color_stamps: tuple[int, ...]
    laser_stamps: tuple[int, ...]


def depth_stamp(i: int) -> int:
    return T0 + i * 100 * MS


def write_ros2_scene(path: Path, *, depth: str = "image16", color: str | None = "rgb8", laser: bool = True,
                     tf: bool = True, frames: int = 5, calibration_from: int = 0, extra: Callable | None = None,
                     chunk_size: int = 1024 * 1024) -> Scene:
    """A ROS 2 log: depth at 10 Hz (`image16`, `image32`, `cloud`, `both`), colour 10 ms after each depth
    frame (`rgb8`, `bgr8`, `mono8`, `jpeg`, `png`, `both` = rgb8 + jpeg), laser at 20 Hz, rig on /tf_static.
    Calibrations start with depth frame `calibration_from`."""
    optical = "camera_optical_frame"
    color_stamps, laser_stamps = [], []
    with Ros2Log(path, chunk_size=chunk_size) as log:
        if tf:
            log.write("/tf_static", "tf2_msgs/msg/TFMessage",
                      ros2_tf([(T0 - 10**9, p, c, xyz, q) for p, c, xyz, q in RIG]), T0 - 10**9)
        for k in range(2 * frames + 1):
            if laser:
                stamp = T0 - 45 * MS + k * 50 * MS
                laser_stamps.append(stamp)
                log.write("/scan", "sensor_msgs/msg/LaserScan", ros2_scan(stamp, "laser"), stamp + 1 * MS)
            i = k // 2
            if k % 2 or i >= frames:
                continue
            stamp = depth_stamp(i)
            d = depth_m(i)
            if i >= calibration_from:
                log.write("/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo", ros2_camera_info(stamp, optical),
                          stamp)
                log.write("/camera/color/camera_info", "sensor_msgs/msg/CameraInfo", ros2_camera_info(stamp, optical),
                          stamp)
            if depth in ("image16", "both"):
                mm = np.nan_to_num(d * 1000.0, nan=0.0).round().astype("<u2")
                log.write("/camera/depth/image_raw", "sensor_msgs/msg/Image", ros2_image(stamp, optical, mm, "16UC1"),
                          stamp + 2 * MS)
            if depth == "image32":
                log.write("/camera/depth/image_raw", "sensor_msgs/msg/Image",
                          ros2_image(stamp, optical, d.astype("<f4"), "32FC1"), stamp + 2 * MS)
            if depth in ("cloud", "both"):
                pts = np.full((H, W, 3), np.nan)
                p, uv = optical_points(d)
                pts[uv[:, 1], uv[:, 0]] = p
                log.write("/camera/depth/points", "sensor_msgs/msg/PointCloud2", ros2_cloud(stamp, optical, pts),
                          stamp + 3 * MS)
            cstamp = stamp + 10 * MS
            if color in ("rgb8", "bgr8", "mono8", "both"):
                enc = "rgb8" if color == "both" else color
                log.write("/camera/color/image_raw", "sensor_msgs/msg/Image",
                          ros2_image(cstamp, optical, color_image(enc), enc), cstamp + 2 * MS)
                color_stamps.append(cstamp)
            if color in ("jpeg", "png", "both"):
                fmt = "jpeg" if color == "both" else color
                log.write("/camera/color/image_raw/compressed", "sensor_msgs/msg/CompressedImage",
                          ros2_compressed(cstamp, optical, color_image("rgb8"), fmt), cstamp + 2 * MS)
                if color != "both":
                    color_stamps.append(cstamp)
            if extra is not None:
                extra(log, i, stamp)
    return Scene(path, frames, tuple(depth_stamp(i) for i in range(frames)), tuple(color_stamps), tuple(laser_stamps))


# ----------------------------------------------------------------------------------------- Foxglove

def _pb_time(message: object, stamp_ns: int) -> None:
    message.timestamp.seconds = stamp_ns // 1_000_000_000
    message.timestamp.nanos = stamp_ns % 1_000_000_000


def write_foxglove_protobuf_scene(path: Path, *, depth: str = "image16", frames: int = 5,
                                  cloud_pose_z: float = 0.0) -> Scene:
    """The scene through foxglove_schemas_protobuf: FrameTransforms on /tf (published once), RawImage 16UC1 or
    PointCloud depth, CameraCalibration, CompressedImage jpeg colour, LaserScan (start/end angles)."""
    from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from foxglove_schemas_protobuf.LaserScan_pb2 import LaserScan
    from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
    from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
    from mcap_protobuf.writer import Writer

    optical = "camera_optical_frame"
    color_stamps, laser_stamps = [], []
    with open(path, "wb") as stream, Writer(stream) as writer:
        tf = FrameTransforms()
        for parent, child, xyz, q in RIG:
            t = tf.transforms.add()
            _pb_time(t, T0 - 10**9)
            t.parent_frame_id, t.child_frame_id = parent, child
            t.translation.x, t.translation.y, t.translation.z = xyz
            t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w = q
        writer.write_message("/tf", tf, log_time=T0 - 10**9, publish_time=T0 - 10**9)
        for k in range(2 * frames + 1):
            stamp = T0 - 45 * MS + k * 50 * MS
            scan = LaserScan(frame_id="laser", start_angle=LASER_ANGLE_MIN,
                             end_angle=LASER_ANGLE_MIN + LASER_INC * (len(LASER_RANGES) - 1))
            _pb_time(scan, stamp)
            # Foxglove has no range limits: give the invalid ones as NaN/inf/0 only.
            scan.ranges.extend([1.0, 2.0, float("nan"), float("inf"), 0.0, 3.5, 3.0])
            writer.write_message("/scan", scan, log_time=stamp + MS, publish_time=stamp + MS)
            laser_stamps.append(stamp)
            i = k // 2
            if k % 2 or i >= frames:
                continue
            stamp = depth_stamp(i)
            d = depth_m(i)
            calib = CameraCalibration(frame_id=optical, width=W, height=H, distortion_model="plumb_bob",
                                      K=[FX, 0, CX, 0, FY, CY, 0, 0, 1])
            _pb_time(calib, stamp)
            writer.write_message("/camera/calibration", calib, log_time=stamp, publish_time=stamp)
            if depth == "image16":
                mm = np.nan_to_num(d * 1000.0, nan=0.0).round().astype("<u2")
                image = RawImage(frame_id=optical, width=W, height=H, encoding="16UC1", step=W * 2, data=mm.tobytes())
                _pb_time(image, stamp)
                writer.write_message("/camera/depth", image, log_time=stamp + 2 * MS, publish_time=stamp)
            else:
                p, _ = optical_points(d)
                p = p - np.array([0.0, 0.0, cloud_pose_z])  # the cloud's pose adds it back
                data, _ = pack_points(p[None, :, :], XYZ)
                cloud = PointCloud(frame_id=optical, point_stride=12, data=data)
                cloud.pose.position.z = cloud_pose_z
                cloud.pose.orientation.w = 1.0
                for name, offset in (("x", 0), ("y", 4), ("z", 8)):
                    cloud.fields.add(name=name, offset=offset, type=PackedElementField.FLOAT32)
                _pb_time(cloud, stamp)
                writer.write_message("/camera/points", cloud, log_time=stamp + 2 * MS, publish_time=stamp)
            cstamp = stamp + 10 * MS
            jpeg = CompressedImage(frame_id=optical, format="jpeg", data=encode_image(color_image("rgb8"), "jpeg"))
            _pb_time(jpeg, cstamp)
            writer.write_message("/camera/image", jpeg, log_time=cstamp + MS, publish_time=cstamp)
            color_stamps.append(cstamp)
    return Scene(path, frames, tuple(depth_stamp(i) for i in range(frames)), tuple(color_stamps), tuple(laser_stamps))


def _json_time(stamp_ns: int) -> dict:
    return {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000}


def write_foxglove_json_scene(path: Path, *, frames: int = 3) -> Scene:
    """Foxglove JSON: FrameTransform per edge, PointCloud (base64 data), RawImage rgb8, calibration, LaserScan."""
    from mcap.writer import Writer

    optical = "camera_optical_frame"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="voodoo tests")
        ids = {}
        for name in ("foxglove.FrameTransform", "foxglove.PointCloud", "foxglove.RawImage",
                     "foxglove.CameraCalibration", "foxglove.LaserScan"):
            ids[name] = writer.register_schema(name, "jsonschema", json.dumps({"type": "object"}).encode())
        channels = {topic: writer.register_channel(topic, "json", ids[name]) for topic, name in [
            ("/tf", "foxglove.FrameTransform"), ("/points", "foxglove.PointCloud"), ("/image", "foxglove.RawImage"),
            ("/calibration", "foxglove.CameraCalibration"), ("/scan", "foxglove.LaserScan")]}

        def put(topic: str, obj: dict, log_time: int) -> None:
            writer.add_message(channels[topic], log_time, json.dumps(obj).encode(), log_time)

        for parent, child, xyz, q in RIG:
            put("/tf", {"timestamp": _json_time(T0 - 10**9), "parent_frame_id": parent, "child_frame_id": child,
                        "translation": dict(zip("xyz", xyz)), "rotation": dict(zip("xyzw", q))}, T0 - 10**9)
        for i in range(frames):
            stamp = depth_stamp(i)
            p, _ = optical_points(depth_m(i))
            data, _ = pack_points(p[None, :, :], XYZ)
            fields = [{"name": n, "offset": o, "type": 7} for n, _, o in XYZ.fields]
            put("/calibration", {"timestamp": _json_time(stamp), "frame_id": optical, "width": W, "height": H,
                                 "distortion_model": "", "D": [], "K": [FX, 0, CX, 0, FY, CY, 0, 0, 1]}, stamp)
            put("/points", {"timestamp": _json_time(stamp), "frame_id": optical, "point_stride": 12,
                            "fields": fields, "data": base64.b64encode(data).decode()}, stamp + MS)
            rgb = color_image("rgb8")
            put("/image", {"timestamp": _json_time(stamp + 10 * MS), "frame_id": optical, "width": W, "height": H,
                           "encoding": "rgb8", "step": 3 * W, "data": base64.b64encode(rgb.tobytes()).decode()},
                stamp + 11 * MS)
            put("/scan", {"timestamp": _json_time(stamp + 5 * MS), "frame_id": "laser", "start_angle": -0.5,
                          "end_angle": 1.0, "ranges": [1.0, 2.0, 3.0, 0.0]}, stamp + 6 * MS)
        writer.finish()
    stamps = tuple(depth_stamp(i) for i in range(frames))
    return Scene(path, frames, stamps, tuple(s + 10 * MS for s in stamps), tuple(s + 5 * MS for s in stamps))


# ----------------------------------------------------------------------------------------- ROS 1

ROS1_HEADER = "uint32 seq\ntime stamp\nstring frame_id"
ROS1_POINTCLOUD2 = (
    "Header header\nuint32 height\nuint32 width\nPointField[] fields\nbool is_bigendian\nuint32 point_step\n"
    "uint32 row_step\nuint8[] data\nbool is_dense\n" + "=" * 80 + "\nMSG: std_msgs/Header\n" + ROS1_HEADER + "\n"
    + "=" * 80 + "\nMSG: sensor_msgs/PointField\nuint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\n"
    "uint8 INT32=5\nuint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\nstring name\nuint32 offset\nuint8 datatype\n"
    "uint32 count\n"
)


def write_ros1_cloud_log(path: Path, *, frames: int = 3, layout: Layout = PADDED) -> Scene:
    """ROS 1 (profile ros1, `sensor_msgs/PointCloud2`), no TF: points stay in the cloud's frame."""
    from mcap_ros1._vendor.genpy import Time
    from mcap_ros1._vendor.genpy.dynamic import generate_dynamic
    from mcap_ros1.writer import Writer

    types = generate_dynamic("sensor_msgs/PointCloud2", ROS1_POINTCLOUD2)
    cloud_type, field_type = types["sensor_msgs/PointCloud2"], types["sensor_msgs/PointField"]
    with open(path, "wb") as stream:
        writer = Writer(stream)
        for i in range(frames):
            stamp = depth_stamp(i)
            p, _ = optical_points(depth_m(i))
            data, row_step = pack_points(p[None, :, :], layout)
            msg = cloud_type()
            msg.header.stamp = Time(stamp // 1_000_000_000, stamp % 1_000_000_000)
            msg.header.frame_id = "tof_link"
            msg.height, msg.width = 1, p.shape[0]
            msg.fields = [field_type(name=n, offset=o, datatype=_NP[k], count=1) for n, k, o in layout.fields]
            msg.is_bigendian, msg.point_step = layout.big_endian, layout.point_step
            msg.row_step, msg.data = row_step, data
            writer.write_message("/tof/points", msg, log_time=stamp + MS)
        writer.finish()
    return Scene(path, frames, tuple(depth_stamp(i) for i in range(frames)), (), ())
