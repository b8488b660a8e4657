"""Which channels feed which sensor: found by schema, one source per sensor, plus the fixed frame.

Every channel whose (encoding, schema) is in the decoder table is looked at through its first
message (an image's encoding tells a depth image from a colour image). Then, per sensor role:

- `tof` (depth, one source): a depth image with its calibration first (organized, smallest, the
  raw measurement; a cloud of the same camera is usually derived from it), then an organized point
  cloud, then any point cloud; ties go to the channel with more messages.
- `camera` (colour, one source, needs a calibration): raw colour (rgb8/bgr8/...) first (lossless,
  no decoding cost), then compressed jpeg/png, then mono8; ties to more messages.
- `laser`: one source per laser frame id (two lasers on a robot are two sensors: `laser`,
  `laser_2`, ...); the same frame twice keeps the channel with more messages.
- `keypoints` (recorded 2D keypoints: vision_msgs Detection2DArray, foxglove.ImageAnnotations,
  voodoo.Keypoints2D): every channel with a calibration, ids `keypoints`, `keypoints_2`, ...; the
  calibration with the message's frame id first (the frame id names the camera), else the one in
  the channel's namespace (ImageAnnotations have no frame id).
- A calibration belongs to an image channel when it sits in the image's namespace
  (`/cam/camera_info` for `/cam/image_raw`) or carries the same frame id (a depth image registered
  to the colour camera shares its calibration), preferring the namespace, then the frame id.

The fixed frame is the root of the TF tree that holds the depth sensor's frame, or the depth
sensor's frame when the log has no TF for it; `fixed_frame=` overrides. "Up" in the fixed frame is
+z (ROS body frames, REP-103) unless the fixed frame is a camera optical frame (its id contains
"optical", or it is the frame of a depth image with no TF: ROS images live in optical frames), where
it is -y; `up=` overrides.
"""

from __future__ import annotations

import posixpath
from dataclasses import dataclass

import numpy as np

from voodoo_cli.errors import ConfigError
from voodoo_cli.ingest.decoders import (
    CALIBRATION,
    CLOUD,
    COMPRESSED_IMAGE,
    IMAGE,
    KEYPOINTS,
    SCAN,
    TRANSFORMS,
    TRUTH,
    MessageDecoder,
    kind_of,
)
from voodoo_cli.ingest.images import COLOR_ENCODINGS, compressed_format, is_depth_encoding
from voodoo_cli.ingest.messages import DecodeProblem, TransformSample
from voodoo_cli.ingest.problems import ProblemSink
from voodoo_cli.ingest.source import McapSource
from voodoo_cli.ingest.tf import TfTree
from voodoo_cli.ingest.types import ChannelInfo, LogInventory, SensorSource

__all__ = ["ChannelFacts", "ReadPlan", "SourcePlan", "build_plan", "parse_up"]

_TF_PEEK = 50
_PERIOD_PEEK = 8
_DEFAULT_DEPTH_PERIOD_NS = 66_666_667  # 15 Hz, when a log has a single depth message
_DEFAULT_COLOR_PERIOD_NS = 100_000_000

_UP_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class ChannelFacts:
    """What the first message of a channel says about it."""

    topic: str
    schema_name: str
    message_encoding: str
    kind: str | None
    count: int
    frame_id: str = ""
    encoding: str = ""  # image encoding or compressed format
    width: int = 0
    height: int = 0
    reason: str = ""  # why the channel cannot be used ("" = usable)

    @property
    def usable(self) -> bool:
        return self.kind is not None and self.count > 0 and not self.reason

    @property
    def is_depth(self) -> bool:
        return self.kind == CLOUD or (self.kind == IMAGE and is_depth_encoding(self.encoding))

    @property
    def is_color(self) -> bool:
        return self.kind == COMPRESSED_IMAGE or (self.kind == IMAGE and not is_depth_encoding(self.encoding))


@dataclass(frozen=True)
class SourcePlan:
    """One chosen channel: its sensor id, topic, kind, frame and paired calibration topic."""

    sensor_id: str
    topic: str
    kind: str
    frame_id: str
    calibration_topic: str | None = None
    period_ns: int = 0  # median stamp spacing (keypoint channels: their attachment window)


