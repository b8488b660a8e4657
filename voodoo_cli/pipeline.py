"""`voodoo track` for one log: ingest -> measurements -> tracker -> the three output files.

Per log `NAME.mcap` the outputs in `out_dir` are `NAME.poses.jsonl`, `NAME.timing.csv` and
`NAME.steps.csv` (docs/contracts.md). All three stream to `*.partial` files and are renamed only when
the whole log has been tracked, the poses file last: an interrupted run (Ctrl-C, a crash) leaves no
half file, and a poses file is only ever beside the reports of the same run. A rerun skips a log whose
three files exist and whose poses header carries the same settings fingerprint (`run.settings_sha256`,
see `pipeline_config.ResolvedRun.settings_sha256`); `force` redoes it.

The frames tracked before the body's sizes settled (the proportion trials and the girth reading) are
held back and written once they have, tracked again with the settled sizes from the log read a second
time (`tracker.refine`, pipeline_refine.py); later frames are written as they come.

A log that cannot be read becomes a failed `LogReport` (one line naming the file), never an
exception, so that a batch goes on. A truncated log (the reader stops early with an `InputError`,
or reports a problem of severity "error") keeps what was read: complete outputs for the readable
frames, a warning, and the report's exit code 3.

Many logs: `voodoo_cli/batch.py`.
"""

from __future__ import annotations

import contextlib
import os
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from voodoo_cli.errors import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_OK, InputError, LogFormatError, VoodooError
from voodoo_cli.pipeline_config import ALL_SENSORS, ResolvedRun, TrackOptions, header_roles, resolve
from voodoo_cli.pipeline_ensemble import FrameMerger, member_settings
from voodoo_cli.pipeline_outputs import (
    LogOutputs,
    OutputPaths,
    log_identity,
    output_paths,
    outputs_complete,
    run_header,
)
from voodoo_cli.pipeline_refine import (
    HeldFrame,
    StartRefiner,
    counts_of,
    pick_facing_the_walk,
    retrack,
    retrack_backward,
)

if TYPE_CHECKING:
    from voodoo_cli.tracking import Tracker, TrackerSettings

__all__ = [
    "LogReport",
    "OutputPaths",
    "ProgressSink",
    "TrackOptions",
    "check_options",
    "failed_report",
    "output_paths",
    "outputs_complete",
    "track_log",
    "track_resolved",
]


class ProgressSink(Protocol):
    """What `track_log` / `track_logs` tell a progress display. Every method is optional."""

    def log_started(self, log: str, total_frames: int) -> None: ...
    def frame_done(self, log: str) -> None: ...
    def log_finished(self, report: LogReport) -> None: ...


@dataclass(frozen=True)
class LogReport:
    """What happened to one log.

    `status`: "tracked" (outputs written), "skipped" (outputs already complete for these settings),
    "truncated" (the log ended early; outputs written for what was read; exit code 3) or "failed"
    (no outputs; `error` says why). `frames` counts frames written; `tracked_frames` those whose status
    is not "lost"; `refined_frames` those written from the second tracking of the start with the settled
    body (`tracker.refine`); `seconds` the wall time of reading and tracking.
    """

    log: str
    status: str
    exit_code: int = EXIT_OK
    frames: int = 0
    tracked_frames: int = 0
    mean_icp_steps: float = 0.0
    refined_frames: int = 0
    ensemble_picks: tuple[int, ...] = ()  # frames written from each tracker of an ensemble (empty: one tracker)
    seconds: float = 0.0
    poses_path: str | None = None
    outputs: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    error: str | None = None
    traceback: str | None = None  # internal errors (bugs) only

    @property
    def ok(self) -> bool:
        return self.exit_code == EXIT_OK

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0

    @property
    def tracked_percent(self) -> float:
        return 100.0 * self.tracked_frames / self.frames if self.frames else 0.0

    def summary(self) -> str:
        """One line for the console."""
        if self.status == "failed":
            return f"{self.log}: failed: {self.error}"
        if self.status == "skipped":
            return f"{self.log}: skipped, outputs complete for these settings -> {self.poses_path} (--force redoes)"
        text = (
            f"{self.log}: {self.frames} frames, {self.tracked_percent:.1f}% tracked, "
            f"{self.mean_icp_steps:.2f} ICP steps/frame, {self.fps:.1f} frames/s -> {self.poses_path}"
        )
        if self.refined_frames:
            text += f" (first {self.refined_frames} frames tracked again with the settled body)"
        if self.ensemble_picks:
            picks = "/".join(map(str, self.ensemble_picks))
            text += f" (ensemble of {len(self.ensemble_picks)}: frames from each {picks})"
        return text + (" (log truncated)" if self.status == "truncated" else "")


