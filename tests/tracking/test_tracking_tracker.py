"""The tracker end to end on synthetic data rendered from the body models (seeded)."""

from __future__ import annotations

import itertools
import json
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from tracking_synth import (
    SAME_SIZE,
    facing_camera,
    joint_errors,
    measurements,
    perturb,
    pose_body,
    random_rotvecs,
    render,
    surface_points,
)

from voodoo_cli.model import body_from_json, load_body_model, shipped_body_path
from voodoo_cli.tracking import STAGES, STEP_STAGES, Tracker, load_settings
from voodoo_cli.tracking.icp import run_icp
from voodoo_cli.tracking.types import FrameResult

# exact samples all around every limb (`surface_points`) are no one-sided view: matched to the closest
# point, not to the side facing a sensor
ALL_ROUND = {"closest_point.visible_side": False}
CONVERGE = {"icp.epsilon_m": 0.0, "icp.max_steps": 40, "icp.init_steps": 40, **ALL_ROUND}


@pytest.fixture(scope="module")
def human():
    return load_body_model()


def _track(body, settings, frames, init):
    tracker = Tracker(body, settings)
    results = [tracker.track(i, measurements(pts), init=init if i == 0 else None) for i, pts in enumerate(frames)]
    return tracker, results


@pytest.mark.parametrize("seed", range(4))
def test_recovers_random_poses_from_a_perturbed_start(human, seed):
    """Property: random plausible pose -> exact surface points -> every joint within 1 cm."""
    rng = np.random.default_rng(seed)
    truth = pose_body(
        human, facing_camera(2.5, rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)), random_rotvecs(human, rng)
    )
    pts = surface_points(human, truth)
    start = perturb(truth, rng, trans_m=0.04, rot_rad=0.06)
    _, results = _track(human, load_settings(overrides=CONVERGE), [pts, pts], start)
    errors = joint_errors(human, results[-1].limb2fixed, truth)
    assert max(errors.values()) < 0.01, errors
    assert results[-1].status == "tracking"


def test_one_sided_noisy_view_stays_close(human):
    """A ToF-like view (one side, self-occlusion, 1 cm noise along the rays) from a perturbed start."""
    rng = np.random.default_rng(11)
    truth = pose_body(human, facing_camera(2.5), random_rotvecs(human, rng, scale=0.6))
    frames = [render(human, truth, noise_m=0.01, rng=rng) for _ in range(6)]
    _, results = _track(human, load_settings(), frames, perturb(truth, rng, 0.04, 0.05))
    errors = joint_errors(human, results[-1].limb2fixed, truth)
    assert np.mean(list(errors.values())) < 0.03, errors
    assert all(r.status == "tracking" for r in results)


@pytest.mark.parametrize("root_band_weight", ["own", "weaker"])
def test_walking_sideways_stays_captured(human, root_band_weight):
    """8 cm a frame sideways (DESIGN.md: 5-10 cm at 15 Hz), starting from standing still: the prediction
    keeps the model on the person. With the paper's bands (`own`) every frame is within 4 cm; with the
    torso pulled only as much as its weaker neighbour is measured (`weaker`, the default) the arms drag
    the torso along less and it lags up to 7-8 cm for a few frames before it has the speed (the trade
    for the profile views, docs/tracker.md "Hidden limbs"), and is within 2 cm again by the end."""
    rng = np.random.default_rng(12)
    frames, truths = [], []
    for i in range(15):
        truth = pose_body(human, facing_camera(2.8, -0.6 + 0.08 * i))
        truths.append(truth)
        frames.append(render(human, truth, noise_m=0.005, rng=rng))
    settings = load_settings(overrides={"joints.root_band_weight": root_band_weight})
    _, results = _track(human, settings, frames, truths[0])
    errors = [np.mean(list(joint_errors(human, r.limb2fixed, t).values())) for r, t in zip(results, truths)]
    assert max(errors) < (0.04 if root_band_weight == "own" else 0.08), errors
    assert max(errors[-3:]) < 0.02, errors
    assert all(r.status == "tracking" for r in results)


