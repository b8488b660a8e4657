"""A shin the laser saw through (`laser_lift.py`): the beam test, the knee turned about its hinge line, and
the tracker lifting a swing-phase shin that the depth camera cannot see."""

from __future__ import annotations

import numpy as np
import pytest
from test_tracking_laser_legs import LASER_XYZ, STEP_RAD, UP, _laser_points, _measurements, _scan
from test_tracking_limb_search import _scene
from tracking_synth import CAMERA_XYZ, facing_camera, pose_body

from voodoo_cli.model import load_body_model
from voodoo_cli.sensors.types import Measurements
from voodoo_cli.tracking import Tracker, load_settings
from voodoo_cli.tracking.joint_limits import HingeLimits
from voodoo_cli.tracking.laser_lift import flexion, seen_through, set_flexion


@pytest.fixture(scope="module")
def human():
    return load_body_model()


def _on_bearing(range_m: float, bearing_deg: float) -> np.ndarray:
    a = np.radians(bearing_deg)
    return (LASER_XYZ + range_m * np.array([np.cos(a), np.sin(a), 0.0]))[:, None]


def test_seen_through_wants_a_beam_that_went_on_beyond_the_point():
    wall = np.hstack([_on_bearing(4.0, b) for b in np.arange(-10.0, 10.0, 0.5)])
    query = np.hstack([_on_bearing(2.0, 3.0), _on_bearing(3.9, 3.0), _on_bearing(2.0, 30.0)])
    # the wall 2 m behind: seen through; 10 cm in front of the wall: within the margin; no beam that way
    assert seen_through(wall, LASER_XYZ, UP, query, 0.15).tolist() == [True, False, False]
    # the shin there (a return at its range), or the other leg in front of it: no evidence the shin is not
    for blocker in (2.0, 1.5):
        scan = np.hstack([wall, _on_bearing(blocker, 3.0)])
        assert not seen_through(scan, LASER_XYZ, UP, query[:, :1], 0.15)[0]
    assert seen_through(np.zeros((3, 0)), LASER_XYZ, UP, query, 0.15).tolist() == [False] * 3


@pytest.mark.parametrize("theta", [0.0, 0.7, 1.4, 2.2])
def test_set_flexion_turns_the_shin_about_the_knee_only(human, theta):
    limits = HingeLimits.of(human)
    names = list(human.limb_names)
    poses = pose_body(human, facing_camera(2.6))
    T = np.stack([poses[n] for n in names])
    hinge = int(np.flatnonzero(limits.child == names.index("r_lower_leg"))[0])
    before = T.copy()
    set_flexion(T, limits, hinge, theta)
    assert flexion(T, limits, hinge) == pytest.approx(theta, abs=1e-9)
    shin = names.index("r_lower_leg")
    others = [i for i in range(len(names)) if i != shin]
    np.testing.assert_allclose(T[others], before[others])
    np.testing.assert_allclose(T[shin, :3, 3], before[shin, :3, 3], atol=1e-9)  # the knee stays where it was
    if theta > 0.5:  # bent: the foot goes up and back (the person faces the camera at the origin: back is +x)
        length = human.limb("r_lower_leg").length_m
        sole, sole0 = T[shin, :3, 3] + length * T[shin, :3, 2], before[shin, :3, 3] + length * before[shin, :3, 2]
        assert sole[2] > sole0[2] + 0.1 and sole[0] > sole0[0] + 0.1


def _frame(body, truth) -> Measurements:
    """The room of `_scene` seen by a depth camera whose view ends above the person's knees (as a ToF 1.35 m up
    sees a person 2 m away: elevation -15 degrees, the floor from 4.5 m on), and a laser scan at shin height:
    the shins' points and the wall behind the rest."""
    depth = _scene(body, truth)
    rel = depth - CAMERA_XYZ
    depth = depth[np.arctan2(rel[:, 2], np.hypot(rel[:, 0], rel[:, 1])) > np.radians(-15.0)]
    legs = _laser_points(body, truth)
    wall = _scan([], wall_x=4.5).T
    if legs.size:
        bearing = lambda p: np.arctan2(p[:, 1] - LASER_XYZ[1], p[:, 0] - LASER_XYZ[0])  # noqa: E731
        wall = wall[np.min(np.abs(bearing(wall)[:, None] - bearing(legs)[None, :]), axis=1) > STEP_RAD]
    return _measurements(depth, np.vstack([legs.reshape(-1, 3), wall]))


