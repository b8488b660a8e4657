"""Helpers for the simulator tests: generate short logs once per session, read them back with the
plain mcap reader and the decoder factories (no voodoo ingest), and look up the static transforms."""

from __future__ import annotations

import atexit
import functools
import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory
from scipy.spatial.transform import Rotation

from voodoo_cli.sim import SimOptions, simulate_log

_TMP = Path(tempfile.mkdtemp(prefix="voodoo-sim-tests-"))
atexit.register(shutil.rmtree, _TMP, ignore_errors=True)

# Low rates keep the tests fast; every sensor still delivers several messages.
FAST = {"tof_rate_hz": 8.0, "camera_rate_hz": 6.0, "laser_rate_hz": 12.0}


@functools.cache
def _make(key: tuple) -> Path:
    options = dict(key)
    path = _TMP / f"log{len(list(_TMP.iterdir()))}.mcap"
    simulate_log(path, SimOptions(**options))
    return path


def make_log(**options) -> Path:
    """A simulated log for these options, generated once per test session (do not modify it)."""
    merged = {**FAST, "duration_s": 1.5, **options}
    return _make(tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in merged.items())))


@dataclass
class Message:
    topic: str
    schema_name: str
    schema_encoding: str
    message_encoding: str
    log_time: int
    data: bytes
    decoded: object  # the decoded message, or the parsed JSON for json channels


def read_messages(path: Path) -> dict[str, list[Message]]:
    """All messages by topic, decoded by the mcap ROS 2 / protobuf decoders (JSON parsed)."""
    out: dict[str, list[Message]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[Ros2DecoderFactory(), ProtobufDecoderFactory()])
        summary = reader.get_summary()
        binary = [c.topic for c in summary.channels.values() if c.message_encoding != "json"]
        for schema, channel, message, decoded in reader.iter_decoded_messages(topics=binary, log_time_order=True):
            out.setdefault(channel.topic, []).append(Message(channel.topic, schema.name, schema.encoding,
                                                             channel.message_encoding, message.log_time,
                                                             message.data, decoded))
        f.seek(0)
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.message_encoding == "json":
                out.setdefault(channel.topic, []).append(Message(channel.topic, schema.name, schema.encoding,
                                                                 "json", message.log_time, message.data,
                                                                 json.loads(message.data)))
    return out


def stamp_ns(decoded) -> int:
    """Header stamp of a ROS 2 message or timestamp of a Foxglove message."""
    if hasattr(decoded, "header"):
        return decoded.header.stamp.sec * 1_000_000_000 + decoded.header.stamp.nanosec
    return decoded.timestamp.seconds * 1_000_000_000 + decoded.timestamp.nanos


def frame_id(decoded) -> str:
    return decoded.header.frame_id if hasattr(decoded, "header") else decoded.frame_id


def static_tf(messages: dict[str, list[Message]]) -> dict[str, np.ndarray]:
    """frame -> frame2base_link (4x4) from the log's /tf_static (either encoding)."""
    parents: dict[str, tuple[str, np.ndarray]] = {}
    for message in messages["/tf_static"]:
        for tf in message.decoded.transforms:
            if hasattr(tf, "header"):
                parent, t, q = tf.header.frame_id, tf.transform.translation, tf.transform.rotation
            else:
                parent, t, q = tf.parent_frame_id, tf.translation, tf.rotation
            T = np.eye(4)
            T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
            T[:3, 3] = [t.x, t.y, t.z]
            parents[tf.child_frame_id] = (parent, T)

    def to_base(frame: str) -> np.ndarray:
        if frame == "base_link":
            return np.eye(4)
        parent, T = parents[frame]
        return to_base(parent) @ T

    return {frame: to_base(frame) for frame in [*parents, "base_link"]}


def intrinsics_K(decoded) -> np.ndarray:
    K = decoded.k if hasattr(decoded, "k") else decoded.K
    return np.asarray(K, float).reshape(3, 3)


def project(K: np.ndarray, optical2base: np.ndarray, points_base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) and optical depth (N,) of base_link points (N, 3)."""
    base2optical = np.linalg.inv(optical2base)
    p = points_base @ base2optical[:3, :3].T + base2optical[:3, 3]
    return np.stack([K[0, 0] * p[:, 0] / p[:, 2] + K[0, 2], K[1, 1] * p[:, 1] / p[:, 2] + K[1, 2]], 1), p[:, 2]


def depth_image_m(decoded) -> np.ndarray:
    """A 16UC1 depth image (ROS Image or foxglove.RawImage) in metres (0 invalid)."""
    return np.frombuffer(decoded.data, "<u2").reshape(decoded.height, decoded.width) / 1000.0


def color_image(decoded) -> np.ndarray:
    """RGB (H, W, 3) uint8 from a CompressedImage (either encoding) or an rgb8 image."""
    import cv2

    if hasattr(decoded, "format"):
        bgr = cv2.imdecode(np.frombuffer(decoded.data, np.uint8), cv2.IMREAD_COLOR)
        return bgr[..., ::-1]
    return np.frombuffer(decoded.data, np.uint8).reshape(decoded.height, decoded.width, 3)


def truth_joints(truth: dict) -> tuple[list[str], np.ndarray]:
    names = list(truth["joints"])
    return names, np.array([truth["joints"][n] for n in names], float)
