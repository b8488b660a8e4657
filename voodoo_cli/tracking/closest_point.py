"""Closest point on the surface of a degenerate cylinder (paper 3.2 / 5.2 "Closest point computation").

The hot loop of the tracker: it runs for every sampled point in every ICP step. It is one compiled loop
over points (numba, `cache=True`: compiled once per machine, then loaded from `__pycache__`); every point
reads its coordinates and its limb's parameters once and keeps all intermediate values in registers, where
the former whole-array numpy version (`tests/tracking/closest_point_reference.py`) wrote ~60 temporary
arrays per call. Same algorithm, same results (test_tracking_speed_paths.py); about 10x faster
(docs/tracker.md "Speed").

Surface = side + both caps. The side is ruled: for a direction (cos t, sin t) its generator runs from
(a0 cos t, b0 sin t, 0) to (a1 cos t, b1 sin t, L). We alternate (i) the closest point of the
cross-section ellipse at the current height (evolute iteration: project the point onto the osculating
circle at the current estimate and map back to the ellipse; no trigonometry) and (ii) the closest
point on that generator. Every candidate is a true surface point, so a distance is never
under-estimated; tests bound the over-estimate against brute force (< 0.5 mm). Caps: the point's foot
on a cap plane counts when it lies inside that cap's ellipse. Inside the ICP loop the previous step's
direction warm-starts a single alternation.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["closest_point_on_limbs", "ellipse_closest_direction"]

_TINY = 1e-12
_DEEP = 0.9  # scaled radius below which an inside point gets the extra starts ...
_ECCENTRIC = 0.1  # ... if its cross-section's half-axes differ by more than this fraction
# fast-math without "no NaN / no inf" (the caps use comparisons that must stay IEEE) and without
# reassociation (results independent of vector width)
_FASTMATH = {"nsz", "arcp", "contract", "afn"}
_DEEP_ITERATIONS = np.array([2, 1], dtype=np.int64)  # the extra starts always search fully


@njit(cache=True, fastmath=_FASTMATH, inline="always")
def _ellipse_direction(px, py, a, b, tx, ty, iterations):
    """One point: refine (tx, ty) = (cos t, sin t) so that (a tx, b ty) is the closest ellipse point to
    (px, py) (first quadrant), by `iterations` evolute steps."""
    inv_a = 1.0 / a
    inv_b = 1.0 / b
    c = a * a - b * b
    ca = c * inv_a
    cb = c * inv_b
    for _ in range(iterations):
        ex = ca * (tx * tx * tx)  # centre of curvature (on the evolute) at the current estimate
        ey = -cb * (ty * ty * ty)
        rx = a * tx - ex
        ry = b * ty - ey
        qx = px - ex
        qy = py - ey
        k = math.sqrt((rx * rx + ry * ry) / max(qx * qx + qy * qy, _TINY))  # radius / distance
        tx = min(max((qx * k + ex) * inv_a, 1e-15), 1.0)  # > 0: (tx, ty) never vanishes
        ty = min(max((qy * k + ey) * inv_b, 0.0), 1.0)
        inv_n = 1.0 / math.sqrt(tx * tx + ty * ty)
        tx *= inv_n
        ty *= inv_n
    return tx, ty


@njit(cache=True, fastmath=_FASTMATH, inline="always")
def _side(px, py, qz, a0, b0, da, db, length, inv_length, tx, ty, ellipse_iterations):
    """One point: closest side point (first quadrant) from the start direction (tx, ty) ->
    (sx, sy, sz, distance, tx, ty)."""
    s = min(max(qz * inv_length, 0.0), 1.0)
    a = a0 + da * s
    b = b0 + db * s
    dz2 = length * length
    bx = by = dx = dy = u = 0.0
    for iterations in ellipse_iterations:
        tx, ty = _ellipse_direction(px, py, a, b, tx, ty, iterations)
        bx = a0 * tx  # the generator through direction (tx, ty): bottom point and direction
        by = b0 * ty
        dx = da * tx
        dy = db * ty
        u = ((px - bx) * dx + (py - by) * dy + qz * length) / (dx * dx + dy * dy + dz2)
        u = min(max(u, 0.0), 1.0)
        a = a0 + da * u
        b = b0 + db * u
    sx = bx + u * dx
    sy = by + u * dy
    sz = u * length
    ex = px - sx
    ey = py - sy
    ez = qz - sz
    return sx, sy, sz, math.sqrt(ex * ex + ey * ey + ez * ez), tx, ty


@njit(cache=True, fastmath=_FASTMATH, inline="always")
def _projection_start(px, py, a, b, along_y):
    """Start direction from the projection onto the ellipse parallel to y (`along_y`) or to x."""
    ux = px / a
    uy = py / b
    if along_y:
        tx = max(ux, 1e-15)
        ty = math.sqrt(max(1.0 - ux * ux, 0.0))
    else:
        tx = max(math.sqrt(max(1.0 - uy * uy, 0.0)), 1e-15)
        ty = uy
    n = math.sqrt(tx * tx + ty * ty)
    return tx / n, ty / n


@njit(cache=True, fastmath=_FASTMATH)
def _closest_kernel(q, params, ellipse_iterations, warm, tx_io, ty_io, out, dist):
    """q (3, N), params (5, N) -> out (3, N), dist (N,); tx_io, ty_io (N,): start (if `warm`) and result."""
    for i in range(q.shape[1]):
        qx = q[0, i]
        qy = q[1, i]
        qz = q[2, i]
        a0 = params[0, i]
        b0 = params[1, i]
        a1 = params[2, i]
        b1 = params[3, i]
        length = params[4, i]
        da = a1 - a0
        db = b1 - b0
        inv_length = 1.0 / length
        px = abs(qx)
        py = abs(qy)
        s = min(max(qz * inv_length, 0.0), 1.0)
        a = a0 + da * s
        b = b0 + db * s
        ux = px / a
        uy = py / b
        n = math.sqrt(ux * ux + uy * uy)
        if warm:
            tx = tx_io[i]
            ty = ty_io[i]
        else:  # outside the cross-section: start radially in the ellipse's scaled coordinates
            inv_n = 1.0 / max(n, _TINY)
            tx = max(ux * inv_n, 1e-15)
            ty = 1.0 if n < _TINY else uy * inv_n
        sx, sy, sz, d_side, tx, ty = _side(px, py, qz, a0, b0, da, db, length, inv_length, tx, ty,
                                           ellipse_iterations)  # fmt: skip
        # Deep inside an eccentric cross-section, where a start can sit in the basin of the wrong axis:
        # also start from both projections onto the ellipse, parallel to x and to y, keeping the best.
        # (Near the surface, where noisy data points lie, and for near-circular sections the first
        # start is right.)
        if n < _DEEP and abs(a - b) > _ECCENTRIC * max(a, b):
            for along_y in (False, True):
                sx0, sy0 = _projection_start(px, py, a, b, along_y)
                c = _side(px, py, qz, a0, b0, da, db, length, inv_length, sx0, sy0, _DEEP_ITERATIONS)
                if c[3] < d_side:
                    sx, sy, sz, d_side, tx, ty = c
        # caps: the foot of the point on each cap plane, when it lies inside the cap ellipse
        xb = px / a0
        yb = py / b0
        xt = px / a1
        yt = py / b1
        in_bottom = xb * xb + yb * yb <= 1.0
        in_top = xt * xt + yt * yt <= 1.0
        d_bottom = abs(qz)
        d_top = abs(qz - length)
        use_bottom = in_bottom and d_bottom < d_side and (not in_top or d_bottom <= d_top)
        use_top = (not use_bottom) and in_top and d_top < d_side
        if use_bottom:
            out[0, i] = qx
            out[1, i] = qy
            out[2, i] = 0.0
            dist[i] = d_bottom
        elif use_top:
            out[0, i] = qx
            out[1, i] = qy
            out[2, i] = length
            dist[i] = d_top
        else:
            out[0, i] = math.copysign(sx, qx)
            out[1, i] = math.copysign(sy, qy)
            out[2, i] = sz
            dist[i] = d_side
        tx_io[i] = tx
        ty_io[i] = ty


@njit(cache=True, fastmath=_FASTMATH)
def _ellipse_kernel(px, py, a, b, tx, ty, iterations):
    for i in range(px.shape[0]):
        tx[i], ty[i] = _ellipse_direction(px[i], py[i], a[i], b[i], tx[i], ty[i], iterations)


def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def ellipse_closest_direction(
    px: np.ndarray, py: np.ndarray, a: np.ndarray, b: np.ndarray, tx: np.ndarray, ty: np.ndarray, iterations: int
) -> tuple[np.ndarray, np.ndarray]:
    """Refine (tx, ty) = (cos t, sin t) so that (a tx, b ty) is the closest ellipse point to (px, py).

    All arrays (N,), first quadrant (px, py >= 0, tx, ty >= 0); returns the refined unit (tx, ty) (new arrays).
    """
    tx_out = np.array(tx, dtype=np.float64)
    ty_out = np.array(ty, dtype=np.float64)
    _ellipse_kernel(_f64(px), _f64(py), _f64(a), _f64(b), tx_out, ty_out, int(iterations))
    return tx_out, ty_out


def closest_point_on_limbs(
    q_xyz: np.ndarray,
    params: np.ndarray,
    *,
    ellipse_iterations: tuple[int, ...] = (2, 1),
    start: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Closest surface points of degenerate cylinders.

    `q_xyz` (3, N): each point in its own limb's frame; `params` (5, N): that limb's
    [a0, b0, a1, b1, length] (gathered per point). Returns the closest points (3, N) in the same limb
    frames, the distances (N,) in metres, and the side directions (tx, ty) found, which can warm-start
    the next call for nearly the same points (`start`). `ellipse_iterations`: evolute iterations in
    each height/direction alternation.
    """
    q = _f64(q_xyz)
    n = q.shape[1]
    if start is None:
        tx = np.empty(n)
        ty = np.empty(n)
    else:  # copies: the caller's previous directions stay as they were
        tx = np.array(start[0], dtype=np.float64)
        ty = np.array(start[1], dtype=np.float64)
    out = np.empty((3, n))
    dist = np.empty(n)
    iters = np.asarray(ellipse_iterations, dtype=np.int64)
    _closest_kernel(q, _f64(params), iters, start is not None, tx, ty, out, dist)
    return out, dist, (tx, ty)