def _track_swing(human, lift_rad: float) -> tuple[float, int]:
    """Stand 1 s, then fold the right shin up behind (knee 95 degrees, the foot above the scan plane): the
    right ankle's error (m) after 1 s, and how many times the tracker lifted a shin."""
    stand = pose_body(human, facing_camera(2.6))
    swing = pose_body(human, facing_camera(2.6), {"r_hip": np.array([-0.2, 0.0, 0.0]),
                                                  "r_knee": np.array([1.65, 0.0, 0.0])})  # fmt: skip
    tracker = Tracker(human, load_settings().replace({"laser_legs.lift_rad": lift_rad}))
    standing, swinging = _frame(human, stand), _frame(human, swing)
    for i in range(30):
        r = tracker.track(int(i * 66.7e6), standing if i < 15 else swinging)
        assert r.status in ("tracking", "initialised"), (i, r.status)
    truth = human.joints_xyz(swing)["r_talocrural"]
    return float(np.linalg.norm(r.joints_xyz["r_talocrural"] - truth)), tracker.lifted


def test_a_shin_the_laser_saw_through_is_lifted_behind_the_knee(human):
    """Without the lift the model shin hangs straight down where the laser sees the wall (the ankle about
    0.5 m off); lifted, it is folded up behind like the person's. A standing leg is never lifted: the laser
    sees both shins where the model's cross the plane."""
    off, n_off = _track_swing(human, 0.0)
    on, n_on = _track_swing(human, 1.4)
    assert n_off == 0 and n_on > 0
    assert off > 0.3, off
    assert on < 0.4 * off, (on, off)
    tracker = Tracker(human, load_settings().replace({"laser_legs.lift_rad": 1.4}))
    standing = _frame(human, pose_body(human, facing_camera(2.6)))
    for i in range(10):
        tracker.track(int(i * 66.7e6), standing)
    assert tracker.lifted == 0


def test_the_lift_is_on_by_default_and_off_for_settings_files_from_before():
    from voodoo_cli.tracking.settings import settings_from_json

    assert load_settings().laser_legs.lift_rad == pytest.approx(1.4)
    doc = load_settings().to_json()
    del doc["laser_legs"]["lift_rad"]
    assert settings_from_json(doc).laser_legs.lift_rad == 0.0


def test_a_shin_beside_the_leg_the_laser_sees_is_not_lifted(human):
    """The model's right shin has slid 15 cm sideways off the person's, which stands straight: the beam at
    its crossing passes the leg and reaches the wall, but the laser sees that leg within reach, so the shin
    is beside its crossing, not above the plane. The same model shin over a person's shin folded up behind
    is lifted."""
    names = list(human.limb_names)
    stand = pose_body(human, facing_camera(2.6))
    swing = pose_body(human, facing_camera(2.6), {"r_hip": np.array([-0.2, 0.0, 0.0]),
                                                  "r_knee": np.array([1.65, 0.0, 0.0])})  # fmt: skip
    model = np.stack([stand[n] for n in names])
    shin = names.index("r_lower_leg")
    model[shin, :3, 3] += np.array([0.0, 0.15, 0.0])
    tracker = Tracker(human, load_settings())
    for truth, lifted in ((stand, False), (swing, True)):
        m = _frame(human, truth)
        tracker._field = tracker._field_of_view(m, np.asarray(m.points_xyz, dtype=float).T)
        out = tracker._lift_shins(model, m)
        assert (out is not model) == lifted
        if lifted:
            assert out[shin, 2, 2] > -0.5  # the shin's axis no longer points straight down
