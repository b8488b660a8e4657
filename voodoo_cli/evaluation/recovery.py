"""Loss detection and recovery, measured on simulated logs with scripted events (`voodoo simulate
--event leave:T0-T1`, `--event jump:T:DX,DY`).

The events and the person's visibility are read from the log's own ground-truth channel (each truth
message lists the events active at that frame and `tof_visible_fraction`, the fraction of joints that
project into the depth image), so no event time has to be passed around.

Definitions (one `RecoveryReport` per event):

- **leave**: the window is the run of frames whose truth lists `leave` (sidestep out, out of view,
  back). The person is *visible again* at the first frame after the last fully out-of-view frame whose
  visible fraction is back to the normal level (the median over the frames without events; the feet
  of a near person may be cut off at any time). That frame is the *reference*.
- **jump**: the reference is the first frame whose truth lists `jump` (the person is displaced
  between it and the previous frame).
- *lost detected*: some frame from the event's start up to `window_s` after the reference has status
  `lost` or `reinitialised` (the tracker gave the track up; since 2026-12-18 it looks for the person
  again in the frame where it lost them, so a person found at once leaves no `lost` frame).
- *recovered at*: the first frame at or after the reference from which, for `hold_s`, every frame has a
  status other than `lost` and a mean joint error below `good_mm` (10 cm). `recovery_s` is its time
  after the reference; None when it never happens.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from voodoo_cli.errors import InputError
from voodoo_cli.evaluation.metrics import EvalReport

__all__ = ["RecoveryReport", "TruthTimeline", "analyse_recovery", "frame_mean_errors", "read_truth_timeline"]

GOOD_MM = 100.0
HOLD_S = 0.3
WINDOW_S = 1.0


@dataclass(frozen=True)
class TruthTimeline:
    """Per truth frame (T,), sorted by stamp: stamps, visible fraction, active events."""

    stamps_ns: np.ndarray
    visible_fraction: np.ndarray
    events: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class RecoveryReport:
    """Recovery from one event. Times in seconds after the log's first truth frame."""

    event: str  # "leave" | "jump"
    event_start_s: float  # first frame of the event window
    reference_s: float  # leave: visible again; jump: the jump
    frames_lost: int  # frames with status "lost" from the event's start to reference + window_s
    lost_detected: bool
    first_lost_s: float | None
    reinitialised_s: float | None  # first "reinitialised" frame after the event's start
    recovered_s: float | None
    recovery_s: float | None  # recovered_s - reference_s
    error_after_mm: float | None  # mean joint error over the hold window from recovered_s
    error_at_1s_mm: float | None  # mean joint error of the frame nearest to reference + 1 s

    def to_dict(self) -> dict:
        return asdict(self)


def read_truth_timeline(log_path: str | os.PathLike[str]) -> TruthTimeline:
    """The visibility and events of each truth message of a simulated log (topic `/voodoo/ground_truth`)."""
    from mcap.reader import make_reader

    rows = []
    path = Path(log_path)
    try:
        with open(path, "rb") as handle:
            for _schema, _channel, message in make_reader(handle).iter_messages(topics=["/voodoo/ground_truth"]):
                obj = json.loads(message.data)
                rows.append((int(obj["timestamp_ns"]), float(obj.get("tof_visible_fraction", 1.0)),
                             tuple(obj.get("events") or ())))  # fmt: skip
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"cannot read the ground-truth timeline ({type(exc).__name__}: {exc})", path=path) from exc
    if not rows:
        raise InputError("has no ground-truth messages on /voodoo/ground_truth", path=path)
    rows.sort()
    return TruthTimeline(
        stamps_ns=np.array([r[0] for r in rows], dtype=np.int64),
        visible_fraction=np.array([r[1] for r in rows]),
        events=tuple(r[2] for r in rows),
    )


def frame_mean_errors(report: EvalReport) -> np.ndarray:
    """(M,) mean joint error (mm) of each matched frame (NaN when it has no joint)."""
    e = report.errors_mm
    finite = np.isfinite(e)
    counts = finite.sum(axis=1)
    return np.where(counts > 0, np.where(finite, e, 0.0).sum(axis=1) / np.maximum(counts, 1), np.nan)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index runs where mask is True."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def _references(timeline: TruthTimeline) -> list[tuple[str, int, int]]:
    """(kind, event start index, reference index) per event, into the timeline."""
    has = [set(e) for e in timeline.events]
    quiet = np.array([not e for e in has])
    normal = float(np.median(timeline.visible_fraction[quiet])) if quiet.any() else 1.0
    out = []
    for start, end in _runs(np.array(["leave" in e for e in has])):
        vis = timeline.visible_fraction
        out_of_view = np.flatnonzero(vis[start:end] <= 0.0) + start
        after = (out_of_view[-1] + 1) if out_of_view.size else start
        back = np.flatnonzero(vis[after:] >= normal - 1e-6) + after
        out.append(("leave", int(start), int(back[0]) if back.size else len(vis) - 1))
    out += [("jump", i, i) for i, e in enumerate(has) if "jump" in e]
    return sorted(out, key=lambda r: r[1])


def analyse_recovery(
    report: EvalReport,
    timeline: TruthTimeline,
    *,
    good_mm: float = GOOD_MM,
    hold_s: float = HOLD_S,
    window_s: float = WINDOW_S,
) -> list[RecoveryReport]:
    """One `RecoveryReport` per leave/jump event of the log (see the module docstring)."""
    t0 = int(timeline.stamps_ns[0])
    t_s = (report.truth_t_ns - t0) / 1e9  # matched frames, on the truth's clock
    status = np.array(report.frame_status)
    err = frame_mean_errors(report)
    good = (status != "lost") & (err < good_mm)
    reports = []
    for kind, start, ref in _references(timeline):
        start_s = (int(timeline.stamps_ns[start]) - t0) / 1e9
        ref_s = (int(timeline.stamps_ns[ref]) - t0) / 1e9
        in_window = (t_s >= start_s - 1e-9) & (t_s <= ref_s + window_s + 1e-9)
        lost = in_window & (status == "lost")
        reinit = np.flatnonzero((t_s >= start_s - 1e-9) & (status == "reinitialised"))
        recovered = None
        for k in np.flatnonzero(t_s >= ref_s - 1e-9):
            hold = (t_s >= t_s[k]) & (t_s <= t_s[k] + hold_s + 1e-9)
            if np.all(good[hold]):
                recovered = int(k)
                break
        error_after = None
        if recovered is not None:
            hold = (t_s >= t_s[recovered]) & (t_s <= t_s[recovered] + hold_s + 1e-9)
            error_after = float(np.nanmean(err[hold]))
        at_1s = int(np.argmin(np.abs(t_s - (ref_s + 1.0))))
        reports.append(
            RecoveryReport(
                event=kind,
                event_start_s=round(start_s, 4),
                reference_s=round(ref_s, 4),
                frames_lost=int(lost.sum()),
                lost_detected=bool(lost.any() or (in_window & (status == "reinitialised")).any()),
                first_lost_s=round(float(t_s[lost][0]), 4) if lost.any() else None,
                reinitialised_s=round(float(t_s[reinit[0]]), 4) if reinit.size else None,
                recovered_s=round(float(t_s[recovered]), 4) if recovered is not None else None,
                recovery_s=round(float(t_s[recovered] - ref_s), 4) if recovered is not None else None,
                error_after_mm=error_after,
                error_at_1s_mm=float(err[at_1s]) if abs(t_s[at_1s] - ref_s - 1.0) < 0.5 else None,
            )
        )
    return reports
