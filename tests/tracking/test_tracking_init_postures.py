"""Initialisation on poses the rest model does not start near: the face blob decides front and back, arm
posture hypotheses reach a raised arm, and a frame long after the last one is initialised afresh.

Synthetic one-frame views (`tracking_synth.render`: a depth camera at 1.2 m looking along +x) of the
default human; the face ray, where used, goes from the camera through the model's face point."""

from __future__ import annotations

import numpy as np
import pytest
from tracking_synth import CAMERA_XYZ, SAME_SIZE, facing_camera, joint_errors, measurements, pose_body, render

from voodoo_cli.model import load_body_model
from voodoo_cli.tracking import Tracker, load_settings
from voodoo_cli.tracking.heading import crown_height, face_seen, mirror_limbs, turn_around


@pytest.fixture(scope="module")
def human():
    return load_body_model()


def _scene(body, truth, noise_m=0.005):
    """(N, 3) the person rendered, on a floor (the initialisation stands the model on it)."""
    gx, gy = np.meshgrid(np.arange(1.0, 5.0, 0.05), np.arange(-2.0, 2.0, 0.05))
    floor = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    return np.concatenate([render(body, truth, noise_m=noise_m, rng=np.random.default_rng(3)), floor])


def _stack(body, poses):
    return np.stack([poses[n] for n in body.limb_names])


def _face_ray(body, poses, range_m=None, top_m=0.10, drop_m=0.0):
    """A skin blob's ray through the face point (`drop_m` lower), its top edge `top_m` above the skull base
    (a face: up to the hairline, 8-12 cm in the simulator; a nape seen past a head turned away: -3 to +1 cm,
    its middle 7 cm under the face point)."""
    face = body.features_xyz(poses)["face"] - np.array([0.0, 0.0, drop_m])
    skull = body.joints_xyz(poses)["skullbase"]
    d = face - CAMERA_XYZ
    r = np.linalg.norm(d)
    top = np.array([face[0], face[1], skull[2] + top_m]) - CAMERA_XYZ
    extra = dict(ray_origins_xyz=CAMERA_XYZ[None].copy(), ray_directions_xyz=(d / r)[None], ray_weights=np.ones(1),
                 ray_features=("skin",), ray_sizes_px=np.full(1, 50.0),
                 ray_top_directions_xyz=(top / np.linalg.norm(top))[None])  # fmt: skip
    extra["ray_ranges_m"] = np.array([r - 0.08 if range_m is None else range_m])
    return extra


def _forward_toward_camera(result) -> float:
    """Cosine between the model's horizontal forward axis and the horizontal direction to the camera."""
    torso = result.limb2fixed["torso"]
    fwd = torso[:3, 0] * [1, 1, 0]
    to_cam = (CAMERA_XYZ - torso[:3, 3]) * [1, 1, 0]
    return float(fwd @ to_cam / np.linalg.norm(fwd) / np.linalg.norm(to_cam))


# --- front / back from the face blob ---------------------------------------------------------------------


def test_face_seen_needs_a_skin_ray_near_the_face_at_an_agreeing_range():
    o, d = np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]])
    face = np.array([2.0, 0.05, 0.0])
    assert face_seen(face, o, d, ("skin",), np.array([1.93]), 0.12, 0.4) is not None
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4) is not None  # range unknown: not held against it
    assert face_seen(face, o, d, ("skin",), np.array([4.0]), 0.12, 0.4) is None  # a poster behind him
    beside = face + np.array([0.0, 0.3, 0.0])  # a hand beside the head
    assert face_seen(beside, o, d, ("skin",), None, 0.12, 0.4) is None
    assert face_seen(face, o, d, ("l_hand",), None, 0.12, 0.4) is None  # a labelled hand is no face


