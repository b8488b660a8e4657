"""An arm the ICP left behind is found again from its hand's skin blob (`search.free_blobs`): the arm is
started reaching for a blob that no feature holds (`limb_postures.reach_directions`), and a posture whose
hand then holds the ray is preferred to one the depth alone likes.

Synthetic views (`tracking_synth.render`: a depth camera at 1.2 m looking along +x) of the default human
2.6 m in front of the camera, as in test_tracking_limb_search.py."""

from __future__ import annotations

import numpy as np
import pytest
from test_tracking_limb_search import ARM_UP, _scene
from tracking_synth import CAMERA_XYZ, facing_camera, measurements, pose_body

from voodoo_cli.model import load_body_model
from voodoo_cli.tracking import Tracker, load_settings
from voodoo_cli.tracking.limb_postures import pose_chain_along, reach_directions


@pytest.fixture(scope="module")
def human():
    return load_body_model()


@pytest.mark.parametrize("seed", range(20))
def test_reach_directions_put_the_point_on_the_target_with_the_elbow_hanging(seed):
    rng = np.random.default_rng(seed)
    shoulder = rng.normal(size=3)
    upper, lower = rng.uniform(0.2, 0.4, size=2)
    down = np.array([0.0, 0.0, -1.0])
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    dist = rng.uniform(abs(upper - lower) + 0.02, upper + lower - 0.02)
    target = shoulder + dist * direction
    u, f = reach_directions(shoulder, target, upper, lower, down)
    assert np.linalg.norm(u) == pytest.approx(1.0) and np.linalg.norm(f) == pytest.approx(1.0)
    assert np.allclose(shoulder + upper * u + lower * f, target, atol=1e-9)
    elbow = shoulder + upper * u
    # the elbow lies below the shoulder-target line (on the side of `down`), unless the line is vertical
    foot = shoulder + ((elbow - shoulder) @ direction) * direction
    if abs(direction @ down) < 0.95:
        assert (elbow - foot) @ down > 0.0
    # beyond reach: the arm points straight at the target
    far = shoulder + 2.0 * (upper + lower) * direction
    u, f = reach_directions(shoulder, far, upper, lower, down)
    assert u @ direction > 0.99 and f @ direction > 0.99


def test_pose_chain_along_places_the_hand_point_where_asked(human):
    poses = pose_body(human, facing_camera(2.6))
    limb2fixed = np.stack([poses[n] for n in human.limb_names])
    idx = human.limb_index()
    shoulder = limb2fixed[idx["r_upper_arm"], :3, 3]
    hand_z = human.features["r_hand"].position_m[2]
    target = shoulder + np.array([-0.2, -0.35, 0.3])
    u, f = reach_directions(shoulder, target, human.limb("r_upper_arm").length_m, hand_z, np.array([0, 0, -1.0]))
    moved = pose_chain_along(human, limb2fixed, "arm", "r", u, f)
    hand = human.features["r_hand"].at(moved[idx["r_lower_arm"]])
    assert np.allclose(hand, target, atol=1e-6)
    assert np.allclose(moved[idx["l_upper_arm"]], limb2fixed[idx["l_upper_arm"]])  # the other arm stays


def _hand_ray(body, truth):
    """A skin blob's ray from the camera through the right hand, its range measured 3 cm short of it."""
    hand = body.features_xyz(truth)["r_hand"]
    d = hand - CAMERA_XYZ
    r = float(np.linalg.norm(d))
    return dict(ray_origins_xyz=CAMERA_XYZ[None].copy(), ray_directions_xyz=(d / r)[None],
                ray_weights=np.full(1, np.nan), ray_features=("skin",), ray_sizes_px=np.full(1, 200.0),
                ray_ranges_m=np.array([r - 0.03]), ray_top_directions_xyz=(d / r)[None])  # fmt: skip