def test_result_records_timing_and_steps(human):
    truth = pose_body(human, facing_camera(2.5))
    ticks = itertools.count()
    tracker = Tracker(human, load_settings(), clock=lambda: 0.001 * next(ticks))
    r: FrameResult = tracker.track(5, measurements(render(human, truth)), init=truth)
    assert set(r.timing.seconds) == {*STAGES, "total"}
    assert all(v > 0 for v in r.timing.seconds.values())  # the injected clock is used
    assert 1 <= r.icp_steps == len(r.steps) <= tracker.settings.icp.init_steps
    assert all(set(s.seconds) == set(STEP_STAGES) for s in r.steps)
    assert r.timing.n_after_body_box >= r.timing.n_after_downsampling > 0
    assert list(r.joints_xyz) == list(human.joint_names) and set(r.limb2fixed) == set(human.limb_names)
    assert r.stamp_ns == 5 and 0.0 <= r.inlier_ratio <= 1.0


# --- joint behaviour ------------------------------------------------------------------------------


def _two_limb_body(half_axes, weight=1.0):
    doc = json.loads(shipped_body_path("arm-fig5").read_text())
    doc["joints"][0]["half_axes_m"] = list(half_axes)
    doc["joints"][0]["weight"] = weight
    doc["limbs"][1]["bottom_radii_m"] = doc["limbs"][1]["top_radii_m"] = [0.06, 0.025]  # twist is observable
    return body_from_json(doc, "two-limb")


def _followed_rotation(body, rotvec, steps=80):
    """How far the child follows data rotated by `rotvec` (anchor frame) about the joint: achieved / asked."""
    rest = pose_body(body, np.eye(4))
    posed = pose_body(body, np.eye(4), {"elbow": np.asarray(rotvec, float)})
    pts = surface_points(body, {"upper_arm": rest["upper_arm"], "lower_arm": posed["lower_arm"]})
    settings = load_settings(overrides={**ALL_ROUND, "icp.epsilon_m": 0.0, "icp.max_steps": steps,
                                        "icp.init_steps": steps,
                                        "downsampling.factor": 1.0,
                                        "downsampling.max_points_per_limb": 4000})  # fmt: skip
    r = Tracker(body, settings).track(0, measurements(pts), init=rest)
    rel = np.linalg.inv(r.limb2fixed["upper_arm"]) @ r.limb2fixed["lower_arm"]
    rest_rel = np.linalg.inv(rest["upper_arm"]) @ rest["lower_arm"]
    angle = Rotation.from_matrix(rel[:3, :3] @ rest_rel[:3, :3].T).magnitude()
    return angle / np.linalg.norm(rotvec)


# arm-fig5's joint anchor: x = the hinge axis (vertical), y = along the arm, z = the other bending axis
AXES = {"hinge_axis": [0.3, 0, 0], "across": [0, 0, 0.3], "twist": [0, 0.3, 0]}


def test_universal_lets_all_three_rotations_through():
    body = _two_limb_body([0.0, 0.0])
    for name, rv in AXES.items():
        assert _followed_rotation(body, rv) > 0.9, name


def test_hinge_resists_two_rotations_and_elliptic_all_three():
    hinge = _two_limb_body([0.04, 0.0])
    elliptic = _two_limb_body([0.05, 0.05])
    free = {name: _followed_rotation(hinge, rv) for name, rv in AXES.items()}
    assert free["hinge_axis"] > 0.9
    assert free["across"] < 0.8 and free["twist"] < 0.8
    stiff = {name: _followed_rotation(elliptic, rv) for name, rv in AXES.items()}
    assert all(v < 0.85 for v in stiff.values()), stiff  # a universal joint follows all three fully (> 0.9)


def test_stiffness_grows_with_weight():
    follow = [_followed_rotation(_two_limb_body([0.04, 0.0], weight=w), AXES["across"]) for w in (0.5, 1.0, 2.0, 4.0)]
    assert all(a > b for a, b in itertools.pairwise(follow)), follow


# --- other bodies -------------------------------------------------------------------------------