@dataclass(frozen=True)
class ReadPlan:
    """Everything the frame assembler needs to know before reading messages."""

    inventory: LogInventory
    depth: SourcePlan | None
    color: SourcePlan | None
    lasers: tuple[SourcePlan, ...]
    tf_static_topics: tuple[str, ...]
    tf_dynamic_topics: tuple[str, ...]
    truth_topic: str | None
    static_transforms: tuple[TransformSample, ...]
    seed_transforms: tuple[TransformSample, ...]
    fixed_frame: str | None
    up_fixed: tuple[float, float, float]
    depth_period_ns: int
    color_period_ns: int
    no_depth_reason: str = ""
    keypoints: tuple[SourcePlan, ...] = ()  # recorded 2D keypoints, one source per channel


def parse_up(text: str) -> tuple[float, float, float]:
    """An up direction from "z", "-y", "+x" or "0,0,1" (normalised). Raises ConfigError."""
    value = text.strip().lower()
    sign = -1.0 if value.startswith("-") else 1.0
    axis = value.lstrip("+-")
    if axis in _UP_AXES:
        x, y, z = _UP_AXES[axis]
        return (sign * x, sign * y, sign * z)
    try:
        x, y, z = (float(part) for part in value.split(","))
    except ValueError:
        raise ConfigError(f"--up {text!r}: expected an axis such as z, -y, +x or three numbers x,y,z") from None
    norm = (x * x + y * y + z * z) ** 0.5
    if norm == 0:
        raise ConfigError(f"--up {text!r}: the direction has zero length")
    return (x / norm, y / norm, z / norm)


def _is_static_topic(topic: str) -> bool:
    return "static" in topic.lower()


def _peek_facts(source: McapSource, channel: object, decoder: MessageDecoder, sink: ProblemSink) -> ChannelFacts:
    schema = source.schema_of(channel)
    schema_name = schema.name if schema is not None else ""
    kind = kind_of(channel.message_encoding, schema_name)
    count = source.counts.get(channel.id, 0)
    base = ChannelFacts(channel.topic, schema_name, channel.message_encoding, kind, count)
    if kind is None or count == 0 or kind in (TRANSFORMS, TRUTH):
        return base
    first = source.first_messages(channel.topic, 1, sink)
    if not first:
        return _replace(base, reason="no message could be read")
    try:
        msg = decoder.decode(first[0].schema, first[0].channel, first[0].message)
    except DecodeProblem as problem:
        return _replace(base, reason=f"first message cannot be decoded: {problem}")
    frame = getattr(msg, "frame_id", "").lstrip("/")
    if kind == CLOUD:
        return _replace(base, frame_id=frame, width=msg.width, height=msg.height)
    if kind == IMAGE:
        facts = _replace(base, frame_id=frame, encoding=msg.encoding, width=msg.width, height=msg.height)
        known = is_depth_encoding(msg.encoding) or msg.encoding in COLOR_ENCODINGS
        if not known:
            return _replace(facts, reason=f"image encoding {msg.encoding!r} is not supported (depth: 32FC1, 16UC1; "
                                          f"colour: {', '.join(COLOR_ENCODINGS)})")
        return facts
    if kind == COMPRESSED_IMAGE:
        facts = _replace(base, frame_id=frame, encoding=msg.format)
        if compressed_format(msg.format) is None:
            return _replace(facts, reason=f"compressed image format {msg.format!r} is not supported (jpeg, png)")
        return facts
    if kind == CALIBRATION:
        return _replace(base, frame_id=frame, width=msg.intrinsics.width, height=msg.intrinsics.height)
    return _replace(base, frame_id=frame)


def _replace(facts: ChannelFacts, **changes: object) -> ChannelFacts:
    from dataclasses import replace

    return replace(facts, **changes)


def _calibration_for(image: ChannelFacts, calibrations: list[ChannelFacts]) -> ChannelFacts | None:
    best, best_key = None, None
    image_parts = image.topic.strip("/").split("/")
    for calib in calibrations:
        namespace = posixpath.dirname(calib.topic.rstrip("/"))
        in_namespace = image.topic.startswith(namespace.rstrip("/") + "/")
        same_frame = bool(image.frame_id) and calib.frame_id == image.frame_id
        if not (in_namespace or same_frame):
            continue
        same_size = (calib.width, calib.height) == (image.width, image.height) or image.kind == COMPRESSED_IMAGE
        parts = calib.topic.strip("/").split("/")
        common = next((i for i, (a, b) in enumerate(zip(image_parts, parts)) if a != b), min(len(parts),
                                                                                             len(image_parts)))
        key = (in_namespace, same_frame, same_size, common, calib.count)
        if best_key is None or key > best_key:
            best, best_key = calib, key
    return best