def _blob_on_the_x_axis():
    """A camera at the origin looking along x at a face 2 m away: ray origins, directions (1, 3), the face point
    and the head's axis (3,), and `top(rise_m)`, the direction (1, 3) through a blob top edge `rise_m` over it."""

    def top(rise_m):
        t = np.array([2.0, 0.0, rise_m])
        return (t / np.linalg.norm(t))[None]

    return np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]]), np.array([2.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), top


def test_face_seen_wants_the_skin_to_reach_above_the_skull_base():
    """A face's skin reaches up to the hairline; the nape seen past a head turned away stops below the hair."""
    o, d, face, up, top = _blob_on_the_x_axis()
    kw = dict(head_up=up, head_length_m=0.275)
    assert face_seen(face, o, d, ("skin",), np.array([1.95]), 0.12, 0.4, tops=top(0.11), **kw) is not None
    assert face_seen(face, o, d, ("skin",), np.array([1.95]), 0.12, 0.4, tops=top(-0.03), **kw) is None
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, tops=top(0.11), **kw) is not None  # range unknown
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, tops=top(0.01), **kw) is None
    # a head lying on its side: the rise is measured along the head's axis, not the vertical
    sideways = np.array([0.0, 1.0, 0.0])
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, tops=top(0.11), head_up=sideways,
                     head_length_m=0.275) is None  # fmt: skip
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, tops=None, **kw) is not None  # no tops: not judged
    # measured from the skull base when given (the default body's face point lies 3.5 cm under it)
    skull = face + np.array([0.0, 0.0, 0.035])
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, tops=top(0.09), **kw) is not None
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, tops=top(0.09), skullbase_xyz=skull, **kw) is None
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, tops=top(0.12), skullbase_xyz=skull, **kw) is not None
    # a small blob (an ear, a nape past the hair: its top 3 cm over its centroid) is no face, however high
    low_skull = face - np.array([0.0, 0.0, 0.06])
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, tops=top(0.03), skullbase_xyz=low_skull, **kw) is None
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, tops=top(0.07), skullbase_xyz=low_skull, **kw) is not None


def test_face_seen_rejects_a_blob_reaching_far_above_its_centroid():
    """A face merged with a skin-coloured poster behind the head reaches too far up to be a face alone."""
    o, d, face, up, top = _blob_on_the_x_axis()
    kw = dict(head_up=up, head_length_m=0.275)
    # 0.65 head lengths (17.9 cm) is the most a face reaches above its centroid
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, tops=top(0.17), **kw) is not None
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, tops=top(0.19), **kw) is None
    # a bigger head allows a bigger face
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, tops=top(0.19), head_up=up,
                     head_length_m=0.31) is not None  # fmt: skip


def test_a_nape_blob_does_not_turn_a_model_facing_away(human):
    """The person faces away; the camera sees the skin of the nape below the hair (7 cm below the face point,
    its top 2 cm under the skull base): no reason to turn the model to face the camera."""
    tracker = Tracker(human, load_settings())
    truth = _stack(human, pose_body(human, facing_camera(2.5)))
    away = turn_around(truth, mirror_limbs(human.limb_names))
    poses = {n: away[i] for i, n in enumerate(human.limb_names)}
    nape = measurements(render(human, poses), **_face_ray(human, poses, top_m=-0.02, drop_m=0.07))
    assert not tracker._faces_away(away, nape)
    # a blob reaching up to a hairline is a face (its centroid 3 cm lower than the face point: 16.5 cm from
    # there to its top edge, 0.6 head lengths; the nape's centroid 7 cm lower would make it a face merged
    # with skin-coloured background, `test_face_seen_rejects_a_blob_reaching_far_above_its_centroid`)
    face = measurements(render(human, poses), **_face_ray(human, poses, drop_m=0.03))
    assert tracker._faces_away(away, face)