def test_fig5_end_follows_a_heavily_weighted_end_point():
    """Paper Fig. 5: two cylinders, a cloud, and one heavily weighted measurement of the end point."""
    body = load_body_model(shipped_body_path("arm-fig5"))
    rest = pose_body(body, np.eye(4))
    pts = surface_points(body, rest)
    wanted_end = body.features_xyz(pose_body(body, np.eye(4), {"elbow": [0.35, 0, 0]}))["r_hand"]
    settings = load_settings(overrides=CONVERGE)
    plain = Tracker(body, settings).track(0, measurements(pts), init=rest)
    with_end = Tracker(body, settings).track(
        0,
        measurements(
            pts, labelled_xyz=wanted_end[None], labelled_limbs=("r_hand",), labelled_weights=np.array([300.0])
        ),
        init=rest,
    )
    end_plain = body.features_xyz(plain.limb2fixed)["r_hand"]
    end_fused = body.features_xyz(with_end.limb2fixed)["r_hand"]
    assert np.linalg.norm(end_plain - body.features_xyz(rest)["r_hand"]) < 0.005
    assert np.linalg.norm(end_fused - wanted_end) < 0.3 * np.linalg.norm(end_plain - wanted_end)
    # the same through a ray (a hand tracker in a camera at the origin): weight 20 from the settings
    ray = wanted_end / np.linalg.norm(wanted_end)
    m = measurements(pts, ray_origins_xyz=np.zeros((1, 3)), ray_directions_xyz=ray[None],
                     ray_weights=np.array([np.nan]), ray_features=("skin",), ray_sizes_px=np.array([40.0]))  # fmt: skip
    by_ray = Tracker(body, load_settings(overrides={**CONVERGE, "features.hand_weight": 300.0})).track(0, m, init=rest)
    end_ray = body.features_xyz(by_ray.limb2fixed)["r_hand"]
    off_ray = np.linalg.norm(np.cross(end_ray, ray))
    assert off_ray < 0.3 * np.linalg.norm(np.cross(end_plain, ray))


def test_arm_body_tracks():
    body = load_body_model(shipped_body_path("arm-fig5"))
    rng = np.random.default_rng(4)
    truth = pose_body(body, np.eye(4), {"elbow": [0.5, 0, 0]})
    _, results = _track(body, load_settings(overrides=CONVERGE), [surface_points(body, truth)] * 2,
                        perturb(truth, rng, 0.03, 0.05))  # fmt: skip
    assert max(joint_errors(body, results[-1].limb2fixed, truth).values()) < 0.01


def test_body_with_a_box_tracks():
    body = load_body_model(shipped_body_path("human-with-box"))
    rng = np.random.default_rng(5)
    truth = pose_body(body, facing_camera(2.5, 0.2, 0.2), {"neck": [0.1, 0.0, 0.2], "l_knee": [0.3, 0, 0]})
    _, results = _track(body, load_settings(overrides=CONVERGE), [surface_points(body, truth)] * 2,
                        perturb(truth, rng, 0.03, 0.05))  # fmt: skip
    assert max(joint_errors(body, results[-1].limb2fixed, truth).values()) < 0.01
    box_error = np.linalg.norm(results[-1].limb2fixed["box"][:3, 3] - truth["box"][:3, 3])
    assert box_error < 0.01


# --- start and loss -----------------------------------------------------------------------------


def _scene(body, truth, rng, clutter=True):
    """The person, a floor, and a cupboard-sized block of clutter to the side."""
    person = render(body, truth, noise_m=0.005, rng=rng)
    gx, gy = np.meshgrid(np.arange(1.0, 5.0, 0.05), np.arange(-2.0, 2.0, 0.05))
    floor = np.column_stack([gx.ravel(), gy.ravel(), rng.normal(0, 0.003, gx.size)])
    parts = [person, floor]
    if clutter:
        bx, bz = np.meshgrid(np.arange(-0.3, 0.3, 0.03), np.arange(0.0, 0.8, 0.03))
        parts.append(np.column_stack([np.full(bx.size, 3.5), 1.6 + bx.ravel(), bz.ravel()]))
    return np.concatenate(parts)


def test_automatic_initialisation_finds_the_person(human):
    rng = np.random.default_rng(21)
    truth = pose_body(human, facing_camera(3.0, -0.4), random_rotvecs(human, rng, scale=0.3))
    frames = [_scene(human, truth, rng) for _ in range(4)]
    tracker = Tracker(human, load_settings())
    results = [tracker.track(i, measurements(p)) for i, p in enumerate(frames)]
    assert [r.status for r in results] == ["tracking"] * 4
    assert np.mean(list(joint_errors(human, results[-1].limb2fixed, truth).values())) < 0.05


