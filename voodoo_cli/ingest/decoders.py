"""From an MCAP message to one of the shapes in `messages.py`, chosen from a look-up table.

Bytes on the wire are decoded by the existing libraries (CDR by `mcap_ros2`, ROS 1 by
`mcap_ros1`, protobuf by `mcap_protobuf`, JSON by the standard library); this module only reads
fields out of their objects. The table `DECODERS` is keyed by (message encoding, schema name) and
gives the message kind and the function that normalises the decoded object. Field access goes
through `_get`, which reads an attribute or a dict key under any of its spellings (ROS 2 `k`,
ROS 1 `K`; `nanosec`, `nsecs`, `nanos`, `nsec`), so one normaliser serves every encoding of a family.
"""

from __future__ import annotations

import base64
import json
from collections.abc import Callable
from typing import Any

import numpy as np

from voodoo_cli.ingest.messages import (
    CalibrationMessage,
    CloudMessage,
    CompressedImageMessage,
    DecodeProblem,
    FieldSpec,
    ImageMessage,
    ScanMessage,
    TransformSample,
    TransformsMessage,
)
from voodoo_cli.ingest.types import CameraIntrinsics, TruthFrame

__all__ = [
    "CALIBRATION",
    "CLOUD",
    "COMPRESSED_IMAGE",
    "DECODERS",
    "IMAGE",
    "SCAN",
    "TRANSFORMS",
    "TRUTH",
    "TRUTH_SCHEMA",
    "MessageDecoder",
    "decoder_factories",
    "kind_of",
    "make_payload_decoder",
    "normalise",
]

CLOUD = "cloud"
IMAGE = "image"
COMPRESSED_IMAGE = "compressed_image"
CALIBRATION = "calibration"
SCAN = "scan"
TRANSFORMS = "transforms"
TRUTH = "truth"

TRUTH_SCHEMA = "voodoo.GroundTruth"

_MISSING = object()

# numpy dtypes of the point-field type codes. ROS and Foxglove number them differently:
# ROS sensor_msgs/PointField: INT8=1 UINT8=2 INT16=3 UINT16=4 INT32=5 UINT32=6 FLOAT32=7 FLOAT64=8;
# foxglove.PackedElementField: UINT8=1 INT8=2 UINT16=3 INT16=4 UINT32=5 INT32=6 FLOAT32=7 FLOAT64=8.
_ROS_POINT_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
_FOXGLOVE_POINT_TYPES = {1: "u1", 2: "i1", 3: "u2", 4: "i2", 5: "u4", 6: "i4", 7: "f4", 8: "f8"}
_FOXGLOVE_TYPE_NAMES = {"UINT8": 1, "INT8": 2, "UINT16": 3, "INT16": 4, "UINT32": 5, "INT32": 6, "FLOAT32": 7,
                        "FLOAT64": 8}


def _get(obj: Any, *names: str, default: Any = _MISSING) -> Any:
    """The first of `names` present on `obj` (attribute or dict key)."""
    for name in names:
        if isinstance(obj, dict):
            if name in obj:
                return obj[name]
            camel = _camel(name)  # protobuf's own JSON mapping spells fields in camelCase
            if camel in obj:
                return obj[camel]
        elif hasattr(obj, name):
            return getattr(obj, name)
    if default is _MISSING:
        raise DecodeProblem(f"message has no field {names[0]!r}")
    return default


def _camel(name: str) -> str:
    head, *rest = name.split("_")
    return head + "".join(part[:1].upper() + part[1:] for part in rest)


def _rfc3339_ns(text: str) -> int:
    """Nanoseconds of an RFC 3339 time ("2024-01-01T00:00:05.123456789Z", protobuf's JSON Timestamp)."""
    import datetime as dt

    body, _, zone = text.rstrip("Z").partition("+")
    seconds_part, _, fraction = body.partition(".")
    base = dt.datetime.fromisoformat(seconds_part).replace(tzinfo=dt.timezone.utc)
    if zone:
        raise DecodeProblem(f"timestamp {text!r} is not in UTC")
    return int(base.timestamp()) * 1_000_000_000 + int((fraction + "000000000")[:9])


