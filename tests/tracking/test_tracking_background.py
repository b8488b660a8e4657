"""The static background (tracking/background.py): the voxel map's timing at any frame rate, what teaches
it, what it forgets, and the tracker removing a room's furniture but never the person."""

from __future__ import annotations

import numpy as np
import pytest
from test_tracking_limb_search import _scene
from tracking_synth import facing_camera, measurements, pose_body

from voodoo_cli.model import load_body_model
from voodoo_cli.tracking import Tracker, load_settings
from voodoo_cli.tracking.background import StaticBackground, voxel_keys


@pytest.fixture(scope="module")
def human():
    return load_body_model()


def _map(**kw) -> StaticBackground:
    args = {"voxel_m": 0.06, "memory_s": 2.0, "min_occupancy": 0.5, "body_margin_m": 0.15, **kw}
    return StaticBackground(**args)


def _seconds_to_static(rate_hz: float, memory_s: float = 2.0) -> float:
    bg = _map(memory_s=memory_s)
    point = np.array([[1.03], [-0.51], [0.22]])
    for i in range(int(10 * memory_s * rate_hz)):
        t_ns = int(i * 1e9 / rate_hz)
        bg.learn(t_ns, bg.voxels(point), np.ones(1, bool))
        if bg.background_mask(t_ns, bg.voxels(point)).all():
            return i / rate_hz
    raise AssertionError("never static")


def test_voxel_keys_are_equal_within_a_voxel_and_differ_across():
    """Seeded points: two points share a key exactly when their floor(p / voxel) agree, negative
    coordinates included."""
    pts = np.random.default_rng(4).uniform(-3.0, 3.0, (3, 400))
    keys = voxel_keys(pts, 0.06)
    idx = np.floor(pts / 0.06).astype(int)
    same_key = keys[:, None] == keys[None, :]
    same_idx = np.all(idx[:, :, None] == idx[:, None, :], axis=0)
    np.testing.assert_array_equal(same_key, same_idx)
    assert voxel_keys(np.array([[-0.001], [0.0], [0.0]]), 0.06)[0] != voxel_keys(np.zeros((3, 1)), 0.06)[0]


@pytest.mark.parametrize("rate_hz", [10.0, 15.0, 30.0])
def test_a_voxel_occupied_every_frame_is_background_after_the_same_time_at_any_rate(rate_hz):
    """Occupancy 1 - exp(-t / memory_s) reaches 0.5 at t = 1.39 s for memory_s 2 (the first frame counts as
    a 15 Hz frame), whatever the frame rate."""
    assert 1.25 <= _seconds_to_static(rate_hz) <= 1.45


def test_points_near_the_person_never_teach_and_a_freed_voxel_is_forgotten():
    bg = _map()
    wall = np.array([[4.0], [0.3], [1.0]])
    near = np.array([[2.5], [0.0], [1.0]])
    pts = np.hstack([wall, near])
    for i in range(60):  # 4 s at 15 Hz, the "near" point inside the person's margin throughout
        bg.learn(int(i * 66.7e6), bg.voxels(pts), np.array([True, False]))
    mask = bg.background_mask(int(59 * 66.7e6), bg.voxels(pts))
    assert mask.tolist() == [True, False]
    # the wall's voxel free from then on (nothing there): background for a while, then not
    t = [int((60 + i) * 66.7e6) for i in range(60)]
    flags = []
    for stamp in t:
        bg.learn(stamp, bg.voxels(np.zeros((3, 0))), np.zeros(0, bool))
        flags.append(bool(bg.background_mask(stamp, bg.voxels(wall))[0]))
    assert flags[0] and not flags[-1]
    first_free = flags.index(False)
    assert 0.8 <= first_free * 0.0667 <= 2.0  # ln(2 * 0.97...) * 2 s: the occupancy halves in ~1.3 s


@pytest.mark.parametrize("hold", [True, False])
def test_a_static_voxel_the_person_comes_near_stays_background_when_held(hold):
    """A shelf learned for 3 s, then the person 5 cm from it for 3 s (its points no longer taught): held, it
    is still background (faded, it stopped being one within 1.4 s and pulled the model onto itself); the
    voxel of a point that moved away (nothing in it) fades either way."""
    bg = _map(hold_near=hold)
    shelf, gone = np.array([[5.2], [1.3], [1.0]]), np.array([[4.0], [-1.0], [0.5]])
    both = np.hstack([shelf, gone])
    for i in range(45):
        bg.learn(int(i * 66.7e6), bg.voxels(both), np.ones(2, bool))
    assert bg.background_mask(int(44 * 66.7e6), bg.voxels(both)).all()
    for i in range(45, 90):  # the shelf's points now lie near the person; the other point is gone
        bg.learn(int(i * 66.7e6), bg.voxels(shelf), np.zeros(1, bool))
    stamp = int(89 * 66.7e6)
    assert bool(bg.background_mask(stamp, bg.voxels(shelf))[0]) is hold
    assert not bg.background_mask(stamp, bg.voxels(gone)).any()
    assert load_settings().background.hold_near_person  # the shipped settings hold


