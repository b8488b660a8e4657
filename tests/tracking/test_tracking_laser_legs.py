"""The legs in a laser scan (tracking/laser_legs.py): leg sections found in a scan, where a shin crosses the
scan plane, which shin takes which section, and the tracker following a shin only the laser sees."""

from __future__ import annotations

import numpy as np
import pytest
from test_tracking_limb_search import _scene
from tracking_synth import CAMERA_XYZ, facing_camera, pose_body

from voodoo_cli.model import load_body_model
from voodoo_cli.sensors.types import Measurements
from voodoo_cli.tracking import Tracker, load_settings
from voodoo_cli.tracking.laser_legs import assign_sections, leg_sections, plane_crossings
from voodoo_cli.tracking.limb_search import surface_distances

LASER_XYZ = np.array([0.22, 0.0, 0.30])
UP = np.array([0.0, 0.0, 1.0])
STEP_RAD = np.radians(0.5)


@pytest.fixture(scope="module")
def human():
    return load_body_model()


def _scan(circles: list[tuple[float, float, float]], wall_x: float | None = 4.5) -> np.ndarray:
    """(3, K) the end points of a 0.5-degree scan from `LASER_XYZ` over +-60 degrees: vertical cylinders
    `circles` (x, y, radius), then a wall at x = `wall_x` (None: nothing)."""
    pts = []
    for a in np.arange(-np.pi / 3, np.pi / 3, STEP_RAD):
        d = np.array([np.cos(a), np.sin(a)])
        best = np.inf if wall_x is None else (wall_x - LASER_XYZ[0]) / d[0]
        for cx, cy, r in circles:
            m = np.array([cx, cy]) - LASER_XYZ[:2]
            b = m @ d
            disc = b * b - (m @ m - r * r)
            if disc >= 0 and b - np.sqrt(disc) > 0:
                best = min(best, b - np.sqrt(disc))
        if np.isfinite(best):
            pts.append([LASER_XYZ[0] + best * d[0], LASER_XYZ[1] + best * d[1], LASER_XYZ[2]])
    return np.array(pts).T


def test_leg_sections_are_the_legs_axes_and_not_the_wall():
    """Two shins (radius 5 cm) at 2.5 m: two sections, each within 1.5 cm of its axis (the arc's mean
    pushed 2r/pi back); the wall (one long run) and a lone point are no section."""
    legs = [(2.5, 0.12, 0.05), (2.45, -0.15, 0.05)]
    pts = _scan(legs)
    lone = np.array([[3.0], [0.9], [0.30]])
    sections = leg_sections(np.hstack([pts, lone]), LASER_XYZ, UP, 0.08, 0.22, 2, 2 * 0.05 / np.pi)
    assert sections.shape == (2, 3)
    for cx, cy, _ in legs:
        assert np.min(np.linalg.norm(sections[:, :2] - [cx, cy], axis=1)) < 0.015
    np.testing.assert_allclose(sections[:, 2], 0.30)


def test_leg_sections_order_by_beam_angle_not_by_input_order():
    """Shuffled points give the same sections (a fused pair of scans is not in beam order)."""
    pts = _scan([(2.5, 0.12, 0.05), (2.45, -0.15, 0.05)])
    perm = np.random.default_rng(7).permutation(pts.shape[1])
    a = leg_sections(pts, LASER_XYZ, UP, 0.08, 0.22, 2, 0.03)
    b = leg_sections(pts[:, perm], LASER_XYZ, UP, 0.08, 0.22, 2, 0.03)
    np.testing.assert_allclose(np.sort(a, axis=0), np.sort(b, axis=0))


def test_a_box_wider_than_a_leg_is_no_section():
    pts = _scan([(2.5, 0.6, 0.2)])  # 40 cm across
    assert leg_sections(pts, LASER_XYZ, UP, 0.08, 0.22, 2, 0.03).shape == (0, 3)


