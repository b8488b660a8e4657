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


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy", inline="always")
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


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy", inline="always")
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


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy", inline="always")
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


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy")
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


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy", inline="always")
def _ellipse_step(px, py, a, b, tx, ty):
    """One evolute iteration of `_ellipse_direction`, straight-line code (no loop: the callers below unroll
    a fixed schedule so that LLVM vectorises the loop over points)."""
    inv_a = 1.0 / a
    inv_b = 1.0 / b
    c = a * a - b * b
    ex = c * inv_a * (tx * tx * tx)
    ey = -c * inv_b * (ty * ty * ty)
    rx = a * tx - ex
    ry = b * ty - ey
    qx = px - ex
    qy = py - ey
    k = math.sqrt((rx * rx + ry * ry) / max(qx * qx + qy * qy, _TINY))
    tx = min(max((qx * k + ex) * inv_a, 1e-15), 1.0)
    ty = min(max((qy * k + ey) * inv_b, 0.0), 1.0)
    inv_n = 1.0 / math.sqrt(tx * tx + ty * ty)
    return tx * inv_n, ty * inv_n


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy", inline="always")
def _generator(px, py, qz, a0, b0, da, db, length, tx, ty):
    """Closest point parameter u in [0, 1] on the side's generator through direction (tx, ty), and that
    generator's bottom point (bx, by) and direction (dx, dy)."""
    bx = a0 * tx
    by = b0 * ty
    dx = da * tx
    dy = db * ty
    u = ((px - bx) * dx + (py - by) * dy + qz * length) / (dx * dx + dy * dy + length * length)
    return min(max(u, 0.0), 1.0), bx, by, dx, dy


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy", inline="always")
def _side_fixed(px, py, qz, a0, b0, da, db, length, a, b, tx, ty, cold):
    """`_side` with the schedule (2, 1) (`cold`) or (1,), unrolled: (sx, sy, sz, distance, tx, ty)."""
    if cold:
        tx, ty = _ellipse_step(px, py, a, b, tx, ty)
        tx, ty = _ellipse_step(px, py, a, b, tx, ty)
        u, bx, by, dx, dy = _generator(px, py, qz, a0, b0, da, db, length, tx, ty)
        a = a0 + da * u
        b = b0 + db * u
    tx, ty = _ellipse_step(px, py, a, b, tx, ty)
    u, bx, by, dx, dy = _generator(px, py, qz, a0, b0, da, db, length, tx, ty)
    sx = bx + u * dx
    sy = by + u * dy
    sz = u * length
    ex = px - sx
    ey = py - sy
    ez = qz - sz
    return sx, sy, sz, math.sqrt(ex * ex + ey * ey + ez * ez), tx, ty


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy", inline="always")
def _fast_point(qx, qy, qz, a0, b0, a1, b1, length, tx, ty, warm):
    """One point, schedule (2, 1) from the radial start (cold) or (1,) from (tx, ty) (warm), no extra starts.
    Returns (cx, cy, cz, distance, tx, ty, deep): `deep` marks a point that needs the extra starts."""
    da = a1 - a0
    db = b1 - b0
    px = abs(qx)
    py = abs(qy)
    s = min(max(qz / length, 0.0), 1.0)
    a = a0 + da * s
    b = b0 + db * s
    ux = px / a
    uy = py / b
    n = math.sqrt(ux * ux + uy * uy)
    if not warm:
        inv_n = 1.0 / max(n, _TINY)
        tx = max(ux * inv_n, 1e-15)
        ty = 1.0 if n < _TINY else uy * inv_n
    sx, sy, sz, d_side, tx, ty = _side_fixed(px, py, qz, a0, b0, da, db, length, a, b, tx, ty, not warm)
    deep = (n < _DEEP) & (abs(a - b) > _ECCENTRIC * max(a, b))
    xb = px / a0
    yb = py / b0
    xt = px / a1
    yt = py / b1
    d_bottom = abs(qz) if xb * xb + yb * yb <= 1.0 else np.inf
    d_top = abs(qz - length) if xt * xt + yt * yt <= 1.0 else np.inf
    use_bottom = (d_bottom < d_side) & (d_bottom <= d_top)
    use_top = (d_top < d_side) & ~use_bottom
    cap = use_bottom | use_top
    cx = qx if cap else math.copysign(sx, qx)
    cy = qy if cap else math.copysign(sy, qy)
    cz = 0.0 if use_bottom else (length if use_top else sz)
    return cx, cy, cz, min(d_side, min(d_bottom, d_top)), tx, ty, deep


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy", inline="always")
def _keep_nearer(px, py, qx, qy, qz, a0, b0, da, db, length, a, b, along_y, cx, cy, cz, best, bx, by):
    """The side point from the projection start `along_y`, if nearer than `best`: (cx, cy, cz, best, bx, by)."""
    tx, ty = _projection_start(px, py, a, b, along_y)
    sx, sy, sz, d, tx, ty = _side_fixed(px, py, qz, a0, b0, da, db, length, a, b, tx, ty, True)
    better = d < best
    return (
        math.copysign(sx, qx) if better else cx,
        math.copysign(sy, qy) if better else cy,
        sz if better else cz,
        d if better else best,
        tx if better else bx,
        ty if better else by,
    )


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy")
def _fast_deep(q0, q1, q2, p0, p1, p2, p3, p4, o0, o1, o2, dist, tx_out, ty_out):
    """The extra starts of deep rows (gathered, contiguous; both projections, schedule (2, 1)), in place: a side point
    nearer than the point's current closest point (side or cap) replaces it. Same choice as `_closest_kernel`:
    a cap is only taken when nearer than every side candidate."""
    for i in range(q0.shape[0]):
        qx = q0[i]
        qy = q1[i]
        qz = q2[i]
        a0 = p0[i]
        b0 = p1[i]
        length = p4[i]
        da = p2[i] - a0
        db = p3[i] - b0
        px = abs(qx)
        py = abs(qy)
        s = min(max(qz / length, 0.0), 1.0)
        a = a0 + da * s
        b = b0 + db * s
        cx = o0[i]
        cy = o1[i]
        cz = o2[i]
        best = dist[i]
        bx = tx_out[i]
        by = ty_out[i]
        # both projections, unrolled, with branch-free selects: the loop vectorises
        cx, cy, cz, best, bx, by = _keep_nearer(px, py, qx, qy, qz, a0, b0, da, db, length, a, b, False,
                                                cx, cy, cz, best, bx, by)  # fmt: skip
        cx, cy, cz, best, bx, by = _keep_nearer(px, py, qx, qy, qz, a0, b0, da, db, length, a, b, True,
                                                cx, cy, cz, best, bx, by)  # fmt: skip
        o0[i] = cx
        o1[i] = cy
        o2[i] = cz
        dist[i] = best
        tx_out[i] = bx
        ty_out[i] = by


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy")
def _fast_cold(q0, q1, q2, p0, p1, p2, p3, p4, o0, o1, o2, dist, tx_out, ty_out, deep):
    """All rows 1-D contiguous (coordinates, parameters, outputs): the vectorised loop over points."""
    for i in range(q0.shape[0]):
        o0[i], o1[i], o2[i], dist[i], tx_out[i], ty_out[i], deep[i] = _fast_point(
            q0[i], q1[i], q2[i], p0[i], p1[i], p2[i], p3[i], p4[i], 0.0, 0.0, False
        )


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy")
def _fast_warm(q0, q1, q2, p0, p1, p2, p3, p4, tx_in, ty_in, o0, o1, o2, dist, tx_out, ty_out, deep):
    for i in range(q0.shape[0]):
        o0[i], o1[i], o2[i], dist[i], tx_out[i], ty_out[i], deep[i] = _fast_point(
            q0[i], q1[i], q2[i], p0[i], p1[i], p2[i], p3[i], p4[i], tx_in[i], ty_in[i], True
        )


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy")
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
    p = _f64(params)
    n = q.shape[1]
    schedule = tuple(int(k) for k in ellipse_iterations)
    warm = start is not None
    out = np.empty((3, n))
    dist = np.empty(n)
    tx = np.empty(n)
    ty = np.empty(n)
    if warm:
        tx_in = _f64(start[0])
        ty_in = _f64(start[1])
    if schedule == ((1,) if warm else (2, 1)):  # the tracker's two schedules: the vectorised kernels
        deep = np.empty(n, dtype=np.bool_)
        if warm:
            _fast_warm(*q, *p, tx_in, ty_in, *out, dist, tx, ty, deep)
        else:
            _fast_cold(*q, *p, *out, dist, tx, ty, deep)
        rows = np.flatnonzero(deep)  # deep inside an eccentric section: also the extra starts
        if rows.size:  # gathered into contiguous rows, so that this loop vectorises too
            sub_out = out.take(rows, axis=1)  # take: C order (q[:, rows] would be strided)
            sub_dist = dist[rows]
            sub_tx = tx[rows]
            sub_ty = ty[rows]
            _fast_deep(*q.take(rows, axis=1), *p.take(rows, axis=1), *sub_out, sub_dist, sub_tx, sub_ty)
            out[:, rows] = sub_out
            dist[rows] = sub_dist
            tx[rows] = sub_tx
            ty[rows] = sub_ty
        return out, dist, (tx, ty)
    # any other schedule: the general kernel (one pass, extra starts inline)
    if warm:
        tx[:] = tx_in
        ty[:] = ty_in
    _closest_kernel(q, p, np.asarray(schedule, dtype=np.int64), warm, tx, ty, out, dist)
    return out, dist, (tx, ty)
