"""Closest points restricted to the side of a limb that faces the sensor (a one-sided view).

A depth point can only lie on the part of a limb's surface the sensor sees. A point inside a limb's
cylinder (the model stands a little too far away, or is a little too thick) is nearest to the *back*
surface when it lies behind the axis; matching it there pulls the model toward the sensor until its back
surface reaches the point (the bias seen on walking people in profile). Here such a back-facing match is
replaced by the point where the sensor's ray through the measured point enters the cylinder: a point seen
by the sensor is matched to where the model says the sensor would see it.

Flat arrays as in `closest_point.py`: limb-frame coordinates in rows (3, K), gathered limb parameters
(5, K) [a0, b0, a1, b1, length]. The cylinder's taper is taken at the point's height (the half-axes of
the cross-section there), which is exact for the shipped untapered limbs and close for the others.
"""

from __future__ import annotations

import numpy as np

__all__ = ["front_side_points"]

_TINY = 1e-12


def front_side_points(
    q: np.ndarray, c: np.ndarray, d: np.ndarray, params_rows: np.ndarray, view: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Replace back-facing closest points by the sensor ray's entry point into the limb.

    q (3, K) points, c (3, K) their closest surface points, d (K,) distances, all in each row's limb
    frame; params_rows (5, K); view (3, K) the sensor's position in each row's limb frame. A match is
    back-facing when the side's outward normal at c points away from the sensor. Rows whose ray misses
    the cylinder, cap matches and front-facing matches are kept. Returns (c, d, replaced (K,) bool).
    """
    length = params_rows[4]
    z = np.clip(q[2], 0.0, length)
    f = z / np.maximum(length, _TINY)
    a = params_rows[0] + (params_rows[2] - params_rows[0]) * f
    b = params_rows[1] + (params_rows[3] - params_rows[1]) * f
    ia2 = 1.0 / (a * a)
    ib2 = 1.0 / (b * b)
    # outward normal of the side at c (cross-section only); caps (c inside its ellipse) are left alone
    on_side = np.abs(c[0] * c[0] * ia2 + c[1] * c[1] * ib2 - 1.0) < 1e-3
    facing = c[0] * ia2 * (c[0] - view[0]) + c[1] * ib2 * (c[1] - view[1])
    # only points inside the cylinder: a point beyond the back surface says the model stands in front of
    # it (too near the sensor); its closest point (on the back) pulls the model back, as it should
    inside = q[0] * q[0] * ia2 + q[1] * q[1] * ib2 < 1.0
    back = on_side & inside & (facing > 0.0)
    if not back.any():
        return c, d, back
    # ray s + u (q - s) against x^2/a^2 + y^2/b^2 = 1: the smaller root is where it enters
    s = view[:, back]
    r = q[:, back] - s
    A = r[0] * r[0] * ia2[back] + r[1] * r[1] * ib2[back]
    B = 2.0 * (s[0] * r[0] * ia2[back] + s[1] * r[1] * ib2[back])
    C = s[0] * s[0] * ia2[back] + s[1] * s[1] * ib2[back] - 1.0
    disc = B * B - 4.0 * A * C
    u = (-B - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * np.maximum(A, _TINY))
    # the entry must lie between the sensor and the point: with the sensor inside the infinite cylinder
    # (a limb pointing at it: an arm held towards the camera, a torso bowed towards it) the smaller root is
    # behind the sensor, and matching there would throw the limb away
    hit = (disc >= 0.0) & (A > _TINY) & (C > 0.0) & (u > 0.0) & (u <= 1.0)
    entry = s + u * r
    idx = np.flatnonzero(back)[hit]
    c = c.copy()
    d = d.copy()
    c[:, idx] = entry[:, hit]
    c[2, idx] = np.clip(c[2, idx], 0.0, length[idx])
    d[idx] = np.linalg.norm(q[:, idx] - c[:, idx], axis=0)
    replaced = np.zeros(back.shape, bool)
    replaced[idx] = True
    return c, d, replaced
