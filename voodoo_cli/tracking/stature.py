"""How tall the person is, from the depth cluster the initialisation found: the top of the head.

The body model is scaled to the person's height (`init.scale_to_height`), so the reading of the head's
top decides every limb's length until a calibration says otherwise. Two things make the highest depth
point lie below the top of the head:

- **pixels**: the topmost pixel that sees the head lies up to one pixel pitch below the outline, and the
  pixel straddling the outline sees the head and the wall behind it at once (a ToF "mixed pixel"), which
  the flying-pixel filter removes. Measured on the simulated logs (2-4 m, 0.25 degree pixels): the third
  highest point of the person lies 1.1-3.1 pixel pitches (median 2.4) under the true top, so
  `top_edge_pixels` (2) pitches are added. The pitch is measured from the points themselves, as the
  median angular spacing of the highest ones (the range noise does not move it), times their range;
- **the view**: a tall person near the sensor has the head above the top of the view (1.93 m at 2 m
  under a camera 1.2 m up whose view ends 14 degrees above the horizontal). The highest points then lie
  on the view's upper edge, and the height is only a lower bound `L`; the estimate is the expected
  stature of an adult at least `L` tall, under a normal prior (`stature_prior_m`: mean, standard
  deviation), the mean of that normal truncated at `L`. The view's upper edge is read from the points
  (`FieldOfView`); it is the sensor's only where the scene beside the head reaches as high (a wall): in
  a hall whose ceiling is beyond the sensor's range the head is the highest thing seen, not cut off.

The 99.5th percentile used before read 3-6 cm low on every simulated log (under 1 % of a cluster of
1000-7000 points lies in the dome of the head).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.stats import norm

__all__ = ["HeadTop", "expected_stature", "head_top"]

_RANK = 3  # the highest points: the third, so that a stray pixel above the head does not count
_TOP_SHARE = 0.02  # the pitch is measured among this share of the highest points (at least _TOP_MIN of them)
_TOP_MIN = 30
_CUT_PIXELS = 1.5  # the highest points this close (in pixel pitches) to the view's upper edge: cut off
# ... where the scene beside the head (within this many pitches to its sides) reaches as high, with at
# least _BESIDE_MIN points on one side
_BESIDE_PIXELS = 40.0
_BESIDE_MIN = 3


@dataclass(frozen=True)
class HeadTop:
    """`height` the top of the head along `up` (fixed frame coordinate, not above the floor); `pitch_m` the
    pixel pitch at the head; `cut` the view's upper edge cut the head off (`height` is a lower bound)."""

    height: float
    pitch_m: float
    cut: bool


def head_top(
    points_xyz: np.ndarray,
    basis: np.ndarray,
    origin_xyz: np.ndarray | None,
    view_top_rad: float | None,
    top_edge_pixels: float,
    scene_xyz: np.ndarray | None = None,
) -> HeadTop:
    """The top of the person's head from their cluster `points_xyz` (K, 3) fixed frame.

    `basis` (3, 3) rows: two horizontals and up; `origin_xyz` (3,) where the depth sensor is (None: the
    fixed frame's origin); `view_top_rad` the elevation of the view's upper edge above the horizontal
    (`FieldOfView.elevation_rad[1]`, None: unknown, never cut); `top_edge_pixels` pixel pitches between
    the highest points and the head's outline. `scene_xyz` (N, 3) every point of the frame: the view's
    upper edge read from the points is the sensor's only where the scene beside the head reaches as high
    (`_edge_filled`); a hall whose ceiling is beyond the sensor's range has nothing up there, and the
    person's head is then the highest thing seen, not cut off.
    """
    origin = np.zeros(3) if origin_xyz is None else np.asarray(origin_xyz, dtype=float).reshape(3)
    local = (np.asarray(points_xyz, dtype=float) - origin) @ np.asarray(basis, dtype=float).T  # (K, 3)
    order = np.argsort(local[:, 2])[::-1]
    rank = min(_RANK, len(order)) - 1
    highest = local[order[rank]]
    top = local[order[: max(_TOP_MIN, int(len(order) * _TOP_SHARE))]]
    ranges = np.hypot(top[:, 0], top[:, 1])
    if len(top) >= 3:
        angles = np.column_stack([np.arctan2(top[:, 1], top[:, 0]), np.arctan2(top[:, 2], ranges)])
        pitch_rad = float(np.median(cKDTree(angles).query(angles, k=2)[0][:, 1]))
    else:
        pitch_rad = 0.0
    pitch_m = pitch_rad * float(np.median(ranges)) if len(ranges) else 0.0
    elevation = math.atan2(float(highest[2]), float(np.hypot(highest[0], highest[1])))
    cut = view_top_rad is not None and pitch_rad > 0.0 and elevation >= view_top_rad - _CUT_PIXELS * pitch_rad
    if cut and scene_xyz is not None:
        cut = _edge_filled(scene_xyz, basis, origin, top, elevation, pitch_rad)
    up_origin = float(origin @ np.asarray(basis, dtype=float)[2])
    return HeadTop(height=up_origin + float(highest[2]) + top_edge_pixels * pitch_m, pitch_m=pitch_m, cut=bool(cut))


def _edge_filled(scene_xyz: np.ndarray, basis: np.ndarray, origin: np.ndarray, head_local: np.ndarray,
                 elevation_rad: float, pitch_rad: float) -> bool:
    """Whether the scene beside the head (`_BESIDE_PIXELS` pitches to either side of the highest points'
    azimuths `head_local` (K, 3), sensor-centred) reaches as high as the head (within `_CUT_PIXELS`
    pitches of `elevation_rad`, at least `_BESIDE_MIN` points on one side): the view's edge, not an empty
    ceiling. Beside the head, the image row's curve (a pinhole's top row dips toward its sides) and the
    camera's tilt do not matter."""
    local = (np.asarray(scene_xyz, dtype=float) - origin) @ np.asarray(basis, dtype=float).T
    centre = float(np.angle(np.mean(np.exp(1j * np.arctan2(head_local[:, 1], head_local[:, 0])))))
    head_az = np.angle(np.exp(1j * (np.arctan2(head_local[:, 1], head_local[:, 0]) - centre)))
    az = np.angle(np.exp(1j * (np.arctan2(local[:, 1], local[:, 0]) - centre)))
    el = np.arctan2(local[:, 2], np.hypot(local[:, 0], local[:, 1]))
    high = el >= elevation_rad - _CUT_PIXELS * pitch_rad
    width = _BESIDE_PIXELS * pitch_rad
    left = high & (az < head_az.min() - pitch_rad) & (az >= head_az.min() - width)
    right = high & (az > head_az.max() + pitch_rad) & (az <= head_az.max() + width)
    return bool(max(np.count_nonzero(left), np.count_nonzero(right)) >= _BESIDE_MIN)


def expected_stature(lower_bound_m: float, mean_m: float, sd_m: float) -> float:
    """E[H | H >= lower_bound_m] for H ~ Normal(mean_m, sd_m): the mean of the truncated normal."""
    if sd_m <= 0.0:
        return max(lower_bound_m, mean_m)
    a = (lower_bound_m - mean_m) / sd_m
    tail = float(norm.sf(a))
    if tail < 1e-12:  # far beyond the prior: the bound itself
        return lower_bound_m
    return mean_m + sd_m * float(norm.pdf(a)) / tail
