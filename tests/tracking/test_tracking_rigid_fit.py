"""The weighted closed-form fit against scipy's `Rotation.align_vectors`; weights are one row each."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from voodoo_cli.tracking.rigid_fit import fit_rigid, moments, residual_sq


def test_matches_align_vectors_with_weights_batched_over_limbs():
    rng = np.random.default_rng(3)
    n, L = 600, 5
    limb = rng.integers(0, L, n)
    x = rng.normal(size=(3, n))
    truth = Rotation.random(L, random_state=4)
    shift = rng.normal(size=(L, 3))
    p = np.einsum("nij,jn->in", truth.as_matrix()[limb], x) + shift[limb].T + rng.normal(0, 0.01, (3, n))
    w = rng.uniform(0.1, 30.0, n)
    R, t = fit_rigid(moments(x, p, w, limb, L))
    for k in range(L):
        m = limb == k
        xc = x[:, m].T - np.average(x[:, m].T, axis=0, weights=w[m])
        pc = p[:, m].T - np.average(p[:, m].T, axis=0, weights=w[m])
        ref, _ = Rotation.align_vectors(pc, xc, weights=w[m])
        np.testing.assert_allclose(R[k], ref.as_matrix(), atol=1e-10)
        np.testing.assert_allclose(np.linalg.det(R[k]), 1.0)
        resid = ((R[k] @ x[:, m] + t[k][:, None] - p[:, m]) ** 2).sum(axis=0) @ w[m]
        np.testing.assert_allclose(
            residual_sq(moments(x[:, m], p[:, m], w[m], np.zeros(m.sum(), int), 1), R[k : k + 1], t[k : k + 1]),
            resid,
            rtol=1e-8,
        )


def test_reflection_is_never_returned():
    # a mirrored point set: the best orthogonal map is a reflection; the fit must give a rotation
    rng = np.random.default_rng(5)
    x = rng.normal(size=(3, 50))
    p = x * np.array([[-1.0], [1.0], [1.0]])
    R, _ = fit_rigid(moments(x, p, np.ones(50), np.zeros(50, int), 1))
    np.testing.assert_allclose(np.linalg.det(R[0]), 1.0)


def test_one_weighted_row_equals_repeated_rows():
    rng = np.random.default_rng(6)
    x = rng.normal(size=(3, 10))
    p = x + 0.1
    w = np.ones(10)
    w[3] = 7.0
    repeated = np.concatenate([x, np.repeat(x[:, 3:4], 6, axis=1)], axis=1)
    repeated_p = np.concatenate([p, np.repeat(p[:, 3:4], 6, axis=1)], axis=1)
    a = moments(x, p, w, np.zeros(10, int), 1)
    b = moments(repeated, repeated_p, np.ones(16), np.zeros(16, int), 1)
    np.testing.assert_allclose(a, b)


def test_limb_without_rows_keeps_its_pose():
    R, t = fit_rigid(np.zeros((2, 18)))
    np.testing.assert_allclose(R, np.broadcast_to(np.eye(3), (2, 3, 3)))
    np.testing.assert_allclose(t, 0.0)
