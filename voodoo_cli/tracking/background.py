"""The static background: voxels of the fixed frame that stay occupied while the person is elsewhere.

The paper's body box (5.2, step 1) keeps every point near the model; furniture the person walks past (a
box beside the legs, a chair) is then as good a match as the legs. A robot watching a person mostly
stands still, and what stands still is no person. So the tracker learns, from its own fits, where the
scene is: a voxel (edge `voxel_m`) is *occupied* in a frame when a point of that frame lies in it and
farther than `body_margin_m` outside the tracked body's box (the person cannot be there), and its
*occupancy* is that indicator averaged over time with the time constant `memory_s` (an exponential
moving average, so the figure means the same at 10 Hz and at 30 Hz). Points in voxels whose occupancy is
at least `min_occupancy` are background and removed before the body box.

Why this cannot eat the person: a voxel learns only from points outside the body's box; while the person
is tracked their points are inside it. A voxel the person later enters had been free (no points), and the
occupancy of one that was occupied fades within a few `memory_s` of it becoming free, so a moving scene
(a robot driving with the fixed frame on its base) is forgotten as it passes. Only frames that fitted
well teach (a model carried off the person would teach the person's points).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["StaticBackground", "VoxelFrame", "voxel_keys"]

_BIAS = 1 << 20  # voxel indices within +-2^20 (+-63 km at 6 cm) pack into one int64
_PRUNE = 0.02  # occupancies below this are forgotten (keeps the map to the scene's current surfaces)


def voxel_keys(points_fixed: np.ndarray, voxel_m: float) -> np.ndarray:
    """(N,) int64 voxel keys of the points (3, N) metres; equal keys = same voxel of edge `voxel_m`."""
    idx = np.floor(points_fixed / voxel_m).astype(np.int64) + _BIAS
    return (idx[0] << 42) | (idx[1] << 21) | idx[2]


class VoxelFrame(NamedTuple):
    """One frame's points as voxels, computed once for the mask and the learning: `sorted_keys` (N,) int64
    ascending, `order` (N,) the point of each sorted key (sorted lookups are several times faster)."""

    sorted_keys: np.ndarray
    order: np.ndarray


def _distinct(sorted_keys: np.ndarray) -> np.ndarray:
    """The distinct values of an ascending array (np.unique sorts again, and hashes: 20x slower here)."""
    if not sorted_keys.size:
        return sorted_keys
    return sorted_keys[np.concatenate([[True], sorted_keys[1:] != sorted_keys[:-1]])]


class StaticBackground:
    """The map of static voxels of one track (`tracking.settings.Background`)."""

    def __init__(self, voxel_m: float, memory_s: float, min_occupancy: float, body_margin_m: float,
                 hold_near: bool = False) -> None:  # fmt: skip
        self.voxel_m = voxel_m
        self.memory_s = memory_s
        self.min_occupancy = min_occupancy
        self.body_margin_m = body_margin_m
        self.hold_near = hold_near
        self._keys = np.empty(0, np.int64)  # sorted voxel keys
        self._occupancy = np.empty(0)  # (K,) in [0, 1]
        self._static = np.empty(0, np.int64)  # sorted keys with occupancy >= min_occupancy
        self._last_ns: int | None = None  # the stamp of the last frame that taught the map

    def reset(self) -> None:
        """Forget the map (the next frames learn it again)."""
        self._keys, self._occupancy, self._static = np.empty(0, np.int64), np.empty(0), np.empty(0, np.int64)

    @property
    def enabled(self) -> bool:
        return self.voxel_m > 0 and self.memory_s > 0

    @property
    def n_static(self) -> int:
        return int(self._static.size)

    def voxels(self, points_fixed: np.ndarray) -> VoxelFrame:
        """The points (3, N) as a `VoxelFrame` (all in one voxel when the map is off)."""
        if not self.enabled:
            n = points_fixed.shape[1]
            return VoxelFrame(np.zeros(n, np.int64), np.arange(n))
        keys = voxel_keys(points_fixed, self.voxel_m)
        order = np.argsort(keys, kind="stable")
        return VoxelFrame(keys[order], order)

    def background_mask(self, stamp_ns: int, frame: VoxelFrame) -> np.ndarray:
        """(N,) bool: the frame's points that lie in static voxels; none when the map was last taught more
        than `memory_s` before `stamp_ns` (the scene, or the robot, may have moved since)."""
        n = frame.order.size
        stale = self._last_ns is None or (stamp_ns - self._last_ns) * 1e-9 > self.memory_s
        if not self.enabled or stale or not self._static.size or not n:
            return np.zeros(n, dtype=bool)
        at = np.minimum(np.searchsorted(self._static, frame.sorted_keys), self._static.size - 1)
        mask = np.empty(n, dtype=bool)
        mask[frame.order] = self._static[at] == frame.sorted_keys
        return mask

    def learn(self, stamp_ns: int, frame: VoxelFrame, away: np.ndarray) -> None:
        """One frame's evidence: `frame` the points' voxels, `away` (N,) bool the points far from the person."""
        if not self.enabled:
            return
        dt_s = 0.0 if self._last_ns is None else max(0.0, (stamp_ns - self._last_ns) * 1e-9)
        self._last_ns = stamp_ns
        if dt_s > self.memory_s:  # taught too long ago: start afresh (a log of frames seconds apart learns nothing)
            self.reset()
            dt_s = 0.0
        # a first frame (dt 0) counts like a frame of a 15 Hz log
        keep = math.exp(-(dt_s if dt_s > 0 else 1 / 15) / self.memory_s)
        in_order = away[frame.order]
        hits = _distinct(frame.sorted_keys[in_order])
        occupancy = self._occupancy * keep
        if self.hold_near and self._keys.size:
            # a voxel with points near the person is not seen free: it keeps its occupancy. Faded, the shelf a
            # person walks up to stopped being background within a second and pulled the model onto itself
            near = np.setdiff1d(_distinct(frame.sorted_keys[~in_order]), hits, assume_unique=True)
            j = np.searchsorted(self._keys, near)
            held = j < self._keys.size
            held[held] = self._keys[j[held]] == near[held]
            occupancy[j[held]] = self._occupancy[j[held]]
        at = np.searchsorted(self._keys, hits)
        known = at < self._keys.size
        known[known] = self._keys[at[known]] == hits[known]
        occupancy[at[known]] += 1.0 - keep
        # new voxels go in at their sorted places (no sort of the whole map)
        keys = np.insert(self._keys, at[~known], hits[~known])
        occupancy = np.insert(occupancy, at[~known], 1.0 - keep)
        alive = occupancy >= _PRUNE
        self._keys, self._occupancy = keys[alive], occupancy[alive]
        self._static = self._keys[self._occupancy >= self.min_occupancy]
