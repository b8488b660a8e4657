"""`voodoo info LOG...`: what a log holds and whether voodoo can use it, as text or JSON.

For each log: duration, every channel (topic, schema, encoding, count, rate), the sensors chosen and
the alternatives not used, TF frames, the fixed frame and up direction, and every problem found.
Unless `quick`, every frame is also assembled once (as `voodoo track` would read it), so damaged
messages show up as problems and the frame counts are real.

Exit code per log: 0 when it is usable and no problem was found; 3 (EXIT_BAD_INPUT) when it could
not be opened, has no usable depth source, or any problem was found (whatever was readable is still
reported). Several logs: 0 if all are clean, 3 if all failed, 6 (EXIT_SOME_FAILED) if some did.
"""

from __future__ import annotations

import datetime as dt
import json
from dataclasses import dataclass, field

from voodoo_cli.errors import EXIT_BAD_INPUT, EXIT_OK, EXIT_SOME_FAILED, ConfigError, VoodooError
from voodoo_cli.ingest.reader import open_log
from voodoo_cli.ingest.types import LogInventory, Problem

__all__ = ["InfoResult", "LogReport", "info_logs", "report_log"]


@dataclass(frozen=True)
class LogReport:
    """The information on one log. `inventory` is None when the log could not be opened (`error` says why)."""

    path: str
    inventory: LogInventory | None
    error: str | None = None
    frames_read: int | None = None
    frames_with_color: int = 0
    frames_with_laser: int = 0
    problems: tuple[Problem, ...] = ()
    usable: bool = False
    frames_with_keypoints: int = 0

    @property
    def failed(self) -> bool:
        return self.error is not None or not self.usable or bool(self.problems)

    @property
    def exit_code(self) -> int:
        return EXIT_BAD_INPUT if self.failed else EXIT_OK


@dataclass(frozen=True)
class InfoResult:
    """What `voodoo info` prints: `text` on stdout, `messages` (one line each) on stderr, and its exit code."""

    text: str
    messages: tuple[str, ...] = field(default=())
    exit_code: int = EXIT_OK
    reports: tuple[LogReport, ...] = ()


def report_log(path: str, *, quick: bool = False, **overrides: object) -> LogReport:
    """Open one log and (unless `quick`) read all its frames once; never raises for bad input."""
    try:
        reader = open_log(path, **overrides)  # type: ignore[arg-type]
    except ConfigError:
        raise  # a bad option is the user's command, not the log: stop with exit code 4
    except VoodooError as error:
        return LogReport(path, None, error=str(error))
    inventory = reader.inventory
    usable = any(sensor.role == "tof" for sensor in inventory.sensors)
    frames_read = None
    with_color = with_laser = with_keypoints = 0
    if usable and not quick:
        frames_read = 0
        try:
            for frame in reader.frames():
                frames_read += 1
                with_color += frame.color is not None
                with_laser += bool(frame.lasers)
                with_keypoints += bool(frame.keypoints)
        except VoodooError as error:
            return LogReport(path, inventory, str(error), frames_read, with_color, with_laser, tuple(reader.problems),
                             frames_with_keypoints=with_keypoints)
        usable = frames_read > 0
    return LogReport(path, inventory, None, frames_read, with_color, with_laser, tuple(reader.problems), usable,
                     frames_with_keypoints=with_keypoints)


def _utc(ns: int) -> str:
    return dt.datetime.fromtimestamp(ns / 1e9, tz=dt.UTC).strftime("%Y-%m-%d %H:%M:%S.%f")[:-4] + " UTC"


def _axis(up: tuple[float, float, float] | None) -> str:
    if up is None:
        return "-"
    names = {(1.0, 0.0, 0.0): "+x", (0.0, 1.0, 0.0): "+y", (0.0, 0.0, 1.0): "+z",
             (-1.0, 0.0, 0.0): "-x", (0.0, -1.0, 0.0): "-y", (0.0, 0.0, -1.0): "-z"}
    key = tuple(float(v) + 0.0 for v in up)
    return names.get(key, ",".join(f"{v:.3f}" for v in up))


def _table(rows: list[list[str]], indent: str = "  ") -> list[str]:
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    right = {3, 4}
    lines = []
    for row in rows:
        cells = [cell.rjust(widths[i]) if i in right else cell.ljust(widths[i]) for i, cell in enumerate(row)]
        lines.append((indent + "  ".join(cells)).rstrip())
    return lines


