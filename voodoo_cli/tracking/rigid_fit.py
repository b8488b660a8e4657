"""Weighted closed-form rigid fit per limb (paper 3.2, eqs. 1-7; Horn 1987), batched over limbs.

Correspondences arrive as flat columns (model point x, data point p, weight w, limb index); arrays are
structure-of-arrays, coordinates in rows (3, N), so every product runs over contiguous memory. Per limb
we need only weighted moments — W, sum w x, sum w p, sum w x p^T, sum w |x|^2, sum w |p|^2 — so a
weight costs one multiplication, never repeated rows (paper 4.3). The rotation of every limb comes
from one batched SVD of the (L, 3, 3) cross-covariances (Kabsch), with the reflection case handled by
flipping the smallest singular direction.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["N_MOMENTS", "fit_rigid", "moments", "residual_sq"]

N_MOMENTS = 18  # W, sum w x (3), sum w p (3), sum w x p^T (9, row-major), sum w |x|^2, sum w |p|^2


@njit(cache=True, error_model="numpy")
def _moments_kernel(x, p, w, limb, out):
    """Accumulate the 18 moments of every row into out[limb[i]] (one pass over the rows, any row order)."""
    for i in range(w.shape[0]):
        m = out[limb[i]]
        wi = w[i]
        x0, x1, x2 = x[0, i], x[1, i], x[2, i]
        p0, p1, p2 = p[0, i], p[1, i], p[2, i]
        wx0, wx1, wx2 = wi * x0, wi * x1, wi * x2
        wp0, wp1, wp2 = wi * p0, wi * p1, wi * p2
        m[0] += wi
        m[1] += wx0
        m[2] += wx1
        m[3] += wx2
        m[4] += wp0
        m[5] += wp1
        m[6] += wp2
        m[7] += wx0 * p0
        m[8] += wx0 * p1
        m[9] += wx0 * p2
        m[10] += wx1 * p0
        m[11] += wx1 * p1
        m[12] += wx1 * p2
        m[13] += wx2 * p0
        m[14] += wx2 * p1
        m[15] += wx2 * p2
        m[16] += wx0 * x0 + wx1 * x1 + wx2 * x2
        m[17] += wp0 * p0 + wp1 * p1 + wp2 * p2


def moments(x: np.ndarray, p: np.ndarray, w: np.ndarray, limb: np.ndarray, n_limbs: int) -> np.ndarray:
    """Per-limb weighted moments (L, 18) of x (3, N) -> p (3, N), weights w (N,), limb (N,) int.

    One compiled pass over the rows (numba), scattering into the limb's row: no (N, L) indicator matrix,
    no temporaries (the numpy version, tests/tracking/closest_point_reference.py, is the reference)."""
    out = np.zeros((n_limbs, N_MOMENTS))
    if w.shape[0]:
        _moments_kernel(
            np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(p, dtype=np.float64),
            np.ascontiguousarray(w, dtype=np.float64), np.ascontiguousarray(limb, dtype=np.intp), out,
        )  # fmt: skip
    return out


def fit_rigid(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (L, 3, 3) and translations (L, 3) minimising sum w |R x + t - p|^2 per limb.

    `m` (L, 18) from `moments`. A limb with no weight gets the identity.
    """
    W = m[:, 0]
    has = W > 0
    Wsafe = np.where(has, W, 1.0)
    mx = m[:, 1:4] / Wsafe[:, None]
    mp = m[:, 4:7] / Wsafe[:, None]
    H = m[:, 7:16].reshape(-1, 3, 3) - W[:, None, None] * mx[:, :, None] * mp[:, None, :]
    U, _, Vt = np.linalg.svd(H)
    V = np.swapaxes(Vt, 1, 2)
    Ut = np.swapaxes(U, 1, 2)
    d = np.sign(np.linalg.det(V @ Ut))
    d[d == 0] = 1.0
    V[:, :, 2] *= d[:, None]  # R = V diag(1, 1, d) U^T: a rotation, never a reflection
    R = V @ Ut
    R[~has] = np.eye(3)
    t = mp - np.einsum("lij,lj->li", R, mx)
    t[~has] = 0.0
    return R, t


def residual_sq(m: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Per-limb sum w |R x + t - p|^2 (L,) from the moments `m` (L, 18) of those rows, without the rows."""
    W = m[:, 0]
    sx = m[:, 1:4]
    sp = m[:, 4:7]
    Mxp = m[:, 7:16].reshape(-1, 3, 3)
    tr = np.einsum("lij,lji->l", R, Mxp)  # sum w p.(R x) = trace(R sum w x p^T)
    Rsx = np.einsum("lij,lj->li", R, sx)
    out = m[:, 16] + m[:, 17] + W * np.einsum("li,li->l", t, t) + 2 * np.einsum("li,li->l", t, Rsx)
    out -= 2 * tr + 2 * np.einsum("li,li->l", t, sp)
    return np.maximum(out, 0.0)