def test_a_map_taught_longer_ago_than_its_memory_removes_nothing_and_starts_afresh():
    """Frames seconds apart (the real RGB-D log: 5 frames over 90 s) never build a map."""
    bg = _map()
    wall = np.array([[4.0], [0.3], [1.0]])
    for i in range(40):
        bg.learn(int(i * 66.7e6), bg.voxels(wall), np.ones(1, bool))
    later = int(39 * 66.7e6 + 5e9)
    assert bg.background_mask(int(39 * 66.7e6), bg.voxels(wall)).all()
    assert not bg.background_mask(later, bg.voxels(wall)).any()  # stale
    bg.learn(later, bg.voxels(wall), np.ones(1, bool))
    assert bg.n_static == 0 and not bg.background_mask(later, bg.voxels(wall)).any()


def test_off_when_the_voxel_is_zero():
    bg = _map(voxel_m=0.0)
    wall = np.array([[4.0], [0.3], [1.0]])
    for i in range(40):
        bg.learn(int(i * 66.7e6), bg.voxels(wall), np.ones(1, bool))
    assert not bg.enabled and not bg.background_mask(int(39 * 66.7e6), bg.voxels(wall)).any()


def _box(centre, size=0.3, step=0.02) -> np.ndarray:
    """(N, 3) points on the surface of a cube."""
    g = np.arange(-size / 2, size / 2 + 1e-9, step)
    a, b = np.meshgrid(g, g)
    faces = []
    for axis in range(3):
        for side in (-size / 2, size / 2):
            f = np.zeros((a.size, 3))
            f[:, axis] = side
            f[:, (axis + 1) % 3], f[:, (axis + 2) % 3] = a.ravel(), b.ravel()
            faces.append(f)
    return np.unique(np.round(np.concatenate(faces), 6), axis=0) + np.asarray(centre)


def _track_room(human, extra: np.ndarray, frames: int = 31):
    """The tracker on a still person 2.6 m from the camera in a room (floor, wall) plus `extra` (N, 3), at
    15 Hz: (tracker, last result, truth, the person's points, the points removed in each frame)."""
    from tracking_synth import render

    truth = pose_body(human, facing_camera(2.6))
    frame = measurements(np.vstack([_scene(human, truth), extra]))
    tracker = Tracker(human, load_settings())
    removed = []
    for i in range(frames):
        r = tracker.track(int(i * 66.7e6), frame)
        assert r.status in ("tracking", "initialised"), r.status
        removed.append(tracker.n_background)
    person = render(human, truth, noise_m=0.005, rng=np.random.default_rng(3))
    return tracker, r, truth, person, removed, len(frame.points_xyz)


def test_the_tracker_removes_the_room_and_a_box_beside_the_person_but_never_the_person(human):
    """A box 0.6 m to the person's side: after 2 s the floor, the wall and the box are removed before the
    body box, no point of the person is, and the fit stays on the person."""
    assert load_settings().background.voxel_m > 0  # on by default
    box = _box([2.6, -0.85, 0.6])
    tracker, r, truth, person, removed, n = _track_room(human, box)
    assert removed[0] == 0 and removed[15] == 0  # 1 s: nothing is background yet
    assert removed[-1] > 0.5 * n
    stamp = int(30 * 66.7e6)
    bg = tracker._background
    assert not bg.background_mask(stamp, bg.voxels(person.T)).any()
    assert bg.background_mask(stamp, bg.voxels(box.T)).mean() > 0.9
    err = max(np.linalg.norm(r.joints_xyz[j] - p) for j, p in human.joints_xyz(truth).items())
    assert err < 0.05, err


def test_a_box_within_the_margin_of_the_person_is_never_background(human):
    """A box 5 cm beside the foot is inside `body_margin_m`: it could be the person, so it never teaches
    the map and stays (it pulls that shin as it did before: the map's limit, docs/tracker.md)."""
    box = _box([2.6, -0.30, 0.12], size=0.2)
    tracker, _, _, person, removed, _ = _track_room(human, box)
    stamp = int(30 * 66.7e6)
    assert removed[-1] > 0  # the room is learned
    bg = tracker._background
    assert not bg.background_mask(stamp, bg.voxels(box.T)).any()
    assert not bg.background_mask(stamp, bg.voxels(person.T)).any()


def test_settings_files_from_before_have_no_background(human):
    """A settings document without a "background" group gets voxel_m 0 (off), as it tracked before."""
    from voodoo_cli.tracking.settings import settings_from_json

    doc = load_settings().to_json()
    del doc["background"]
    assert settings_from_json(doc).background.voxel_m == 0.0
    doc = load_settings().to_json()
    del doc["background"]["hold_near_person"]
    assert not settings_from_json(doc).background.hold_near_person  # faded, as it did before