def _text(report: LogReport) -> str:
    lines = [f"== {report.path}"]
    inv = report.inventory
    if inv is None:
        lines.append(f"error      {report.error}")
        return "\n".join(lines)
    span = f" ({_utc(inv.start_ns)} to {_utc(inv.end_ns)})" if inv.message_count else ""
    reading = "indexed" if inv.indexed else "no usable index: read record by record"
    lines.append(f"duration   {inv.duration_s:.2f} s{span}")
    lines.append(f"messages   {inv.message_count} in {len(inv.channels)} channels; profile {inv.profile or '-'}; "
                 f"{reading}")
    lines.append("channels")
    rows = [["topic", "schema", "encoding", "count", "rate"]]
    for channel in inv.channels:
        rate = "-" if channel.rate_hz is None else f"{channel.rate_hz:.2f} Hz"
        rows.append([channel.topic, channel.schema_name or "(none)", channel.message_encoding,
                     str(channel.message_count), rate])
    lines.extend(_table(rows) if inv.channels else ["  none"])
    lines.append("sensors")
    if not inv.sensors:
        lines.append("  none usable")
    for sensor in inv.sensors:
        frame = f" [frame {sensor.frame_id}]" if sensor.frame_id else ""
        lines.append(f"  {sensor.role + ' ':<8}{sensor.topic}: {sensor.detail}{frame}")
        if sensor.alternatives:
            lines.append(f"  {'':<8}not used (one source per sensor): {', '.join(sensor.alternatives)}")
    for note in inv.notes:
        if "not used" in note:
            lines.append(f"  note: {note}")
    frames = ", ".join(inv.tf_frames) if inv.tf_frames else "no transforms"
    lines.append(f"TF frames  {frames}")
    fixed_note = next((n for n in inv.notes if n.startswith("fixed frame")), None)
    if inv.fixed_frame is None:
        lines.append("fixed      none (no depth sensor)")
    else:
        reason = f" ({fixed_note.split(': ', 1)[1]})" if fixed_note and ": " in fixed_note else ""
        lines.append(f"fixed      {inv.fixed_frame}{reason}; up {_axis(inv.up_fixed)}")
    if report.frames_read is not None:
        keypoints = (f", {report.frames_with_keypoints} with keypoints"
                     if any(s.role == "keypoints" for s in inv.sensors) else "")
        lines.append(f"frames     {report.frames_read} read: {report.frames_with_color} with colour, "
                     f"{report.frames_with_laser} with laser{keypoints}")
    if report.error:
        lines.append(f"error      {report.error}")
    if report.problems:
        lines.append("problems")
        lines.extend(f"  {p.severity}: {p.message}" for p in report.problems)
    else:
        lines.append("problems   none")
    return "\n".join(lines)


def _json(report: LogReport) -> dict:
    inv = report.inventory
    data: dict = {"path": report.path, "ok": not report.failed, "error": report.error}
    if inv is not None:
        data.update({
            "start_ns": inv.start_ns, "end_ns": inv.end_ns, "duration_s": inv.duration_s,
            "message_count": inv.message_count, "profile": inv.profile, "indexed": inv.indexed,
            "channels": [{"topic": c.topic, "schema": c.schema_name, "schema_encoding": c.schema_encoding,
                          "message_encoding": c.message_encoding, "count": c.message_count, "rate_hz": c.rate_hz}
                         for c in inv.channels],
            "sensors": [{"role": s.role, "topic": s.topic, "schema": s.schema_name, "frame_id": s.frame_id,
                         "detail": s.detail, "calibration_topic": s.calibration_topic,
                         "alternatives": list(s.alternatives)} for s in inv.sensors],
            "tf_frames": list(inv.tf_frames), "fixed_frame": inv.fixed_frame,
            "up_fixed": None if inv.up_fixed is None else list(inv.up_fixed), "notes": list(inv.notes),
        })
    data["frames"] = None if report.frames_read is None else {
        "read": report.frames_read, "with_color": report.frames_with_color, "with_laser": report.frames_with_laser,
        "with_keypoints": report.frames_with_keypoints}
    data["problems"] = [{"severity": p.severity, "message": p.message} for p in report.problems]
    return data


def info_logs(paths: list[str], *, fmt: str = "text", quick: bool = False, **overrides: object) -> InfoResult:
    """Report on every log in `paths`; see the module docstring for the exit code."""
    reports = [report_log(path, quick=quick, **overrides) for path in paths]
    messages = []
    for report in reports:
        if report.error is not None:
            messages.append(f"error: {report.error}" if report.path in report.error
                            else f"error: {report.path}: {report.error}")
        for problem in report.problems:
            messages.append(f"{problem.severity}: {problem}")
        if report.error is None and not report.usable and report.inventory is not None and not any(
                p.severity == "error" for p in report.problems):
            messages.append(f"error: {report.path}: no tracking frames could be read")
    if fmt == "json":
        text = json.dumps({"logs": [_json(report) for report in reports]}, indent=2)
    else:
        text = "\n\n".join(_text(report) for report in reports)
    failed = sum(report.failed for report in reports)
    if failed == 0:
        code = EXIT_OK
    elif failed == len(reports):
        code = EXIT_BAD_INPUT
    else:
        code = EXIT_SOME_FAILED
    return InfoResult(text, tuple(messages), code, tuple(reports))
