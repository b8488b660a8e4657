"""Visible-side matching (visible_side.py) and joint-space prediction (predict.py, mode "joints")."""

from __future__ import annotations

import numpy as np
import pytest

from voodoo_cli.model import load_body_model
from voodoo_cli.model.transforms import make_transform, rotation_about
from voodoo_cli.tracking.closest_point import closest_point_on_limbs
from voodoo_cli.tracking.predict import predict
from voodoo_cli.tracking.visible_side import front_side_points

PARAMS = np.array([0.1, 0.15, 0.1, 0.15, 0.6])  # an upright elliptic cylinder, 0.6 m long


def _match(q: np.ndarray, view: np.ndarray):
    rows = np.repeat(PARAMS[:, None], q.shape[1], axis=1)
    c, d, _ = closest_point_on_limbs(q, rows)
    return c, d, front_side_points(q, c, d, rows, np.repeat(view[:, None], q.shape[1], axis=1))


def test_inside_point_behind_the_axis_goes_to_the_front():
    view = np.array([3.0, 0.0, 0.3])  # the sensor on +x
    q = np.array([[-0.08], [0.0], [0.3]])  # inside, 2 cm before the back surface
    c, d, (c2, d2, replaced) = _match(q, view)
    assert c[0, 0] == pytest.approx(-0.1, abs=1e-6) and d[0] == pytest.approx(0.02, abs=1e-6)
    assert replaced[0]
    assert c2[:, 0] == pytest.approx([0.1, 0.0, 0.3], abs=1e-6)  # where the sensor's ray enters
    assert d2[0] == pytest.approx(0.18, abs=1e-6)


def test_front_points_outside_points_and_caps_keep_their_closest_point():
    rng = np.random.default_rng(3)
    view = np.array([3.0, 0.5, 1.0])
    front = np.array([[0.09, 0.12, 0.2], [0.0, 0.05, 0.0], [0.3, 0.4, 0.3]])  # inside in front, outside, outside
    behind = np.array([[-0.15, -0.3], [0.0, 0.1], [0.3, 0.2]])  # beyond the back surface: pulls the model back
    cap = np.array([[0.0], [0.0], [0.65]])
    q = np.concatenate([front, behind, cap, rng.uniform(-0.3, 0.3, (3, 50)) + np.array([[0.5], [0.0], [0.3]])], axis=1)
    c, d, (c2, d2, replaced) = _match(q, view)
    assert not replaced.any()
    assert np.array_equal(c, c2) and np.array_equal(d, d2)


def test_replaced_points_lie_on_the_surface_facing_the_sensor():
    rng = np.random.default_rng(5)
    view = np.array([2.5, -1.0, 1.2])
    ang = rng.uniform(0, 2 * np.pi, 200)
    rad = rng.uniform(0.2, 0.95, 200)
    q = np.stack([0.1 * rad * np.cos(ang), 0.15 * rad * np.sin(ang), rng.uniform(0.05, 0.55, 200)])
    _, _, (c2, d2, replaced) = _match(q, view)
    assert replaced.sum() > 30
    c = c2[:, replaced]
    assert np.abs((c[0] / 0.1) ** 2 + (c[1] / 0.15) ** 2 - 1.0) == pytest.approx(0.0, abs=1e-6)
    normal = np.stack([c[0] / 0.01, c[1] / 0.0225])
    assert np.all(np.sum(normal * (view[:2, None] - c[:2]), axis=0) > 0)  # facing the sensor
    assert np.allclose(d2[replaced], np.linalg.norm(q[:, replaced] - c, axis=0))


def test_a_limb_pointing_at_the_sensor_keeps_its_closest_points():
    """The sensor inside the limb's infinite cylinder (an arm held towards the camera, a torso bowed towards
    it): the ray's entry into the cylinder lies behind the sensor, so nothing is replaced."""
    view = np.array([0.02, 0.0, 3.0])  # on the axis, beyond the top cap
    q = np.array([[-0.08, 0.05], [0.0, -0.1], [0.3, 0.4]])  # inside, on the far side of the axis from +x
    c, d, (c2, d2, replaced) = _match(q, view)
    assert not replaced.any()
    assert np.array_equal(c, c2) and np.array_equal(d, d2)