def _keypoint_calibration(facts: ChannelFacts, calibrations: list[ChannelFacts]) -> ChannelFacts | None:
    """The calibration of a keypoint channel: same frame id first (the detector's header names its camera),
    then the channel's namespace (`/cam/calibration` for `/cam/annotations`), then the closer topic."""
    best, best_key = None, None
    parts = facts.topic.strip("/").split("/")
    for calib in calibrations:
        namespace = posixpath.dirname(calib.topic.rstrip("/")).rstrip("/")
        in_namespace = facts.topic.startswith(namespace + "/")
        same_frame = bool(facts.frame_id) and calib.frame_id == facts.frame_id
        if not (in_namespace or same_frame):
            continue
        calib_parts = calib.topic.strip("/").split("/")
        common = next((i for i, (a, b) in enumerate(zip(parts, calib_parts)) if a != b), min(len(parts),
                                                                                            len(calib_parts)))
        key = (same_frame, in_namespace, common, calib.count, calib.topic)
        if best_key is None or key > best_key:
            best, best_key = calib, key
    return best


def _describe(facts: ChannelFacts, calib: ChannelFacts | None) -> str:
    if facts.kind == CLOUD:
        if facts.height > 1:
            return f"point cloud ({facts.width}x{facts.height} organized)"
        return f"point cloud ({facts.width * facts.height} points)"
    if facts.kind == IMAGE:
        what = "depth image" if facts.is_depth else "image"
        text = f"{what} {facts.encoding} {facts.width}x{facts.height}"
    elif facts.kind == COMPRESSED_IMAGE:
        text = f"compressed {compressed_format(facts.encoding) or facts.encoding}"
    elif facts.kind == SCAN:
        return "laser scan"
    elif facts.kind == KEYPOINTS:
        text = f"2D keypoints ({facts.schema_name.rsplit('/', 1)[-1].rsplit('.', 1)[-1]})"
    else:
        return facts.kind or ""
    return text + (f", calibration {calib.topic}" if calib is not None else ", no calibration")


def _rate_hz(count: int, duration_ns: int) -> float | None:
    if count < 2 or duration_ns <= 0:
        return None
    return (count - 1) / (duration_ns / 1e9)


def _period_ns(count: int, duration_ns: int, default: int) -> int:
    return int(duration_ns / (count - 1)) if count >= 2 and duration_ns > 0 else default


def _period_from_stamps(source: McapSource, topic: str, decoder: MessageDecoder, sink: ProblemSink,
                        fallback: int) -> int:
    """The median stamp spacing of a channel's first messages (robust to a log whose other channels
    start earlier or end later); `fallback` when fewer than two are readable."""
    stamps = []
    for raw in source.first_messages(topic, _PERIOD_PEEK, sink):
        try:
            stamps.append(decoder.decode(raw.schema, raw.channel, raw.message).stamp_ns)
        except DecodeProblem:
            continue
    steps = np.diff(np.sort(np.asarray(stamps, dtype=np.int64)))
    steps = steps[steps > 0]
    return int(np.median(steps)) if steps.size else fallback


def _pick_override(role: str, option: str, topic: str, facts: dict[str, ChannelFacts], ok: bool,
                   what: str) -> ChannelFacts:
    chosen = facts.get(topic)
    if chosen is None:
        raise ConfigError(f"{option} {topic}: no such topic in the log (topics: {', '.join(sorted(facts))})")
    if not ok:
        raise ConfigError(f"{option} {topic}: a {chosen.schema_name or 'schemaless'} channel cannot be the {what}")
    if chosen.reason:
        raise ConfigError(f"{option} {topic}: {chosen.reason}")
    return chosen


