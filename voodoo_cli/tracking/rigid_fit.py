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

__all__ = ["N_MOMENTS", "fit_rigid", "moments", "residual_sq"]

N_MOMENTS = 18  # W, sum w x (3), sum w p (3), sum w x p^T (9, row-major), sum w |x|^2, sum w |p|^2


def moments(x: np.ndarray, p: np.ndarray, w: np.ndarray, limb: np.ndarray, n_limbs: int) -> np.ndarray:
    """Per-limb weighted moments (L, 18) of x (3, N) -> p (3, N), weights w (N,), limb (N,) int."""
    n = w.shape[0]
    cols = np.empty((N_MOMENTS, n))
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