def _bytes(value: Any) -> bytes:
    """A byte payload from whatever the decoder gave: bytes, a list of ints, or base64 text (JSON)."""
    if isinstance(value, bytes):
        return value
    if isinstance(value, (bytearray, memoryview)):
        return bytes(value)
    if isinstance(value, str):
        return base64.b64decode(value)
    if isinstance(value, np.ndarray):
        return value.astype(np.uint8, copy=False).tobytes()
    return bytes(value)


def _time_ns(stamp: Any) -> int:
    """Integer nanoseconds of a ROS 2 / ROS 1 / protobuf / JSON time value."""
    if stamp is None:
        return 0
    if isinstance(stamp, str):
        return _rfc3339_ns(stamp)
    if hasattr(stamp, "to_nsec"):  # genpy (ROS 1)
        return int(stamp.to_nsec())
    sec = _get(stamp, "sec", "secs", "seconds", default=0)
    nsec = _get(stamp, "nanosec", "nsecs", "nanos", "nsec", default=0)
    return int(sec) * 1_000_000_000 + int(nsec)


def _ros_header(msg: Any, log_time_ns: int) -> tuple[int, str]:
    header = _get(msg, "header")
    stamp = _time_ns(_get(header, "stamp", default=None))
    return (stamp if stamp > 0 else log_time_ns), str(_get(header, "frame_id", default=""))


def _foxglove_header(msg: Any, log_time_ns: int) -> tuple[int, str]:
    stamp = _time_ns(_get(msg, "timestamp", default=None))
    return (stamp if stamp > 0 else log_time_ns), str(_get(msg, "frame_id", default=""))


def _xyz(obj: Any) -> tuple[float, float, float]:
    return (float(_get(obj, "x", default=0.0)), float(_get(obj, "y", default=0.0)), float(_get(obj, "z", default=0.0)))


def _xyzw(obj: Any) -> tuple[float, float, float, float]:
    q = (*_xyz(obj), float(_get(obj, "w", default=1.0)))
    # An unset protobuf quaternion is all zeros: read it as the identity, not as an invalid rotation.
    return (0.0, 0.0, 0.0, 1.0) if not any(q) else q


def _pose_matrix(pose: Any) -> np.ndarray | None:
    """4x4 matrix of a foxglove.Pose, or None when absent or the identity."""
    if pose is None:
        return None
    from voodoo_cli.ingest.tf import matrix_from_xyz_xyzw

    t = _xyz(_get(pose, "position", default={}))
    q = _xyzw(_get(pose, "orientation", default={}))
    if t == (0.0, 0.0, 0.0) and q == (0.0, 0.0, 0.0, 1.0):
        return None
    return matrix_from_xyz_xyzw(t, q)


def _point_fields(fields: Any, type_names: dict[int, str], big_endian: bool, *,
                  foxglove: bool) -> tuple[FieldSpec, ...]:
    order = ">" if big_endian else "<"
    specs = []
    for field in fields:
        code = _get(field, "type", "datatype")
        if isinstance(code, str):
            code = _FOXGLOVE_TYPE_NAMES.get(code.upper(), 0) if foxglove else int(code)
        code = int(code)
        if code not in type_names:
            continue  # an unknown type is fine for fields we do not read; x/y/z are checked later
        count = int(_get(field, "count", default=1) or 1)
        if count != 1:
            continue  # array-valued fields (e.g. a descriptor) are never x, y or z
        dtype = np.dtype(order + type_names[code])
        specs.append(FieldSpec(str(_get(field, "name")), int(_get(field, "offset")), dtype))
    return tuple(specs)


def _ros_cloud(msg: Any, log_time_ns: int) -> CloudMessage:
    stamp, frame = _ros_header(msg, log_time_ns)
    big = bool(_get(msg, "is_bigendian", default=False))
    width, height = int(_get(msg, "width")), int(_get(msg, "height"))
    point_step = int(_get(msg, "point_step"))
    row_step = int(_get(msg, "row_step", default=0)) or width * point_step
    fields = _point_fields(_get(msg, "fields"), _ROS_POINT_TYPES, big, foxglove=False)
    return CloudMessage(stamp, frame, width, max(height, 1), point_step, row_step, fields, _bytes(_get(msg, "data")))


