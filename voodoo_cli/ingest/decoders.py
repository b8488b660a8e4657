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

from voodoo_cli.ingest.keypoints import (
    KEYPOINTS_SCHEMA,
    UNLABELLED,
    DetectedKeypoint,
    KeypointsMessage,
    labels_from_texts,
    normalise_label,
)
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
    "KEYPOINTS",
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
KEYPOINTS = "keypoints"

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
    base = dt.datetime.fromisoformat(seconds_part).replace(tzinfo=dt.UTC)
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


def _finite_keypoints(keypoints: list[DetectedKeypoint]) -> tuple[DetectedKeypoint, ...]:
    """Keypoints with a finite position and confidence (a detector's NaN means "not found")."""
    return tuple(k for k in keypoints if np.all(np.isfinite([k.u, k.v, k.confidence])))


def _hypothesis(result: Any) -> tuple[float, str]:
    """(score, class) of a vision_msgs ObjectHypothesisWithPose: `hypothesis.{score, class_id}` (vision_msgs
    >= 3), or `score` and `id` on the result itself (older; ROS 1 `id` is an integer)."""
    hypothesis = _get(result, "hypothesis", default=result)
    label = _get(hypothesis, "class_id", "id", default="")
    return float(_get(hypothesis, "score", default=0.0)), str(label)


def _ros_detections(msg: Any, log_time_ns: int) -> KeypointsMessage:
    """vision_msgs/Detection2DArray: one keypoint per detection at its box centre, labelled with its best
    hypothesis (its score is the confidence; a detection without hypotheses is unlabelled, confidence 1)."""
    stamp, frame = _ros_header(msg, log_time_ns)
    keypoints = []
    for detection in _get(msg, "detections", default=[]) or []:
        if not frame:
            frame = str(_get(_get(detection, "header", default={}), "frame_id", default=""))
        center = _get(_get(detection, "bbox"), "center")
        # vision_msgs >= 4: center is a vision_msgs/Pose2D with a Point2D `position`; older: geometry_msgs/Pose2D.
        position = _get(center, "position", default=center)
        results = [_hypothesis(r) for r in _get(detection, "results", default=[]) or []]
        score, label = max(results, key=lambda r: r[0]) if results else (1.0, "")
        keypoints.append(DetectedKeypoint(normalise_label(label), float(_get(position, "x")),
                                          float(_get(position, "y")), score))
    return KeypointsMessage(stamp, frame.lstrip("/"), _finite_keypoints(keypoints))


def _metadata(annotation: Any) -> dict[str, str]:
    """foxglove KeyValuePair list (or a JSON object) -> dict."""
    items = _get(annotation, "metadata", default=None) or []
    if isinstance(items, dict):
        return {str(k): str(v) for k, v in items.items()}
    return {str(_get(kv, "key", default="")): str(_get(kv, "value", default="")) for kv in items}


def _confidence(meta: dict[str, str]) -> float:
    text = meta.get("confidence") or meta.get("score")
    try:
        return 1.0 if text is None else float(text)
    except ValueError:
        return 1.0


def _is_points_type(value: Any) -> bool:
    """foxglove.PointsAnnotation.Type POINTS (1; the JSON mapping may spell it "POINTS")."""
    if isinstance(value, str):
        return value.strip().upper() in ("POINTS", "1")
    return int(value or 0) == 1


def _uv(point: Any) -> tuple[float, float]:
    return float(_get(point, "x", default=np.nan)), float(_get(point, "y", default=np.nan))