def test_a_face_seen_while_tracking_turns_a_model_fitted_back_to_front(human):
    """Tracking starts back to front (forced); the camera sees the face in every frame: after
    `heading.face_frames` frames the model faces the camera and stays so. A nape leaves it as it is."""
    truth = pose_body(human, facing_camera(2.6, yaw_rad=0.3))
    backwards = turn_around(_stack(human, truth), mirror_limbs(human.limb_names))
    start = {n: backwards[i] for i, n in enumerate(human.limb_names)}
    n = load_settings().heading.face_frames
    assert n >= 1
    for blob, turned in ((dict(), True), (dict(top_m=-0.02, drop_m=0.07), False)):
        tracker = Tracker(human, load_settings())
        m = measurements(_scene(human, truth), **_face_ray(human, truth, **blob))
        cosines = [_forward_toward_camera(tracker.track(0, m, init=start))]
        cosines += [_forward_toward_camera(tracker.track(k * 66_000_000, m)) for k in range(1, n + 3)]
        assert cosines[0] < 0.0
        if turned:
            assert all(c < 0.0 for c in cosines[:n - 1]) and all(c > 0.9 for c in cosines[n:]), cosines
        else:
            assert all(c < 0.0 for c in cosines), cosines


def test_a_face_blob_says_a_model_fitted_back_to_front_faces_away(human):
    """The fit of the person facing the camera, turned around (same surface, front to the back), faces away
    from a skin blob where the head is; not without one, nor from a blob at another range, nor the right fit."""
    tracker = Tracker(human, load_settings())
    truth = pose_body(human, facing_camera(2.5, yaw_rad=0.5))
    backwards = turn_around(_stack(human, truth), mirror_limbs(human.limb_names))
    seen = measurements(render(human, truth), **_face_ray(human, truth))
    assert tracker._faces_away(backwards, seen)
    assert not tracker._faces_away(_stack(human, truth), seen)
    assert not tracker._faces_away(backwards, measurements(render(human, truth)))
    far = measurements(render(human, truth), **_face_ray(human, truth, range_m=5.0))
    assert not tracker._faces_away(backwards, far)


@pytest.mark.parametrize("yaw_deg", [0.0, 35.0])
def test_the_first_frame_faces_the_camera_when_the_face_is_seen(human, yaw_deg):
    truth = pose_body(human, facing_camera(2.6, yaw_rad=np.radians(yaw_deg)))
    m = measurements(_scene(human, truth), **_face_ray(human, truth))
    result = Tracker(human, load_settings()).track(0, m)
    assert result.status == "tracking"
    assert _forward_toward_camera(result) > np.cos(np.radians(yaw_deg + 25.0))


# --- arm postures ----------------------------------------------------------------------------------------


def _wrist_errors(body, truth, settings):
    """Wrist errors (m) of a frame 8 s after one of the person standing with the arms down elsewhere: a
    fresh initialisation after the gap, where the arm postures are tried (`init.arm_hypotheses`)."""
    tracker = Tracker(body, settings)
    assert tracker.track(0, measurements(_scene(body, pose_body(body, facing_camera(3.0, 0.4))))).status == "tracking"
    r = tracker.track(8_000_000_000, measurements(_scene(body, truth)))
    assert r.status == "reinitialised"
    true_j = body.joints_xyz(truth)
    return [float(np.linalg.norm(r.joints_xyz[n] - true_j[n])) for n in ("l_radiocarpal", "r_radiocarpal")]


def test_raised_arms_are_reached_by_the_arm_hypotheses(human):
    """Left arm raised sideways about 75 degrees, right arm forward with the elbow bent: the initialised
    model's wrists lie within 3 cm of the true ones with the posture hypotheses; from arms hanging down
    they do not."""
    rot = {"l_shoulder": np.array([1.3, 0.0, 0.0]), "r_shoulder": np.array([-0.6, 0.0, 0.0]),
           "r_elbow": np.array([-1.2, 0.0, 0.0])}  # fmt: skip
    truth = pose_body(human, facing_camera(2.6), rot)
    with_postures = _wrist_errors(human, truth, load_settings())
    without = _wrist_errors(human, truth, load_settings(overrides={"init.arm_hypotheses": "never"}))
    assert max(with_postures) < 0.03, with_postures
    assert max(without) > 0.06, without