def _foxglove_cloud(msg: Any, log_time_ns: int) -> CloudMessage:
    stamp, frame = _foxglove_header(msg, log_time_ns)
    point_step = int(_get(msg, "point_stride"))
    data = _bytes(_get(msg, "data", default=b""))
    if point_step <= 0:
        raise DecodeProblem(f"point_stride is {point_step}")
    if len(data) % point_step:
        raise DecodeProblem(f"data is {len(data)} bytes, not a multiple of point_stride {point_step}")
    width = len(data) // point_step
    # foxglove.PackedElementField data is little-endian (the schema says so).
    fields = _point_fields(_get(msg, "fields"), _FOXGLOVE_POINT_TYPES, False, foxglove=True)
    pose = _pose_matrix(_get(msg, "pose", default=None))
    return CloudMessage(stamp, frame, width, 1, point_step, width * point_step, fields, data, pose)


def _ros_image(msg: Any, log_time_ns: int) -> ImageMessage:
    stamp, frame = _ros_header(msg, log_time_ns)
    return ImageMessage(stamp, frame, int(_get(msg, "width")), int(_get(msg, "height")), str(_get(msg, "encoding")),
                        int(_get(msg, "step", default=0)), bool(_get(msg, "is_bigendian", default=False)),
                        _bytes(_get(msg, "data")))


def _foxglove_image(msg: Any, log_time_ns: int) -> ImageMessage:
    stamp, frame = _foxglove_header(msg, log_time_ns)
    return ImageMessage(stamp, frame, int(_get(msg, "width")), int(_get(msg, "height")), str(_get(msg, "encoding")),
                        int(_get(msg, "step", default=0)), False, _bytes(_get(msg, "data", default=b"")))


def _ros_compressed(msg: Any, log_time_ns: int) -> CompressedImageMessage:
    stamp, frame = _ros_header(msg, log_time_ns)
    return CompressedImageMessage(stamp, frame, str(_get(msg, "format", default="")), _bytes(_get(msg, "data")))


def _foxglove_compressed(msg: Any, log_time_ns: int) -> CompressedImageMessage:
    stamp, frame = _foxglove_header(msg, log_time_ns)
    return CompressedImageMessage(stamp, frame, str(_get(msg, "format", default="")),
                                  _bytes(_get(msg, "data", default=b"")))


def _intrinsics(msg: Any) -> CameraIntrinsics:
    K = np.asarray(list(_get(msg, "k", "K")), dtype=np.float64)
    if K.size != 9 or not np.all(np.isfinite(K)) or K[0] <= 0 or K[4] <= 0:
        raise DecodeProblem(f"camera matrix K is {K.tolist()}, expected 9 values with fx, fy > 0")
    D = np.asarray(list(_get(msg, "d", "D", default=[])), dtype=np.float64)
    return CameraIntrinsics(int(_get(msg, "width")), int(_get(msg, "height")), K.reshape(3, 3), D,
                            str(_get(msg, "distortion_model", default="") or ""))


def _ros_calibration(msg: Any, log_time_ns: int) -> CalibrationMessage:
    stamp, frame = _ros_header(msg, log_time_ns)
    return CalibrationMessage(stamp, frame, _intrinsics(msg))


def _foxglove_calibration(msg: Any, log_time_ns: int) -> CalibrationMessage:
    stamp, frame = _foxglove_header(msg, log_time_ns)
    return CalibrationMessage(stamp, frame, _intrinsics(msg))


def _ros_scan(msg: Any, log_time_ns: int) -> ScanMessage:
    stamp, frame = _ros_header(msg, log_time_ns)
    ranges = np.asarray(_get(msg, "ranges"), dtype=np.float64)
    # ROS: beam i points at angle_min + i * angle_increment (angle_max is only informative).
    angles = float(_get(msg, "angle_min")) + np.arange(ranges.size) * float(_get(msg, "angle_increment"))
    return ScanMessage(stamp, frame, angles, ranges, float(_get(msg, "range_min", default=0.0)),
                       float(_get(msg, "range_max", default=np.inf)))


