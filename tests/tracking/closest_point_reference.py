"""The pure-numpy closest point of `voodoo_cli.tracking.closest_point` before it was compiled with numba.

Kept as a reference: `benchmarks/bench_icp.py` times the compiled kernel against it in the same process and
`test_tracking_speed_paths.py` checks that both give the same points. Same algorithm, whole-array
operations (structure of arrays, one column per point).
"""

from __future__ import annotations

import numpy as np

__all__ = ["closest_point_on_limbs_numpy", "ellipse_closest_direction", "moments_numpy"]

_TINY = 1e-12
_DEEP = 0.9  # scaled radius below which an inside point gets the extra starts ...
_ECCENTRIC = 0.1  # ... if its cross-section's half-axes differ by more than this fraction


def ellipse_closest_direction(
    px: np.ndarray, py: np.ndarray, a: np.ndarray, b: np.ndarray, tx: np.ndarray, ty: np.ndarray, iterations: int
) -> tuple[np.ndarray, np.ndarray]:
    """Refine (tx, ty) = (cos t, sin t) so that (a tx, b ty) is the closest ellipse point to (px, py).

    All arrays (N,), first quadrant (px, py >= 0, tx, ty >= 0); returns the refined unit (tx, ty).
    """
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
        k = np.sqrt((rx * rx + ry * ry) / np.maximum(qx * qx + qy * qy, _TINY))  # radius / distance
        tx = np.minimum(np.maximum((qx * k + ex) * inv_a, 1e-15), 1.0)  # > 0: (tx, ty) never vanishes
        ty = np.minimum(np.maximum((qy * k + ey) * inv_b, 0.0), 1.0)
        inv_n = 1.0 / np.sqrt(tx * tx + ty * ty)
        tx = tx * inv_n
        ty = ty * inv_n
    return tx, ty


def _side(px, py, qz, a0, b0, da, db, length, inv_length, tx, ty, ellipse_iterations):
    """Closest side point (first quadrant) from the start direction (tx, ty): (sx, sy, sz, d, tx, ty)."""
    s = np.minimum(np.maximum(qz * inv_length, 0.0), 1.0)
    a = a0 + da * s
    b = b0 + db * s
    dz2 = length * length
    for iterations in ellipse_iterations:
        tx, ty = ellipse_closest_direction(px, py, a, b, tx, ty, iterations)
        bx = a0 * tx  # the generator through direction (tx, ty): bottom point and direction
        by = b0 * ty
        dx = da * tx
        dy = db * ty
        u = ((px - bx) * dx + (py - by) * dy + qz * length) / (dx * dx + dy * dy + dz2)
        u = np.minimum(np.maximum(u, 0.0), 1.0)
        a = a0 + da * u
        b = b0 + db * u
    sx = bx + u * dx
    sy = by + u * dy
    sz = u * length
    ex = px - sx
    ey = py - sy
    ez = qz - sz
    return sx, sy, sz, np.sqrt(ex * ex + ey * ey + ez * ez), tx, ty


def _projection_start(px, py, a, b, along_y):
    """Start direction from the projection onto the ellipse parallel to y (`along_y`) or to x."""
    ux = px / a
    uy = py / b
    tx = np.maximum(ux if along_y else np.sqrt(np.maximum(1.0 - uy * uy, 0.0)), 1e-15)
    ty = np.sqrt(np.maximum(1.0 - ux * ux, 0.0)) if along_y else uy
    n = np.sqrt(tx * tx + ty * ty)
    return tx / n, ty / n


def closest_point_on_limbs_numpy(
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
    qx, qy, qz = q_xyz
    a0, b0, a1, b1, length = params
    da = a1 - a0
    db = b1 - b0
    inv_length = 1.0 / length
    px = np.abs(qx)
    py = np.abs(qy)

    s = np.minimum(np.maximum(qz * inv_length, 0.0), 1.0)
    a = a0 + da * s
    b = b0 + db * s
    ux = px / a
    uy = py / b
    n = np.sqrt(ux * ux + uy * uy)
    if start is not None:
        tx, ty = start
    else:  # outside the cross-section: start radially in the ellipse's scaled coordinates
        inv_n = 1.0 / np.maximum(n, _TINY)
        tx = np.maximum(ux * inv_n, 1e-15)
        ty = np.where(n < _TINY, 1.0, uy * inv_n)
    sx, sy, sz, d_side, tx, ty = _side(px, py, qz, a0, b0, da, db, length, inv_length, tx, ty, ellipse_iterations)
    # Deep inside an eccentric cross-section, where a start can sit in the basin of the wrong axis: also
    # start from both projections onto the ellipse, parallel to x and to y, keeping the best. (Near the
    # surface, where noisy data points lie, and for near-circular sections the first start is right.)
    rows = np.flatnonzero((n < _DEEP) & (np.abs(a - b) > _ECCENTRIC * np.maximum(a, b)))
    if rows.size:
        sub = (px[rows], py[rows], qz[rows], a0[rows], b0[rows], da[rows], db[rows], length[rows], inv_length[rows])
        for along_y in (False, True):
            cand = _side(*sub, *_projection_start(sub[0], sub[1], a[rows], b[rows], along_y), (2, 1))
            better = cand[3] < d_side[rows]
            keep = rows[better]
            sx[keep], sy[keep], sz[keep], d_side[keep], tx[keep], ty[keep] = (v[better] for v in cand)

    # caps: the foot of the point on each cap plane, when it lies inside the cap ellipse
    xb = px / a0
    yb = py / b0
    xt = px / a1
    yt = py / b1
    d_bottom = np.where(xb * xb + yb * yb <= 1.0, np.abs(qz), np.inf)
    d_top = np.where(xt * xt + yt * yt <= 1.0, np.abs(qz - length), np.inf)

    use_bottom = (d_bottom < d_side) & (d_bottom <= d_top)
    use_top = (d_top < d_side) & ~use_bottom
    on_cap = use_bottom | use_top
    out = np.empty_like(q_xyz)
    out[0] = np.where(on_cap, qx, np.copysign(sx, qx))
    out[1] = np.where(on_cap, qy, np.copysign(sy, qy))
    out[2] = np.where(use_bottom, 0.0, np.where(use_top, length, sz))
    return out, np.minimum(d_side, np.minimum(d_bottom, d_top)), (tx, ty)


def moments_numpy(x: np.ndarray, p: np.ndarray, w: np.ndarray, limb: np.ndarray, n_limbs: int) -> np.ndarray:
    """Per-limb weighted moments (L, 18) of x (3, N) -> p (3, N), weights w (N,), limb (N,) int."""
    n = w.shape[0]
    cols = np.empty((18, n))
    cols[0] = w
    wx = np.multiply(x, w, out=cols[1:4])
    wp = np.multiply(p, w, out=cols[4:7])
    for i in range(3):
        np.multiply(wx[i], p, out=cols[7 + 3 * i : 10 + 3 * i])
    cols[16] = (wx * x).sum(axis=0)
    cols[17] = (wp * p).sum(axis=0)
    # one (18, N) @ (N, L) product against the limb indicator: faster than 18 bincounts, any row order
    onehot = np.zeros((n, n_limbs))
    onehot[np.arange(n), limb] = 1.0
    return (cols @ onehot).T
