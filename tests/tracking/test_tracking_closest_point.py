"""Closest point on the degenerate cylinder against brute force over a dense surface sampling."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from voodoo_cli.model.limb import Limb
from voodoo_cli.tracking.closest_point import closest_point_on_limbs


def _random_limb(rng):
    a0, b0 = rng.uniform(0.02, 0.18, 2)
    return Limb(
        "x", None, np.array([a0, b0]), np.array([a0, b0]) * rng.uniform(0.5, 1.5, 2), rng.uniform(0.15, 0.7), np.eye(4)
    )


def _queries(rng, length, n=2000):
    q = np.array([rng.uniform(-0.35, 0.35, n), rng.uniform(-0.35, 0.35, n), rng.uniform(-0.2, length + 0.2, n)])
    q[2, :300] = rng.uniform(-0.02, 0.02, 300)  # near the bottom cap
    q[2, 300:500] = length + rng.uniform(-0.02, 0.02, 200)  # near the top cap
    q[:2, 500:1000] *= 0.3  # many inside
    return q


@pytest.mark.parametrize("seed", range(3))
def test_matches_brute_force_inside_outside_and_near_caps(seed):
    rng = np.random.default_rng(seed)
    for _ in range(2):
        limb = _random_limb(rng)
        samples = limb.surface_samples(720, 400, 200)  # about 1.5 mm apart
        q = _queries(rng, limb.length_m)
        params = np.repeat(limb.params[:, None], q.shape[1], axis=1)
        c, d, _ = closest_point_on_limbs(q, params)
        brute, _ = cKDTree(samples).query(q.T)
        # brute force over-estimates by at most the sampling resolution; ours never by more than 0.5 mm
        assert np.all(d <= brute + 5e-4)
        assert np.all(d >= brute - 2e-3)
        np.testing.assert_allclose(np.linalg.norm(c - q, axis=0), d, atol=1e-9)
        # the returned points lie on the surface: their distance to the sampling is within its resolution
        on, _ = cKDTree(samples).query(c.T)
        assert on.max() < 2e-3


def test_warm_start_gives_the_same_points_after_a_small_motion():
    rng = np.random.default_rng(7)
    limb = _random_limb(rng)
    q = _queries(rng, limb.length_m)
    params = np.repeat(limb.params[:, None], q.shape[1], axis=1)
    _, _, direction = closest_point_on_limbs(q, params)
    moved = q + rng.normal(0.0, 0.005, q.shape)
    _, cold, _ = closest_point_on_limbs(moved, params)
    _, warm, _ = closest_point_on_limbs(moved, params, start=direction, ellipse_iterations=(1,))
    assert np.all(warm >= cold - 1e-12) and np.percentile(warm - cold, 99.9) < 1e-4


def test_exact_cases():
    limb = Limb("c", None, np.array([0.1, 0.1]), np.array([0.1, 0.1]), 0.5, np.eye(4))
    params = np.repeat(limb.params[:, None], 4, axis=1)
    q = np.array([[0.3, 0.0, 0.25], [0.0, 0.02, 0.25], [0.05, 0.0, 0.6], [0.0, 0.0, 0.0]]).T
    c, d, _ = closest_point_on_limbs(q, params)
    np.testing.assert_allclose(d, [0.2, 0.08, 0.1, 0.0], atol=1e-9)
    np.testing.assert_allclose(c[:, 0], [0.1, 0.0, 0.25], atol=1e-9)
    np.testing.assert_allclose(c[:, 2], [0.05, 0.0, 0.5], atol=1e-9)
