"""The MCAP file itself: its channels and counts, and its messages as a stream, surviving damage.

An intact file is read through its summary and index (`mcap.reader.SeekingReader`): channels and
counts come from the summary, messages in log-time order chunk by chunk. A file whose summary is
missing or unreadable (a recorder killed mid-write, a cut download) is read record by record with
`mcap.stream_reader.StreamReader`, in file order, and reading stops cleanly at the first broken
record with an error-level `Problem`; everything before it is used. (`SeekingReader` would fall back
to sorting the whole file in memory, which a long log must never do.)
"""

from __future__ import annotations

import heapq
import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from voodoo_cli.errors import InputError, LogFormatError
from voodoo_cli.ingest.problems import ProblemSink

__all__ = ["McapSource", "RawMessage"]

_MAGIC = b"\x89MCAP0\r\n"
# How many messages of each channel a streaming scan keeps for classifying channels (first) and
# for the TF tree (all of /tf_static, the first few of /tf).
_PEEK_MESSAGES = 8
_PEEK_TF_MESSAGES = 50


@dataclass(frozen=True)
class RawMessage:
    """One message record with its channel and schema (schema None when the channel has none)."""

    schema: Any
    channel: Any
    message: Any


@dataclass
class McapSource:
    """One MCAP file: header, channels, counts, time span; `messages()` streams its records.

    Use `McapSource.open(path, sink)`; problems found while scanning go to `sink`.
    """

    path: str
    profile: str
    library: str
    indexed: bool
    schemas: dict[int, Any]
    channels: dict[int, Any]
    counts: dict[int, int]
    start_ns: int
    end_ns: int
    # Streaming scans (no summary) keep the first messages of each channel for classification.
    _peeks: dict[int, list[Any]] = field(default_factory=dict)
    _summary: Any = None
    # Log-time span (first, last) of each channel, for rates: from the message indexes or the scan.
    spans: dict[int, tuple[int, int]] = field(default_factory=dict)

    @staticmethod
    def open(path: str | os.PathLike[str], sink: ProblemSink) -> McapSource:
        """Open `path`: raise InputError if missing, LogFormatError if not MCAP or unreadable from the start."""
        path = os.fspath(path)
        if not os.path.exists(path):
            raise InputError(f"no such file: {path}", path=path)
        if os.path.isdir(path):
            raise InputError(f"{path} is a directory, not an MCAP file", path=path)
        try:
            with open(path, "rb") as stream:
                head = stream.read(len(_MAGIC))
        except OSError as error:
            raise InputError(f"cannot read {path}: {error.strerror}", path=path) from error
        if head != _MAGIC:
            what = "empty" if not head else f"starts with {head!r}"
            raise LogFormatError(f"not an MCAP file ({what}; expected the MCAP magic {_MAGIC!r})", path=path)
        from mcap.reader import SeekingReader

        with open(path, "rb") as stream:
            reader = SeekingReader(stream)
            try:
                header = reader.get_header()
            except Exception as error:
                raise LogFormatError(f"MCAP header unreadable ({error!r}): file is truncated or corrupt",
                                     path=path) from error
            summary = None
            try:
                summary = reader.get_summary()
            except Exception as error:  # a truncated file ends in garbage where the footer should be
                sink.warn("", f"no readable summary at the end of the file ({type(error).__name__}): "
                          "the file is truncated or was not closed; reading it record by record")
            else:
                if summary is None:
                    sink.warn("", "the file has no summary section: reading it record by record")
        profile, library = header.profile, header.library
        if summary is not None and summary.statistics is not None and summary.chunk_indexes:
            stats = summary.statistics
            counts = {cid: int(stats.channel_message_counts.get(cid, 0)) for cid in summary.channels}
            source = McapSource(path, profile, library, True, dict(summary.schemas), dict(summary.channels), counts,
                                int(stats.message_start_time), int(stats.message_end_time))
            source._summary = summary
            source.spans = _channel_spans(path, summary)
            return source
        return McapSource._scan(path, profile, library, sink)

    @staticmethod
    def _scan(path: str, profile: str, library: str, sink: ProblemSink) -> McapSource:
        """Read every record once (no decoding): channels, counts, times, and a few messages to peek at."""
        source = McapSource(path, profile, library, False, {}, {}, {}, 0, 0)
        start, end = None, None
        peeks: dict[int, list[Any]] = {}
        limits: dict[int, int] = {}
        for raw in source._stream_records(sink):
            cid = raw.message.channel_id
            source.counts[cid] = source.counts.get(cid, 0) + 1
            log_time = raw.message.log_time
            start = log_time if start is None else min(start, log_time)
            end = log_time if end is None else max(end, log_time)
            first, last = source.spans.get(cid, (log_time, log_time))
            source.spans[cid] = (min(first, log_time), max(last, log_time))
            kept = peeks.setdefault(cid, [])
            limit = limits.get(cid)
            if limit is None:
                limit = limits[cid] = _peek_limit(raw)
            if limit < 0 or len(kept) < limit:
                kept.append(raw.message)
        for cid in source.channels:
            source.counts.setdefault(cid, 0)
        source.start_ns, source.end_ns = start or 0, end or 0
        source._peeks = peeks
        return source

    def topic_channels(self, topic: str) -> list[Any]:
        return [channel for channel in self.channels.values() if channel.topic == topic]

    def schema_of(self, channel: Any) -> Any:
        return self.schemas.get(channel.schema_id) if channel.schema_id else None

    def first_messages(self, topic: str, limit: int | None, sink: ProblemSink) -> list[RawMessage]:
        """The first `limit` messages of `topic` (all when None), without reading the rest of the file."""
        result: list[RawMessage] = []
        if not self.indexed:
            for channel in self.topic_channels(topic):
                for message in self._peeks.get(channel.id, [])[:limit]:
                    result.append(RawMessage(self.schema_of(channel), channel, message))
            return sorted(result, key=lambda raw: raw.message.log_time)
        for raw in self.messages(topics=[topic], sink=sink):
            result.append(raw)
            if limit is not None and len(result) >= limit:
                break
        return result

    def messages(self, *, topics: list[str] | None = None, start_ns: int | None = None, end_ns: int | None = None,
                 sink: ProblemSink) -> Iterator[RawMessage]:
        """Messages of `topics` (all when None) logged in [start_ns, end_ns], in log-time order when the
        file is indexed, in file order otherwise. A broken record ends the stream with an error in `sink`."""
        wanted = None if topics is None else set(topics)
        if not self.indexed:
            for raw in self._stream_records(sink):
                if wanted is not None and raw.channel.topic not in wanted:
                    continue
                t = raw.message.log_time
                if (start_ns is not None and t < start_ns) or (end_ns is not None and t > end_ns):
                    continue
                yield raw
            return
        yield from self._indexed_messages(wanted, start_ns, end_ns, sink)

    def _indexed_messages(self, wanted: set[str] | None, start_ns: int | None, end_ns: int | None,
                          sink: ProblemSink) -> Iterator[RawMessage]:
        """Chunk by chunk through the index, merged into log-time order with a small heap: a message is
        released once no later chunk can hold an earlier one. A damaged chunk is reported and skipped, so
        the rest of the log is still read."""
        from mcap.records import Chunk, Message
        from mcap.stream_reader import breakup_chunk

        summary = self._summary
        ids = None if wanted is None else {cid for cid, ch in self.channels.items() if ch.topic in wanted}
        chunks = [c for c in summary.chunk_indexes
                  if (ids is None or not c.message_index_offsets or ids & set(c.message_index_offsets))
                  and (start_ns is None or c.message_end_time >= start_ns)
                  and (end_ns is None or c.message_start_time <= end_ns)]
        chunks.sort(key=lambda c: (c.message_start_time, c.chunk_start_offset))
        heap: list[tuple[int, int, Any]] = []
        order = 0
        with open(self.path, "rb") as stream:
            from mcap.data_stream import ReadDataStream

            for position, index in enumerate(chunks):
                try:
                    stream.seek(index.chunk_start_offset + 1 + 8)
                    records = breakup_chunk(Chunk.read(ReadDataStream(stream)), validate_crc=True)
                except Exception as error:
                    span = (f"t={(index.message_start_time - self.start_ns) / 1e9:.1f}"
                            f"-{(index.message_end_time - self.start_ns) / 1e9:.1f} s")
                    sink.error(f"corrupt chunk at byte {index.chunk_start_offset} ({span}): its messages were "
                               f"skipped ({_error_text(error)})")
                    continue
                for record in records:
                    if not isinstance(record, Message):
                        continue
                    if ids is not None and record.channel_id not in ids:
                        continue
                    t = record.log_time
                    if (start_ns is not None and t < start_ns) or (end_ns is not None and t > end_ns):
                        continue
                    heapq.heappush(heap, (t, order, record))
                    order += 1
                horizon = chunks[position + 1].message_start_time if position + 1 < len(chunks) else None
                while heap and (horizon is None or heap[0][0] < horizon):
                    _, _, record = heapq.heappop(heap)
                    channel = self.channels.get(record.channel_id)
                    if channel is not None:
                        yield RawMessage(self.schema_of(channel), channel, record)

    def _broken_text(self, error: Exception, first_ns: int | None, last_ns: int | None, offset: int) -> str:
        if last_ns is None or first_ns is None:
            after = "before the first message"
        else:
            after = f"after {(last_ns - first_ns) / 1e9:.1f} s"
        size = os.path.getsize(self.path)
        kind = "truncated" if offset >= size or _is_end_of_data(error) else "corrupt"
        return f"{kind} {after}: reading stopped at byte {offset} of {size} ({_error_text(error)})"

    def _stream_records(self, sink: ProblemSink) -> Iterator[RawMessage]:
        """Every message record in file order, registering schemas and channels as they appear."""
        from mcap.records import Channel, DataEnd, Message, Schema
        from mcap.stream_reader import StreamReader

        first_ns = last_ns = None
        with open(self.path, "rb") as stream:
            records = StreamReader(stream, validate_crcs=True).records
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    return
                except Exception as error:
                    sink.error(self._broken_text(error, first_ns, last_ns, stream.tell()))
                    return
                if isinstance(record, Schema):
                    self.schemas[record.id] = record
                elif isinstance(record, Channel):
                    self.channels[record.id] = record
                elif isinstance(record, Message):
                    channel = self.channels.get(record.channel_id)
                    if channel is None:
                        sink.warn("", f"message on unknown channel id {record.channel_id}: skipped")
                        continue
                    last_ns = record.log_time
                    first_ns = last_ns if first_ns is None else min(first_ns, last_ns)
                    yield RawMessage(self.schema_of(channel), channel, record)
                elif isinstance(record, DataEnd):
                    return  # the summary section follows; nothing more to read


