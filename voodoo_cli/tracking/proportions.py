"""The person's leg proportions, found while tracking: paired trials of other leg lengths on live frames.

A person is not the default body scaled to their height: the motion-capture subjects of the accuracy
matrix have thighs and shins 13-15 % longer against the rest of the body, and tracked with the default
proportions their hips sit 6.5 cm low and their ankles 5 cm high in every frame (docs/tracker.md
"Proportions"). `--calibrate` searches them by tracking its window again with each ratio (20-50 s a log);
this is the cheap version the tracker runs by default: after `start_frames` tracked frames, each frame
that is tracked is also tracked a second time, from the same start, with a body whose legs are one of
`ratios` times as long against the rest (stature and girth kept, `calibrate_body.with_length_ratio`),
and the second fit is undone. The pair differs by the proportions alone (the same points, the same
start). Once every ratio has `trials` frames, the ratio is chosen by one of two rules (`rule`):

- "shoulders" (shipped): where the arms hang against the torso. The feet stand on the floor, the head's
  top is the measured stature, and the arms are held by their own points; the elastic bands let the
  upper arm's joint part from the torso's (paper 4.3), and how far it sits above it along the torso's
  axis (`shoulder_gap_m`) says whether the trunk between the hips and the shoulders is too long (legs too
  short: the arms hang high) or too short. Tracked whole at each fixed leg ratio, the 18 matrix logs'
  median gap falls 4-6 mm with each 6 % of leg length from about -2 mm at their own proportions on the
  default subjects, and stays at +1 to +7 mm until 1.18-1.30 (their best lengths) on the long-legged
  motion-capture subjects. The rule expects the gap at each ratio above 1 as the median of the trial
  frames' own gaps plus that ratio's mean paired change, and keeps the longest legs, going up from 1,
  whose expected gap stays above `shoulder_above_m`. It never shortens the legs: below the default
  proportions the gap told the lengths apart too poorly, so only the ratios above 1 are tried. It needs
  the hands held by their 2D features: in a log whose trial frames mostly have none (no camera fused),
  the residual rule decides instead, over every ratio.
- "residual": the ratio nearest 1 whose mean residual ratio (trial against own, frame by frame) is within
  `tie_rel` of the lowest. The residual over the matched points favours short legs by 1-5 % (the shorter
  leg ends leave points unmatched) and told the long-legged subjects' lengths apart poorly.

The track goes on with the chosen body, and so do re-initialisations. Frames without depth points try
nothing (`Tracker.track`); a search short of samples after three times its frames gives up (1.0).

`ProportionTrials` is the bookkeeping only; the tracker runs the fits (`Tracker.track`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from voodoo_cli.model.body import BodyModel
from voodoo_cli.tracking.calibrate_body import limb_groups
from voodoo_cli.tracking.settings import Proportions

__all__ = ["ProportionTrials", "shoulder_gap_m"]


class ProportionTrials:
    """Which ratio the next tracked frame tries, the residual ratios measured, and the decision."""

    def __init__(self, settings: Proportions, body: BodyModel) -> None:
        self.settings = settings
        groups = limb_groups(body)
        self.limbs: tuple[str, ...] = tuple(n for g in settings.groups if g in groups for n in groups[g])
        self.ratios = tuple(r for r in settings.ratios if r != 1.0)
        self.longer = tuple(sorted(r for r in self.ratios if r > 1.0))  # the shoulder rule's ratios
        self.samples: dict[float, list[float]] = {r: [] for r in self.ratios}
        # the shoulder rule's samples: per ratio the trial's shoulder gap minus the frame's own (m), and the
        # own fits' gaps of every trial frame
        self.gap_changes: dict[float, list[float]] = {r: [] for r in self.ratios}
        self.own_gaps: list[float] = []
        self.frames_2d = 0  # trial frames with 2D features (rays): the shoulder rule needs the hands held
        self.tracked = 0  # tracked frames seen
        self.attempts = 0  # trials run
        # the trial bodies, built once: a body is rebuilt through its file format and checked by the schema
        # (about 70 ms, twice a frame's fit); keyed by the sizes of the body they vary and the ratio
        self._variants: dict[tuple[bytes, float], BodyModel] = {}
        self.chosen: float | None = None  # decided (1.0: the body's own proportions)

    @property
    def active(self) -> bool:
        return self.settings.trials > 0 and bool(self.limbs) and bool(self.ratios) and self.chosen is None

    def next_ratio(self, seen_2d: bool = True) -> float | None:
        """The ratio the coming frame tries if it is tracked (None: none due, or decided); `seen_2d` the frame
        has 2D features (with it the shoulder rule may decide: only the ratios above 1 are tried)."""
        if not self.active or self.tracked < self.settings.start_frames:
            return None
        shoulders = self._shoulders_decide(self.frames_2d + bool(seen_2d), self.attempts + 1)
        return min(self._needed(shoulders), key=lambda r: len(self.samples[r]))

    def _shoulders_decide(self, frames_2d: int, attempts: int) -> bool:
        """The shoulder rule is in force after `attempts` trial frames of which `frames_2d` had 2D features."""
        return self.settings.rule == "shoulders" and 2 * frames_2d >= attempts

    def _needed(self, shoulders: bool) -> tuple[float, ...]:
        """The ratios the rule in force tries: the shoulder rule those above 1 (all if there are none)."""
        return (self.longer or self.ratios) if shoulders else self.ratios

    def variant(self, body: BodyModel, ratio: float, build: Callable[[], BodyModel]) -> BodyModel:
        """The trial body of `body` at `ratio`: `build()` the first time, the same body after that."""
        key = (body.params().tobytes(), ratio)
        if key not in self._variants:
            self._variants[key] = build()
        return self._variants[key]

    def count_tracked(self) -> None:
        self.tracked += 1

    def record(self, ratio: float, score_m: float, own_score_m: float, gap_m: float = np.nan,
               own_gap_m: float = np.nan, seen_2d: bool = True) -> float | None:  # fmt: skip
        """Note one trial; returns the chosen ratio once every ratio has its trials (else None).

        `score_m`, `own_score_m` the trial's and the frame's own ICP residual; `gap_m`, `own_gap_m` their
        shoulder gaps (`shoulder_gap_m`; the "shoulders" rule); `seen_2d` the frame had 2D features. A
        frame whose own fit has no residual (or, for the shoulder rule, a trial that lost the person) gives
        no sample; after three times the trials' frames without enough samples the search gives up and
        keeps the body's own proportions (1.0)."""
        self.attempts += 1
        self.frames_2d += bool(seen_2d)
        if np.isfinite(own_score_m) and own_score_m > 0.0:  # a trial that lost the person: an infinite ratio
            self.samples[ratio].append(score_m / own_score_m)
            if np.isfinite(gap_m) and np.isfinite(own_gap_m):
                self.gap_changes[ratio].append(gap_m - own_gap_m)
                self.own_gaps.append(own_gap_m)
        shoulders = self.shoulder_rule
        needed = self._needed(shoulders)
        counted = self.gap_changes if shoulders else self.samples
        if min(len(counted[r]) for r in needed) < self.settings.trials:
            if self.attempts >= 3 * self.settings.trials * len(needed):
                self.chosen = 1.0
                return self.chosen
            return None
        self.chosen = self._by_shoulders() if shoulders else self._by_residual()
        return self.chosen

    @property
    def shoulder_rule(self) -> bool:
        """The shoulder rule decides: it is configured, and at least half the trial frames had 2D features.
        Without them (no camera fused) the arms follow the torso on the bands more than the hands hold
        them: the gap changed half as much with the legs' length (the sample bow, ToF only: -1.4 mm at
        1.06 against -6.2 with the camera), the default subjects took longer legs, and the 18 matrix logs
        tracked with the ToF alone measured 108.9 mm pooled with the shoulder rule, 96.5 with the residual's."""
        return self._shoulders_decide(self.frames_2d, self.attempts)

    def _by_residual(self) -> float:
        """The ratio nearest 1 whose mean residual ratio is within `tie_rel` of the lowest."""
        mean = {1.0: 1.0, **{r: float(np.mean(v)) for r, v in self.samples.items()}}
        best = min(mean.values())
        near = sorted(mean, key=lambda r: abs(np.log(r)))
        return next(r for r in near if mean[r] <= best * (1.0 + self.settings.tie_rel))

    def _by_shoulders(self) -> float:
        """The longest legs, going up from the body's own, whose expected shoulder gap (the median of the
        own fits' plus the ratio's mean change) stays above `shoulder_above_m`; 1.0 when the first does not.
        Ratios below 1 are not chosen: the gap told them apart too poorly (module docstring)."""
        level = float(np.median(self.own_gaps))
        chosen = 1.0
        for r in self.longer:
            if level + float(np.mean(self.gap_changes[r])) <= self.settings.shoulder_above_m:
                break
            chosen = r
        return chosen

    def report(self) -> dict:
        """What was tried and chosen (a dict for reading and printing)."""
        return {
            "limbs": list(self.limbs),
            "rule": "shoulders" if self.shoulder_rule else "residual",
            "mean_residual_ratio": {f"{r:g}": round(float(np.mean(v)), 4) for r, v in self.samples.items() if v},
            "median_own_shoulder_gap_m": round(float(np.median(self.own_gaps)), 5) if self.own_gaps else None,
            "mean_shoulder_gap_change_m": {
                f"{r:g}": round(float(np.mean(v)), 5) for r, v in self.gap_changes.items() if v
            },
            "trials": {f"{r:g}": len(v) for r, v in self.samples.items()},
            "chosen_ratio": self.chosen,
        }


def shoulder_gap_m(limb2fixed: np.ndarray, joint_in_limb: np.ndarray, joint_in_parent: np.ndarray,
                   parent: np.ndarray, arms: Sequence[int]) -> float:
    """How far each upper arm's joint sits above its parent's (the torso's) along the parent's axis, metres,
    averaged over `arms` (limb indices); positive: the arms hang from above the torso's shoulders.

    `limb2fixed` (L, 4, 4) poses; `joint_in_limb`, `joint_in_parent` (4, L) each limb's joint with its
    parent in its own and in the parent's frame, `parent` (L,) (`icp.BodyTables`). The elastic bands let
    the two points part where the data pull them apart (paper 4.3)."""
    gaps = []
    for i in arms:
        p = int(parent[i])
        on_parent = limb2fixed[p] @ joint_in_parent[:, i]
        on_arm = limb2fixed[i] @ joint_in_limb[:, i]
        gaps.append(float(limb2fixed[p, :3, 2] @ (on_arm - on_parent)[:3]))
    return float(np.mean(gaps)) if gaps else float("nan")

