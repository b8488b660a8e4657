"""A shin the laser saw through: lifted out of the scan plane by bending its knee.

At 2 m the ToF (1.35 m high, tilted 4 degrees) sees nothing below the knees, and a shin without depth
points is held by its band and the posture rows, relaxed toward the rest posture: straight down. In a
walk's or a hop's swing phase the true knee is bent 50-130 degrees and the foot is up behind, above the
scan plane of the laser at shin height (0.3 m). The laser then says what the ToF cannot: where the
straight model shin crosses the plane the beam went on to the wall, so no shin is there. That shin is
lifted: its knee bent to `laser_legs.lift_rad` about the knee's hinge line (the thigh unchanged), which
puts the foot above the plane, where the person's is.

Only a shin that nothing else measures is lifted (its crossing and its foot outside the depth sensor's
view), and only on positive evidence: a beam within `_BEAM_RAD` of the crossing's bearing that returned
more than `margin_m` beyond it. A beam that stopped short of the crossing (the other leg in front of it)
says nothing; one that stopped at it saw the shin. `Tracker._lift_shins` adds two rules from the logs
(docs/tracker.md "A shin the laser saw through"): no leg the laser sees near the crossing (the shin slid
beside the person's, it is not up), and the other leg standing where the laser sees it (both lifted,
nothing holds the body up).
"""

from __future__ import annotations

import numpy as np

from voodoo_cli.tracking.joint_limits import HingeLimits, hinge_flexions, turn_hinges
from voodoo_cli.tracking.laser_legs import plane_basis

__all__ = ["flexion", "seen_through", "set_flexion"]

_BEAM_RAD = np.deg2rad(0.75)  # beams this close in bearing to a crossing look at it (a SICK at 0.5 deg steps)


def _plane_bearings(points_fixed: np.ndarray, origin: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bearing (rad) and range (m) in the scan plane of points (3, N) from the scanner at `origin` (3,)."""
    u, v = plane_basis(normal)
    rel = points_fixed - origin[:, None]
    a, b = u @ rel, v @ rel
    return np.arctan2(b, a), np.hypot(a, b)


def seen_through(laser_fixed: np.ndarray, origin: np.ndarray, normal: np.ndarray, query_fixed: np.ndarray,
                 margin_m: float) -> np.ndarray:  # fmt: skip
    """(Q,) bool: for each point (3, Q) in or near the scan plane, whether a beam of the scan (its returns
    `laser_fixed` (3, N), the scanner at `origin` with the plane's unit `normal`, fixed frame) passed it:
    every return within `_BEAM_RAD` of its bearing lies more than `margin_m` beyond it, and there is one."""
    if not laser_fixed.shape[1] or not query_fixed.shape[1]:
        return np.zeros(query_fixed.shape[1], dtype=bool)
    bearing, rng = _plane_bearings(laser_fixed, origin, normal)
    q_bearing, q_rng = _plane_bearings(query_fixed, origin, normal)
    diff = np.abs(np.angle(np.exp(1j * (bearing[None, :] - q_bearing[:, None]))))  # (Q, N)
    near = diff <= _BEAM_RAD
    beyond = rng[None, :] > q_rng[:, None] + margin_m
    return near.any(axis=1) & ~(near & ~beyond).any(axis=1)


def set_flexion(T: np.ndarray, limits: HingeLimits, hinge: int, theta_rad: float) -> None:
    """Turn the child limb of hinge `hinge` of `limits` about its hinge line so that its flexion is
    `theta_rad` (in place on the poses T (L, 4, 4)); the parent and the other limbs stay. The child's own
    children are not moved: a lower leg has none."""
    Fp, theta = hinge_flexions(T, limits)
    turn_hinges(T, limits, np.array([hinge]), Fp[hinge : hinge + 1], np.array([theta_rad - theta[hinge]]))


def flexion(T: np.ndarray, limits: HingeLimits, hinge: int) -> float:
    """The flexion (rad) of hinge `hinge` of `limits` at the poses T (L, 4, 4)."""
    return float(hinge_flexions(T, limits)[1][hinge])