def _peek_limit(raw: RawMessage) -> int:
    """How many messages of this channel a streaming scan keeps (-1: all, for /tf_static)."""
    from voodoo_cli.ingest.decoders import TRANSFORMS, kind_of

    schema_name = raw.schema.name if raw.schema is not None else ""
    if kind_of(raw.channel.message_encoding, schema_name) != TRANSFORMS:
        return _PEEK_MESSAGES
    return -1 if "static" in raw.channel.topic.lower() else _PEEK_TF_MESSAGES


def _channel_spans(path: str, summary: Any) -> dict[int, tuple[int, int]]:
    """(first, last) log time of each channel from the message index records of its first and last chunks
    (two small reads per channel); a channel whose index cannot be read gets its chunks' time span."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import MessageIndex

    spans: dict[int, tuple[int, int]] = {}
    holding: dict[int, list[Any]] = {}
    for index in summary.chunk_indexes:
        for cid in index.message_index_offsets:
            holding.setdefault(cid, []).append(index)
    with open(path, "rb") as stream:
        def times(index: Any, cid: int) -> list[int]:
            try:
                stream.seek(index.message_index_offsets[cid] + 1 + 8)
                return [t for t, _ in MessageIndex.read(ReadDataStream(stream)).records]
            except Exception:
                return [index.message_start_time, index.message_end_time]

        for cid, chunks in holding.items():
            first_chunk = min(chunks, key=lambda c: c.message_start_time)
            last_chunk = max(chunks, key=lambda c: c.message_end_time)
            first_times, last_times = times(first_chunk, cid), times(last_chunk, cid)
            if first_times and last_times:
                spans[cid] = (min(first_times), max(last_times))
    return spans


def _error_text(error: Exception) -> str:
    text = str(error).strip()
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def _is_end_of_data(error: Exception) -> bool:
    from mcap.exceptions import EndOfFile

    return isinstance(error, (EndOfFile, EOFError, struct.error)) or "end of" in str(error).lower()