def test_a_first_start_takes_the_cluster_the_body_fits_not_the_largest(human):
    """A bookshelf-sized slab (1.8 m tall, 0.8 m wide) behind and beside the person holds more points than
    the person: `find_person` ranks it first, and before the clusters were scored the track started on it.
    The first start places the standing body on the largest clusters and keeps the one it fits best."""
    from voodoo_cli.tracking.init import find_people, find_person

    rng = np.random.default_rng(22)
    truth = pose_body(human, facing_camera(3.0, -0.4), random_rotvecs(human, rng, scale=0.3))
    sy, sz = np.meshgrid(np.arange(0.4, 1.2, 0.01), np.arange(0.0, 1.8, 0.01))
    shelf = np.column_stack([np.full(sy.size, 4.2), sy.ravel(), sz.ravel()])
    frames = [np.concatenate([_scene(human, truth, rng, clutter=False), shelf]) for _ in range(3)]
    settings = load_settings()
    largest = find_person(frames[0], np.array([0.0, 0.0, 1.0]), settings.init)
    assert largest is not None and np.median(largest.points_xyz[:, 0]) > 4.0  # the shelf
    assert len(find_people(frames[0], np.array([0.0, 0.0, 1.0]), settings.init, most=3)) == 2
    tracker = Tracker(human, settings)
    results = [tracker.track(i, measurements(p)) for i, p in enumerate(frames)]
    assert [r.status for r in results] == ["tracking"] * 3
    assert np.mean(list(joint_errors(human, results[-1].limb2fixed, truth).values())) < 0.05


@pytest.mark.parametrize("trials, girth, settled", [(0, 0, [False, True, True, True]),
                                                     (4, 0, [False] * 4), (0, 12, [False] * 4)])
def test_the_shape_settles_once_the_person_is_found_and_the_size_searches_decided(human, trials, girth, settled):
    """`Tracker.shape_settled` (the refined start's signal, pipeline_refine.py): not before the person is found,
    and not while the proportion trials or the girth reading still wait for frames."""
    rng = np.random.default_rng(21)
    truth = pose_body(human, facing_camera(3.0, -0.4), random_rotvecs(human, rng, scale=0.3))
    frames = [_scene(human, truth, rng) for _ in range(3)]
    tracker = Tracker(human, load_settings(overrides={"proportions": {"trials": trials}, "girth": {"frames": girth}}))
    seen = [tracker.shape_settled]
    for i, p in enumerate(frames):
        tracker.track(i, measurements(p))
        seen.append(tracker.shape_settled)
    assert seen == settled


def test_lost_when_the_person_vanishes_then_reinitialised_when_back(human):
    """A dropout (frames without data) is tolerated for `loss.frames` - 1 frames; a person gone from a
    frame that still has data (the floor) is lost at once; back 1.5 m away, they are found again."""
    rng = np.random.default_rng(22)
    here = pose_body(human, facing_camera(2.5, -0.5))
    there = pose_body(human, facing_camera(3.0, 0.9))  # a jump of 1.5 m
    lost_after = load_settings().loss.frames
    frames = [_scene(human, here, rng, clutter=False) for _ in range(3)]
    frames += [np.zeros((0, 3))] * (lost_after - 1)
    floor_only = _scene(human, here, rng, clutter=False)[len(render(human, here)) :]
    frames += [floor_only] * 3
    frames += [_scene(human, there, rng, clutter=False) for _ in range(3)]
    tracker = Tracker(human, load_settings(overrides=SAME_SIZE))
    statuses = [tracker.track(i, measurements(p)).status for i, p in enumerate(frames)]
    k = 3 + lost_after - 1
    assert statuses[:k] == ["tracking"] * k, statuses  # the dropout is tolerated
    assert statuses[k : k + 3] == ["lost"] * 3, statuses
    assert statuses[k + 3] == "reinitialised" and statuses[k + 4 :] == ["tracking"] * 2, statuses
    final = tracker.track(len(frames), measurements(_scene(human, there, rng, clutter=False)))
    assert np.mean(list(joint_errors(human, final.limb2fixed, there).values())) < 0.06


def test_init_overrides_the_start_and_empty_frames_do_not_crash(human):
    truth = pose_body(human, facing_camera(2.5))
    tracker = Tracker(human, load_settings())
    r = tracker.track(0, measurements(np.zeros((0, 3))))
    assert r.status == "lost" and r.icp_steps == 0 and set(r.joints_xyz) == set(human.joint_names)
    r = tracker.track(1, measurements(render(human, truth)), init=truth)
    assert r.status == "tracking"
    assert max(joint_errors(human, r.limb2fixed, truth).values()) < 0.01


