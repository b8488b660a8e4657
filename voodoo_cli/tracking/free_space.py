"""Free space: the model may not lie where the depth sensor saw through it (docs/tracker.md "Free space").

ICP pulls the model onto the points it matched and is blind to the rest of the view. A limb that lost
its points, such as a shin folded back behind its thigh in a hop or a far arm behind the torso, has
nothing pulling it, and the posture rows turn it toward its rest posture: a straight leg hanging in
front of the knee, where the sensor sees the wall or the floor far behind. That view is evidence: every
pixel says the space between the sensor and its surface is empty.

The view is held as a grid of lines of sight about the depth sensor (`LineOfSight`: azimuth and
elevation cells of `cell_rad`, each with the nearest range measured in it). Every ICP step a few points
on each limb's axis are looked up; one whose cell was seen more than `margin_m` beyond it lies in free
space, and becomes a point-to-point row pulling it to the nearest cell the person's points fill (the
frame's points in the body box, without the static background), at its own range: across the line of
sight, toward the silhouette. Where that cell is its own (the person was seen there, but behind the
sample: an arm placed in front of the torso it is hidden behind), the pull is along the line of sight,
to just behind the surface seen. Empty cells (no return, or outside the field of view) say nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

__all__ = ["LineOfSight", "axis_samples", "free_space_rows"]

_BEHIND_M = 0.05  # how far behind a seen surface a hidden sample is pulled (about a limb's radius)


def axis_samples(params: np.ndarray, fractions: tuple[float, ...]) -> np.ndarray:
    """Points on every limb's axis (L, S, 3) in the limb frames, at `fractions` of its length (+z)."""
    z = np.asarray(fractions, dtype=float)[None, :] * params[:, 4:5]
    pts = np.zeros((params.shape[0], z.shape[1], 3))
    pts[:, :, 2] = z
    return pts


@dataclass(frozen=True)
class LineOfSight:
    """Nearest measured range per line-of-sight cell about `viewpoint` (3,), and the nearest cell the
    person fills for every cell.

    `nearest` (A, E) metres, inf where nothing was seen; `occupied_index` (2, A, E) the cell indices of
    the nearest person cell (None when the person fills none). Cells are `cell_rad` of azimuth and
    elevation in `basis` (3, 3: rows forward toward the person, left, up), about the viewpoint.
    """

    viewpoint: np.ndarray
    basis: np.ndarray
    cell_rad: float
    az0: float
    el0: float
    nearest: np.ndarray
    occupied_index: np.ndarray | None

    @classmethod
    def build(cls, viewpoint: np.ndarray, up: np.ndarray, view_points: np.ndarray, person_points: np.ndarray,
              cell_rad: float) -> LineOfSight | None:
        """From all of the depth sensor's points (3, M) and the person's (3, K), fixed frame; None without
        either."""
        if view_points.shape[1] == 0 or person_points.shape[1] == 0:
            return None
        viewpoint = np.asarray(viewpoint, dtype=float)
        up = np.asarray(up, dtype=float) / np.linalg.norm(up)
        forward = person_points.mean(axis=1) - viewpoint
        forward = forward - (forward @ up) * up
        if np.linalg.norm(forward) < 1e-6:  # the person straight above or below the sensor
            return None
        forward /= np.linalg.norm(forward)
        basis = np.stack([forward, np.cross(up, forward), up])
        az, el, rng = _polar(basis, viewpoint, view_points)
        az0, el0 = float(az.min()) - cell_rad, float(el.min()) - cell_rad
        ia, ie = _cells(az, el, az0, el0, cell_rad)
        shape = (int(ia.max()) + 2, int(ie.max()) + 2)
        nearest = np.full(shape, np.inf)
        np.minimum.at(nearest, (ia, ie), rng)
        occupied = np.zeros(shape, dtype=bool)
        paz, pel, _ = _polar(basis, viewpoint, person_points)
        pa, pe = _cells(paz, pel, az0, el0, cell_rad)
        inside = (pa >= 0) & (pa < shape[0]) & (pe >= 0) & (pe < shape[1])
        occupied[pa[inside], pe[inside]] = True
        index = None
        if occupied.any():  # (2, A, E): for every cell, the nearest cell the person fills
            index = distance_transform_edt(~occupied, return_distances=False, return_indices=True)
        return cls(viewpoint, basis, float(cell_rad), az0, el0, nearest, index)

    def lookup(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For points (3, S): their range (S,), the nearest range seen in their cell (S,; inf: nothing or
        outside the grid), and their cell indices (S,), (S,) (clipped into the grid)."""
        az, el, rng = _polar(self.basis, self.viewpoint, points)
        ia, ie = _cells(az, el, self.az0, self.el0, self.cell_rad)
        inside = (ia >= 0) & (ia < self.nearest.shape[0]) & (ie >= 0) & (ie < self.nearest.shape[1])
        ia, ie = np.clip(ia, 0, self.nearest.shape[0] - 1), np.clip(ie, 0, self.nearest.shape[1] - 1)
        seen = np.where(inside, self.nearest[ia, ie], np.inf)
        return rng, seen, ia, ie

    def direction(self, ia: np.ndarray, ie: np.ndarray) -> np.ndarray:
        """Unit directions (3, S), fixed frame, through the centres of cells (ia, ie)."""
        az = self.az0 + (ia + 0.5) * self.cell_rad
        el = self.el0 + (ie + 0.5) * self.cell_rad
        local = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        return self.basis.T @ local


def _polar(basis: np.ndarray, viewpoint: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    local = basis @ (points - viewpoint[:, None])
    horizontal = np.hypot(local[0], local[1])
    return np.arctan2(local[1], local[0]), np.arctan2(local[2], horizontal), np.hypot(horizontal, local[2])


def _cells(az: np.ndarray, el: np.ndarray, az0: float, el0: float, cell_rad: float) -> tuple[np.ndarray, np.ndarray]:
    return np.floor((az - az0) / cell_rad).astype(np.int64), np.floor((el - el0) / cell_rad).astype(np.int64)


def free_space_rows(
    R: np.ndarray, t: np.ndarray, samples: np.ndarray, view: LineOfSight, margin_m: float, weight: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Point-to-point rows for the axis samples (L, S, 3, limb frames) of limbs posed (R (L, 3, 3),
    t (L, 3)) that lie in free space: (model points (3, K) and their targets (3, K), both in their limb's
    frame, weights (K,), limbs (K,))."""
    S = samples.shape[1]
    fixed = (np.einsum("lij,lsj->lsi", R, samples) + t[:, None, :]).reshape(-1, 3).T  # (3, L * S)
    rng, seen, ia, ie = view.lookup(fixed)
    free = np.isfinite(seen) & (seen > rng + margin_m)
    if not free.any() or view.occupied_index is None:
        return np.zeros((3, 0)), np.zeros((3, 0)), np.zeros(0), np.zeros(0, np.intp)
    k = np.flatnonzero(free)
    ja, je = view.occupied_index[0, ia[k], ie[k]], view.occupied_index[1, ia[k], ie[k]]
    own = (ja == ia[k]) & (je == ie[k])
    # across the line of sight to the silhouette at the sample's own range; in its own person cell, behind
    # the surface seen there
    reach = np.where(own, seen[k] + _BEHIND_M, rng[k])
    target = view.viewpoint[:, None] + view.direction(ja, je) * reach
    limb = (k // S).astype(np.intp)
    model = samples.reshape(-1, 3)[k].T
    target_limb = np.einsum("kji,jk->ik", R[limb], target - t[limb].T)
    return model, target_limb, np.full(k.size, float(weight)), limb