def test_an_arm_hanging_down_stays_down(human):
    """Only the left arm raised: the right arm, hanging by the side, is not moved to a posture that explains
    the torso's view about as well (a forearm in front of the torso)."""
    truth = pose_body(human, facing_camera(2.6), {"l_shoulder": np.array([1.3, 0.0, 0.0])})
    assert max(_wrist_errors(human, truth, load_settings())) < 0.03


# --- a long gap ------------------------------------------------------------------------------------------


def test_a_frame_long_after_the_last_is_initialised_afresh(human):
    """Two frames 8 s apart, the person 0.6 m to the side with an arm raised: the second frame is
    reinitialised (not started from the stale pose) and its raised arm is found by the heading fits alone
    (arm postures off); with init.max_gap_s 0 it is not reinitialised."""
    first = pose_body(human, facing_camera(2.6))
    second = pose_body(human, facing_camera(2.8, lateral_m=0.6), {"l_shoulder": np.array([1.3, 0.0, 0.0])})
    m1, m2 = measurements(_scene(human, first)), measurements(_scene(human, second))
    true_j = human.joints_xyz(second)
    for gap_s, status in ((1.0, "reinitialised"), (0.0, "tracking")):
        tracker = Tracker(human, load_settings(overrides={"init.max_gap_s": gap_s, "init.arm_hypotheses": "never",
                                                          **SAME_SIZE}))  # fmt: skip
        assert tracker.track(0, m1).status == "tracking"
        r = tracker.track(8_000_000_000, m2)
        assert r.status == status
        if status == "reinitialised":
            assert float(np.linalg.norm(r.joints_xyz["l_radiocarpal"] - true_j["l_radiocarpal"])) < 0.08


def _shifted(poses: dict[str, np.ndarray], offset_m) -> dict[str, np.ndarray]:
    out = {}
    for name, T in poses.items():
        T = T.copy()
        T[:3, 3] += offset_m
        out[name] = T
    return out


def _track_errors(human, truth, start, recheck_s, frames=15, max_steps=None):
    m = measurements(_scene(human, truth))
    steps = {} if max_steps is None else {"icp.max_steps": max_steps}
    tracker = Tracker(human, load_settings(overrides={"init.recheck_s": recheck_s, **steps}))
    tracker.track(0, m, init=start)
    errors, poses = [], []
    for i in range(1, frames + 1):
        result = tracker.track(i * 66_666_667, m)  # 15 Hz
        errors.append(np.mean(list(joint_errors(human, result.limb2fixed, truth).values())))
        poses.append(np.stack([result.limb2fixed[n] for n in human.limb_names]))
    return np.array(errors), poses


def test_a_recheck_replaces_a_track_that_sank_by_a_fresh_start(human):
    """A model started 35 cm too low on a person standing still wanders for a second from the depth alone;
    with `init.recheck_s` 0.5 the check after half a second replaces it by a fresh start and it stays on
    the person from there on. At the paper's 6 ICP steps a frame: with the default 20 the track climbs
    back by itself within 8 frames, and the check would have nothing to replace."""
    truth = pose_body(human, facing_camera(2.6, yaw_rad=0.3))
    start = _shifted(truth, [0.0, 0.0, -0.35])
    without, _ = _track_errors(human, truth, start, 0.0, max_steps=6)
    with_check, _ = _track_errors(human, truth, start, 0.5, max_steps=6)
    assert without[7:12].max() > 0.1  # frames 8-12: still off without the check
    assert with_check[7:].max() < 0.02  # the check came at frame 8 (0.53 s)


def test_a_recheck_keeps_a_track_that_fits_on_the_person(human):
    truth = pose_body(human, facing_camera(2.6, yaw_rad=0.3), {"r_shoulder": [-1.3, 0.0, 0.0]})
    with_check, _ = _track_errors(human, truth, truth, 0.2, frames=12)
    assert with_check.max() < 0.02