def _foxglove_annotations(msg: Any, log_time_ns: int) -> KeypointsMessage:
    """foxglove.ImageAnnotations: every point of every POINTS annotation is a keypoint. Its label is the
    annotation's metadata `label` (or `class`, `class_id`, `name`), else the nearest TextAnnotation within
    TEXT_LABEL_RADIUS_PX, else UNLABELLED; its confidence the metadata `confidence`/`score`, else 1.
    ImageAnnotations carry no frame id: the channel's calibration names the camera. Foxglove puts the origin
    at the top-left corner of the top-left pixel, voodoo (like ROS CameraInfo and OpenCV) at its centre:
    u = x - 0.5, v = y - 0.5."""
    stamp = _time_ns(_get(msg, "timestamp", default=None))
    annotations = [a for a in _get(msg, "points", default=[]) or [] if _is_points_type(_get(a, "type", default=0))]
    if stamp <= 0:  # no message timestamp: the annotations' own, else the log time
        stamps = [_time_ns(_get(a, "timestamp", default=None)) for a in annotations]
        stamp = next((s for s in stamps if s > 0), log_time_ns)
    texts = list(_get(msg, "texts", default=[]) or [])
    texts_uv = np.array([_uv(_get(t, "position", default={})) for t in texts], dtype=np.float64).reshape(-1, 2)
    strings = [str(_get(t, "text", default="")) for t in texts]
    keypoints: list[DetectedKeypoint] = []
    for annotation in annotations:
        meta = _metadata(annotation)
        uv = np.array([_uv(p) for p in _get(annotation, "points", default=[]) or []], dtype=np.float64).reshape(-1, 2)
        named = next((meta[key] for key in ("label", "class", "class_id", "name") if meta.get(key)), None)
        labels = [normalise_label(named)] * len(uv) if named else labels_from_texts(uv, texts_uv, strings)
        confidence = _confidence(meta)
        keypoints.extend(DetectedKeypoint(label, u - 0.5, v - 0.5, confidence)
                         for label, (u, v) in zip(labels, uv.tolist()))
    return KeypointsMessage(stamp, "", _finite_keypoints(keypoints))


def _voodoo_keypoints(msg: Any, log_time_ns: int) -> KeypointsMessage:
    """voodoo.Keypoints2D (schemas/keypoints-2d.schema.json)."""
    keypoints = [DetectedKeypoint(normalise_label(_get(k, "label", default="") or UNLABELLED), float(_get(k, "u")),
                                  float(_get(k, "v")), float(_get(k, "confidence", default=1.0)))
                 for k in _get(msg, "keypoints")]
    stamp = int(_get(msg, "timestamp_ns", default=0) or log_time_ns)
    return KeypointsMessage(stamp, str(_get(msg, "frame_id", default="")).lstrip("/"), _finite_keypoints(keypoints))


Normaliser = Callable[[Any, int], Any]

_ROS_FAMILY: dict[str, tuple[str, Normaliser]] = {
    "sensor_msgs/PointCloud2": (CLOUD, _ros_cloud),
    "sensor_msgs/Image": (IMAGE, _ros_image),
    "sensor_msgs/CompressedImage": (COMPRESSED_IMAGE, _ros_compressed),
    "sensor_msgs/CameraInfo": (CALIBRATION, _ros_calibration),
    "sensor_msgs/LaserScan": (SCAN, _ros_scan),
    "tf2_msgs/TFMessage": (TRANSFORMS, _ros_tf),
    "vision_msgs/Detection2DArray": (KEYPOINTS, _ros_detections),
}
_FOXGLOVE_FAMILY: dict[str, tuple[str, Normaliser]] = {
    "foxglove.PointCloud": (CLOUD, _foxglove_cloud),
    "foxglove.RawImage": (IMAGE, _foxglove_image),
    "foxglove.CompressedImage": (COMPRESSED_IMAGE, _foxglove_compressed),
    "foxglove.CameraCalibration": (CALIBRATION, _foxglove_calibration),
    "foxglove.LaserScan": (SCAN, _foxglove_scan),
    "foxglove.FrameTransform": (TRANSFORMS, _foxglove_frame_transform),
    "foxglove.FrameTransforms": (TRANSFORMS, _foxglove_frame_transforms),
    "foxglove.ImageAnnotations": (KEYPOINTS, _foxglove_annotations),
}


def _build_table() -> dict[tuple[str, str], tuple[str, Normaliser]]:
    table: dict[tuple[str, str], tuple[str, Normaliser]] = {}
    for name, entry in _ROS_FAMILY.items():
        package, message = name.split("/")
        table[("cdr", f"{package}/msg/{message}")] = entry  # ROS 2
        table[("ros1", name)] = entry  # ROS 1 spelling
    table[("ros1", "tf/tfMessage")] = _ROS_FAMILY["tf2_msgs/TFMessage"]
    # foxglove_msgs: the ROS spelling of the Foxglove schemas (same fields; ROS times).
    table[("cdr", "foxglove_msgs/msg/ImageAnnotations")] = _FOXGLOVE_FAMILY["foxglove.ImageAnnotations"]
    table[("ros1", "foxglove_msgs/ImageAnnotations")] = _FOXGLOVE_FAMILY["foxglove.ImageAnnotations"]
    for name, entry in _FOXGLOVE_FAMILY.items():
        table[("protobuf", name)] = entry
        table[("json", name)] = entry
    table[("json", TRUTH_SCHEMA)] = (TRUTH, _truth)
    table[("json", KEYPOINTS_SCHEMA)] = (KEYPOINTS, _voodoo_keypoints)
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