# --- the pieces other parts provide; looked up at call time so tests can put fakes in their place ---


def _open_log(path: Path, options: TrackOptions, start_ns: int | None, end_ns: int | None):
    from voodoo_cli.ingest import open_log

    return open_log(
        path,
        tof_topic=options.tof_topic,
        camera_topic=options.camera_topic,
        laser_topic=options.laser_topic,
        fixed_frame=options.fixed_frame,
        up=options.up,
        start_ns=start_ns,
        end_ns=end_ns,
    )


def _build_measurements(frame, settings, sensors: frozenset[str]):
    from voodoo_cli.sensors import build_measurements

    return build_measurements(frame, settings, sensors)


def _make_tracker(body, settings, up_fixed, clock: Callable[[], float]):
    from voodoo_cli.tracking import Tracker

    return Tracker(body, settings, up_fixed=up_fixed, clock=clock)


class _Member:
    """One tracker of the run (of the ensemble's members, pipeline_ensemble.py): its settings, the tracker
    (made at the first frame, which tells the up direction) and its start refiner."""

    def __init__(self, settings) -> None:
        self.settings = settings
        self.tracker = None
        self.refiner = StartRefiner(settings.refine.enabled, settings.refine.max_frames)


def _sensors_used(reader, fused: frozenset[str]) -> dict[str, str | None]:
    """Role -> topic of the channel used, for the header; None for a sensor not fused or absent."""
    inventory = getattr(reader, "inventory", None)
    sources = {s.role: s.topic for s in getattr(inventory, "sensors", ())}
    return {role: (sources.get(role) if used else None) for role, used in header_roles(fused).items()}


def _window_ns(reader_start_ns: int | None, options: TrackOptions) -> tuple[int | None, int | None]:
    if reader_start_ns is None:
        return None, None
    start = None if options.start_s is None else reader_start_ns + round(options.start_s * 1e9)
    end = None if options.end_s is None else reader_start_ns + round(options.end_s * 1e9)
    return start, end


def _log_start_ns(log: Path) -> int | None:
    """The log time of the log's first message, the origin of --start/--end; None when unreadable
    (the reader then says what is wrong with the file)."""
    from mcap.reader import make_reader

    try:
        with open(log, "rb") as stream:
            summary = make_reader(stream).get_summary()
            if summary is not None and summary.statistics is not None and summary.statistics.message_count:
                return int(summary.statistics.message_start_time)
            stream.seek(0)  # no summary (an unfinished recording): the first message in the file
            for _schema, _channel, message in make_reader(stream).iter_messages(log_time_order=False):
                return int(message.log_time)
    except Exception:  # any mcap decoding error: open_log reports the file's problem properly
        return None
    return None


def _frames_safely(reader, stopped: list[InputError]) -> Iterator[Any]:
    """The reader's frames; an InputError mid-log (a truncated file) ends the iteration, kept in `stopped`."""
    iterator = iter(reader.frames())
    while True:
        try:
            frame = next(iterator)
        except StopIteration:
            return
        except InputError as error:
            stopped.append(error)
            return
        yield frame


def check_options(options: TrackOptions) -> None:
    from voodoo_cli.errors import ConfigError

    if options.start_s is not None and options.start_s < 0:
        raise ConfigError(f"--start {options.start_s}: must be >= 0 s (seconds from the log's start)")
    if options.start_s is not None and options.end_s is not None and options.end_s <= options.start_s:
        raise ConfigError(f"--end {options.end_s} must be after --start {options.start_s}")
    if options.up is not None:
        from voodoo_cli.ingest import parse_up

        parse_up(options.up)  # ConfigError for a bad value, before any log is opened


