"""Tracking one log with several trackers at once and writing, frame by frame, the fit that explains the
data best (`tracker.ensemble`, docs/tracker.md "Ensemble").

The tracker is a local search: each frame starts from the last, so a track that took a wrong turn (a
hidden arm slid down the thigh, the legs pulled onto a box beside them, a walker turned round) carries
it on for many frames, and which turn it takes depends on small things. On the 18 logs of the accuracy
matrix a change of a setting that helps a few of them moves others by tens of millimetres either way.
Trackers whose settings differ in such a small way go wrong at different frames, and where they
disagree the one that went wrong explains its points worse: its ICP residual (the RMS distance of the
matched measurements to the model, `FrameResult.residual_m`) is higher. So each member tracks the whole
log on its own (its own state, body sizes, start refinement), from the same measurements, and each frame
is written from the member with the lowest residual among those not lost (`pick_member`). The members
never exchange poses: independent, their mistakes stay uncorrelated.

The first member is the tracker with the run's own settings; each further one is those settings with one
entry of `ensemble.members` (dotted keys) merged over them.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import Any

__all__ = ["FrameMerger", "member_settings", "pick_member"]


def member_settings(settings) -> list:
    """The settings of each member (`TrackerSettings`): `settings` alone when the ensemble is off, else
    `settings` and, per entry of `ensemble.members`, `settings` with that entry's overrides."""
    ensemble = settings.ensemble
    if not ensemble.enabled or not ensemble.members:
        return [settings]
    own = settings.replace({"ensemble.enabled": False})
    return [own, *(own.replace({**dict(member), "ensemble.enabled": False}) for member in ensemble.members)]


def _residual(result) -> float:
    value = getattr(result, "residual_m", math.nan)
    return float(value) if value is not None and math.isfinite(value) else math.inf


def pick_member(results: Sequence[Any]) -> int:
    """Index of the result to write: the lowest residual among those not lost (the first on a tie); the
    first member's when every one is lost."""
    tracked = [(_residual(result), i) for i, result in enumerate(results) if result.status != "lost"]
    return min(tracked)[1] if tracked else 0


class FrameMerger:
    """Each member's finished frames (`HeldFrame`s: written now, or released by its start refiner) in, the
    frames to write out in read order, each from the member `pick_member` chooses, once every member has
    finished it. `picked` counts the frames written from each member."""

    def __init__(self, n_members: int) -> None:
        self._order: list[int] = []  # frame indices in the order read
        self._next = 0
        self._done: list[dict[int, Any]] = [{} for _ in range(n_members)]
        self.picked = [0] * n_members

    def read(self, index: int) -> None:
        self._order.append(int(index))

    def finished(self, member: int, held) -> None:
        self._done[member][held.index] = held

    def ready(self) -> Iterator[Any]:
        """The frames every member has finished, in read order, up to the first one some member still holds."""
        while self._next < len(self._order):
            index = self._order[self._next]
            if any(index not in done for done in self._done):
                return
            candidates = [done.pop(index) for done in self._done]
            k = pick_member([c.result for c in candidates])
            self.picked[k] += 1
            self._next += 1
            yield candidates[k]