def _foxglove_scan(msg: Any, log_time_ns: int) -> ScanMessage:
    stamp, frame = _foxglove_header(msg, log_time_ns)
    ranges = np.asarray(list(_get(msg, "ranges", default=[])), dtype=np.float64)
    # Foxglove: the beams are spread evenly from start_angle to end_angle, both included.
    angles = np.linspace(float(_get(msg, "start_angle")), float(_get(msg, "end_angle")), ranges.size)
    pose = _pose_matrix(_get(msg, "pose", default=None))
    # foxglove.LaserScan has no range limits: a zero range is the usual "no return".
    return ScanMessage(stamp, frame, angles, ranges, np.nextafter(0.0, 1.0), np.inf, pose)


def _ros_transform(t: Any, log_time_ns: int) -> TransformSample:
    stamp, parent = _ros_header(t, log_time_ns)
    transform = _get(t, "transform")
    return TransformSample(stamp, parent.lstrip("/"), str(_get(t, "child_frame_id")).lstrip("/"),
                           _xyz(_get(transform, "translation")), _xyzw(_get(transform, "rotation")))


def _ros_tf(msg: Any, log_time_ns: int) -> TransformsMessage:
    return TransformsMessage(tuple(_ros_transform(t, log_time_ns) for t in _get(msg, "transforms")))


def _foxglove_transform(t: Any, log_time_ns: int) -> TransformSample:
    stamp = _time_ns(_get(t, "timestamp", default=None)) or log_time_ns
    return TransformSample(stamp, str(_get(t, "parent_frame_id")).lstrip("/"),
                           str(_get(t, "child_frame_id")).lstrip("/"),
                           _xyz(_get(t, "translation", default={})), _xyzw(_get(t, "rotation", default={})))


def _foxglove_frame_transform(msg: Any, log_time_ns: int) -> TransformsMessage:
    return TransformsMessage((_foxglove_transform(msg, log_time_ns),))


def _foxglove_frame_transforms(msg: Any, log_time_ns: int) -> TransformsMessage:
    return TransformsMessage(tuple(_foxglove_transform(t, log_time_ns) for t in _get(msg, "transforms")))


def _truth(msg: Any, log_time_ns: int) -> TruthFrame:
    joints = _get(msg, "joints")
    joints_xyz = {}
    for name, value in joints.items():
        xyz = tuple(float(v) for v in value)
        if len(xyz) != 3:
            raise DecodeProblem(f"joint {name!r} has {len(xyz)} coordinates, expected 3")
        joints_xyz[str(name)] = xyz
    stamp = int(_get(msg, "timestamp_ns", default=0) or log_time_ns)
    return TruthFrame(stamp, str(_get(msg, "frame_id", default="")), joints_xyz)


Normaliser = Callable[[Any, int], Any]

_ROS_FAMILY: dict[str, tuple[str, Normaliser]] = {
    "sensor_msgs/PointCloud2": (CLOUD, _ros_cloud),
    "sensor_msgs/Image": (IMAGE, _ros_image),
    "sensor_msgs/CompressedImage": (COMPRESSED_IMAGE, _ros_compressed),
    "sensor_msgs/CameraInfo": (CALIBRATION, _ros_calibration),
    "sensor_msgs/LaserScan": (SCAN, _ros_scan),
    "tf2_msgs/TFMessage": (TRANSFORMS, _ros_tf),
}
_FOXGLOVE_FAMILY: dict[str, tuple[str, Normaliser]] = {
    "foxglove.PointCloud": (CLOUD, _foxglove_cloud),
    "foxglove.RawImage": (IMAGE, _foxglove_image),
    "foxglove.CompressedImage": (COMPRESSED_IMAGE, _foxglove_compressed),
    "foxglove.CameraCalibration": (CALIBRATION, _foxglove_calibration),
    "foxglove.LaserScan": (SCAN, _foxglove_scan),
    "foxglove.FrameTransform": (TRANSFORMS, _foxglove_frame_transform),
    "foxglove.FrameTransforms": (TRANSFORMS, _foxglove_frame_transforms),
}