def _track_resolved(
    log: Path, out_dir: Path, run: ResolvedRun, progress: ProgressSink | None, clock: Callable[[], float]
) -> LogReport:
    options = run.options
    paths = output_paths(log, out_dir)
    if not log.is_file():
        raise InputError("no such file" if not log.exists() else "is not a file", path=log)
    sha = run.settings_sha256(log_identity(log))
    if not options.force and outputs_complete(paths, sha):
        return LogReport(
            log=str(log), status="skipped", poses_path=str(paths.poses), outputs=tuple(str(p) for p in paths.all())
        )

    started = clock()
    start_ns = end_ns = None
    if options.start_s is not None or options.end_s is not None:
        start_ns, end_ns = _window_ns(_log_start_ns(log), options)
    reader = _open_log(log, options, start_ns, end_ns)
    warnings = list(run.warnings)
    fused = frozenset(options.sensors or ALL_SENSORS)
    sensors_used = _sensors_used(reader, fused)
    asked = header_roles(options.sensors) if options.sensors else {}
    for role in sorted(r for r, used in asked.items() if used):  # only a sensor asked for by name is missed aloud
        if sensors_used.get(role) is None:
            warnings.append(f"{log}: --sensors asks for {role} but the log has no {role} channel; tracking without it")

    total = 0
    with contextlib.suppress(Exception):
        total = int(reader.expected_frames())
    if progress is not None and hasattr(progress, "log_started"):
        progress.log_started(str(log), total)

    calibration = None
    if options.calibrate:
        run, calibration, more = _calibrate(log, run, start_ns, end_ns, fused, clock)
        warnings.extend(more)

    stopped: list[InputError] = []
    outputs: LogOutputs | None = None
    # one member per tracker of the ensemble (pipeline_ensemble.py); without one, the run's tracker alone
    members = [_Member(settings) for settings in member_settings(run.tracker_settings)]
    merger = FrameMerger(len(members))

    @contextlib.contextmanager
    def read_again():
        again = _open_log(log, options, start_ns, end_ns)  # the log read again: the held frames' measurements
        try:
            yield _frames_safely(again, [])
        finally:
            if hasattr(again, "close"):
                again.close()

    def build(frame):
        return _build_measurements(frame, run.sensor_settings, fused)

    def make(body, settings, up_fixed):
        return _make_tracker(body, settings, up_fixed, clock)

    def retrack_held(member: _Member) -> Callable[[list[HeldFrame], Any], list[HeldFrame]]:
        settings = member.settings

        def again(held: list[HeldFrame], body) -> list[HeldFrame]:
            backward = None
            read: list = []  # the held frames as the backward pass read and built them, for the forward pass
            # (not with --init: a pose for the first frame)
            if settings.refine.direction in ("backward", "both") and run.init is None:
                with read_again() as frames:
                    backward = retrack_backward(held, body, settings, frames, build, make, clock,
                                                settings.refine.max_held_mb * 1e6, keep=read)  # fmt: skip
                if backward is not None and settings.refine.direction == "backward":
                    return backward
            if read:
                forward = retrack(held, body, settings, (), build, make, None, clock, read=read)
            else:
                with read_again() as frames:
                    forward = retrack(held, body, settings, frames, build, make,
                                      None if run.init is None else run.init.limb2fixed, clock)  # fmt: skip
            if backward is None:
                return forward
            return pick_facing_the_walk(forward, backward, body.root, member.tracker.up_fixed, settings.heading)

        return again

    def release(k: int) -> None:
        member = members[k]
        for h in member.refiner.release(member.tracker.body, retrack_held(member)):
            merger.finished(k, h)

    def write_ready() -> None:
        for h in merger.ready():
            outputs.write(h.index, h.result, h.counts, h.s_measurements)

    with contextlib.ExitStack() as stack:
        if hasattr(reader, "close"):
            stack.callback(reader.close)
        read = 0  # frames read (the first starts from --init)
        for frame in _frames_safely(reader, stopped):
            if outputs is None:
                fixed = frame.fixed_frame
                if run.init is not None and run.init.frame_id != fixed:
                    warnings.append(
                        f"{log}: --init pose is in frame {run.init.frame_id!r}, the log's fixed frame is {fixed!r}"
                    )
                header = run_header(run, log, fixed, sensors_used, sha, calibration)
                outputs = stack.enter_context(LogOutputs(paths, header, run.tracker_settings.smoothing))
                for member in members:
                    member.tracker = _make_tracker(run.body, member.settings, frame.up_fixed, clock)
            t0 = clock()
            measurements = _build_measurements(frame, run.sensor_settings, fused)
            s_measurements = clock() - t0
            init = None
            if run.init is not None and read == 0:
                init = run.init.limb2fixed
            read += 1
            merger.read(frame.index)
            for k, member in enumerate(members):
                result = member.tracker.track(frame.stamp_ns, measurements, init=init)
                if member.refiner.holding:
                    member.refiner.hold(frame.index, frame.stamp_ns, result, measurements, s_measurements)
                    if member.refiner.due(member.tracker):
                        release(k)
                else:
                    merger.finished(k, HeldFrame(frame.index, int(frame.stamp_ns), result, counts_of(measurements),
                                                 float(s_measurements)))  # fmt: skip
            write_ready()
            if progress is not None and hasattr(progress, "frame_done"):
                progress.frame_done(str(log))
        for k, member in enumerate(members):
            if member.refiner.holding and member.tracker is not None:  # the log ended before the body settled
                release(k)
        if outputs is not None:
            write_ready()
    seconds = clock() - started

    problems = [p for p in getattr(reader, "problems", ())]
    if outputs is None:  # nothing to write: the log fails as a whole
        if stopped:
            raise stopped[0]
        errors = [p for p in problems if getattr(p, "severity", "warning") == "error"]
        if errors:
            raise LogFormatError(str(errors[0].message), path=log)
        raise InputError("no depth frames to track" + _window_text(options), path=log)
    truncated = bool(stopped) or any(getattr(p, "severity", "warning") == "error" for p in problems)
    warnings.extend(str(p) for p in problems)
    warnings.extend(_out_of_view_warning(log, members[0].tracker, members[0].settings))
    warnings.extend(f"{error} (the outputs hold the frames read before it)" for error in stopped)
    return LogReport(
        log=str(log),
        status="truncated" if truncated else "tracked",
        exit_code=EXIT_BAD_INPUT if truncated else EXIT_OK,
        frames=outputs.frames,
        tracked_frames=outputs.tracked,
        mean_icp_steps=outputs.icp_steps / outputs.frames if outputs.frames else 0.0,
        refined_frames=members[0].refiner.refined,
        ensemble_picks=tuple(merger.picked) if len(members) > 1 else (),
        seconds=seconds,
        poses_path=str(paths.poses),
        outputs=tuple(str(p) for p in paths.all()),
        warnings=tuple(dict.fromkeys(warnings)),
    )


