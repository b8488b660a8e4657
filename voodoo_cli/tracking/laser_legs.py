"""The legs in a laser scan: where each shin crosses the scan plane, as artificial correspondences.

A SICK-type scanner at shin height cuts each shin in one short arc of points. The ICP matches those points
to the nearest lower leg's surface only within the limb boxes and the maximum closest-point distance, so a
model shin that is 30-50 cm off never sees them: at 2 m the ToF (1.35 m high, tilted 4 degrees) sees
nothing below the knees, and a shin swung the wrong way (cmu_hop-A: a straight model leg pointing at the
robot while the person's knee is bent and the foot stands back under the body, 0.5 m away) stays there,
held only by its band and the posture rows. A leg found in a scan is the classic cue of laser-based person
tracking; here it becomes one correspondence per shin:

- `leg_sections`: the scan's points within the body box, sorted by beam angle in the scan plane, split
  where two neighbours lie more than `gap_m` apart (a range jump: a leg in front of the other, or the wall
  behind); every run no wider than `max_width_m` with at least `min_points` points is a leg section. Its
  centre is the arc's mean pushed `shift_m` away from the scanner: the seen arc of a cylinder of radius r
  has its mean 2r/pi in front of the axis. Sections farther than `max_from_root_m` from the torso's origin
  (in the plane) are dropped.
- `plane_crossings`: where each lower leg's axis, knee to sole, meets the scan plane.
- `assign_sections`: a section near a crossing is that shin's; the shins without one share out the other
  sections within reach, so two overlapping model legs never swap sections.
- The ICP (`icp.run_icp`) then pulls the crossing point of each assigned shin's axis to its section, every
  step (the crossing moves as the shin turns), with a weight that falls with the distance (a far section
  is more likely clutter). A shin lifted above the plane (the free leg of a hop) has no crossing and no
  pull.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["assign_sections", "leg_sections", "plane_basis", "plane_crossings"]


def plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,) spanning the plane with unit `normal` (3,)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(normal, u)


def leg_sections(
    points_fixed: np.ndarray,
    origin: np.ndarray,
    normal: np.ndarray,
    gap_m: float,
    max_width_m: float,
    min_points: int,
    shift_m: float,
    centre_fixed: np.ndarray | None = None,
    max_from_centre_m: float = np.inf,
) -> np.ndarray:
    """(C, 3) centres of the leg-sized runs of scan points `points_fixed` (3, K) (fixed frame), see the module.

    `origin` (3,) the scanner's position, `normal` (3,) the scan plane's unit normal, both in the fixed frame.
    Sections farther than `max_from_centre_m` from `centre_fixed` (3,) (the torso), in the plane, are dropped.
    """
    if points_fixed.shape[1] < max(min_points, 1):
        return np.zeros((0, 3))
    normal = normal / np.linalg.norm(normal)
    u, v = plane_basis(normal)
    rel = points_fixed.T - origin  # (K, 3)
    order = np.argsort(np.arctan2(rel @ v, rel @ u), kind="stable")
    p = points_fixed.T[order]
    jumps = np.flatnonzero(np.linalg.norm(np.diff(p, axis=0), axis=1) > gap_m) + 1
    bounds = np.concatenate([[0], jumps, [p.shape[0]]])
    centres = []
    for a, b in itertools.pairwise(bounds):
        if b - a < min_points or np.linalg.norm(p[b - 1] - p[a]) > max_width_m:
            continue
        mean = p[a:b].mean(axis=0)
        away = _in_plane(mean - origin, normal)
        centres.append(mean + shift_m * away / max(np.linalg.norm(away), 1e-9))
    sections = np.array(centres).reshape(-1, 3)
    if centre_fixed is None:
        return sections
    return sections[np.linalg.norm(_in_plane(sections - centre_fixed, normal), axis=-1) <= max_from_centre_m]


def _in_plane(v: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Vectors `v` (..., 3) without their component along the unit `normal` (3,)."""
    return v - (v @ normal)[..., None] * normal


def plane_crossings(
    knee_fixed: np.ndarray,
    axis_fixed: np.ndarray,
    length_m: np.ndarray,
    origin: np.ndarray,
    normal: np.ndarray,
    min_cosine: float = 0.2,
) -> np.ndarray:
    """(F,) distance from each knee (F, 3) along its shin's unit axis (F, 3) to the scan plane; NaN where the
    axis does not reach the plane within its length `length_m` (F,), or runs within acos(`min_cosine`) of
    parallel to it (a shin held horizontal: its crossing is ill-defined)."""
    denom = axis_fixed @ normal
    with np.errstate(divide="ignore", invalid="ignore"):
        s = ((origin - knee_fixed) @ normal) / denom
    ok = (np.abs(denom) >= min_cosine) & (s >= 0.0) & (s <= length_m)
    return np.where(ok, s, np.nan)


def assign_sections(
    crossings_fixed: np.ndarray, sections: np.ndarray, max_distance_m: float, claim_m: float
) -> np.ndarray:
    """(F,) the section (row of `sections` (C, 3)) given to each shin crossing (F, 3; NaN rows: no crossing),
    -1 for none.

    A section within `claim_m` of a crossing belongs to the nearest such shin (its own points already
    hold it there); the shins left without one share out the unclaimed sections within `max_distance_m`,
    distinct sections at the least summed distance (rectangular: with one section only the nearer shin
    takes it). So a shin never takes the section another shin stands on: in a side view, where the legs
    overlap in the scan, two model shins a few centimetres apart would otherwise swap sections and cross.
    """
    F = crossings_fixed.shape[0]
    out = np.full(F, -1, dtype=np.intp)
    live = np.flatnonzero(~np.isnan(crossings_fixed[:, 0]))
    C = sections.shape[0]
    if not live.size or not C:
        return out
    diff = crossings_fixed[live, None, :] - sections[None, :, :]
    d = np.sqrt(np.einsum("fck,fck->fc", diff, diff))  # (F', C)
    owner = np.argmin(d, axis=0)  # (C,) the nearest shin of each section
    claimed = d[owner, np.arange(C)] <= claim_m
    taken = np.full(live.size, -1, dtype=np.intp)
    for c in np.flatnonzero(claimed):
        i = owner[c]
        if taken[i] < 0 or d[i, c] < d[i, taken[i]]:
            taken[i] = c
    free_shins = np.flatnonzero(taken < 0)
    free_sections = np.flatnonzero(~claimed)
    if free_shins.size and free_sections.size:
        sub = d[free_shins][:, free_sections]
        if free_shins.size == 1 or free_sections.size == 1:
            # the nearest (shin, section) pair only (two shins, one section: only the nearer takes it)
            i, c = divmod(int(np.argmin(sub)), sub.shape[1])
            rows, cols = np.array([i]), np.array([c])
        else:
            rows, cols = linear_sum_assignment(sub)
        ok = sub[rows, cols] <= max_distance_m
        taken[free_shins[rows[ok]]] = free_sections[cols[ok]]
    out[live] = taken
    return out
