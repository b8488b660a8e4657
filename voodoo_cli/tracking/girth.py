"""The person's girth, found while tracking: the width of the torso's and thighs' outlines in the depth points.

The tracker scales the body model to the person's height (`init.scale_to_height`) but not to their
girth, and a one-sided view cannot tell a thicker limb from one further back: the ICP fits the visible
front of the default cylinders, so a broad person's torso axis sits in front of theirs and a slim
person's behind, by the difference of the radii. On the accuracy matrix's subjects of girth 0.8 and
1.2 the torso joints sat 13-32 mm off along the line of sight, the right sign every time, and every
joint hangs from the torso. What a depth view does measure is the outline: the points' spread across
the line of sight is the limb's width (`calibrate_fit.silhouette_width_ratio`, the measurement of
`--calibrate`).

`GirthEstimate` is the cheap version the tracker runs by default: it keeps `frames` well-fitted tracked
frames (at least `spacing_s` apart), and then reads the median ratio of the person's outline width to
the model's over the limbs `groups` in all of them. A ratio off 1 by more than `dead_band_rel` (the
outline of a cylinder is not that of a person, and a few percent of girth is a few millimetres of
depth) is applied, within [`min_ratio`, `max_ratio`], to the radii of every limb but those of
`keep_groups` (the head: girth is flesh, not skull). The lateral offsets of the joints are kept (a
broader person's shoulder joints are not further apart), so is every length. Decided once per track;
re-initialisations keep it.

The bookkeeping is here; the tracker offers the frames and swaps the body (`Tracker.track`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cache

import numpy as np

from voodoo_cli.model import BodyModel
from voodoo_cli.tracking.calibrate import load_calibration_settings
from voodoo_cli.tracking.calibrate_body import limb_groups, resized_body
from voodoo_cli.tracking.calibrate_fit import FitFrame, FitSettings, assign_points, silhouette_width_ratio
from voodoo_cli.tracking.settings import Girth

__all__ = ["GirthEstimate", "with_girth"]

_MAX_POINTS_PER_LIMB = 400  # as the tracker's own downsampling cap; `--calibrate` ships 120


@cache
def _assign_settings() -> FitSettings:
    """The point assignment of the width reading: `--calibrate`'s (calibration-settings.json "fit", of which
    `assign_points` uses the distance and the points per limb), with `_MAX_POINTS_PER_LIMB`."""
    return replace(load_calibration_settings().fit, max_points_per_limb=_MAX_POINTS_PER_LIMB)


def with_girth(body: BodyModel, ratio: float, keep_groups: tuple[str, ...] = ("head",)) -> BodyModel:
    """`body` with the radii of every limb outside `keep_groups` times `ratio` (lengths and joints kept)."""
    params = body.params().copy()
    groups = limb_groups(body)
    kept = {n for g in keep_groups for n in groups.get(g, ())}
    for i, name in enumerate(body.limb_names):
        if name not in kept:
            params[i, :4] *= ratio
    return resized_body(body, params, 1.0, body.name)


@dataclass
class GirthDecision:
    """What the estimate read: the median `measured` ratio over `instances` limb views, and the `ratio` applied."""

    measured: float
    instances: int
    ratio: float


class GirthEstimate:
    """The frames kept for the width reading, and the decision."""

    def __init__(self, settings: Girth, body: BodyModel) -> None:
        self.settings = settings
        groups = limb_groups(body)
        self.limbs: tuple[str, ...] = tuple(n for g in settings.groups if g in groups for n in groups[g])
        self._frames: list[FitFrame] = []
        self._last_ns: int | None = None
        self.decision: GirthDecision | None = None

    @property
    def active(self) -> bool:
        return self.settings.frames > 0 and bool(self.limbs) and self.decision is None

    def wants(self, stamp_ns: int) -> bool:
        """Whether a well-fitted frame at `stamp_ns` would be kept (the previous one is `spacing_s` back)."""
        if not self.active:
            return False
        return self._last_ns is None or (stamp_ns - self._last_ns) * 1e-9 >= self.settings.spacing_s

    def offer(self, stamp_ns: int, frame: FitFrame) -> GirthDecision | None:
        """Keep one well-fitted frame (`wants` said yes); the decision once `frames` are kept, else None."""
        self._frames.append(frame)
        self._last_ns = stamp_ns
        if len(self._frames) < self.settings.frames:
            return None
        s = self.settings
        frames, self._frames = self._frames, []
        assigned = [assign_points(f, _assign_settings()) for f in frames]
        width = silhouette_width_ratio(self.limbs, frames, assigned)
        if width is None or width.instances < s.min_instances:
            self.decision = GirthDecision(np.nan, 0 if width is None else width.instances, 1.0)
            return self.decision
        ratio = float(np.clip(width.ratio, s.min_ratio, s.max_ratio))
        if abs(ratio - 1.0) <= s.dead_band_rel:
            ratio = 1.0
        self.decision = GirthDecision(width.ratio, width.instances, ratio)
        return self.decision