def _bowed(body, body2fixed, pitch_rad):
    """The person bowing forward by `pitch_rad` at the hips, legs and upper arms vertical."""
    o = body.rest_limb2body()[body.root][:3, 3]
    c, s = np.cos(pitch_rad), np.sin(pitch_rad)
    tip = np.eye(4)
    tip[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]  # the body's +z towards its +x (forward)
    tip[:3, 3] = o - tip[:3, :3] @ o
    back = {f"{side}_{j}": np.array(v) for side in "lr" for j, v in
            (("hip", [-pitch_rad, 0.0, 0.0]), ("shoulder", [0.0, -pitch_rad, 0.0]))}  # fmt: skip
    truth = pose_body(body, body2fixed @ tip, back)
    assert abs(truth["l_lower_leg"][2, 2] + 1.0) < 1e-6 and abs(truth["l_upper_arm"][2, 2] + 1.0) < 1e-6
    return truth


def test_reinitialised_on_a_person_who_comes_back_bowing(human):
    """A person who comes back into view bowed 55 degrees: the bowed hypotheses (`init.bow_hypotheses_deg`)
    find the person at once (with upright hypotheses only, `[]`, no start fits and the frames stay lost)."""
    rng = np.random.default_rng(23)
    upright = pose_body(human, facing_camera(2.6))
    truth = _bowed(human, facing_camera(2.6), np.deg2rad(55.0))
    floor_only = _scene(human, upright, rng, clutter=False)[len(render(human, upright)) :]
    frames = [_scene(human, upright, rng, clutter=False) for _ in range(3)] + [floor_only] * 4
    frames += [_scene(human, truth, rng, clutter=False) for _ in range(2)]
    tracker = Tracker(human, load_settings(overrides=SAME_SIZE))
    results = [tracker.track(i, measurements(p)) for i, p in enumerate(frames)]
    assert [r.status for r in results[:3]] == ["tracking"] * 3
    assert [r.status for r in results[7:]] == ["reinitialised", "tracking"]
    assert np.mean(list(joint_errors(human, results[-1].limb2fixed, truth).values())) < 0.06


def test_a_hidden_arm_off_its_shoulder_neither_stays_off_nor_turns_the_torso(human):
    """A person in profile whose far arm has no points (docs/tracker.md, "Hidden limbs"), tracked from a start
    with that arm 6 cm off its shoulder (as after a frame whose stray points pulled it off): carried by the
    torso hinged at the shoulder (posture rows), the arm's gap closes within a few frames, and the torso,
    pulled by the arm only as much as the arm is measured (`joints.root_band_weight` "weaker"), keeps its
    heading. Before, the carried gap stayed (the band stretched frame after frame) and turned the torso."""
    truth = pose_body(human, facing_camera(2.5, yaw_rad=-np.pi / 2))
    arm = ("l_upper_arm", "l_lower_arm")
    hidden = {n: T.copy() for n, T in truth.items()}
    for n in arm:
        hidden[n][2, 3] += 50.0  # out of the camera's view: the far arm has no points
    person = render(human, hidden, noise_m=0.005, rng=np.random.default_rng(3))
    pts = np.ascontiguousarray(person.T)
    tracker = Tracker(human, load_settings())
    poses = np.stack([truth[n] for n in human.limb_names])
    back = -truth["torso"][:3, 0]  # the torso's x axis is the body's forward
    for n in arm:
        poses[human.limb_names.index(n), :3, 3] += 0.06 * back
    for _ in range(5):  # five frames of the same view, each from the last one's result
        frame, _, _ = tracker.prepare_frame(pts, np.ones(pts.shape[1]), measurements(person), poses)
        poses = run_icp(poses, frame, tracker.tables, tracker.settings, tracker.settings.icp.max_steps,
                        time.perf_counter).limb2fixed
    final = dict(zip(human.limb_names, poses))
    turn = Rotation.from_matrix(final["torso"][:3, :3] @ truth["torso"][:3, :3].T).magnitude()
    assert np.degrees(turn) < 2.0
    shoulder = next(j for j in human.joints if j.child_limb == "l_upper_arm")
    on_torso, on_arm = (p.mean(axis=0) for p in shoulder.band_points())
    gap = final["torso"][:3, :3] @ on_torso + final["torso"][:3, 3] - (
        final["l_upper_arm"][:3, :3] @ on_arm + final["l_upper_arm"][:3, 3]
    )
    assert np.linalg.norm(gap) < 0.015
