"""Loss detection (DESIGN.md: detect a lost track and re-initialise rather than drift for the rest of the log).

A frame is bad when the body box holds too few points, too few sampled points lie within the maximum
distance of the model (inlier ratio), or the residual is too large. After `frames` bad frames in a row the
track is lost; the tracker then re-initialises from the measurements until a good frame comes back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from voodoo_cli.tracking.settings import Loss

__all__ = ["LossMonitor", "frame_is_bad"]


def frame_is_bad(loss: Loss, n_body_box: int, inlier_ratio: float, residual_m: float, support: float = 1.0,
                 in_view: float = 1.0) -> bool:
    return bool(
        n_body_box < loss.min_points
        or support < loss.min_support
        or in_view < loss.min_in_view
        or not np.isfinite(inlier_ratio)
        or inlier_ratio < loss.min_inlier_ratio
        or not np.isfinite(residual_m)
        or residual_m > loss.max_residual_m
    )


@dataclass
class LossMonitor:
    """Counts bad frames in a row; `update` returns True when the track is (now) lost."""

    loss: Loss
    bad_in_a_row: int = 0

    def update(self, bad: bool) -> bool:
        self.bad_in_a_row = self.bad_in_a_row + 1 if bad else 0
        return self.bad_in_a_row >= self.loss.frames

    def reset(self) -> None:
        self.bad_in_a_row = 0