def _out_of_view_warning(log: Path, tracker: Tracker | None, settings: TrackerSettings) -> list[str]:
    """Why frames stayed lost although the person was found: the start fitted, but less than
    `init.min_in_view` of the model lay inside the depth sensor's view (a person close to the sensor, with
    the head and the legs outside it, or at the view's edge). Without this a log of such frames reads
    "0.0% tracked" and nothing more."""
    n = 0 if tracker is None else tracker.starts_out_of_view
    if not n:
        return []
    share = settings.loss.min_in_view if settings.init.min_in_view is None else settings.init.min_in_view
    return [f"{log}: {n} frame{'s' if n != 1 else ''} left lost although a person was found: less than "
            f"{share:.0%} of the fitted model lay in the depth sensor's view (the person partly outside it: "
            f"close to the sensor, or at the view's edge; tracker.init.min_in_view)"]


def _calibrate(
    log: Path, run: ResolvedRun, start_ns: int | None, end_ns: int | None, fused: frozenset[str],
    clock: Callable[[], float],
) -> tuple[ResolvedRun, dict[str, Any] | None, list[str]]:  # fmt: skip
    """`--calibrate` (docs/calibration.md): read the calibration window (the first `window_s` seconds of the
    frames to track), fit the limb sizes to it, and return the run with the calibrated body and tracker
    settings, the header's `calibration` report, and warnings. The log is read again for the tracking."""
    from dataclasses import replace

    from voodoo_cli.model import BodyModel
    from voodoo_cli.pipeline_config import to_jsonable
    from voodoo_cli.tracking.calibrate import CalibrationFrame, calibrate

    if not isinstance(run.body, BodyModel):
        return run, None, [f"{log}: --calibrate needs a voodoo body model; tracking with the body model's sizes"]
    settings = run.calibration_settings
    window: list[CalibrationFrame] = []
    reader = _open_log(log, run.options, start_ns, end_ns)
    try:
        for frame in _frames_safely(reader, []):  # a damaged log is reported by the tracking pass
            if window and frame.stamp_ns - window[0].stamp_ns > settings.window_s * 1e9:
                break
            init = run.init.limb2fixed if (run.init is not None and not window) else None
            measurements = _build_measurements(frame, run.sensor_settings, fused)
            window.append(CalibrationFrame(frame.index, frame.stamp_ns, measurements, frame.up_fixed, init))
    finally:
        if hasattr(reader, "close"):
            reader.close()
    result = calibrate(
        window, run.body, run.tracker_settings, settings, lambda body, s, up: _make_tracker(body, s, up, clock)
    )
    calibrated = replace(
        run,
        body=result.body,
        body_json=to_jsonable(result.body.to_json()),
        tracker_settings=result.tracker_settings,
        tracker_json=to_jsonable(result.tracker_settings),
    )
    return calibrated, result.report, [f"{log}: {w}" for w in result.warnings]


