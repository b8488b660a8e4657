"""Robustness on logs the tracker has not seen: heading at initialisation, front/back relabelling, loss and
recovery, hinge limits, the fit score. Short simulated logs (`voodoo_cli.sim.simulate_log`) at low rates
in tmp_path, tracked from the ToF alone through the same ingest and sensor code as `voodoo track`."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from mcap.reader import make_reader
from tracking_synth import facing_camera, pose_body, random_rotvecs, surface_points

from voodoo_cli.ingest import open_log
from voodoo_cli.model import load_body_model
from voodoo_cli.pipeline_config import TrackOptions, resolve
from voodoo_cli.sensors import build_measurements
from voodoo_cli.sim import simulate_log
from voodoo_cli.sim.options import SimOptions, parse_event
from voodoo_cli.tracking import Tracker, load_settings
from voodoo_cli.tracking.boxes import candidate_pairs
from voodoo_cli.tracking.fit_quality import ViewGrid, fit_score, surface_samples
from voodoo_cli.tracking.heading import mirror_limbs, turn_around
from voodoo_cli.tracking.icp import body_tables
from voodoo_cli.tracking.init import horizontal_basis
from voodoo_cli.tracking.joint_limits import limit_hinges

TOF_ONLY = frozenset({"tof"})


@pytest.fixture(scope="module")
def human():
    return load_body_model()


def _simulate(path, **kw):
    kw["events"] = tuple(parse_event(e) for e in kw.get("events", ()))
    rate = kw.pop("tof_rate_hz", 7.5)
    simulate_log(path, SimOptions(tof_rate_hz=rate, camera_rate_hz=1.0, laser_rate_hz=1.0, seed=5, **kw))
    truth = []
    with open(path, "rb") as f:
        for _, _, msg in make_reader(f).iter_messages(topics=["/voodoo/ground_truth"]):
            truth.append(json.loads(msg.data))
    return truth


def _track(path, overrides=None):
    """FrameResults of the whole log, ToF only, default settings (plus `overrides`)."""
    run = resolve(TrackOptions(sensors=TOF_ONLY))
    settings = load_settings(overrides=overrides or {})
    results = []
    tracker = None
    for frame in open_log(path).frames():
        if tracker is None:
            tracker = Tracker(run.body, settings, up_fixed=frame.up_fixed)
        results.append(tracker.track(frame.stamp_ns, build_measurements(frame, run.sensor_settings, TOF_ONLY)))
    return results


def _heading_deg(forward_xyz) -> float:
    return float(np.degrees(np.arctan2(forward_xyz[1], forward_xyz[0])))


def _true_heading_deg(joints) -> float:
    j = {k: np.asarray(v) for k, v in joints.items()}
    left = j["l_hip"] - j["r_hip"] + j["l_shoulder"] - j["r_shoulder"]
    return _heading_deg(np.cross(left, [0.0, 0.0, 1.0]))


def _angle_diff(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def _mean_error_m(result, joints) -> float:
    return float(np.mean([np.linalg.norm(result.joints_xyz[n] - np.asarray(joints[n])) for n in result.joints_xyz]))


# --- heading at initialisation ------------------------------------------------------------------------


@pytest.mark.parametrize("yaw", [60.0, -60.0, 25.0])
def test_turned_person_is_initialised_at_its_heading(tmp_path, yaw):
    """A standing person turned 25-60 degrees from the sensor: the first frame's model faces the same way
    (within 20 degrees) — the rest model facing the sensor would be 25-60 degrees off and twisted."""
    truth = _simulate(tmp_path / "turned.mcap", motion="wave", duration_s=0.3, yaw_deg=yaw, distance_m=3.2)
    first = _track(tmp_path / "turned.mcap")[0]
    assert first.status == "tracking"
    model = _heading_deg(first.limb2fixed["torso"][:3, 0])
    assert _angle_diff(model, _true_heading_deg(truth[0]["joints"])) < 20.0
    assert _mean_error_m(first, truth[0]["joints"]) < 0.06


def test_profile_walker_faces_the_way_it_walks(tmp_path):
    """Seen in profile a person's front and back look alike; walking settles it: after a second of walking
    sideways across the view (0.8 m/s) the model faces the walking direction (within 20 degrees)."""
    truth = _simulate(tmp_path / "walk.mcap", motion="walk", duration_s=1.5, distance_m=3.2, tof_rate_hz=15.0)
    results = _track(tmp_path / "walk.mcap")
    assert all(r.status != "lost" for r in results)
    late = range(len(results) - 3, len(results))
    for i in late:
        model = _heading_deg(results[i].limb2fixed["torso"][:3, 0])
        assert _angle_diff(model, _true_heading_deg(truth[i]["joints"])) < 20.0, i
    # (its joints are not yet close: profile walking is the tracker's weak case, see docs/tracker.md)


def _walk_turns(human, path_xy, rate_hz=15.0, time_reversed=False, spin_rad=None, **heading):
    """Frame indices where `Tracker._check_heading` turned a model facing +x whose root follows `path_xy`
    (F, 2) m in the fixed frame (with `time_reversed`: the tracker is told the frames run backwards; with
    `spin_rad` (F,): the model is also turned by that angle about the vertical through its root)."""
    settings = load_settings()
    if heading:
        settings = dataclasses.replace(settings, heading=dataclasses.replace(settings.heading, **heading))
    tracker = Tracker(human, settings)
    tracker.time_reversed = time_reversed
    poses = np.stack([pose_body(human, facing_camera(2.5, yaw_rad=np.pi))[n] for n in human.limb_names])
    root_xyz = poses[human.limb_names.index(human.root), :3, 3].copy()
    turned = []
    for i, (x, y) in enumerate(path_xy):
        moved = poses.copy()
        if spin_rad is not None:
            c, s = np.cos(spin_rad[i]), np.sin(spin_rad[i])
            spin = np.eye(4)
            spin[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
            spin[:3, 3] = root_xyz - spin[:3, :3] @ root_xyz
            moved = spin @ moved
        moved[:, 0, 3] += x
        moved[:, 1, 3] += y
        out = tracker._check_heading(int(i * 1e9 / rate_hz), moved)
        if not np.allclose(out, moved):
            turned.append(i)
            poses = out.copy()
            poses[:, 0, 3] -= x
            poses[:, 1, 3] -= y
    return turned


def test_walking_backwards_turns_the_model_and_swaying_does_not(human):
    """A model facing +x whose root walks steadily along -x at 0.8 m/s is turned round (people walk
    forwards); the same root swaying 0.2 m back and forth along x at a step's pace (peaks of 0.6 m/s over
    the check's window, as the in-place motion capture has) is a person staying put and is not, though the
    speed alone would have turned it (`min_straightness` 0)."""
    t = np.arange(30) / 15.0
    walk = np.column_stack([-0.8 * t, np.zeros_like(t)])
    assert _walk_turns(human, walk)
    sway = np.column_stack([0.2 * np.sin(2 * np.pi * 1.0 * t), 0.02 * np.cos(2 * np.pi * 0.5 * t)])
    assert not _walk_turns(human, sway)
    assert _walk_turns(human, sway, min_straightness=0.0)


def test_in_reversed_time_a_walk_forwards_seems_backwards_and_is_not_turned(human):
    """The refined start's backward pass (pipeline_refine.retrack_backward) shows the tracker a walk in
    reverse: a person walking forwards along +x seems to move along -x. Told so (`time_reversed`), the
    check keeps the model facing +x, and turns a model whose root seems to walk the way it faces (a person
    really walking backwards)."""
    t = np.arange(30) / 15.0
    seems_backwards = np.column_stack([-0.8 * t, np.zeros_like(t)])
    assert _walk_turns(human, seems_backwards) and not _walk_turns(human, seems_backwards, time_reversed=True)
    seems_forwards = -seems_backwards
    assert not _walk_turns(human, seems_forwards) and _walk_turns(human, seems_forwards, time_reversed=True)


def test_a_person_spinning_while_moving_backwards_is_not_turned(human):
    """A hop with a full turn (CMU 131_03) carries the root steadily one way while the person faces every
    way in turn: in the frames where the model faces against the motion it seems to walk backwards, but a
    model whose front swept 108 degrees over the check's window (`heading.max_turn_deg`, shipped 60) is no
    walker going one way, and it is left as it is. With any turn allowed (0) the same frames turn it."""
    t = np.arange(30) / 15.0
    backwards = np.column_stack([-0.5 * t, np.zeros_like(t)])
    spin = np.pi * t  # 180 degrees a second: facing +x at the start and again at the end
    assert load_settings().heading.max_turn_deg == 60.0
    assert not _walk_turns(human, backwards, spin_rad=spin)
    assert _walk_turns(human, backwards, spin_rad=spin, max_turn_deg=0.0)
    assert _walk_turns(human, backwards, spin_rad=np.zeros_like(t))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_walk_fitted_with_jitter_is_still_straight_and_a_jittered_sway_is_not(human, seed):
    """The fitted root of a walker 4 m away jitters by centimetres a frame. Summed frame by frame, 3 cm of
    jitter makes a steady 0.8 m/s walk read 0.55-0.75 straight (below the 0.8 the check asks); measured in
    chords of a third of the window it stays a walk and is turned, at 15 and 30 Hz. The same jitter on
    the sway does not make it a walk."""
    for rate_hz in (15.0, 30.0):
        rng = np.random.default_rng(seed)
        t = np.arange(int(2 * rate_hz)) / rate_hz
        jitter = rng.normal(0.0, 0.03, (t.size, 2))
        walk = np.column_stack([-0.8 * t, np.zeros_like(t)]) + jitter
        assert _walk_turns(human, walk, rate_hz=rate_hz), rate_hz
        sway = np.column_stack([0.2 * np.sin(2 * np.pi * 1.0 * t), 0.02 * np.cos(2 * np.pi * 0.5 * t)]) + jitter
        assert not _walk_turns(human, sway, rate_hz=rate_hz), rate_hz


# --- loss and recovery --------------------------------------------------------------------------------


def _statuses_after_return(truth, results):
    visible = np.array([t["tof_visible_fraction"] for t in truth])
    stamps = np.array([t["timestamp_ns"] for t in truth])
    return visible, stamps, [r.status for r in results]


def test_leaving_the_view_is_lost_then_reinitialised_within_a_second(tmp_path):
    truth = _simulate(tmp_path / "leave.mcap", motion="wave", duration_s=4.0, events=("leave:1-2",), tof_rate_hz=15.0)
    results = _track(tmp_path / "leave.mcap")
    visible, stamps, status = _statuses_after_return(truth, results)
    gone = np.flatnonzero(visible == 0)
    assert gone.size and all(status[i] == "lost" for i in gone)
    back = gone[-1] + 1 + int(np.argmax(visible[gone[-1] + 1 :] >= 0.75))  # fully visible again
    # (re)initialised on the person stepping back in at the side of the view, or at the latest 1 s after
    # the whole person is back
    resumed = next(i for i in range(gone[-1] + 1, len(status)) if status[i] != "lost")
    assert status[resumed] == "reinitialised"
    assert (stamps[resumed] - stamps[back]) * 1e-9 <= 1.0
    # still stepping back in, the first start may slip once more; within a second it holds for good
    steady = [i for i in range(back, len(status)) if (stamps[i] - stamps[back]) * 1e-9 >= 1.0]
    assert steady and all(status[i] == "tracking" for i in steady)
    assert _mean_error_m(results[-1], truth[-1]["joints"]) < 0.1


def test_a_sudden_jump_is_given_up_then_reinitialised_within_a_second(tmp_path):
    truth = _simulate(tmp_path / "jump.mcap", motion="wave", duration_s=2.5, events=("jump:1.2:0.5",), tof_rate_hz=15.0)
    results = _track(tmp_path / "jump.mcap")
    stamps = np.array([t["timestamp_ns"] for t in truth])
    status = [r.status for r in results]
    jumped = int(np.argmax([bool(t["events"]) for t in truth]))
    assert all(s == "tracking" for s in status[:jumped])
    # given up in the jump's frame or the next, and the person looked for in that same frame: found there
    # ("reinitialised"), or lost first and found in a later frame
    given_up = next(i for i in range(jumped, len(status)) if status[i] != "tracking")
    assert given_up <= jumped + 1, status
    resumed = status.index("reinitialised", given_up)
    assert (stamps[resumed] - stamps[jumped]) * 1e-9 <= 1.0
    assert all(s == "tracking" for s in status[resumed + 1 :])
    assert _mean_error_m(results[-1], truth[-1]["joints"]) < 0.06


def test_a_track_the_monitor_gives_up_is_found_again_in_the_same_frame(human):
    """The model carried 1 m off the person (its body box empty) in the loss monitor's last allowed bad
    frame: that frame is not reported lost, the person is found in it ("reinitialised", within 5 cm)."""
    from test_tracking_limb_search import _scene
    from tracking_synth import measurements

    settings = load_settings()
    tracker = Tracker(human, settings)
    truth = pose_body(human, facing_camera(2.6))
    frame = measurements(_scene(human, truth))
    assert tracker.track(0, frame).status == "tracking"
    assert tracker.track(66_000_000, frame).status == "tracking"
    tracker._poses = tracker._poses.copy()
    tracker._poses[:, 1, 3] += 1.0  # carried off sideways
    tracker._history.clear()
    tracker._monitor.bad_in_a_row = settings.loss.frames - 1
    r = tracker.track(133_000_000, frame)
    assert r.status == "reinitialised", r.status
    err = max(np.linalg.norm(r.joints_xyz[j] - p) for j, p in human.joints_xyz(truth).items())
    assert err < 0.05, err


# --- pieces -------------------------------------------------------------------------------------------


def test_turn_around_swaps_labels_and_keeps_the_surface(human):
    rng = np.random.default_rng(3)
    posed = pose_body(human, facing_camera(2.5), random_rotvecs(human, rng))
    T = np.stack([posed[n] for n in human.limb_names])
    flipped = turn_around(T, mirror_limbs(human.limb_names))
    # every surface point of the original lies on the flipped model's surface
    pts = surface_points(human, posed)[::7].T
    _, pi, d = candidate_pairs(np.ascontiguousarray(pts), flipped, human.params(), 0.02)
    nearest = np.full(pts.shape[1], np.inf)
    np.minimum.at(nearest, pi, d)
    assert nearest.max() < 1e-6
    a = human.joints_xyz({n: T[i] for i, n in enumerate(human.limb_names)})
    b = human.joints_xyz({n: flipped[i] for i, n in enumerate(human.limb_names)})
    for side, other in (("l_", "r_"), ("r_", "l_")):
        for name in ("knee", "elbow", "talocrural", "radiocarpal"):
            assert np.allclose(a[side + name], b[other + name], atol=1e-9)
    front_a = T[0, :3, 0]
    assert np.allclose(flipped[0, :3, 0], -front_a)


def test_knee_hyperextension_is_undone_and_a_bent_knee_kept(human):
    tables = body_tables(human, load_settings())
    bent = pose_body(human, facing_camera(), {"l_knee": [0.9, 0, 0]})
    T = np.stack([bent[n] for n in human.limb_names])
    T0 = T.copy()
    limit_hinges(T, tables.hinge_limits)
    assert np.allclose(T, T0)
    over = pose_body(human, facing_camera(), {"l_knee": [-0.6, 0, 0]})
    straight = pose_body(human, facing_camera(), {"l_knee": [-0.05, 0, 0]})
    T = np.stack([over[n] for n in human.limb_names])
    limit_hinges(T, tables.hinge_limits)
    i = human.limb_names.index("l_lower_leg")
    assert np.allclose(T[i], straight["l_lower_leg"], atol=1e-9)


def test_fit_score_prefers_the_true_pose_and_support_drops_when_the_model_is_off(human):
    body2fixed = facing_camera(3.0)
    posed = pose_body(human, body2fixed)
    T = np.stack([posed[n] for n in human.limb_names])
    pts = surface_points(human, posed)
    toward = pts[:, 0] < np.median(pts[:, 0])  # the half facing the sensor (at the origin, along -x)
    cloud = np.ascontiguousarray(pts[toward].T)
    view = ViewGrid(cloud, horizontal_basis(np.array([0.0, 0.0, 1.0])))
    samples = surface_samples(human.params())
    good = fit_score(cloud, view, T, human.params(), samples, 0.1)
    moved = T.copy()
    moved[:, 1, 3] += 0.3  # the person is 30 cm to the side of the model
    bad = fit_score(cloud, view, moved, human.params(), samples, 0.1)
    assert good.total_m < 0.03 < bad.total_m
    assert good.support > 0.8 > 0.5 > bad.support
