"""Refining the start of a track: the frames fitted before the body's sizes settled, tracked again with them.

The tracker learns the person's sizes while it tracks: the height when it first finds them, the legs'
proportions after a few dozen trial frames (tracking/proportions.py), the girth after about a second of
outlines (tracking/girth.py). The frames before those decisions were fitted with sizes the tracker
then threw away, and they are the worst of a track: over the 18 logs of the accuracy matrix the first ten
frames' joints were 53 mm off against 35 mm after the sixtieth frame (docs/tracker.md "Refining the
start"). With the tracker settings' `refine.enabled` the pipeline holds those frames' fits back
(`StartRefiner`) until `Tracker.shape_settled`, reads the log again for them (their measurements are not
kept: a 640 x 480 depth frame is megabytes) and tracks them with a second tracker on the settled body
(`retrack`: no trials, no girth reading, no height scaling), whose fits are written in their place. The
track itself goes on as it was; frames after the settling are written as they come.

Nothing is re-tracked when every tracked held frame already had the settled sizes (a body calibrated
with `--calibrate`, a person of the default proportions and girth), or when `refine.enabled` is false.
A body that has not settled after `refine.max_frames` frames releases them then, re-tracked with the
sizes of that moment when those differ from the held fits'.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

__all__ = ["HeldFrame", "StartRefiner", "retrack", "shapes_differ"]


@dataclass(frozen=True)
class HeldFrame:
    """One frame's fit waiting to be written: what `LogOutputs.write` takes.

    `counts` stands in for the frame's measurements: their `counts` (dict) and `n_rays` only."""

    index: int
    stamp_ns: int
    result: Any  # tracking.types.FrameResult
    counts: Any
    s_measurements: float


def counts_of(measurements) -> SimpleNamespace:
    """What the output writers read of a frame's measurements (`LogOutputs.write`), without the points."""
    return SimpleNamespace(counts=dict(getattr(measurements, "counts", {}) or {}),
                           n_rays=int(getattr(measurements, "n_rays", 0)))  # fmt: skip


def _same_shape(a: dict, b: dict) -> bool:
    """Two results' limb sizes (`FrameResult.shapes`: limb -> (bottom radii, top radii, length)) are equal."""
    if a.keys() != b.keys():
        return False
    for name, (bottom, top, length) in a.items():
        other = b[name]
        if not (np.array_equal(bottom, other[0]) and np.array_equal(top, other[1]) and length == other[2]):
            return False
    return True


def shapes_differ(held: Iterable[HeldFrame], shapes: dict) -> bool:
    """Some tracked frame of `held` was fitted with limb sizes other than `shapes` (`BodyModel.shapes()`);
    lost frames do not count (their sizes are whatever the tracker held)."""
    return any(h.result.status != "lost" and not _same_shape(h.result.shapes, shapes) for h in held)


class StartRefiner:
    """Holds back the first frames' fits until the tracker's body settles (`tracker.refine` settings)."""

    def __init__(self, enabled: bool, max_frames: int) -> None:
        self.holding = bool(enabled)
        self.max_frames = int(max_frames)
        self.held: list[HeldFrame] = []
        self.refined = 0  # frames written from the second tracking

    def hold(self, index: int, stamp_ns: int, result, measurements, s_measurements: float) -> None:
        self.held.append(HeldFrame(index, int(stamp_ns), result, counts_of(measurements), float(s_measurements)))

    def due(self, tracker) -> bool:
        """The held frames are to be released now: the body settled, or `max_frames` are held."""
        return self.holding and (bool(tracker.shape_settled) or len(self.held) >= self.max_frames)

    def release(self, body, retrack_held: Callable[[list[HeldFrame], Any], list[HeldFrame]]) -> list[HeldFrame]:
        """The held frames to write, in order: re-tracked by `retrack_held(held, body)` when some were fitted
        with other sizes than `body`'s, else as held. Holding ends here."""
        held, self.held, self.holding = self.held, [], False
        if not held or not shapes_differ(held, body.shapes()):
            return held
        out = retrack_held(held, body)
        self.refined = sum(a is not b for a, b in zip(out, held, strict=True))
        return out


def retrack(held: list[HeldFrame], body, settings, frames: Iterable[Any], build: Callable[[Any], Any],
            make_tracker: Callable[[Any, Any, Any], Any], init: dict | None,
            clock: Callable[[], float]) -> list[HeldFrame]:  # fmt: skip
    """`held` with each frame tracked again by a new tracker on `body`, from the log's `frames` read again.

    `settings` are the run's tracker settings; the second tracker runs them without proportion trials,
    girth reading, height scaling or refining (the sizes are `body`'s). `build(frame)` makes a frame's
    measurements, `make_tracker(body, settings, up_fixed)` the tracker; `init` (limb2fixed per limb, the
    run's `--init`) starts the first frame. A held frame the second reading does not reach (a log that
    now ends sooner) keeps its first fit."""
    second = settings.replace({"proportions.trials": 0, "girth.frames": 0, "init.scale_to_height": False,
                               "refine.enabled": False})  # fmt: skip
    wanted = {h.index for h in held}
    first, last = held[0].index, held[-1].index
    tracker = None
    again: dict[int, HeldFrame] = {}
    for frame in frames:
        if frame.index > last:
            break
        if frame.index not in wanted:
            continue
        if tracker is None:
            tracker = make_tracker(body, second, frame.up_fixed)
        t0 = clock()
        measurements = build(frame)
        s_measurements = clock() - t0
        result = tracker.track(frame.stamp_ns, measurements, init=init if frame.index == first else None)
        again[frame.index] = HeldFrame(frame.index, int(frame.stamp_ns), result, counts_of(measurements),
                                       s_measurements)  # fmt: skip
    return [again.get(h.index, h) for h in held]
