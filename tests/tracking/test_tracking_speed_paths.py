"""The compiled hot loop (closest point, moments) against the former numpy path, and the ICP stop rule."""

from __future__ import annotations

import time

import numpy as np
import pytest
from closest_point_reference import closest_point_on_limbs_numpy, ellipse_closest_direction, moments_numpy
from tracking_synth import facing_camera, measurements, perturb, pose_body, random_rotvecs, render

from voodoo_cli.errors import ConfigError
from voodoo_cli.model import load_body_model
from voodoo_cli.tracking import Tracker, load_settings
from voodoo_cli.tracking import closest_point as cp
from voodoo_cli.tracking.icp import run_icp
from voodoo_cli.tracking.rigid_fit import moments


def _limbs_and_points(rng, n):
    """Random degenerate cylinders (some strongly eccentric) and points around, inside and beyond them."""
    params = np.empty((5, n))
    params[0] = rng.uniform(0.02, 0.2, n)
    params[1] = params[0] * rng.choice([1.0, 0.5, rng.uniform(0.3, 1.5)], n)
    params[2] = rng.uniform(0.02, 0.2, n)
    params[3] = params[2] * rng.uniform(0.3, 1.5, n)
    params[4] = rng.uniform(0.05, 0.6, n)
    scale = np.maximum(params[0], params[1]) * rng.choice([0.3, 1.0, 2.0], n)
    q = np.stack([rng.uniform(-1, 1, n) * scale, rng.uniform(-1, 1, n) * scale,
                  rng.uniform(-0.3, 1.3, n) * params[4]])  # fmt: skip
    return q, params


@pytest.mark.parametrize("seed", range(3))
def test_compiled_closest_point_equals_the_numpy_path(seed):
    rng = np.random.default_rng(seed)
    q, params = _limbs_and_points(rng, 4000)
    c, d, direction = cp.closest_point_on_limbs(q, params)
    c_ref, d_ref, direction_ref = closest_point_on_limbs_numpy(q, params)
    np.testing.assert_allclose(d, d_ref, atol=1e-12)
    np.testing.assert_allclose(c, c_ref, atol=1e-9)
    # warm start (the ICP's later steps): from the same directions, after a small motion
    moved = q + rng.normal(0, 0.003, q.shape)
    _, warm, _ = cp.closest_point_on_limbs(moved, params, start=direction, ellipse_iterations=(1,))
    _, warm_ref, _ = closest_point_on_limbs_numpy(moved, params, start=direction_ref, ellipse_iterations=(1,))
    np.testing.assert_allclose(warm, warm_ref, atol=1e-9)
    assert np.all(np.isfinite(c)) and np.all(d >= 0)


def test_other_schedules_use_the_general_kernel():
    rng = np.random.default_rng(5)
    q, params = _limbs_and_points(rng, 1500)
    for schedule in ((3, 2), (1,), (2, 1, 1)):
        _, d, _ = cp.closest_point_on_limbs(q, params, ellipse_iterations=schedule)
        _, d_ref, _ = closest_point_on_limbs_numpy(q, params, ellipse_iterations=schedule)
        np.testing.assert_allclose(d, d_ref, atol=1e-12)


def test_inputs_of_any_layout_and_no_points():
    rng = np.random.default_rng(6)
    q, params = _limbs_and_points(rng, 300)
    _, d_ref, _ = closest_point_on_limbs_numpy(q, params)
    _, d, _ = cp.closest_point_on_limbs(np.asfortranarray(q[:, ::-1])[:, ::-1], params.astype(np.float32))
    np.testing.assert_allclose(d, closest_point_on_limbs_numpy(q, params.astype(np.float32).astype(float))[1])
    assert d_ref.shape == d.shape
    c, d, (tx, _) = cp.closest_point_on_limbs(np.zeros((3, 0)), np.zeros((5, 0)))
    assert c.shape == (3, 0) and d.shape == (0,) and tx.shape == (0,)


def test_ellipse_direction_equals_the_numpy_path():
    rng = np.random.default_rng(7)
    n = 500
    a, b = rng.uniform(0.05, 0.2, n), rng.uniform(0.05, 0.2, n)
    px, py = np.abs(rng.normal(0, 0.2, n)), np.abs(rng.normal(0, 0.2, n))
    t = rng.uniform(0, np.pi / 2, n)
    tx, ty = cp.ellipse_closest_direction(px, py, a, b, np.cos(t), np.sin(t), 4)
    rx, ry = ellipse_closest_direction(px, py, a, b, np.cos(t), np.sin(t), 4)
    np.testing.assert_allclose(tx, rx, atol=1e-12)
    np.testing.assert_allclose(ty, ry, atol=1e-12)


def test_compiled_moments_equal_the_numpy_path():
    rng = np.random.default_rng(8)
    n = 2000
    x, p = rng.normal(size=(3, n)), rng.normal(size=(3, n))
    w = rng.uniform(0, 3, n)
    limb = rng.integers(0, 7, n)  # limbs 7 and 8 get no rows
    np.testing.assert_allclose(moments(x, p, w, limb, 9), moments_numpy(x, p, w, limb, 9), atol=1e-9)
    assert np.array_equal(moments(x[:, :0], p[:, :0], w[:0], limb[:0], 4), np.zeros((4, 18)))


@pytest.fixture(scope="module")
def human():
    return load_body_model()


def _noisy_frame(human, settings, rng, start_error_m, start_error_rad):
    truth = pose_body(human, facing_camera(2.5), random_rotvecs(human, rng, 0.5))
    cloud = render(human, truth, noise_m=0.01, rng=rng)
    tracker = Tracker(human, settings)
    start = perturb(truth, rng, start_error_m, start_error_rad)
    start_arr = np.stack([start[n] for n in human.limb_names])
    frame, _, _ = tracker.prepare_frame(np.ascontiguousarray(cloud.T), np.ones(len(cloud)), measurements(cloud),
                                        start_arr)  # fmt: skip
    return tracker, frame, start_arr


def test_stop_rule_calm_frames_stop_early_and_big_motions_take_more_steps(human):
    """A start at the noisy data's own optimum converges at once (the step that converged counts); a start
    centimetres off keeps stepping while the model moves by more than the noise."""
    # a motion of 30 % of the noise counts as settled (the shipped 4 % keeps nearly every step, see docs)
    loose = load_settings(overrides={"icp.motion_per_noise": 0.3})
    rng = np.random.default_rng(3)
    tracker, frame, start = _noisy_frame(human, loose, rng, 0.04, 0.06)
    far = run_icp(start, frame, tracker.tables, loose, 6, time.perf_counter)
    settled = run_icp(far.limb2fixed, frame, tracker.tables, loose, 6, time.perf_counter)
    assert len(far.steps) > len(settled.steps) >= 1
    assert len(settled.steps) <= 2
    strict = load_settings(overrides={"icp.epsilon_m": 0.0})  # 0: no step converges
    assert len(run_icp(far.limb2fixed, frame, tracker.tables, strict, 6, time.perf_counter).steps) == 6


def test_stop_rule_settings_are_checked():
    s = load_settings()
    assert s.icp.motion_per_noise > 0
    with pytest.raises(ConfigError):
        load_settings(overrides={"icp.motion_per_noise": -1.0})