def test_a_fresh_start_that_wins_a_recheck_gets_the_tracked_arms(human):
    """`_with_arms_of`: the arms of the track, carried by the new trunk (the same pose relative to the
    torso); every other limb as the fresh start has it."""
    tracker = Tracker(human, load_settings())
    tracked = pose_body(human, facing_camera(2.6, yaw_rad=0.3), {"r_shoulder": [-1.3, 0.0, 0.0],
                                                                 "l_elbow": [0.0, 1.2, 0.0]})
    fresh = pose_body(human, facing_camera(2.4, lateral_m=0.2, yaw_rad=-0.2))
    names = human.limb_names
    out = tracker._with_arms_of(np.stack([fresh[n] for n in names]), np.stack([tracked[n] for n in names]))
    for i, n in enumerate(names):
        if n.endswith(("upper_arm", "lower_arm")):
            np.testing.assert_allclose(np.linalg.inv(out[0]) @ out[i], np.linalg.inv(tracked["torso"]) @ tracked[n],
                                       atol=1e-12)  # fmt: skip
        else:
            np.testing.assert_array_equal(out[i], fresh[n])


def test_crown_height_is_the_top_of_the_head_over_the_face():
    """The top of the head the depth shows, in the column over the face point: not a shoulder or a wall beside
    it, nothing far above; None without enough points there."""
    rng = np.random.default_rng(5)
    up, face = np.array([0.0, 0.0, 1.0]), np.array([2.0, 0.0, 1.6])
    head = face[:, None] + np.vstack([rng.uniform(-0.08, 0.08, (2, 400)), rng.uniform(-0.1, 0.12, (1, 400))])
    beside = np.array([[2.0, 0.4, 1.9], [2.0, -0.3, 1.95]]).T  # a raised hand beside the head, a shelf
    above = np.array([[2.0, 0.0, 2.3]]).T  # a lamp over the head (0.7 m above the face point)
    crown = crown_height(np.hstack([head, beside, above]), face, up)
    assert crown == pytest.approx(1.72, abs=0.01)
    assert crown_height(head[:, :5], face, up) is None
    assert crown_height(np.zeros((3, 0)), face, up) is None


def test_face_seen_wants_the_blob_top_near_the_crown():
    """A face's top edge (the hairline) lies a few centimetres under the crown the depth sees; a nape's most of
    a head under it, whatever the model's skull base says."""
    o, d, face, up, top = _blob_on_the_x_axis()
    kw = dict(head_up=up, head_length_m=0.275, tops=top(0.11), up=up)
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, crown_m=0.15, **kw) is not None  # 4 cm under it
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, crown_m=0.22, **kw) is None  # 11 cm under it
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, crown_m=None, **kw) is not None  # no crown: not judged
    assert face_seen(face, o, d, ("skin",), None, 0.12, 0.4, crown_m=0.0, **kw) is not None  # the crown out of view


def test_a_nape_does_not_turn_a_model_that_sank_in_a_turn(human):
    """The person faces away and the model with them, but 13 cm too low (it sank in a turn): the nape's top now
    lies well above the model's skull base, as a face's would. The crown the depth shows says it is a nape."""
    tracker = Tracker(human, load_settings())
    truth = _stack(human, pose_body(human, facing_camera(2.5)))
    away = turn_around(truth, mirror_limbs(human.limb_names))
    poses = {n: away[i] for i, n in enumerate(human.limb_names)}
    nape = measurements(render(human, poses), **_face_ray(human, poses, top_m=-0.02, drop_m=0.07))
    sunk = away.copy()
    sunk[:, 2, 3] -= 0.13
    assert not tracker._faces_away(sunk, nape)
    # the same blob with no depth to show the crown (a camera-only frame) is judged on the skull base alone
    blind = measurements(np.zeros((0, 3)), **_face_ray(human, poses, top_m=-0.02, drop_m=0.07))
    assert tracker._faces_away(sunk, blind)