@pytest.mark.parametrize("seed", range(5))
def test_plane_crossings_lie_on_the_plane_and_on_the_shin(seed):
    """Seeded shins: where the crossing is defined it lies on the plane and between knee and sole; a shin
    whose sole is above the plane, or which runs nearly parallel to it, has none."""
    rng = np.random.default_rng(seed)
    knee = rng.uniform([-1, -1, 0.2], [1, 1, 0.8], (20, 3))
    axis = rng.normal(size=(20, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    length = rng.uniform(0.3, 0.6, 20)
    s = plane_crossings(knee, axis, length, LASER_XYZ, UP)
    ok = np.isfinite(s)
    c = knee + s[:, None] * axis
    np.testing.assert_allclose(c[ok, 2], 0.30, atol=1e-12)
    assert np.all((s[ok] >= 0) & (s[ok] <= length[ok]))
    sole = knee + length[:, None] * axis
    straddles = (knee[:, 2] - 0.30) * (sole[:, 2] - 0.30) <= 0
    steep = np.abs(axis[:, 2]) >= 0.2
    np.testing.assert_array_equal(ok, straddles & steep)


def test_a_shin_never_takes_the_section_the_other_shin_stands_on():
    """Side view: the left shin on its section, the right shin 25 cm off and nearer to the left's section
    than to its own: the right shin takes its own; with only the left's section it takes nothing."""
    crossings = np.array([[2.50, 0.10, 0.3], [2.40, -0.10, 0.3]])
    left, right = [2.52, 0.10, 0.3], [2.38, -0.37, 0.3]
    np.testing.assert_array_equal(assign_sections(crossings, np.array([left, right]), 0.35, 0.12), [0, 1])
    np.testing.assert_array_equal(assign_sections(crossings, np.array([left]), 0.35, 0.12), [0, -1])


def test_one_free_section_goes_to_the_nearer_free_shin_within_reach():
    crossings = np.array([[2.5, 0.3, 0.3], [2.5, -0.3, 0.3], [np.nan] * 3])
    np.testing.assert_array_equal(assign_sections(crossings, np.array([[2.5, 0.05, 0.3]]), 0.35, 0.12), [0, -1, -1])
    np.testing.assert_array_equal(assign_sections(crossings, np.array([[2.5, 0.0, 0.3]]), 0.2, 0.12), [-1, -1, -1])
    assert (assign_sections(np.full((2, 3), np.nan), np.array([[2.5, 0.0, 0.3]]), 0.35, 0.12) == -1).all()


def _laser_points(body, truth: dict[str, np.ndarray]) -> np.ndarray:
    """(N, 3) what a scanner at `LASER_XYZ` sees of the shins: the nearest surface sample in each 0.5-degree
    beam, among the samples within 1 cm of the scan plane."""
    pts = []
    for name in ("l_lower_leg", "r_lower_leg"):
        limb = body.limb(name)
        s = limb.surface_samples(144, 400, 4)
        T = truth[name]
        pts.append(s @ T[:3, :3].T + T[:3, 3])
    p = np.concatenate(pts)
    p = p[np.abs(p[:, 2] - LASER_XYZ[2]) < 0.01]
    rel = p[:, :2] - LASER_XYZ[:2]
    beam = np.floor(np.arctan2(rel[:, 1], rel[:, 0]) / STEP_RAD).astype(int)
    rng = np.linalg.norm(rel, axis=1)
    order = np.lexsort((rng, beam))
    first = np.concatenate([[True], beam[order][1:] != beam[order][:-1]])
    out = p[order[first]]
    out[:, 2] = LASER_XYZ[2]
    return out


def _frame(body, truth, hide: str | None = None) -> Measurements:
    """The room of `_scene` (the person, a floor, a wall) seen by the depth camera without the points of
    limb `hide` (a shin hidden from it), and the laser's points of the shins."""
    depth = _scene(body, truth)
    if hide is not None:
        params = body.limb(hide).params[None, :]
        near = [surface_distances(p, truth[hide][None], params)[0] < 0.03 for p in depth]
        depth = depth[~np.array(near)]
    return _measurements(depth, _laser_points(body, truth))


def _measurements(depth: np.ndarray, laser: np.ndarray) -> Measurements:
    """Measurements of depth points (N, 3) from the camera at `CAMERA_XYZ` and laser points (K, 3) in the
    scan plane at `LASER_XYZ`."""
    n, k = len(depth), len(laser)
    return Measurements(
        points_xyz=np.vstack([depth, laser]),
        point_weights=np.concatenate([np.ones(n), np.full(k, 4.0)]),
        point_sensor=np.concatenate([np.zeros(n, np.int16), np.ones(k, np.int16)]),
        sensor_names=("tof", "laser"),
        counts={"tof": n, "laser": k},
        sensor_limbs={"laser": ("l_lower_leg", "r_lower_leg")},
        viewpoint_xyz=CAMERA_XYZ.copy(),
        laser_plane_xyz=np.stack([LASER_XYZ, UP]),
    )


def _track_bent_knee(human, weight: float) -> float:
    """Stand 1 s seen whole, then bend the right knee back (the thigh forward) with that shin seen only by
    the laser: the right ankle's error after 1 s, metres."""
    stand = pose_body(human, facing_camera(2.6))
    knee_bent = {"r_hip": np.array([-0.35, 0.0, 0.0]), "r_knee": np.array([1.15, 0.0, 0.0])}
    bent = pose_body(human, facing_camera(2.6), knee_bent)
    tracker = Tracker(human, load_settings().replace({"laser_legs.weight": weight}))
    whole, shin_hidden = _frame(human, stand), _frame(human, bent, hide="r_lower_leg")
    for i in range(30):
        r = tracker.track(int(i * 66.7e6), whole if i < 15 else shin_hidden)
        assert r.status in ("tracking", "initialised"), (i, r.status)
    truth = human.joints_xyz(bent)["r_talocrural"]
    return float(np.linalg.norm(r.joints_xyz["r_talocrural"] - truth))


def test_the_tracker_follows_a_shin_only_the_laser_sees(human):
    """The bent shin seen by the laser alone: with the leg sections its ankle ends up at least 40 % nearer
    the truth than without them, where the model shin stays hanging straight (0.45 m off). (It does not
    get all the way: the straight model sole is the lowest and the ground contact holds it on the floor;
    with `weight` 80 the ankle ends within 6 cm.)"""
    assert load_settings().laser_legs.weight > 0  # on by default
    on, off = _track_bent_knee(human, load_settings().laser_legs.weight), _track_bent_knee(human, 0.0)
    assert off > 0.3, off
    assert on < 0.6 * off, (on, off)


def test_settings_files_from_before_have_no_laser_legs():
    from voodoo_cli.tracking.settings import settings_from_json

    doc = load_settings().to_json()
    del doc["laser_legs"]
    assert settings_from_json(doc).laser_legs.weight == 0.0