def build_plan(source: McapSource, sink: ProblemSink, *, tof_topic: str | None = None,
               camera_topic: str | None = None, laser_topic: str | None = None, fixed_frame: str | None = None,
               up: str | None = None) -> ReadPlan:
    """Look at every channel, choose one source per sensor, build the TF tree; problems go to `sink`."""
    decoder = MessageDecoder()
    facts_by_topic: dict[str, ChannelFacts] = {}
    for channel in sorted(source.channels.values(), key=lambda c: c.topic):
        if channel.topic in facts_by_topic:
            continue  # the same topic registered twice (a recorder restart): first one describes it
        facts_by_topic[channel.topic] = _peek_facts(source, channel, decoder, sink)
    all_facts = list(facts_by_topic.values())
    notes: list[str] = []
    for facts in all_facts:
        if facts.kind is not None and facts.count > 0 and facts.reason:
            sink.warn(facts.topic, f"channel {facts.topic} ({facts.schema_name}) not used: {facts.reason}")

    calibrations = [f for f in all_facts if f.kind == CALIBRATION and f.usable]
    calib_of = {f.topic: _calibration_for(f, calibrations) for f in all_facts if f.kind in (IMAGE, COMPRESSED_IMAGE)}

    # --- depth: one source ---
    depth_candidates = [f for f in all_facts if f.usable and f.is_depth]
    no_depth_reason = ""
    for f in depth_candidates:
        if f.kind == IMAGE and calib_of.get(f.topic) is None:
            sink.error(f"depth images on {f.topic} ({f.encoding}) have no calibration channel "
                       "(CameraInfo / CameraCalibration in its namespace or with frame id "
                       f"{f.frame_id!r}): they cannot be turned into 3D points")
    usable_depth = [f for f in depth_candidates if f.kind == CLOUD or calib_of.get(f.topic) is not None]

    def depth_rank(f: ChannelFacts) -> tuple:
        kind_rank = 0 if f.kind == IMAGE else 1 if f.height > 1 else 2
        return (kind_rank, -f.count, f.topic)

    if tof_topic is not None:
        chosen = _pick_override("tof", "--tof-topic", tof_topic, facts_by_topic,
                                facts_by_topic.get(tof_topic, ChannelFacts("", "", "", None, 0)).is_depth,
                                "depth sensor (point cloud or 32FC1/16UC1 depth image)")
        if chosen.kind == IMAGE and calib_of.get(chosen.topic) is None:
            raise ConfigError(f"--tof-topic {tof_topic}: depth images without a calibration channel cannot be used")
        depth = chosen
    else:
        depth = min(usable_depth, key=depth_rank) if usable_depth else None
    if depth is None:
        no_depth_reason = ("no usable depth channel (a point cloud, or a 32FC1/16UC1 depth image with its "
                           "calibration)" if depth_candidates else "")

    # --- colour: one source ---
    color_candidates = [f for f in all_facts if f.usable and f.is_color]
    for f in color_candidates:
        if calib_of.get(f.topic) is None:
            notes.append(f"colour images on {f.topic} have no calibration channel: not used")

    def color_rank(f: ChannelFacts) -> tuple:
        mono = f.kind == IMAGE and COLOR_ENCODINGS[f.encoding][1] == 1
        kind_rank = 2 if mono else 0 if f.kind == IMAGE else 1
        return (kind_rank, -f.count, f.topic)

    if camera_topic is not None:
        ok = facts_by_topic.get(camera_topic, ChannelFacts("", "", "", None, 0)).is_color
        color = _pick_override("camera", "--camera-topic", camera_topic, facts_by_topic, ok, "colour camera")
        if calib_of.get(color.topic) is None:
            raise ConfigError(f"--camera-topic {camera_topic}: no calibration channel for these images")
    else:
        calibrated = [f for f in color_candidates if calib_of.get(f.topic) is not None]
        color = min(calibrated, key=color_rank) if calibrated else None

    # --- lasers: one source per laser frame ---
    scans = [f for f in all_facts if f.usable and f.kind == SCAN]
    if laser_topic is not None:
        ok = facts_by_topic.get(laser_topic, ChannelFacts("", "", "", None, 0)).kind == SCAN
        lasers = [_pick_override("laser", "--laser-topic", laser_topic, facts_by_topic, ok, "laser")]
    else:
        by_frame: dict[str, ChannelFacts] = {}
        for f in sorted(scans, key=lambda f: (-f.count, f.topic)):
            by_frame.setdefault(f.frame_id, f)
        lasers = sorted(by_frame.values(), key=lambda f: f.topic)

    # --- recorded 2D keypoints: every channel whose camera has a calibration ---
    keypoint_facts = []
    calib_of_keypoints: dict[str, ChannelFacts] = {}
    for f in sorted((f for f in all_facts if f.usable and f.kind == KEYPOINTS), key=lambda f: f.topic):
        calib = _keypoint_calibration(f, calibrations)
        if calib is None:
            notes.append(f"keypoints on {f.topic} have no calibration channel (CameraInfo / CameraCalibration with "
                         f"frame id {f.frame_id!r} or in its namespace): not used")
            continue
        keypoint_facts.append(f)
        calib_of_keypoints[f.topic] = calib

    # --- TF ---
    tf_topics = [f for f in all_facts if f.kind == TRANSFORMS and f.count > 0]
    static_topics = tuple(f.topic for f in tf_topics if _is_static_topic(f.topic))
    dynamic_topics = tuple(f.topic for f in tf_topics if not _is_static_topic(f.topic))
    tree = TfTree()
    static_samples: list[TransformSample] = []
    seed_samples: list[TransformSample] = []
    for topic in static_topics + dynamic_topics:
        static = topic in static_topics
        for raw in source.first_messages(topic, None if static else _TF_PEEK, sink):
            try:
                msg = decoder.decode(raw.schema, raw.channel, raw.message)
            except DecodeProblem as problem:
                sink.warn(topic, f"transform message on {topic} skipped: {problem}")
                continue
            for sample in msg.transforms:
                tree.add(sample, static=static)
                (static_samples if static else seed_samples).append(sample)

    # --- fixed frame and up ---
    depth_frame = depth.frame_id if depth is not None else None
    if fixed_frame is not None:
        fixed = fixed_frame.lstrip("/")
        sensor_frames = {f.frame_id for f in all_facts if f.frame_id}
        if not tree.knows(fixed) and fixed not in sensor_frames:
            known = ", ".join(sorted(set(tree.frames) | sensor_frames)) or "none"
            raise ConfigError(f"--frame {fixed_frame}: not a frame of this log (frames: {known})")
        notes.append(f"fixed frame {fixed}: from --frame")
    elif depth_frame is None:
        fixed = None
    elif tree.knows(depth_frame):
        fixed = tree.root_of(depth_frame)
        notes.append(f"fixed frame {fixed}: the root of the TF tree holding the depth frame {depth_frame}")
    else:
        fixed = depth_frame
        if tree.is_empty:
            notes.append(f"fixed frame {fixed}: the depth sensor's frame; the log has no TF")
        else:
            notes.append(f"fixed frame {fixed}: the depth sensor's frame; it is not in the log's TF tree")
    if up is not None:
        up_fixed = parse_up(up)
    elif fixed is not None and ("optical" in fixed.lower() or (
            depth is not None and depth.kind == IMAGE and fixed == depth_frame and not tree.knows(depth_frame))):
        up_fixed = (0.0, -1.0, 0.0)
    else:
        up_fixed = (0.0, 0.0, 1.0)

    # --- what is usable at all ---
    truth = next((f for f in all_facts if f.kind == TRUTH and f.count > 0), None)
    if depth is None and color is None and not lasers:
        listed = ", ".join(f"{f.topic} ({f.schema_name or 'no schema'})" for f in all_facts) or "none"
        sink.error(f"no usable sensor channels (no point cloud, depth image, colour image or laser scan "
                   f"that voodoo can read; channels: {listed})")
        no_depth_reason = no_depth_reason or "no usable sensor channels"
    elif depth is None:
        no_depth_reason = no_depth_reason or "no depth channel (point cloud or depth image): no tracking frames"
        found = ([f"camera {color.topic}"] if color is not None else []) + [f"laser {s.topic}" for s in lasers]
        sink.error(f"{no_depth_reason}; found {', '.join(found)}")

    sensors: list[SensorSource] = []

    def alternatives(chosen: ChannelFacts | None, pool: list[ChannelFacts]) -> tuple[str, ...]:
        return tuple(f.topic for f in pool if chosen is None or f.topic != chosen.topic)

    depth_pool = [f for f in all_facts if f.kind is not None and f.is_depth and f.count > 0]
    color_pool = [f for f in all_facts if f.kind is not None and f.is_color and f.count > 0]
    depth_plan = color_plan = None
    if depth is not None:
        calib = calib_of.get(depth.topic)
        sensor_id = "stereo" if "stereo" in (depth.topic + depth.frame_id).lower() else "tof"
        depth_plan = SourcePlan(sensor_id, depth.topic, depth.kind or "", depth.frame_id,
                                calib.topic if calib is not None else None)
        sensors.append(SensorSource("tof", depth.topic, depth.schema_name, depth.frame_id or None,
                                    alternatives(depth, depth_pool), _describe(depth, calib),
                                    depth_plan.calibration_topic))
    if color is not None:
        calib = calib_of.get(color.topic)
        color_plan = SourcePlan("camera", color.topic, color.kind or "", color.frame_id,
                                calib.topic if calib is not None else None)
        sensors.append(SensorSource("camera", color.topic, color.schema_name, color.frame_id or None,
                                    alternatives(color, color_pool), _describe(color, calib),
                                    color_plan.calibration_topic))
    laser_plans = []
    for number, laser in enumerate(lasers):
        sensor_id = "laser" if number == 0 else f"laser_{number + 1}"
        laser_plans.append(SourcePlan(sensor_id, laser.topic, SCAN, laser.frame_id))
        others = tuple(f.topic for f in scans if f.frame_id == laser.frame_id and f.topic != laser.topic)
        sensors.append(SensorSource(sensor_id, laser.topic, laser.schema_name, laser.frame_id or None, others,
                                    _describe(laser, None)))
    keypoint_plans = []
    for number, f in enumerate(keypoint_facts):
        calib = calib_of_keypoints[f.topic]
        sensor_id = "keypoints" if number == 0 else f"keypoints_{number + 1}"
        period = _period_from_stamps(source, f.topic, decoder, sink,
                                     _period_ns(f.count, _span_ns(source, f.topic), _DEFAULT_COLOR_PERIOD_NS))
        keypoint_plans.append(SourcePlan(sensor_id, f.topic, KEYPOINTS, f.frame_id or calib.frame_id, calib.topic,
                                         period))
        sensors.append(SensorSource("keypoints", f.topic, f.schema_name, (f.frame_id or calib.frame_id) or None, (),
                                    _describe(f, calib), calib.topic))
    if truth is not None:
        sensors.append(SensorSource("truth", truth.topic, truth.schema_name, None, (), "ground truth joints"))
    if depth_plan is not None and fixed is not None and depth_plan.frame_id and not tree.knows(depth_plan.frame_id) \
            and fixed != depth_plan.frame_id:
        sink.warn("", f"the depth frame {depth_plan.frame_id} is not connected to the fixed frame {fixed} in TF")

    channels = tuple(
        ChannelInfo(f.topic, f.schema_name, _schema_encoding(source, f.topic), f.message_encoding, f.count,
                    _rate_hz(f.count, _span_ns(source, f.topic)))
        for f in all_facts
    )
    depth_period = color_period = 0
    if depth is not None:
        depth_period = _period_from_stamps(source, depth.topic, decoder, sink,
                                           _period_ns(depth.count, _span_ns(source, depth.topic),
                                                      _DEFAULT_DEPTH_PERIOD_NS))
    if color is not None:
        color_period = _period_from_stamps(source, color.topic, decoder, sink,
                                           _period_ns(color.count, _span_ns(source, color.topic),
                                                      _DEFAULT_COLOR_PERIOD_NS))
    inventory = LogInventory(
        path=source.path, start_ns=source.start_ns, end_ns=source.end_ns, channels=channels,
        sensors=tuple(sensors), tf_frames=tree.frames, fixed_frame=fixed, problems=tuple(sink.problems),
        profile=source.profile, indexed=source.indexed, up_fixed=up_fixed if fixed is not None else None,
        notes=tuple(notes), message_count=sum(source.counts.values()),
    )
    return ReadPlan(
        inventory=inventory, depth=depth_plan, color=color_plan, lasers=tuple(laser_plans),
        tf_static_topics=static_topics, tf_dynamic_topics=dynamic_topics,
        truth_topic=truth.topic if truth is not None else None,
        static_transforms=tuple(static_samples), seed_transforms=tuple(seed_samples),
        fixed_frame=fixed, up_fixed=up_fixed,
        depth_period_ns=depth_period, color_period_ns=color_period,
        no_depth_reason=no_depth_reason, keypoints=tuple(keypoint_plans),
    )


def _span_ns(source: McapSource, topic: str) -> int:
    """Log-time span of a topic's messages (first to last), 0 when unknown."""
    spans = [source.spans[c.id] for c in source.topic_channels(topic) if c.id in source.spans]
    if not spans:
        return 0
    return max(last for _, last in spans) - min(first for first, _ in spans)


def _schema_encoding(source: McapSource, topic: str) -> str:
    for channel in source.topic_channels(topic):
        schema = source.schema_of(channel)
        if schema is not None:
            return schema.encoding
    return ""
