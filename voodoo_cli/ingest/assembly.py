"""Frame assembly: one `Frame` per depth message, with its colour image and laser scans, streaming.

Messages arrive in log-time order; frames are matched on header stamps. A depth message waits in a
short queue until every attached channel has shown a stamp past its window (so nothing closer can
still come), or until it has waited `max_wait` of log time, or the queue is full; then it becomes
a Frame and the buffers behind it are pruned. Memory is therefore bounded by the windows, never by
the log's length.

Attachment windows (stamps, not log times):
- colour: the nearest colour image within one colour period (estimated from the channel's count
  and the log's duration) of the depth stamp; none if no image is that close.
- laser: every scan within half a depth-frame period of the depth stamp (DESIGN.md).
- keypoints (recorded 2D detections): per keypoint channel, the nearest message within one period of
  that channel (a detector may run slower than its camera) of the depth stamp; its keypoints get the
  channel's calibration and the camera pose at the message's own stamp.
Everything is transformed into the fixed frame with the TF tree at each observation's own stamp.
"""

from __future__ import annotations

import bisect
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from voodoo_cli.ingest.channels import ReadPlan, SourcePlan
from voodoo_cli.ingest.decoders import CLOUD, COMPRESSED_IMAGE, MessageDecoder
from voodoo_cli.ingest.images import decode_color, decode_compressed, depth_image_points
from voodoo_cli.ingest.keypoints import keypoints_in_fixed
from voodoo_cli.ingest.laser import scan_points
from voodoo_cli.ingest.messages import CalibrationMessage, DecodeProblem, TransformsMessage
from voodoo_cli.ingest.pointcloud import cloud_points
from voodoo_cli.ingest.problems import ProblemSink
from voodoo_cli.ingest.source import McapSource
from voodoo_cli.ingest.tf import TfTree
from voodoo_cli.ingest.types import ColorObservation, DepthObservation, Frame, Keypoint2D, LaserObservation

__all__ = ["MAX_PENDING_FRAMES", "assemble_frames", "read_window"]

MAX_PENDING_FRAMES = 32
MAX_BUFFERED_COLOR = 64
MAX_BUFFERED_SCANS = 512
MAX_BUFFERED_KEYPOINTS = 256
_LATENESS_NS = 2_000_000_000  # how long (log time) a depth message waits for a silent channel
_EXTRAPOLATION_WARN_NS = 500_000_000
_MIN_COLOR_WINDOW_NS = 20_000_000


@dataclass
class _Pending:
    stamp_ns: int
    log_time_ns: int
    number: int
    msg: Any


@dataclass
class _Timed:
    stamp_ns: int
    number: int
    msg: Any


@dataclass
class _State:
    """Mutable buffers of one assembly pass."""

    tree: TfTree
    watermark: dict[str, int] = field(default_factory=dict)
    calibration: dict[str, CalibrationMessage] = field(default_factory=dict)
    pending: list[_Pending] = field(default_factory=list)
    colors: deque[_Timed] = field(default_factory=deque)
    scans: dict[str, deque[_Timed]] = field(default_factory=dict)
    keypoints: dict[str, deque[_Timed]] = field(default_factory=dict)
    warned_frames: set[tuple[str, str]] = field(default_factory=set)
    last_depth_stamp: int | None = None


def read_window(plan: ReadPlan, start_ns: int | None, end_ns: int | None) -> tuple[int | None, int | None]:
    """Log-time bounds to read for frames stamped in [start_ns, end_ns]: the windows plus lateness."""
    keypoint_period = max((p.period_ns for p in plan.keypoints), default=0)
    margin = max(plan.color_period_ns, keypoint_period) + plan.depth_period_ns + 2 * _LATENESS_NS
    return (None if start_ns is None else start_ns - margin, None if end_ns is None else end_ns + margin)