def test_joint_prediction_keeps_a_swinging_leg_swinging_about_its_hip():
    body = load_body_model()
    names = body.limb_names
    idx = body.limb_index()
    parent = np.array([-1 if b.parent is None else idx[b.parent] for b in body.limbs])
    rest = body.rest_limb2body()
    leg = idx["l_upper_leg"]

    def posed(x_m: float, swing_rad: float) -> np.ndarray:
        body2fixed = make_transform(np.eye(3), [x_m, 0.0, 0.0])
        T = np.stack([body2fixed @ rest[n] for n in names])
        hip = T[leg, :3, 3].copy()
        turn = make_transform(rotation_about([0, 1, 0], swing_rad))
        for i in (leg, idx["l_lower_leg"]):  # the leg turns about the hip (flexion about the left axis)
            T[i] = make_transform(np.eye(3), hip) @ turn @ make_transform(np.eye(3), -hip) @ T[i]
        return T

    history = [(0, posed(0.0, 0.0)), (1_000_000_000, posed(0.05, 0.1))]
    want = posed(0.10, 0.2)
    got = predict(history, 2_000_000_000, "joints", 1.0, 3, idx["torso"], 0.0, parent)
    assert np.allclose(got, want, atol=1e-9)
    rooted = predict(history, 2_000_000_000, "root", 1.0, 3, idx["torso"], 0.0, parent)
    assert np.allclose(rooted[idx["torso"]], want[idx["torso"]], atol=1e-9)
    assert not np.allclose(rooted[leg], want[leg], atol=1e-3)  # the root mode carries the leg along unturned


def test_tracker_with_visible_side_and_joint_prediction_stays_close():
    """The one-sided noisy view (test_tracking_tracker.py) with both options on: no worse than 3 cm."""
    from tracking_synth import (
        CAMERA_XYZ,
        facing_camera,
        joint_errors,
        measurements,
        perturb,
        pose_body,
        random_rotvecs,
        render,
    )

    from voodoo_cli.tracking import Tracker, load_settings

    human = load_body_model()
    rng = np.random.default_rng(11)
    truth = pose_body(human, facing_camera(2.5), random_rotvecs(human, rng, scale=0.6))
    frames = [render(human, truth, noise_m=0.01, rng=rng) for _ in range(6)]
    settings = load_settings(overrides={"closest_point.visible_side": True,
                                        "closest_point.viewpoint_m": CAMERA_XYZ.tolist(),
                                        "prediction.mode": "joints"})  # fmt: skip
    assert settings.closest_point.viewpoint_m == tuple(CAMERA_XYZ)
    tracker = Tracker(human, settings)
    start = perturb(truth, rng, 0.04, 0.05)
    results = [tracker.track(i * 66_000_000, measurements(p), init=start if i == 0 else None)
               for i, p in enumerate(frames)]  # fmt: skip
    errors = joint_errors(human, results[-1].limb2fixed, truth)
    assert np.mean(list(errors.values())) < 0.03, errors
    assert all(r.status == "tracking" for r in results)


def test_visible_side_is_on_by_default():
    """Depth sensors see one side of a person: the shipped settings match points on the visible side."""
    from voodoo_cli.tracking import load_settings

    assert load_settings().closest_point.visible_side is True


@pytest.mark.parametrize("rate_hz", [7.5, 15.0, 30.0])
def test_a_root_that_flipped_is_not_carried_on_and_a_turning_person_is(rate_hz):
    """`max_turn_rad_s` 8: a torso fit that flipped 180 degrees between two frames (an elliptic cylinder
    fits both ways) is not extrapolated, else the next frame starts flipped back and the track flips every
    frame (cmu_hop-B: 49 such frames); a person turning at 3 rad/s (170 deg/s) is predicted as before."""
    body = load_body_model()
    idx = body.limb_index()
    rest = body.rest_limb2body()
    period_ns = int(1e9 / rate_hz)

    def turned(yaw_rad: float) -> np.ndarray:
        return np.stack([make_transform(rotation_about([0, 0, 1], yaw_rad), [2.5, 0.0, 0.0]) @ rest[n]
                         for n in body.limb_names])  # fmt: skip

    root = idx["torso"]
    flip = [(0, turned(0.2)), (period_ns, turned(0.2 + np.pi - 0.05))]
    got = predict(flip, 2 * period_ns, "root", 1.0, 3, root, 2.5, None, 8.0)
    assert np.allclose(got, flip[-1][1], atol=1e-12)
    unlimited = predict(flip, 2 * period_ns, "root", 1.0, 3, root, 2.5, None, 0.0)
    assert not np.allclose(unlimited[root, :3, :3], flip[-1][1][root, :3, :3], atol=0.1)
    step = 3.0 / rate_hz
    turning = [(0, turned(0.0)), (period_ns, turned(step))]
    got = predict(turning, 2 * period_ns, "root", 1.0, 3, root, 2.5, None, 8.0)
    assert np.allclose(got[root, :3, :3], turned(2 * step)[root, :3, :3], atol=1e-9)