def _wrist_errors(body, free_blobs):
    """The right wrist's errors (m) in the two frames after one of the person standing, the arm raised out
    sideways in between (60 cm) and held there, the depth search off (`min_unexplained` out of reach): only
    the hand's blob can find it."""
    settings = load_settings(overrides={"search.free_blobs": free_blobs, "search.min_unexplained": 100_000})
    tracker = Tracker(body, settings)
    first = pose_body(body, facing_camera(2.6))
    assert tracker.track(0, measurements(_scene(body, first), **_hand_ray(body, first))).status == "tracking"
    truth = pose_body(body, facing_camera(2.6), ARM_UP)
    frame = measurements(_scene(body, truth, seed=4), **_hand_ray(body, truth))
    wrist = body.joints_xyz(truth)["r_radiocarpal"]
    out = []
    for k in (1, 2):
        r = tracker.track(k * 66_000_000, frame)
        assert r.status == "tracking"
        out.append(float(np.linalg.norm(r.joints_xyz["r_radiocarpal"] - wrist)))
    return out, tracker


def test_an_arm_is_found_again_by_reaching_for_its_hand_blob(human):
    """Found in the frame (the reaching arm's hand then slides some 20 cm along its ray within the search's
    8 ICP steps: the ray holds it across the line of sight only), on it in the next; lost without (81 cm,
    then 35 cm off)."""
    (found, held), tracker = _wrist_errors(human, True)
    (lost, still), _ = _wrist_errors(human, False)
    assert tracker.replaced >= 1
    assert found < 0.25 and held < 0.07, (found, held)
    assert lost > 0.5 and still > 0.25, (lost, still)


def _rays(points_xyz, ranges_m):
    """Skin blobs' rays from the camera through each point (K, 3), their ranges given (K,)."""
    d = np.asarray(points_xyz, dtype=float) - CAMERA_XYZ
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    k = len(d)
    return dict(ray_origins_xyz=np.repeat(CAMERA_XYZ[None], k, axis=0), ray_directions_xyz=d,
                ray_weights=np.full(k, np.nan), ray_features=("skin",) * k, ray_sizes_px=np.full(k, 200.0),
                ray_ranges_m=np.asarray(ranges_m, dtype=float), ray_top_directions_xyz=d.copy())  # fmt: skip


def test_skin_on_the_neck_and_shoulders_is_no_hand_to_reach_for(human, monkeypatch):
    """The right arm raised (its hand holds nothing): of the free skin blobs, a neck blob whose range was
    read on the left shoulder (as the walk's profile views give it) or on the trunk's top is not a target;
    a hand hanging by the right hip, touching the trunk's lower part, is. Without the rule all three are."""
    truth = pose_body(human, facing_camera(2.6), ARM_UP)
    L = np.stack([truth[n] for n in human.limb_names])
    toward = np.array([-1.0, 0.0, 0.0])  # from the person to the camera
    shoulder_l = truth["l_upper_arm"][:3, 3] + 0.07 * toward  # 2 cm off the left upper arm's front
    torso = truth["torso"]
    trunk_top = torso[:3, 3] + np.array([0.0, 0.0, 0.53]) + 0.13 * toward  # 2 cm before the chest, high up
    hanging = torso[:3, 3] + np.array([-0.05, 0.21, 0.0])  # the person's right is +y
    pts = [human.features_xyz(truth)["face"], shoulder_l, trunk_top, hanging]
    m = measurements(np.zeros((0, 3)), **_rays(pts, [float(np.linalg.norm(p - CAMERA_XYZ)) for p in pts]))
    free = Tracker(human, load_settings())._free_hand_targets(L, m)
    assert set(free) == {"r"} and np.allclose(free["r"], [hanging], atol=1e-6), free
    monkeypatch.setattr(Tracker, "_on_shoulders", lambda *args: False)
    free = Tracker(human, load_settings())._free_hand_targets(L, m)
    assert np.allclose(free["r"], [shoulder_l, trunk_top, hanging], atol=1e-6), free