def _window_text(options: TrackOptions) -> str:
    if options.start_s is None and options.end_s is None:
        return ""
    return f" between --start {options.start_s} s and --end {options.end_s} s"


def failed_report(log: Path, error: BaseException) -> LogReport:
    """A failed log as a report: a VoodooError keeps its exit code; anything else is a bug (exit 1)."""
    if isinstance(error, VoodooError):
        message = str(error)
        if str(log) not in message:
            message = f"{log}: {message}"
        return LogReport(log=str(log), status="failed", exit_code=error.exit_code, error=message)
    text = "".join(traceback.format_exception(type(error), error, error.__traceback__))
    return LogReport(
        log=str(log),
        status="failed",
        exit_code=EXIT_INTERNAL,
        error=f"{log}: internal error {type(error).__name__}: {error}",
        traceback=text,
    )


def track_resolved(
    log: Path,
    out_dir: Path,
    run: ResolvedRun,
    progress: ProgressSink | None = None,
    *,
    clock: Callable[[], float] = time.perf_counter,
) -> LogReport:
    """`track_log` with the settings already resolved (what batch workers call); never raises for a bad
    log. KeyboardInterrupt / SystemExit pass through (partial outputs are removed on the way)."""
    log = Path(log)
    try:
        report = _track_resolved(log, Path(out_dir), run, progress, clock)
    except Exception as error:
        report = failed_report(log, error)
    if progress is not None and hasattr(progress, "log_finished"):
        progress.log_finished(report)
    return report


def track_log(
    log: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    options: TrackOptions | None = None,
    progress: ProgressSink | None = None,
) -> LogReport:
    """Track one log into `out_dir`; see the module docstring for the files and the rerun rule.

    Bad settings (`ConfigError`) and a bad `--init` file (`InputError`) raise; a bad log does not, it
    gives a report with status "failed".
    """
    options = options or TrackOptions()
    check_options(options)
    run = resolve(options)
    return track_resolved(Path(log), Path(out_dir), run, progress)