class _Assembler:
    def __init__(self, source: McapSource, plan: ReadPlan, sink: ProblemSink, start_ns: int | None,
                 end_ns: int | None) -> None:
        assert plan.depth is not None and plan.fixed_frame is not None
        self.source, self.plan, self.sink = source, plan, sink
        self.depth: SourcePlan = plan.depth
        self.fixed: str = plan.fixed_frame
        self.start_ns, self.end_ns = start_ns, end_ns
        self.color_window = max(plan.color_period_ns, _MIN_COLOR_WINDOW_NS)
        self.laser_window = plan.depth_period_ns // 2
        self.keypoint_plans = {p.topic: p for p in plan.keypoints}
        self.keypoint_windows = {p.topic: max(p.period_ns, _MIN_COLOR_WINDOW_NS) for p in plan.keypoints}
        self.max_wait = max(self.color_window, self.laser_window, *self.keypoint_windows.values()) + _LATENESS_NS
        self.decoder = MessageDecoder()
        tree = TfTree()
        for sample in plan.static_transforms:
            tree.add(sample, static=True)
        for sample in plan.seed_transforms:
            tree.add(sample, static=False)
        self.state = _State(tree)
        self.numbers: dict[str, int] = {}
        self.index = 0
        calib_topics = {p.calibration_topic for p in (plan.depth, plan.color, *plan.keypoints)
                        if p is not None and p.calibration_topic}
        self.calib_topics = calib_topics
        self.laser_topics = {p.topic: p for p in plan.lasers}
        self.tf_topics = set(plan.tf_dynamic_topics)
        self.static_tf_topics = set(plan.tf_static_topics)

    # --- helpers ---
    def _where(self, topic: str, number: int, stamp_ns: int | None = None) -> str:
        t = "" if stamp_ns is None else f" (t={(stamp_ns - self.source.start_ns) / 1e9:.2f} s)"
        return f"message {number} on {topic}{t}"

    def _to_fixed(self, frame_id: str, stamp_ns: int, topic: str) -> np.ndarray | None:
        matrix, gap = self.state.tree.lookup_with_gap(frame_id, self.fixed, stamp_ns)
        key = (topic, frame_id)
        if matrix is None:
            if key not in self.state.warned_frames:
                self.state.warned_frames.add(key)
                self.sink.warn(topic, f"{topic}: no TF path from {frame_id!r} to the fixed frame {self.fixed!r}: "
                               "its messages are skipped")
            return None
        if gap > _EXTRAPOLATION_WARN_NS and key not in self.state.warned_frames:
            self.state.warned_frames.add(key)
            self.sink.warn(topic, f"{topic}: TF from {frame_id!r} to {self.fixed!r} extrapolated by "
                           f"{gap / 1e9:.2f} s (held the nearest transform)")
        return matrix

    def _topics(self) -> list[str]:
        topics = {self.depth.topic, *self.laser_topics, *self.tf_topics, *self.static_tf_topics, *self.calib_topics,
                  *self.keypoint_plans}
        if self.plan.color is not None:
            topics.add(self.plan.color.topic)
        return sorted(topics)

    # --- ingest one message ---
    def _take(self, raw: Any) -> None:
        topic = raw.channel.topic
        number = self.numbers.get(topic, 0)
        self.numbers[topic] = number + 1
        try:
            msg = self.decoder.decode(raw.schema, raw.channel, raw.message)
        except DecodeProblem as problem:
            self.sink.warn(topic, f"{self._where(topic, number)}: {problem}; skipped")
            return
        state = self.state
        if isinstance(msg, TransformsMessage):
            static = topic in self.static_tf_topics
            for sample in msg.transforms:
                state.tree.add(sample, static=static)
                if not static:
                    state.watermark[topic] = max(state.watermark.get(topic, sample.stamp_ns), sample.stamp_ns)
            return
        if isinstance(msg, CalibrationMessage):
            state.calibration[topic] = msg
            state.watermark[topic] = max(state.watermark.get(topic, msg.stamp_ns), msg.stamp_ns)
            return
        stamp = msg.stamp_ns
        state.watermark[topic] = max(state.watermark.get(topic, stamp), stamp)
        if topic == self.depth.topic:
            state.last_depth_stamp = stamp
            before = self.start_ns is not None and stamp < self.start_ns
            if before or (self.end_ns is not None and stamp > self.end_ns):
                return
            item = _Pending(stamp, raw.message.log_time, number, msg)
            position = bisect.bisect_right([p.stamp_ns for p in state.pending], stamp)
            state.pending.insert(position, item)
        elif self.plan.color is not None and topic == self.plan.color.topic:
            state.colors.append(_Timed(stamp, number, msg))
            if len(state.colors) > MAX_BUFFERED_COLOR:
                state.colors.popleft()
        elif topic in self.laser_topics:
            scans = state.scans.setdefault(topic, deque())
            scans.append(_Timed(stamp, number, msg))
            if len(scans) > MAX_BUFFERED_SCANS:
                scans.popleft()
        elif topic in self.keypoint_plans:
            buffer = state.keypoints.setdefault(topic, deque())
            buffer.append(_Timed(stamp, number, msg))
            if len(buffer) > MAX_BUFFERED_KEYPOINTS:
                buffer.popleft()

    # --- readiness and emission ---
    def _ready(self, item: _Pending, now_log_ns: int | None) -> bool:
        if now_log_ns is None or len(self.state.pending) > MAX_PENDING_FRAMES:
            return True
        if now_log_ns - item.log_time_ns > self.max_wait:
            return True
        water = self.state.watermark
        if self.plan.color is not None and water.get(self.plan.color.topic, -1) < item.stamp_ns + self.color_window:
            return False
        if any(water.get(topic, -1) < item.stamp_ns + self.laser_window for topic in self.laser_topics):
            return False
        if any(water.get(topic, -1) < item.stamp_ns + window for topic, window in self.keypoint_windows.items()):
            return False
        if self.tf_topics and max(water.get(topic, -1) for topic in self.tf_topics) < item.stamp_ns + self.laser_window:
            return False
        calib = self.depth.calibration_topic
        return not (calib is not None and calib not in self.state.calibration)

    def _emit_ready(self, now_log_ns: int | None) -> Iterator[Frame]:
        state = self.state
        while state.pending and self._ready(state.pending[0], now_log_ns):
            item = state.pending.pop(0)
            frame = self._frame(item)
            self._prune(item.stamp_ns)
            if frame is not None:
                yield frame

    def _prune(self, emitted_stamp: int) -> None:
        state = self.state
        reference = state.pending[0].stamp_ns if state.pending else emitted_stamp
        while state.colors and state.colors[0].stamp_ns < reference - self.color_window:
            state.colors.popleft()
        for scans in state.scans.values():
            while scans and scans[0].stamp_ns < reference - self.laser_window:
                scans.popleft()
        for topic, buffer in state.keypoints.items():
            window = self.keypoint_windows[topic]
            while buffer and buffer[0].stamp_ns < reference - window:
                buffer.popleft()
        state.tree.prune_before(reference - self.max_wait)

    def _prune_idle(self) -> None:
        """With no depth waiting, keep only what a future depth message could still attach."""
        state = self.state
        if state.pending:
            return
        if state.colors:
            newest = state.colors[-1].stamp_ns
            reference = newest if state.last_depth_stamp is None else min(newest, state.last_depth_stamp)
            while state.colors and state.colors[0].stamp_ns < reference - self.color_window:
                state.colors.popleft()
        for scans in state.scans.values():
            if scans:
                newest = scans[-1].stamp_ns
                reference = newest if state.last_depth_stamp is None else min(newest, state.last_depth_stamp)
                while scans and scans[0].stamp_ns < reference - self.laser_window:
                    scans.popleft()
        for topic, buffer in state.keypoints.items():
            if buffer:
                newest = buffer[-1].stamp_ns
                reference = newest if state.last_depth_stamp is None else min(newest, state.last_depth_stamp)
                while buffer and buffer[0].stamp_ns < reference - self.keypoint_windows[topic]:
                    buffer.popleft()

    def _frame(self, item: _Pending) -> Frame | None:
        depth = self._depth(item)
        if depth is None:
            return None
        frame = Frame(index=self.index, stamp_ns=item.stamp_ns, fixed_frame=self.fixed, depth=depth,
                      color=self._color(item.stamp_ns), lasers=self._lasers(item.stamp_ns),
                      keypoints=self._keypoints(item.stamp_ns), up_fixed=self.plan.up_fixed)
        self.index += 1
        return frame

    def _depth(self, item: _Pending) -> DepthObservation | None:
        topic, msg = self.depth.topic, item.msg
        where = self._where(topic, item.number, item.stamp_ns)
        intrinsics = None
        try:
            if self.depth.kind == CLOUD:
                points, pixel_uv, shape = cloud_points(msg)
            else:
                calib = self.state.calibration.get(self.depth.calibration_topic or "")
                if calib is None:
                    self.sink.warn(topic, f"{where}: no calibration received yet on {self.depth.calibration_topic}; "
                                   "skipped")
                    return None
                intrinsics = calib.intrinsics
                points, pixel_uv = depth_image_points(msg, intrinsics)
                shape = (msg.height, msg.width)
        except DecodeProblem as problem:
            self.sink.warn(topic, f"{where}: {problem}; skipped")
            return None
        frame_id = msg.frame_id or self.depth.frame_id
        sensor2fixed = self._to_fixed(frame_id, item.stamp_ns, topic)
        if sensor2fixed is None:
            return None
        points_fixed = points @ sensor2fixed[:3, :3].T + sensor2fixed[:3, 3]
        return DepthObservation(self.depth.sensor_id, frame_id, item.stamp_ns, points_fixed, sensor2fixed,
                                pixel_uv, shape, intrinsics)

    def _color(self, stamp_ns: int) -> ColorObservation | None:
        plan = self.plan.color
        if plan is None or not self.state.colors:
            return None
        nearest = min(self.state.colors, key=lambda timed: abs(timed.stamp_ns - stamp_ns))
        if abs(nearest.stamp_ns - stamp_ns) > self.color_window:
            return None
        calib = self.state.calibration.get(plan.calibration_topic or "")
        where = self._where(plan.topic, nearest.number, nearest.stamp_ns)
        if calib is None:
            self.sink.warn(plan.topic, f"{where}: no calibration received yet on {plan.calibration_topic}; "
                           "colour not attached")
            return None
        msg = nearest.msg
        try:
            rgb = decode_compressed(msg) if plan.kind == COMPRESSED_IMAGE else decode_color(msg)
        except DecodeProblem as problem:
            self.sink.warn(plan.topic, f"{where}: {problem}; colour not attached")
            return None
        intrinsics = calib.intrinsics
        if (intrinsics.width, intrinsics.height) not in ((rgb.shape[1], rgb.shape[0]), (0, 0)):
            self.sink.warn(plan.topic, f"{where}: image is {rgb.shape[1]}x{rgb.shape[0]} but its calibration is "
                           f"{intrinsics.width}x{intrinsics.height}; colour not attached")
            return None
        frame_id = msg.frame_id or plan.frame_id
        camera2fixed = self._to_fixed(frame_id, nearest.stamp_ns, plan.topic)
        if camera2fixed is None:
            return None
        return ColorObservation(plan.sensor_id, frame_id, nearest.stamp_ns, rgb, intrinsics, camera2fixed)

    def _lasers(self, stamp_ns: int) -> tuple[LaserObservation, ...]:
        observations = []
        for topic, plan in self.laser_topics.items():
            for timed in self.state.scans.get(topic, ()):
                if abs(timed.stamp_ns - stamp_ns) > self.laser_window:
                    continue
                msg = timed.msg
                frame_id = msg.frame_id or plan.frame_id
                laser2fixed = self._to_fixed(frame_id, timed.stamp_ns, topic)
                if laser2fixed is None:
                    continue
                points = scan_points(msg) @ laser2fixed[:3, :3].T + laser2fixed[:3, 3]
                observations.append(LaserObservation(plan.sensor_id, frame_id, timed.stamp_ns, points, laser2fixed))
        return tuple(sorted(observations, key=lambda obs: (obs.stamp_ns, obs.sensor_id)))

    def _keypoints(self, stamp_ns: int) -> tuple[Keypoint2D, ...]:
        """The keypoints of the nearest message of each keypoint channel within its window."""
        found: list[Keypoint2D] = []
        for topic, plan in self.keypoint_plans.items():
            buffer = self.state.keypoints.get(topic)
            if not buffer:
                continue
            nearest = min(buffer, key=lambda timed: abs(timed.stamp_ns - stamp_ns))
            if abs(nearest.stamp_ns - stamp_ns) > self.keypoint_windows[topic] or not nearest.msg.keypoints:
                continue
            calib = self.state.calibration.get(plan.calibration_topic or "")
            if calib is None:
                where = self._where(topic, nearest.number, nearest.stamp_ns)
                self.sink.warn(topic, f"{where}: no calibration received yet on {plan.calibration_topic}; "
                               "keypoints not attached")
                continue
            frame_id = nearest.msg.frame_id or plan.frame_id
            camera2fixed = self._to_fixed(frame_id, nearest.stamp_ns, topic)
            if camera2fixed is None:
                continue
            found.extend(keypoints_in_fixed(nearest.msg, plan.sensor_id, calib.intrinsics, camera2fixed))
        return tuple(found)

    def run(self) -> Iterator[Frame]:
        low, high = read_window(self.plan, self.start_ns, self.end_ns)
        for raw in self.source.messages(topics=self._topics(), start_ns=low, end_ns=high, sink=self.sink):
            self._take(raw)
            yield from self._emit_ready(raw.message.log_time)
            self._prune_idle()
        yield from self._emit_ready(None)
        self.sink.finish()


def assemble_frames(source: McapSource, plan: ReadPlan, sink: ProblemSink, *, start_ns: int | None = None,
                    end_ns: int | None = None) -> Iterator[Frame]:
    """Stream the Frames of `source` following `plan` (which must have a depth source and fixed frame)."""
    return _Assembler(source, plan, sink, start_ns, end_ns).run()
