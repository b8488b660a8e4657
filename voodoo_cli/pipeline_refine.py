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

With `refine.direction` "both" (shipped) the held frames are also tracked the other way
(`retrack_backward`): a second tracker starts from the first tracker's fit of the last held frame, a
track with history and the settled body, and tracks the frames before it in reverse order, their stamps
mirrored so that its prediction and checks see time run forwards (`Tracker.time_reversed` tells the
heading check that a walk then runs backwards). The start of a track is its weakest part: a person
first seen in profile may be initialised facing the wrong way until walking tells the tracker so (the
near built-in walk of the accuracy matrix: its first 8 frames 214-266 mm off). But the last held fit may
itself be turned round, and backwards the turn then lasts. Each frame therefore keeps the forward
fit unless, over a stretch where the two passes face opposite ways, the person's walk sides with the
backward one (`pick_facing_the_walk`: people walk forwards). The backward pass holds every held
frame's measurements at once; it is left out above `refine.max_held_mb`, with `--init` (a pose for the
first frame) and when the last held frame is lost. "backward" and "forward" run one pass only.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from voodoo_cli.tracking.settings import FIXED_SIZES

__all__ = [
    "HeldFrame", "StartRefiner", "measurements_nbytes", "pick_facing_the_walk", "retrack", "retrack_backward",
    "shapes_differ",
]  # fmt: skip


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


def measurements_nbytes(measurements) -> int:
    """Bytes of a frame's measurements' arrays (what holding it in memory costs)."""
    return int(sum(getattr(v, "nbytes", 0) for v in vars(measurements).values()))


def _second_settings(settings):
    """The second tracker's settings: the body's sizes are the settled body's, nothing searched again."""
    return settings.replace({**FIXED_SIZES, "refine.enabled": False})


def _read_held(held: list[HeldFrame], frames: Iterable[Any], build: Callable[[Any], Any],
               clock: Callable[[], float]) -> Iterator[tuple[Any, Any, float]]:  # fmt: skip
    """(frame, its measurements, seconds to build them) for each of the log's `frames` read again that is
    one of `held`, in order, stopping after the last held frame."""
    wanted = {h.index for h in held}
    last = held[-1].index
    for frame in frames:
        if frame.index > last:
            break
        if frame.index in wanted:
            t0 = clock()
            measurements = build(frame)
            yield frame, measurements, clock() - t0


def retrack_backward(held: list[HeldFrame], body, settings, frames: Iterable[Any], build: Callable[[Any], Any],
                     make_tracker: Callable[[Any, Any, Any], Any], clock: Callable[[], float],
                     max_bytes: float, keep: list | None = None) -> list[HeldFrame] | None:  # fmt: skip
    """`held` tracked again by a new tracker on `body` in reverse order, from the first tracker's fit of the
    last held frame (`held[-1].result.limb2fixed`), or None when it cannot be: the last held frame is lost,
    the log's `frames` read again do not reach it, or the held frames' measurements exceed `max_bytes`.

    The second tracker sees the stamps mirrored about the last held frame's (2 t_last - t: increasing) and
    `time_reversed`; the results carry the frames' own stamps and come back in the frames' order. Arguments
    as `retrack`'s. `keep`, a list, receives what was read and built, (frame, measurements, seconds) per
    held frame in order, for `retrack`'s `read` (the forward pass then needs no reading of its own); it
    stays empty when the reading stopped at `max_bytes` or did not happen."""
    if not held or held[-1].result.status != "tracking":
        return None
    todo: list[tuple[Any, Any, float]] = []
    size = 0
    for item in _read_held(held, frames, build, clock):
        todo.append(item)
        size += measurements_nbytes(item[1])
        if size > max_bytes:
            return None
    if keep is not None:
        keep.extend(todo)
    if not todo or todo[-1][0].index != held[-1].index:
        return None
    t_last = int(todo[-1][0].stamp_ns)
    tracker = make_tracker(body, _second_settings(settings), todo[-1][0].up_fixed)
    tracker.time_reversed = True
    again: dict[int, HeldFrame] = {}
    for k, (frame, measurements, s_measurements) in enumerate(reversed(todo)):
        start = dict(held[-1].result.limb2fixed) if k == 0 else None
        result = tracker.track(2 * t_last - int(frame.stamp_ns), measurements, init=start)
        result = dataclasses.replace(result, stamp_ns=int(frame.stamp_ns))
        again[frame.index] = HeldFrame(frame.index, int(frame.stamp_ns), result, counts_of(measurements),
                                       s_measurements)  # fmt: skip
    return [again.get(h.index, h) for h in held]


