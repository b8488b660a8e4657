"""Unit tests of the accuracy figures: surface fit and model support, arm angles, recovery analysis."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from voodoo_cli.evaluation.angles import arm_angles
from voodoo_cli.evaluation.overlay import Camera
from voodoo_cli.evaluation.recovery import TruthTimeline, analyse_recovery
from voodoo_cli.evaluation.surface_fit import limb_arrays, limb_surface_samples, model_support, surface_distances
from voodoo_cli.ingest.types import CameraIntrinsics

# one upright elliptic cylinder (a torso), limb frame = fixed frame shifted to (0, 0, 1)
LIMB = {"torso": {"position_m": [0.0, 0.0, 1.0], "orientation_wxyz": [1.0, 0.0, 0.0, 0.0],
                  "bottom_radii_m": [0.15, 0.10], "top_radii_m": [0.15, 0.10], "length_m": 0.5}}


def _surface_points(rng, n, offset_m):
    """n points at `offset_m` outside the side surface of LIMB (fixed frame)."""
    t = rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(0.05, 0.45, n)
    # the outward normal of an ellipse (a cos t, b sin t) is along (cos t / a, sin t / b)
    a, b = 0.15, 0.10
    normal = np.stack([np.cos(t) / a, np.sin(t) / b], axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    xy = np.stack([a * np.cos(t), b * np.sin(t)], axis=1) + offset_m * normal
    return np.column_stack([xy, 1.0 + z])


@pytest.mark.parametrize("offset_m", [0.0, 0.02, 0.05])
def test_surface_distance_is_the_offset(offset_m):
    rng = np.random.default_rng(3)
    points = _surface_points(rng, 500, offset_m)
    _, poses, params = limb_arrays(LIMB)
    distance, owner = surface_distances(points, poses, params)
    assert np.all(owner == 0)
    np.testing.assert_allclose(distance, offset_m, atol=1e-3)


def test_points_outside_the_boxes_or_gate_are_not_assigned():
    _, poses, params = limb_arrays(LIMB)
    points = np.array([[0.0, 0.0, 3.0],  # far above
                       [0.4, 0.0, 1.2],  # 25 cm beside: outside the box enlarged by 10 cm
                       [0.24, 0.0, 1.2],  # 9 cm beside: in the box, within the 15 cm gate
                       [np.nan, 0.0, 1.2]])
    distance, owner = surface_distances(points, poses, params)
    assert owner.tolist() == [-1, -1, 0, -1]
    assert distance[2] == pytest.approx(0.09, abs=1e-6)
    assert np.isnan(distance[[0, 1, 3]]).all()


def test_nearest_limb_wins():
    limbs = dict(LIMB)
    limbs["arm"] = {"position_m": [0.3, 0.0, 1.0], "orientation_wxyz": [1.0, 0.0, 0.0, 0.0],
                    "bottom_radii_m": [0.04, 0.04], "top_radii_m": [0.04, 0.04], "length_m": 0.5}
    _, poses, params = limb_arrays(limbs)
    points = np.array([[0.17, 0.0, 1.2], [0.25, 0.0, 1.2]])  # 2 cm off the torso; 1 cm off the arm
    distance, owner = surface_distances(points, poses, params)
    assert owner.tolist() == [0, 1]
    np.testing.assert_allclose(distance, [0.02, 0.01], atol=1e-6)


def _camera_looking_along_x():
    """A 64x48 pinhole 3 m in front of the limb, looking back along -x (optical z = -x fixed)."""
    K = np.array([[40.0, 0, 32], [0, 40.0, 24], [0, 0, 1]])
    camera2fixed = np.eye(4)
    # optical axes: x right = +y fixed... choose x_opt = -y, y_opt = -z, z_opt = -x
    camera2fixed[:3, :3] = np.array([[0, 0, -1], [-1, 0, 0], [0, -1, 0]], dtype=float)
    camera2fixed[:3, 3] = [3.0, 0.0, 1.25]
    return Camera(CameraIntrinsics(width=64, height=48, K=K, D=np.zeros(5)), camera2fixed)


def test_model_support_sees_data_and_free_space():
    camera = _camera_looking_along_x()
    _, poses, params = limb_arrays(LIMB)
    samples = limb_surface_samples(poses, params)
    assert samples.shape == (1, 240, 3)
    # the front of the cylinder is at x = 0.15, i.e. 2.85 m from the camera: a wall of data there
    on_body = np.full((48, 64), 2.85)
    supported, violated = model_support(on_body, camera, poses, params)
    assert supported[0] > 0 and violated[0] == 0
    # only the background at 5 m: every visible sample is in free space
    background = np.full((48, 64), 5.0)
    supported, violated = model_support(background, camera, poses, params)
    assert supported[0] == 0 and violated[0] > 0
    # no data at all: nothing counted
    supported, violated = model_support(np.full((48, 64), np.nan), camera, poses, params)
    assert supported[0] == violated[0] == 0


BODY = {"sacroiliac": [0, 0, 1.0], "vl5": [0, 0, 1.4], "l_hip": [0, 0.1, 0.95], "r_hip": [0, -0.1, 0.95],
        "l_shoulder": [0, 0.2, 1.45], "r_shoulder": [0, -0.2, 1.45]}


def _with_arms(l_elbow, l_wrist, r_elbow, r_wrist):
    joints = {k: np.asarray(v, float) for k, v in BODY.items()}
    joints.update({"l_elbow": np.asarray(l_elbow, float), "l_radiocarpal": np.asarray(l_wrist, float),
                   "r_elbow": np.asarray(r_elbow, float), "r_radiocarpal": np.asarray(r_wrist, float)})
    return joints


def test_arm_angles_hanging_arms():
    a = arm_angles(_with_arms([0, 0.2, 1.15], [0, 0.2, 0.9], [0, -0.2, 1.15], [0, -0.2, 0.9]))
    for side in "lr":
        assert a[f"{side}_elbow_flexion"] == pytest.approx(0.0, abs=1e-6)
        assert a[f"{side}_shoulder_elevation"] == pytest.approx(0.0, abs=1e-6)
        assert a[f"{side}_shoulder_abduction"] == pytest.approx(0.0, abs=1e-6)


def test_arm_angles_abducted_and_bent_are_signed_outward():
    # both upper arms 90 deg out sideways, both forearms bent 90 deg forward (+x)
    a = arm_angles(_with_arms([0, 0.5, 1.45], [0.25, 0.5, 1.45], [0, -0.5, 1.45], [0.25, -0.5, 1.45]))
    for side in "lr":
        assert a[f"{side}_shoulder_abduction"] == pytest.approx(90.0, abs=1e-6)
        assert a[f"{side}_elbow_flexion"] == pytest.approx(90.0, abs=1e-6)
        assert a[f"{side}_forearm_outward"] == pytest.approx(0.0, abs=1e-6)
    # hands on hips: elbows out, forearms pointing back in towards the hips
    a = arm_angles(_with_arms([0, 0.4, 1.2], [0, 0.2, 1.0], [0, -0.4, 1.2], [0, -0.2, 1.0]))
    for side in "lr":
        assert a[f"{side}_shoulder_abduction"] > 30
        assert a[f"{side}_forearm_outward"] < -30
        assert a[f"{side}_wrist_hip_m"] == pytest.approx(np.hypot(0.1, 0.05))
    # a forward swing is elevation, not abduction
    a = arm_angles(_with_arms([0.25, 0.2, 1.45], [0.5, 0.2, 1.45], [0, -0.2, 1.15], [0, -0.2, 0.9]))
    assert a["l_shoulder_elevation"] == pytest.approx(90.0, abs=1e-6)
    assert a["l_shoulder_abduction"] == pytest.approx(0.0, abs=1e-6)


def _timeline_and_report(status, errors_mm, visible, events, period_s=0.1):
    n = len(status)
    stamps = (np.arange(n) * period_s * 1e9).astype(np.int64) + 10**18
    timeline = TruthTimeline(stamps, np.asarray(visible, float), tuple(tuple(e) for e in events))
    report = SimpleNamespace(truth_t_ns=stamps, frame_status=tuple(status),
                             errors_mm=np.asarray(errors_mm, float)[:, None])
    return timeline, report


def test_recovery_leave():
    # 0-4 quiet, 5-14 leave window (out of view 8-10), fully visible again at 13
    visible = [1, 1, 1, 1, 1, 1, 0.5, 0.2, 0, 0, 0, 0.3, 0.8, 1, 1, 1, 1, 1, 1, 1, 1, 1]
    events = [[]] * 5 + [["leave"]] * 10 + [[]] * 7
    status = ["tracking"] * 8 + ["lost"] * 5 + ["reinitialised"] + ["tracking"] * 8
    errors = [20] * 7 + [500] * 8 + [300, 80, 60, 50, 40, 40, 40]
    timeline, report = _timeline_and_report(status, errors, visible, events)
    (rep,) = analyse_recovery(report, timeline)
    assert rep.event == "leave"
    assert rep.event_start_s == pytest.approx(0.5)
    assert rep.reference_s == pytest.approx(1.3)
    assert rep.frames_lost == 5 and rep.lost_detected
    assert rep.first_lost_s == pytest.approx(0.8)
    assert rep.reinitialised_s == pytest.approx(1.3)
    assert rep.recovered_s == pytest.approx(1.6)  # frame 15 is still 300 mm, 16 on are good
    assert rep.recovery_s == pytest.approx(0.3)
    assert rep.error_at_1s_mm == pytest.approx(40)


def test_recovery_jump_never_recovered():
    visible = [1] * 12
    events = [[]] * 4 + [["jump"]] + [[]] * 7
    status = ["tracking"] * 12
    errors = [20] * 4 + [400] * 8
    timeline, report = _timeline_and_report(status, errors, visible, events)
    (rep,) = analyse_recovery(report, timeline)
    assert rep.event == "jump" and rep.reference_s == pytest.approx(0.4)
    assert not rep.lost_detected and rep.recovered_s is None and rep.recovery_s is None


def test_a_jump_refound_in_its_own_frame_counts_as_detected():
    """The tracker re-initialised in the jump's frame (no lost frame): detected, recovered at once."""
    visible = [1] * 12
    events = [[]] * 4 + [["jump"]] + [[]] * 7
    status = ["tracking"] * 4 + ["reinitialised"] + ["tracking"] * 7
    errors = [20] * 12
    timeline, report = _timeline_and_report(status, errors, visible, events)
    (rep,) = analyse_recovery(report, timeline)
    assert rep.lost_detected and rep.frames_lost == 0 and rep.first_lost_s is None
    assert rep.reinitialised_s == pytest.approx(0.4) and rep.recovery_s == pytest.approx(0.0)


def test_recovery_needs_the_hold_window():
    # a single good frame between bad ones is not a recovery
    visible = [1] * 12
    events = [[]] * 2 + [["jump"]] + [[]] * 9
    status = ["tracking"] * 12
    errors = [20, 20, 400, 50, 400, 400, 50, 50, 50, 50, 50, 50]
    timeline, report = _timeline_and_report(status, errors, visible, events)
    (rep,) = analyse_recovery(report, timeline)
    assert rep.recovered_s == pytest.approx(0.6)
