"""A joint: a set of elastic bands between two limbs (paper sections 4.1 and 4.2).

The bands sit at points of an ellipse in the joint's anchor frame (half-axes along its x and y). The
anchor is given in both limbs' frames; when the joint is satisfied both anchors coincide. Which points
carry a band depends only on which half-axes are zero (paper 4.2: universal and hinge joints are special
cases of the elliptic joint) — a look-up table, not a chain of `if`s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BAND_LAYOUTS", "JOINT_KINDS", "Joint", "joint_kind"]

# (a > 0, b > 0) -> joint kind.
JOINT_KINDS: dict[tuple[bool, bool], str] = {
    (False, False): "universal",  # one band at the anchor origin: 3 free rotations (shoulder)
    (True, False): "hinge",  # two bands at the ends of the line = the rotation axis (knee, elbow)
    (False, True): "hinge",
    (True, True): "elliptic",  # four bands at the ends of both axes: 3 restricted rotations (neck)
}

# Joint kind -> band points as multiples of the half-axes (a, b) in the anchor's xy plane. For a hinge
# one half-axis is zero, so (+-1, +-1) * (a, b) lands on the two ends of the line whichever axis it is.
BAND_LAYOUTS: dict[str, np.ndarray] = {
    "universal": np.array([[0.0, 0.0]]),
    "hinge": np.array([[1.0, 1.0], [-1.0, -1.0]]),
    "elliptic": np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]),
}


def joint_kind(half_axes_m: np.ndarray) -> str:
    """'universal' | 'hinge' | 'elliptic' from the ellipse's two half-axes."""
    return JOINT_KINDS[(bool(half_axes_m[0] > 0.0), bool(half_axes_m[1] > 0.0))]


@dataclass(frozen=True)
class Joint:
    """Elastic bands between `parent_limb` and `child_limb`.

    `half_axes_m` (2,) along the anchor frame's x and y; `anchor2parent` / `anchor2child` (4, 4) the
    anchor frame in the two limb frames; `weight` scales this joint's bands (the ratio of measured to
    artificial correspondences is a tracker setting, paper 4.3). `flexion_range_rad` (lo, hi), hinges only:
    the child's rotation about the anchor's x axis (the hinge line), relative to the rest pose, stays in
    this range (a knee bends backwards only, an elbow forwards); None leaves it free.
    `swing_range_rad` ((forward lo, hi), (outward lo, hi)), for a child hanging down from its parent at
    rest (a thigh from the torso): the direction of the child's axis (its frame's z) in the parent's
    limb frame (x forward, y left, z up), as the angle forward of straight down in the parent's
    sagittal plane and the angle out of that plane away from the body's middle (the side of the parent
    anchor); the tracker keeps both in range (no leg swings out level with the hip). None: free.
    `bend_back_max_rad`, for a parent that has a parent itself (an elbow: upper arm from the torso): the
    most the child's axis may lead backwards off the parent's, where backwards is the grandparent's
    forward (its frame's x) reversed, carried along by the parent's swing from its rest direction; each
    tracked frame starts within it. None: free.
    """

    name: str
    parent_limb: str
    child_limb: str
    half_axes_m: np.ndarray
    weight: float
    anchor2parent: np.ndarray
    anchor2child: np.ndarray
    flexion_range_rad: tuple[float, float] | None = None  # hinge: allowed turn about the anchor's x (the line)
    swing_range_rad: tuple[tuple[float, float], tuple[float, float]] | None = None  # (forward, outward) (lo, hi)
    bend_back_max_rad: float | None = None  # the child leads backwards off the parent's axis by at most this

    @property
    def kind(self) -> str:
        return joint_kind(self.half_axes_m)

    def band_points_anchor(self) -> np.ndarray:
        """(B, 3) band points in the anchor frame (z = 0)."""
        xy = BAND_LAYOUTS[self.kind] * self.half_axes_m
        return np.column_stack([xy, np.zeros(len(xy))])

    def band_points(self) -> tuple[np.ndarray, np.ndarray]:
        """(B, 3) band points in the parent's limb frame and (B, 3) the same bands in the child's."""
        p = self.band_points_anchor()
        on_parent = p @ self.anchor2parent[:3, :3].T + self.anchor2parent[:3, 3]
        on_child = p @ self.anchor2child[:3, :3].T + self.anchor2child[:3, 3]
        return on_parent, on_child
