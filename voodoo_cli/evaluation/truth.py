"""Ground-truth joint positions for `voodoo eval` (formats in docs/eval.md and docs/contracts.md).

Sources, told apart by content (not by name):
- an MCAP log with the truth channel (`/voodoo/ground_truth`, JSON, schema `voodoo.GroundTruth`),
  as `voodoo simulate` writes it; only that channel is read, no sensor message is decoded;
- a JSON Lines file, one truth object per line;
- a JSON file holding an array of truth objects;
- a CSV with columns `t_ns,joint,x,y,z` (and optionally `frame_id`), one row per frame and joint.

A truth object is `{"timestamp_ns": int, "frame_id": str, "joints": {name: [x, y, z]}}` (metres;
`t_ns` is accepted for `timestamp_ns`; other keys such as `subject` are ignored). A record without
`frame_id` gets the frame_id "" (unspecified): the caller assumes the poses' frame.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any

from voodoo_cli.errors import InputError, LogFormatError
from voodoo_cli.ingest.types import TruthFrame

__all__ = ["TRUTH_SCHEMA_NAME", "TRUTH_TOPIC", "read_truth", "truth_from_records"]

TRUTH_TOPIC = "/voodoo/ground_truth"
TRUTH_SCHEMA_NAME = "voodoo.GroundTruth"
_MCAP_MAGIC = b"\x89MCAP"


def _where(path: Path, where: str) -> str:
    return f"{where}: " if where else ""


def _truth_frame(obj: Any, path: Path, where: str) -> TruthFrame:
    """One truth object -> TruthFrame; `InputError` naming the file and record if it is malformed."""
    prefix = _where(path, where)
    if not isinstance(obj, dict):
        raise InputError(f"{prefix}expected a JSON object, got {type(obj).__name__}", path=path)
    stamp = obj.get("timestamp_ns", obj.get("t_ns"))
    if isinstance(stamp, bool) or not isinstance(stamp, int):
        raise InputError(f"{prefix}'timestamp_ns' must be an integer (nanoseconds), got {stamp!r}", path=path)
    frame_id = obj.get("frame_id")
    if frame_id is not None and (not isinstance(frame_id, str) or not frame_id):
        raise InputError(f"{prefix}'frame_id' must be a non-empty string, got {frame_id!r}", path=path)
    joints = obj.get("joints")
    if not isinstance(joints, dict):
        raise InputError(f"{prefix}'joints' must be an object of joint name -> [x, y, z]", path=path)
    joints_xyz: dict[str, tuple[float, float, float]] = {}
    for name, xyz in joints.items():
        if (
            not isinstance(xyz, list | tuple)
            or len(xyz) != 3
            or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in xyz)
        ):
            raise InputError(
                f"{prefix}joint {name!r} must be [x, y, z] finite numbers (metres), got {xyz!r}", path=path
            )
        joints_xyz[str(name)] = (float(xyz[0]), float(xyz[1]), float(xyz[2]))
    return TruthFrame(stamp_ns=int(stamp), frame_id=frame_id or "", joints_xyz=joints_xyz)


def truth_from_records(records: list[Any], path: str | os.PathLike[str], where: str = "record") -> list[TruthFrame]:
    """Truth objects (already parsed JSON) -> TruthFrames sorted by stamp."""
    path = Path(path)
    frames = [_truth_frame(obj, path, f"{where} {i + 1}") for i, obj in enumerate(records)]
    return sorted(frames, key=lambda f: f.stamp_ns)


def _truth_topics(source) -> list[str]:
    """Truth channels by schema name, not topic (DESIGN.md); the documented topic when no channel has
    that schema."""
    by_schema = sorted({
        ch.topic for ch in source.channels.values()
        if (schema := source.schema_of(ch)) is not None and schema.name == TRUTH_SCHEMA_NAME
    })  # fmt: skip
    return by_schema or [TRUTH_TOPIC]


def _read_mcap(path: Path) -> list[TruthFrame]:
    """The truth messages of an MCAP log, read like the sensor data (`ingest.source.McapSource`): a file
    cut short or damaged at its end (no summary) is read record by record up to the first broken record,
    and the truth before it is used."""
    from voodoo_cli.ingest.problems import ProblemSink
    from voodoo_cli.ingest.source import McapSource

    sink = ProblemSink(str(path))
    try:
        source = McapSource.open(path, sink)
        raws = source.messages(topics=_truth_topics(source), sink=sink)
        frames: list[TruthFrame] = []
        for raw in raws:
            channel, message = raw.channel, raw.message
            if channel.message_encoding != "json":
                raise InputError(
                    f"truth channel {channel.topic} has message encoding {channel.message_encoding!r}, "
                    "expected 'json'",
                    path=path,
                )
            try:
                obj = json.loads(message.data)
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise InputError(
                    f"truth message at log time {message.log_time} on {channel.topic} is not JSON ({exc})",
                    path=path,
                ) from None
            frames.append(_truth_frame(obj, path, f"truth message at log time {message.log_time}"))
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", path=path) from exc
    broken = [p.message for p in sink.problems if p.severity == "error"]
    if not frames:
        if broken:
            raise LogFormatError(f"is not a readable MCAP log ({broken[0]})", path=path)
        raise InputError(
            f"has no ground truth: no messages on a {TRUTH_SCHEMA_NAME} channel (topic {TRUTH_TOPIC}); "
            "logs made by `voodoo simulate` have one",
            path=path,
        )
    # a truncated or corrupt tail: the truth read before it is kept (DESIGN.md: use whatever could be read)
    return sorted(frames, key=lambda f: f.stamp_ns)


def _read_csv(path: Path, text: str) -> list[TruthFrame]:
    reader = csv.DictReader(io.StringIO(text))
    needed = ("t_ns", "joint", "x", "y", "z")
    missing = [c for c in needed if c not in (reader.fieldnames or [])]
    if missing:
        raise InputError(
            f"is not a truth CSV: missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
            f"(expected columns {','.join(needed)}[,frame_id])",
            path=path,
        )
    by_stamp: dict[int, tuple[str, dict[str, tuple[float, float, float]]]] = {}
    for line, row in enumerate(reader, start=2):
        try:
            stamp = int(row["t_ns"])
            xyz = (float(row["x"]), float(row["y"]), float(row["z"]))
        except (TypeError, ValueError):
            raise InputError(
                f"line {line}: t_ns must be an integer and x, y, z numbers, got "
                f"{row['t_ns']!r}, {row['x']!r}, {row['y']!r}, {row['z']!r}",
                path=path,
            ) from None
        if not all(math.isfinite(v) for v in xyz):
            raise InputError(f"line {line}: joint {row['joint']!r} has a non-finite position", path=path)
        frame_id = (row.get("frame_id") or "").strip()
        known_frame, joints = by_stamp.setdefault(stamp, (frame_id, {}))
        if frame_id != known_frame:
            raise InputError(
                f"line {line}: frame_id {frame_id!r} differs from {known_frame!r} at t_ns {stamp}", path=path
            )
        joints[row["joint"].strip()] = xyz
    return [TruthFrame(stamp_ns=s, frame_id=fid, joints_xyz=j) for s, (fid, j) in sorted(by_stamp.items())]


def _read_json(path: Path, text: str) -> list[TruthFrame]:
    stripped = text.lstrip()
    if stripped.startswith("["):
        try:
            records = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"is not valid JSON ({exc})", path=path) from None
        return truth_from_records(records, path, "array item")
    records = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            records.append((number, json.loads(line)))
        except json.JSONDecodeError as exc:
            raise InputError(
                f"line {number} is not JSON ({exc}); expected JSON Lines of truth objects", path=path
            ) from None
    frames = [_truth_frame(obj, path, f"line {number}") for number, obj in records]
    return sorted(frames, key=lambda f: f.stamp_ns)


def read_truth(path: str | os.PathLike[str]) -> list[TruthFrame]:
    """Read ground truth from an MCAP log or a truth file; frames sorted by stamp.

    `InputError` (naming the file and the problem) when it is missing, of no known format, or empty.
    """
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            head = handle.read(len(_MCAP_MAGIC))
    except FileNotFoundError:
        raise InputError("no such file", path=path) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", path=path) from exc
    if head == _MCAP_MAGIC:
        return _read_mcap(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(
            "is neither an MCAP log nor a UTF-8 truth file (JSON Lines, JSON array, CSV)", path=path
        ) from None
    stripped = text.lstrip()
    if not stripped:
        raise InputError("is empty; expected ground truth (JSON Lines, JSON array or CSV t_ns,joint,x,y,z)", path=path)
    frames = _read_json(path, text) if stripped[0] in "[{" else _read_csv(path, text)
    if not frames:
        raise InputError("holds no ground-truth frames", path=path)
    return frames
