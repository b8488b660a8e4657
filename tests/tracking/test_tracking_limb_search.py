"""Finding a limb again while tracking (`limb_search.py`, `Tracker._search_limbs`): a leg lifted or an arm
raised between two frames, farther than the frame's ICP follows, is found from the chain postures.

Synthetic views (`tracking_synth.render`: a depth camera at 1.2 m looking along +x) of the default human
standing on a floor, 2.6 m in front of the camera."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from tracking_synth import CAMERA_XYZ, facing_camera, measurements, pose_body, random_rotvecs, render

from voodoo_cli.model import load_body_model
from voodoo_cli.tracking import Tracker, load_settings
from voodoo_cli.tracking.boxes import body_box_mask
from voodoo_cli.tracking.limb_postures import (
    CHAIN_POSTURES,
    chains,
    pose_arm,
    pose_chain,
    pose_chain_along,
    pose_chain_bend_kept,
)
from voodoo_cli.tracking.limb_search import chains_to_search, unexplained_points

KNEE_HIGH = {"l_hip": np.array([-1.4, 0.0, 0.0]), "l_knee": np.array([1.3, 0.0, 0.0])}  # thigh about level
ARM_UP = {"r_shoulder": np.array([-1.5, 0.0, 0.0]), "r_elbow": np.array([-0.3, 0.0, 0.0])}  # out sideways


@pytest.fixture(scope="module")
def human():
    return load_body_model()


def _stack(body, poses):
    return np.stack([poses[n] for n in body.limb_names])


def _directions(points):
    """(N, 2) integer cells of half a degree, azimuth and elevation seen from the camera."""
    d = points - CAMERA_XYZ
    az = np.arctan2(d[:, 1], d[:, 0])
    el = np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))
    return np.floor(np.degrees(np.column_stack([az, el])) * 2.0).astype(int)


def _scene(body, truth, seed=3):
    """(N, 3) the person rendered, on a floor, before a wall 4.5 m from the camera (hidden behind the
    person: a model limb where the person is not has the wall behind it, as in a room)."""
    gx, gy = np.meshgrid(np.arange(1.0, 4.5, 0.05), np.arange(-2.0, 2.0, 0.05))
    floor = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    wy, wz = np.meshgrid(np.arange(-2.0, 2.0, 0.02), np.arange(0.0, 2.4, 0.02))
    wall = np.column_stack([np.full(wy.size, 4.5), wy.ravel(), wz.ravel()])
    person = render(body, truth, noise_m=0.005, rng=np.random.default_rng(seed))
    hidden = {tuple(c) for c in _directions(person)}
    wall = wall[[tuple(c) not in hidden for c in _directions(wall)]]
    return np.concatenate([person, floor, wall])


@pytest.mark.parametrize(
    ("kind", "upper", "lower"), [("arm", "upper_arm", "lower_arm"), ("leg", "upper_leg", "lower_leg")]
)
def test_pose_chain_places_the_chain_along_the_posture_from_its_top_joint(human, kind, upper, lower):
    """Every posture of `CHAIN_POSTURES`: the upper limb from the shoulder or hip along the posture's first
    direction, the lower limb from the upper limb's end along the second (mirrored for the right side);
    nothing else moves."""
    rest = _stack(human, pose_body(human, facing_camera(2.5)))
    assert set(chains(human, kind)) == {"l", "r"}
    np.testing.assert_allclose(pose_chain(human, rest, kind, "l", "down"), rest, atol=1e-9)
    idx = human.limb_index()
    body_R = facing_camera(2.5)[:3, :3]
    for side, sign in (("l", 1.0), ("r", -1.0)):
        for name, (u, f) in CHAIN_POSTURES[kind].items():
            posed = pose_chain(human, rest, kind, side, name)
            up, low = posed[idx[f"{side}_{upper}"]], posed[idx[f"{side}_{lower}"]]
            mirror = np.array([1.0, sign, 1.0])
            np.testing.assert_allclose(up[:3, 2], body_R @ (u * mirror), atol=1e-9)
            np.testing.assert_allclose(low[:3, 2], body_R @ (f * mirror), atol=1e-9)
            np.testing.assert_allclose(up[:3, 3], rest[idx[f"{side}_{upper}"], :3, 3])
            np.testing.assert_allclose(low[:3, 3], up[:3, 3] + human.limb(f"{side}_{upper}").length_m * up[:3, 2])
            moved = {idx[f"{side}_{upper}"], idx[f"{side}_{lower}"]}
            for other in set(range(len(human.limb_names))) - moved:
                np.testing.assert_allclose(posed[other], rest[other])
    if kind == "arm":  # the initialisation's arm postures are the arm chain's
        np.testing.assert_allclose(pose_arm(human, rest, "l", "waving"), pose_chain(human, rest, "arm", "l", "waving"))


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("kind", ["leg", "arm"])
def test_pose_chain_bend_kept_moves_the_upper_limb_and_keeps_the_bend(human, kind, seed):
    """Seeded: a chain bent 25-120 degrees at random, each posture with the bend kept: the upper limb along
    the posture's direction from the same top joint, the lower limb from its end, bent off it by the tracked
    angle (turned with the upper limb by the least rotation: the bend keeps its side when the posture's
    upper limb is the tracked one); nothing else moves. A chain bent less than the minimum gives None."""
    rng = np.random.default_rng(seed)
    side = "lr"[seed % 2]
    upper, lower = chains(human, kind)[side]
    hip, knee = ("hip", "knee") if kind == "leg" else ("shoulder", "elbow")
    bend = rng.uniform(np.deg2rad(25.0), np.deg2rad(120.0))
    tracked = _stack(human, pose_body(human, facing_camera(2.5), {
        f"{side}_{hip}": rng.normal(0.0, 0.4, 3), f"{side}_{knee}": np.array([bend, 0.0, 0.0])}))
    u0, f0 = tracked[upper, :3, 2], tracked[lower, :3, 2]
    angle0 = np.arccos(np.clip(u0 @ f0, -1.0, 1.0))
    assert angle0 > np.deg2rad(20.0)
    assert pose_chain_bend_kept(human, tracked, kind, side, "down", angle0 + 0.05) is None
    body_R = facing_camera(2.5)[:3, :3]
    mirror = np.array([1.0, 1.0 if side == "l" else -1.0, 1.0])
    for name, (u, _) in CHAIN_POSTURES[kind].items():
        posed = pose_chain_bend_kept(human, tracked, kind, side, name, np.deg2rad(20.0))
        up, low = posed[upper], posed[lower]
        np.testing.assert_allclose(up[:3, 2], body_R @ (u * mirror), atol=1e-9)
        np.testing.assert_allclose(up[:3, 3], tracked[upper, :3, 3])
        np.testing.assert_allclose(low[:3, 3], up[:3, 3] + human.limbs[upper].length_m * up[:3, 2], atol=1e-9)
        assert np.arccos(np.clip(up[:3, 2] @ low[:3, 2], -1.0, 1.0)) == pytest.approx(angle0, abs=1e-6)
        # the least rotation taking u0 to the posture's direction (Rodrigues), applied to f0
        axis = np.cross(u0, up[:3, 2])
        turn = Rotation.from_rotvec(axis / np.linalg.norm(axis) * np.arccos(np.clip(u0 @ up[:3, 2], -1.0, 1.0)))
        np.testing.assert_allclose(low[:3, 2], turn.apply(f0), atol=1e-6)
        for other in set(range(len(human.limb_names))) - {upper, lower}:
            np.testing.assert_allclose(posed[other], tracked[other])


def test_unexplained_points_are_counted_for_the_chain_within_reach(human):
    """The person lifted the left knee; the model's leg still hangs: the points of the lifted leg are
    unexplained, and the left leg is the chain with most of them. The true pose explains everything."""
    standing = pose_body(human, facing_camera(2.6))
    lifted = pose_body(human, facing_camera(2.6), KNEE_HIGH)
    points = render(human, lifted, noise_m=0.003, rng=np.random.default_rng(1)).T
    params = human.params()
    chain_limbs = {("leg", s): c for s, c in chains(human, "leg").items()}
    chain_limbs |= {("arm", s): c for s, c in chains(human, "arm").items()}
    reach = {k: human.limbs[u].length_m + human.limbs[lo].length_m for k, (u, lo) in chain_limbs.items()}
    for poses, expect_first in ((standing, ("leg", "l")), (lifted, None)):
        P = _stack(human, poses)
        cluster = points[:, body_box_mask(points, P, params, 0.3)]
        found = chains_to_search(unexplained_points(cluster, P, params, 0.1), P, chain_limbs, reach, 40)
        if expect_first is None:
            assert found == []
        else:
            assert found[0] == expect_first


def _knee_errors(body, second, overrides=None, part="l_knee"):
    """Error (m) of `part` in the frame (66 ms) after one of the person standing, the second frame posed
    by `second` (joint rotations), tracked with the settings `overrides`."""
    tracker = Tracker(body, load_settings(overrides=overrides))
    first = pose_body(body, facing_camera(2.6))
    assert tracker.track(0, measurements(_scene(body, first))).status == "tracking"
    truth = pose_body(body, facing_camera(2.6), second)
    r = tracker.track(66_000_000, measurements(_scene(body, truth, seed=4)))
    assert r.status == "tracking"
    return float(np.linalg.norm(r.joints_xyz[part] - body.joints_xyz(truth)[part])), tracker


def test_a_knee_lifted_between_two_frames_is_found_again(human):
    """The thigh rose to level in one frame (the knee 45 cm forward): the frame's ICP leaves the model leg
    hanging; the leg search finds it (knee within 6 cm). Without it, the knee is more than 20 cm off."""
    with_search, tracker = _knee_errors(human, KNEE_HIGH)
    assert tracker.replaced >= 1
    without, _ = _knee_errors(human, KNEE_HIGH, {"search.min_unexplained": 0})
    assert with_search < 0.06, with_search
    assert without > 0.2, without


def test_an_arm_raised_between_two_frames_is_found_again(human):
    wrist_with, _ = _knee_errors(human, ARM_UP, part="r_radiocarpal")
    wrist_without, _ = _knee_errors(human, ARM_UP, {"search.min_unexplained": 0}, part="r_radiocarpal")
    assert wrist_with < 0.06, wrist_with
    assert wrist_without > 0.2, wrist_without


MARCH = ({"l_hip": np.array([-0.5, 0.0, 0.0]), "l_knee": np.array([1.0, 0.0, 0.0])},  # thigh 30 deg forward
         {"l_hip": np.array([-1.3, 0.0, 0.0]), "l_knee": np.array([1.9, 0.0, 0.0])})  # about level, shank back


@pytest.mark.parametrize("seeds", [(5, 4), (6, 7), (8, 9)])
def test_a_marching_knee_raised_with_the_shank_folded_back_is_found_with_its_bend(human, seeds):
    """A march (CMU 131_01 at 15 Hz): the knee bent under a thigh 30 degrees forward, then in one frame the
    thigh raised to about level with the shank folded back behind it (bent 110 degrees). The leg postures
    bend the knee one way each (a level thigh's shank hangs straight down). Started from the raised thighs'
    postures with the tracked knee's bend as well (`search.keep_bend` as shipped: knee_up, knee_high), the
    ankle is found within 3 cm; without those starts it is 5-11 cm off. (With the views' noise seeds 4, 5
    both are 5.5-5.7 cm off: the search does not always fix it.)"""
    errors = {}
    for keep in (None, []):  # shipped (the raised thighs' postures), none
        tracker = Tracker(human, load_settings(overrides=None if keep is None else {"search.keep_bend": keep}))
        standing = pose_body(human, facing_camera(2.6))
        assert tracker.track(0, measurements(_scene(human, standing))).status == "tracking"
        for k, (rotvecs, seed) in enumerate(zip(MARCH, seeds), start=1):
            truth = pose_body(human, facing_camera(2.6), rotvecs)
            r = tracker.track(k * 66_000_000, measurements(_scene(human, truth, seed=seed)))
            assert r.status == "tracking"
        ankle = r.joints_xyz["l_talocrural"] - human.joints_xyz(truth)["l_talocrural"]
        errors[keep is None] = float(np.linalg.norm(ankle))
    assert errors[True] < 0.03, errors
    assert errors[False] > 0.045, errors


def test_a_person_standing_still_starts_no_search(human):
    """Nothing unexplained: no chain is searched (the search costs time only where the fit left points)."""
    tracker = Tracker(human, load_settings())
    standing = pose_body(human, facing_camera(2.6))
    for k in range(3):
        assert tracker.track(k * 66_000_000, measurements(_scene(human, standing, seed=k))).status == "tracking"
    assert tracker.searched == 0


def _root_error_after_a_glide(body, overrides=None, glide_m=0.3):
    """Root error (m) in the frame after the initialisation, the person 66 ms later `glide_m` to the side
    (a person sliding back into the view: no velocity to predict yet)."""
    tracker = Tracker(body, load_settings(overrides=overrides))
    assert tracker.track(0, measurements(_scene(body, pose_body(body, facing_camera(2.6))))).status == "tracking"
    truth = pose_body(body, facing_camera(2.6, lateral_m=glide_m))
    r = tracker.track(66_000_000, measurements(_scene(body, truth, seed=4)))
    return float(np.linalg.norm(r.limb2fixed["torso"][:3, 3] - truth["torso"][:3, 3]))


def test_a_person_beside_the_model_right_after_the_initialisation_is_followed(human):
    """30 cm to the side in one frame, beyond the closest-point distance (15 cm): the whole body shifted
    toward the unexplained points is tried and fits; without the search the model stays behind."""
    assert _root_error_after_a_glide(human) < 0.04
    assert _root_error_after_a_glide(human, {"search.min_unexplained": 0}) > 0.1


@pytest.mark.parametrize("seed", range(5))
def test_surface_distances_match_the_closest_point_and_are_zero_inside(human, seed):
    """Seeded: a point 1-10 cm outside a limb's side, at its mid-length, is that far from it (a little less
    on a tapered limb: the nearest point of a cone's side is not straight across); a point on its axis is
    inside (0)."""
    from voodoo_cli.tracking import load_settings
    from voodoo_cli.tracking.icp import body_tables
    from voodoo_cli.tracking.limb_search import surface_distances

    rng = np.random.default_rng(seed)
    limb2fixed = _stack(human, pose_body(human, facing_camera(2.6), random_rotvecs(human, rng, 0.3)))
    params = body_tables(human, load_settings()).params
    k = int(rng.integers(len(human.limb_names)))
    a0, _, a1, _, length = params[k]
    gap = rng.uniform(0.01, 0.1)
    local = np.array([(a0 + a1) / 2 + gap, 0.0, length / 2, 1.0])  # along the limb's x axis
    point = (limb2fixed[k] @ local)[:3]
    taper = abs(a1 - a0) / length
    d = surface_distances(point, limb2fixed[[k]], params[[k]])[0]
    assert gap / np.sqrt(1.0 + taper**2) - 1e-6 <= d <= gap + 1e-6
    axis = (limb2fixed[k] @ np.array([0.0, 0.0, length / 2, 1.0]))[:3]
    assert surface_distances(axis, limb2fixed, params)[k] == 0.0


def _legs_swung_across(body, poses):
    """(L, 4, 4) `poses` with each leg aimed at the other leg's knee and ankle (the legs crossed)."""
    idx = body.limb_index()
    knee = {s: poses[idx[f"{s}_lower_leg"], :3, 3] for s in "lr"}
    ankle = {s: knee[s] + body.limb(f"{s}_lower_leg").length_m * poses[idx[f"{s}_lower_leg"], :3, 2] for s in "lr"}
    out = poses
    for side, other in (("l", "r"), ("r", "l")):
        hip = poses[idx[f"{side}_upper_leg"], :3, 3]
        u = (knee[other] - hip) / np.linalg.norm(knee[other] - hip)
        new_knee = hip + body.limb(f"{side}_upper_leg").length_m * u
        f = (ankle[other] - new_knee) / np.linalg.norm(ankle[other] - new_knee)
        out = pose_chain_along(body, out, "leg", side, u, f)
    return out


def test_legs_fitted_crossed_are_uncrossed(human):
    """A person standing with the feet apart, the model's legs crossed over each other (each on the other
    leg's points: at 4 m the depth explains that as well, and bow-B with `--calibrate` stayed so for 108
    frames, the knees 12-16 cm off): `_uncross_legs` swings each leg onto the other's knee and ankle and
    the fit there is kept (knees and ankles within 3 cm). Legs as they should be are not crossed, and with
    `search.uncross_m` 0 nothing is tried."""
    apart = {"l_hip": np.array([0.15, 0.0, 0.0]), "r_hip": np.array([-0.15, 0.0, 0.0])}
    truth = pose_body(human, facing_camera(2.6), apart)
    tracker = Tracker(human, load_settings())
    scene = measurements(_scene(human, truth))
    assert tracker.track(0, scene).status == "tracking"
    assert load_settings().search.uncross_m == 0.03
    true_poses = _stack(human, truth)
    crossed = _legs_swung_across(human, true_poses)
    assert tracker._crossed_legs(true_poses) is None
    assert tracker._crossed_legs(crossed) is not None
    points = np.ascontiguousarray(scene.points_xyz.T)
    weights = np.ones(points.shape[1])
    fixed = tracker._uncross_legs(crossed, points, weights, scene, points, None)
    assert tracker.uncrossed == 1
    names = human.limb_names
    fitted = human.joints_xyz({n: fixed[i] for i, n in enumerate(names)})
    true_joints = human.joints_xyz(truth)
    for joint in ("l_knee", "r_knee", "l_talocrural", "r_talocrural"):
        assert np.linalg.norm(fitted[joint] - true_joints[joint]) < 0.03, joint
    off = Tracker(human, load_settings(overrides={"search.uncross_m": 0.0}))
    assert off._crossed_legs(crossed) is None