def _walk_directions(stamps_ns: np.ndarray, root_xyz: np.ndarray, up: np.ndarray, heading) -> np.ndarray:
    """(F, 3) the horizontal unit walking direction about each frame, zero where the person does not walk:
    over `heading.window_s` centred on the frame the root (F, 3) moved faster than `heading.min_speed_mps`
    along a path at least `heading.min_straightness` straight (a sway or a hop in place is no walk)."""
    flat = root_xyz - np.outer(root_xyz @ up, up)
    out = np.zeros_like(flat)
    half_ns = 0.5 * heading.window_s * 1e9
    for i, t in enumerate(stamps_ns):
        near = np.flatnonzero(np.abs(stamps_ns - t) <= half_ns)
        a, b = near[0], near[-1]
        dt_s = (stamps_ns[b] - stamps_ns[a]) * 1e-9
        if b - a < 2 or dt_s < 0.5 * heading.window_s:
            continue
        step = flat[b] - flat[a]
        path_m = float(np.linalg.norm(np.diff(flat[a : b + 1], axis=0), axis=1).sum())
        dist_m = float(np.linalg.norm(step))
        if dist_m / dt_s > heading.min_speed_mps and dist_m >= heading.min_straightness * path_m:
            out[i] = step / dist_m
    return out


def pick_facing_the_walk(forward: list[HeldFrame], backward: list[HeldFrame], root: str, up_fixed,
                         heading) -> list[HeldFrame]:  # fmt: skip
    """The forward pass's fits, but the backward pass's over each stretch of frames where the two face
    opposite ways (their root limbs' forward axes, x, at a cosine below `-heading.min_cosine`) and the walk
    sides with the backward one: more of the stretch's walking frames (`_walk_directions`) see only the
    backward fit facing the way the person walks (cosine above `heading.min_cosine`) than only the forward
    one. People walk forwards (DESIGN.md), and front and back look alike to a depth sensor, so either pass
    may be turned round: the forward one after a fresh start in profile, the backward one after a start
    from a fit that was. The stretch is taken whole: the first frames of a walk from standing are too slow
    to tell, and they are as turned as the rest. The walk is measured on the forward fits' roots (both
    passes' lie alike). Frames either pass lost keep the forward fit and end a stretch."""
    up = np.asarray(up_fixed, dtype=float) / np.linalg.norm(up_fixed)
    both = [i for i, (f, b) in enumerate(zip(forward, backward, strict=True))
            if f.result.status != "lost" and b.result.status != "lost"]  # fmt: skip
    out = list(forward)
    if len(both) < 3:
        return out

    def ahead(h: HeldFrame) -> np.ndarray:
        x = h.result.limb2fixed[root][:3, 0]
        x = x - (x @ up) * up
        return x / max(np.linalg.norm(x), 1e-9)

    f_ahead = np.array([ahead(forward[i]) for i in both])
    b_ahead = np.array([ahead(backward[i]) for i in both])
    stamps = np.array([forward[i].stamp_ns for i in both], dtype=np.int64)
    walk = _walk_directions(stamps, np.array([forward[i].result.limb2fixed[root][:3, 3] for i in both]), up, heading)
    f_walk, b_walk = np.einsum("ij,ij->i", f_ahead, walk), np.einsum("ij,ij->i", b_ahead, walk)
    c = heading.min_cosine
    opposite = np.einsum("ij,ij->i", f_ahead, b_ahead) < -c
    says_backward = (b_walk > c) & (f_walk < -c)
    says_forward = (f_walk > c) & (b_walk < -c)
    k = 0
    while k < len(both):
        if not opposite[k]:
            k += 1
            continue
        end = k
        while end + 1 < len(both) and opposite[end + 1] and both[end + 1] == both[end] + 1:
            end += 1
        if says_backward[k : end + 1].sum() > says_forward[k : end + 1].sum():
            for m in range(k, end + 1):
                out[both[m]] = backward[both[m]]
        k = end + 1
    return out


def retrack(held: list[HeldFrame], body, settings, frames: Iterable[Any], build: Callable[[Any], Any],
            make_tracker: Callable[[Any, Any, Any], Any], init: dict | None,
            clock: Callable[[], float], read: list | None = None) -> list[HeldFrame]:  # fmt: skip
    """`held` with each frame tracked again by a new tracker on `body`, from the log's `frames` read again.

    `settings` are the run's tracker settings; the second tracker runs them without proportion trials,
    girth reading, height scaling or refining (the sizes are `body`'s). `build(frame)` makes a frame's
    measurements, `make_tracker(body, settings, up_fixed)` the tracker; `init` (limb2fixed per limb, the
    run's `--init`) starts the first frame. A held frame the second reading does not reach (a log that
    now ends sooner) keeps its first fit. `read` (from `retrack_backward`'s `keep`: the held frames read
    and built already) replaces `frames` and `build`."""
    second = _second_settings(settings)
    first = held[0].index
    tracker = None
    again: dict[int, HeldFrame] = {}
    items = read if read is not None else _read_held(held, frames, build, clock)
    for frame, measurements, s_measurements in items:
        if tracker is None:
            tracker = make_tracker(body, second, frame.up_fixed)
        result = tracker.track(frame.stamp_ns, measurements, init=init if frame.index == first else None)
        again[frame.index] = HeldFrame(frame.index, int(frame.stamp_ns), result, counts_of(measurements),
                                       s_measurements)  # fmt: skip
    return [again.get(h.index, h) for h in held]
