"""The person's leg proportions, found while tracking: paired trials of other leg lengths on live frames.

A person is not the default body scaled to their height: the motion-capture subjects of the accuracy
matrix have thighs and shins 13-15 % longer against the rest of the body, and tracked with the default
proportions their hips sit 6.5 cm low and their ankles 5 cm high in every frame (docs/tracker.md
"Proportions"). `--calibrate` searches them by tracking its window again with each ratio (20-50 s a log);
this is the cheap version the tracker runs by default: after `start_frames` tracked frames, each frame
that is tracked is also tracked a second time, from the same start, with a body whose legs are one of
`ratios` times as long against the rest (stature and girth kept, `calibrate_body.with_length_ratio`),
and the second fit is undone. The pair's residuals differ by the proportions alone, not by the frame
(the same points, the same start), so a few frames per ratio tell the ratios apart. Once every ratio
has `trials` frames, the ratio kept is the one nearest 1 whose mean residual ratio against the body's
own is within `tie_rel` of the lowest; the track goes on with it, and so do re-initialisations. Frames
without depth points try nothing (`Tracker.track`); a search short of samples after three times its
frames gives up (1.0).

`ProportionTrials` is the bookkeeping only; the tracker runs the fits (`Tracker.track`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from voodoo_cli.model.body import BodyModel
from voodoo_cli.tracking.calibrate_body import limb_groups
from voodoo_cli.tracking.settings import Proportions

__all__ = ["ProportionTrials"]


class ProportionTrials:
    """Which ratio the next tracked frame tries, the residual ratios measured, and the decision."""

    def __init__(self, settings: Proportions, body: BodyModel) -> None:
        self.settings = settings
        groups = limb_groups(body)
        self.limbs: tuple[str, ...] = tuple(n for g in settings.groups if g in groups for n in groups[g])
        self.ratios = tuple(r for r in settings.ratios if r != 1.0)
        self.samples: dict[float, list[float]] = {r: [] for r in self.ratios}
        self.tracked = 0  # tracked frames seen
        self.attempts = 0  # trials run
        # the trial bodies, built once: a body is rebuilt through its file format and checked by the schema
        # (about 70 ms, twice a frame's fit); keyed by the sizes of the body they vary and the ratio
        self._variants: dict[tuple[bytes, float], BodyModel] = {}
        self.chosen: float | None = None  # decided (1.0: the body's own proportions)

    @property
    def active(self) -> bool:
        return self.settings.trials > 0 and bool(self.limbs) and bool(self.ratios) and self.chosen is None

    def next_ratio(self) -> float | None:
        """The ratio the coming frame tries if it is tracked (None: none due, or decided)."""
        if not self.active or self.tracked < self.settings.start_frames:
            return None
        return min(self.ratios, key=lambda r: len(self.samples[r]))

    def variant(self, body: BodyModel, ratio: float, build: Callable[[], BodyModel]) -> BodyModel:
        """The trial body of `body` at `ratio`: `build()` the first time, the same body after that."""
        key = (body.params().tobytes(), ratio)
        if key not in self._variants:
            self._variants[key] = build()
        return self._variants[key]

    def count_tracked(self) -> None:
        self.tracked += 1

    def record(self, ratio: float, score_m: float, own_score_m: float) -> float | None:
        """Note one trial; returns the chosen ratio once every ratio has its trials (else None).

        A frame whose own fit has no residual gives no sample; after three times the trials' frames
        without enough samples the search gives up and keeps the body's own proportions (1.0)."""
        self.attempts += 1
        if np.isfinite(own_score_m) and own_score_m > 0.0:  # a trial that lost the person: an infinite ratio
            self.samples[ratio].append(score_m / own_score_m)
        if min(len(v) for v in self.samples.values()) < self.settings.trials:
            if self.attempts >= 3 * self.settings.trials * len(self.ratios):
                self.chosen = 1.0
                return self.chosen
            return None
        mean = {1.0: 1.0, **{r: float(np.mean(v)) for r, v in self.samples.items()}}
        best = min(mean.values())
        near = sorted(mean, key=lambda r: abs(np.log(r)))
        self.chosen = next(r for r in near if mean[r] <= best * (1.0 + self.settings.tie_rel))
        return self.chosen

    def report(self) -> dict:
        """What was tried and chosen (a dict for reading and printing)."""
        return {
            "limbs": list(self.limbs),
            "mean_residual_ratio": {f"{r:g}": round(float(np.mean(v)), 4) for r, v in self.samples.items() if v},
            "trials": {f"{r:g}": len(v) for r, v in self.samples.items()},
            "chosen_ratio": self.chosen,
        }