def _build_table() -> dict[tuple[str, str], tuple[str, Normaliser]]:
    table: dict[tuple[str, str], tuple[str, Normaliser]] = {}
    for name, entry in _ROS_FAMILY.items():
        package, message = name.split("/")
        table[("cdr", f"{package}/msg/{message}")] = entry  # ROS 2
        table[("ros1", name)] = entry  # ROS 1 spelling
    table[("ros1", "tf/tfMessage")] = _ROS_FAMILY["tf2_msgs/TFMessage"]
    for name, entry in _FOXGLOVE_FAMILY.items():
        table[("protobuf", name)] = entry
        table[("json", name)] = entry
    table[("json", TRUTH_SCHEMA)] = (TRUTH, _truth)
    return table


DECODERS: dict[tuple[str, str], tuple[str, Normaliser]] = _build_table()


def kind_of(message_encoding: str, schema_name: str) -> str | None:
    """The message kind of a channel (CLOUD, IMAGE, ...), or None when voodoo does not read it."""
    entry = DECODERS.get((message_encoding, schema_name))
    return None if entry is None else entry[0]


class _JsonDecoderFactory:
    """Decodes `json` messages (Foxglove JSON, the ground-truth channel) with the standard library."""

    def decoder_for(self, message_encoding: str, schema: Any) -> Callable[[bytes], Any] | None:
        return json.loads if message_encoding == "json" else None


def decoder_factories() -> list[Any]:
    """The mcap decoder factories for every encoding voodoo reads (ROS 1 only if installed)."""
    from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
    from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

    factories: list[Any] = [Ros2DecoderFactory(), ProtobufDecoderFactory(), _JsonDecoderFactory()]
    try:
        from mcap_ros1.decoder import DecoderFactory as Ros1DecoderFactory
    except ImportError:  # pragma: no cover - mcap-ros1-support is a dependency, but optional in spirit
        pass
    else:
        factories.append(Ros1DecoderFactory())
    return factories


def make_payload_decoder(factories: list[Any], message_encoding: str, schema: Any) -> Callable[[bytes], Any] | None:
    """The bytes -> object decoder of a channel from the first factory that knows it."""
    for factory in factories:
        decoder = factory.decoder_for(message_encoding, schema)
        if decoder is not None:
            return decoder
    return None


def normalise(message_encoding: str, schema_name: str, decoded: Any, log_time_ns: int) -> Any:
    """Normalise a decoded object of a known (encoding, schema) into a `messages.py` shape."""
    _, normaliser = DECODERS[(message_encoding, schema_name)]
    try:
        return normaliser(decoded, log_time_ns)
    except DecodeProblem:
        raise
    except (TypeError, ValueError, KeyError, AttributeError) as error:
        raise DecodeProblem(f"malformed {schema_name} message ({error})") from error


class MessageDecoder:
    """Decodes raw MCAP messages of the known (encoding, schema) pairs into `messages.py` shapes.

    The payload decoder of each channel is built once (the libraries compile the schema then).
    `decode` raises DecodeProblem for a message that cannot be used; the caller skips it.
    """

    def __init__(self) -> None:
        self._factories = decoder_factories()
        self._by_channel: dict[int, Callable[[bytes], Any] | None] = {}

    def decode(self, schema: Any, channel: Any, message: Any) -> Any:
        schema_name = schema.name if schema is not None else ""
        if channel.id not in self._by_channel:
            try:
                self._by_channel[channel.id] = make_payload_decoder(self._factories, channel.message_encoding, schema)
            except Exception as error:  # a schema text the library cannot parse
                raise DecodeProblem(f"schema {schema_name!r} cannot be parsed ({error})") from error
        payload_decoder = self._by_channel[channel.id]
        if payload_decoder is None:
            raise DecodeProblem(f"no decoder for message encoding {channel.message_encoding!r} "
                                f"with schema {schema_name!r}")
        try:
            decoded = payload_decoder(message.data)
        except Exception as error:  # each library raises its own types for a bad payload
            raise DecodeProblem(f"{schema_name} payload of {len(message.data)} bytes cannot be decoded "
                                f"({type(error).__name__}: {error})") from error
        return normalise(channel.message_encoding, schema_name, decoded, message.log_time)
