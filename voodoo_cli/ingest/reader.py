"""Opening a log: `open_log` gives a `LogReader` (frames, ground truth), `inspect_log` only its inventory.

Opening reads the summary (or scans a damaged file record by record), peeks at the first message
of every sensor channel, and reads /tf_static whole; it never decodes the bulk of the log. Each
`frames()` / `truth()` call opens the file anew and streams it, so a reader holds no file handle
between iterations and can be used with or without `with`.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

from voodoo_cli.errors import NoSensorDataError
from voodoo_cli.ingest.assembly import assemble_frames
from voodoo_cli.ingest.channels import ReadPlan, build_plan
from voodoo_cli.ingest.decoders import MessageDecoder
from voodoo_cli.ingest.messages import DecodeProblem
from voodoo_cli.ingest.problems import ProblemSink
from voodoo_cli.ingest.source import McapSource
from voodoo_cli.ingest.types import Frame, LogInventory, Problem, TruthFrame

__all__ = ["LogReader", "inspect_log", "open_log"]


class LogReader:
    """A log opened for reading.

    `inventory` describes the log (channels, chosen sensors, TF frames, fixed frame). `problems` starts
    with the inventory's problems and grows while `frames()` / `truth()` run: warnings for skipped
    messages, errors when reading stopped early (a truncated or corrupt file).
    """

    def __init__(self, path: str | os.PathLike[str], *, tof_topic: str | None = None,
                 camera_topic: str | None = None, laser_topic: str | None = None, fixed_frame: str | None = None,
                 up: str | None = None, start_ns: int | None = None, end_ns: int | None = None) -> None:
        self.path = os.fspath(path)
        self.problems: list[Problem] = []
        self._sink = ProblemSink(self.path, self.problems)
        self._source = McapSource.open(self.path, self._sink)
        self._plan: ReadPlan = build_plan(self._source, self._sink, tof_topic=tof_topic, camera_topic=camera_topic,
                                          laser_topic=laser_topic, fixed_frame=fixed_frame, up=up)
        self._sink.finish()
        self.inventory: LogInventory = self._plan.inventory
        self.start_ns, self.end_ns = start_ns, end_ns

    def __enter__(self) -> LogReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Nothing to release: every iteration opens and closes the file itself."""

    def expected_frames(self) -> int:
        """Number of depth messages (in the time window, estimated from the rate), for progress bars."""
        depth = self._plan.depth
        if depth is None:
            return 0
        total = next((c.message_count for c in self.inventory.channels if c.topic == depth.topic), 0)
        start = self.inventory.start_ns if self.start_ns is None else max(self.start_ns, self.inventory.start_ns)
        end = self.inventory.end_ns if self.end_ns is None else min(self.end_ns, self.inventory.end_ns)
        span = self.inventory.end_ns - self.inventory.start_ns
        if (self.start_ns is None and self.end_ns is None) or span <= 0:
            return total
        return max(0, min(total, round(total * max(0, end - start) / span) + 1))

    def frames(self) -> Iterator[Frame]:
        """One Frame per depth message, in stamp order, streaming. Raises NoSensorDataError at once when the
        log has no usable depth source."""
        if self._plan.depth is None or self._plan.fixed_frame is None:
            reason = self._plan.no_depth_reason or "no usable depth channel"
            raise NoSensorDataError(f"{reason}", path=self.path)
        return assemble_frames(self._source, self._plan, self._sink, start_ns=self.start_ns, end_ns=self.end_ns)

    def truth(self) -> Iterator[TruthFrame]:
        """The ground-truth frames (/voodoo/ground_truth, schema voodoo.GroundTruth, json) in the time window.
        Raises NoSensorDataError at once when the log has no ground-truth channel."""
        topic = self._plan.truth_topic
        if topic is None:
            raise NoSensorDataError("no ground-truth channel (schema voodoo.GroundTruth)", path=self.path)
        return self._truth(topic)

    def _truth(self, topic: str) -> Iterator[TruthFrame]:
        decoder = MessageDecoder()
        for number, raw in enumerate(self._source.messages(topics=[topic], sink=self._sink)):
            try:
                truth = decoder.decode(raw.schema, raw.channel, raw.message)
            except DecodeProblem as problem:
                self._sink.warn(topic, f"message {number} on {topic}: {problem}; skipped")
                continue
            if (self.start_ns is not None and truth.stamp_ns < self.start_ns) or (
                    self.end_ns is not None and truth.stamp_ns > self.end_ns):
                continue
            yield truth
        self._sink.finish()


def open_log(path: str | os.PathLike[str], *, tof_topic: str | None = None, camera_topic: str | None = None,
             laser_topic: str | None = None, fixed_frame: str | None = None, up: str | None = None,
             start_ns: int | None = None, end_ns: int | None = None) -> LogReader:
    """Open an MCAP log for reading frames and ground truth.

    Raises InputError (missing file), LogFormatError (not MCAP / unreadable header), ConfigError (a
    topic or frame override that does not fit the log). A log with damage or without sensors opens;
    its `inventory.problems` say so and `frames()` raises NoSensorDataError when there is no depth.
    """
    return LogReader(path, tof_topic=tof_topic, camera_topic=camera_topic, laser_topic=laser_topic,
                     fixed_frame=fixed_frame, up=up, start_ns=start_ns, end_ns=end_ns)


def inspect_log(path: str | os.PathLike[str], *, tof_topic: str | None = None, camera_topic: str | None = None,
                laser_topic: str | None = None, fixed_frame: str | None = None, up: str | None = None,
                start_ns: int | None = None, end_ns: int | None = None) -> LogInventory:
    """The inventory of a log (what `voodoo info` shows), without reading its messages."""
    return open_log(path, tof_topic=tof_topic, camera_topic=camera_topic, laser_topic=laser_topic,
                    fixed_frame=fixed_frame, up=up, start_ns=start_ns, end_ns=end_ns).inventory
