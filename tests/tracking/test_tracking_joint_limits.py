"""Swing limits of the hips (`joint_limits.limit_swings`), bend limits of the elbows
(`joint_limits.limit_bends`) and gap limits of the joints (`joint_limits.limit_gaps`): seeded property tests
on random poses, the upper arm's roll, the tracker's frame start after a forearm bent backwards, and an arm
slid down the body."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from tracking_synth import facing_camera, measurements, pose_body, render

from voodoo_cli.errors import ConfigError
from voodoo_cli.model import load_body_model
from voodoo_cli.tracking.joint_limits import (
    BendLimits,
    GapLimits,
    SwingLimits,
    bend_forward,
    limit_bends,
    limit_gaps,
    limit_swings,
    swing_angles,
)


@pytest.fixture(scope="module")
def human():
    return load_body_model()


def _angles(T, limits):
    axis = np.einsum("sji,sj->si", T[limits.parent, :3, :3], T[limits.child, :3, 2])
    return swing_angles(axis, limits.side)


def _only_the_children_turned_once(T, before, children, limit):
    """After `limit` (in place on poses) took `before` to `T`: no other limb moved, the children's rotations
    are rotations, and limiting again changes nothing."""
    others = np.setdiff1d(np.arange(len(T)), children)
    np.testing.assert_array_equal(T[others], before[others])
    again = T.copy()
    limit(again)
    np.testing.assert_allclose(again, T, atol=1e-9)
    for R in T[children, :3, :3]:
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)


def _pivots(T, limits):
    return np.einsum("sij,sj->si", T[limits.parent, :3, :3], limits.pivot_parent) + T[limits.parent, :3, 3]


def test_the_default_human_limits_both_hips_and_stands_inside_them(human):
    limits = SwingLimits.of(human)
    assert [human.limb_names[i] for i in limits.child] == ["l_upper_leg", "r_upper_leg"]
    assert list(limits.side) == [1.0, -1.0]
    rest = pose_body(human, facing_camera())
    forward, outward = _angles(np.stack([rest[n] for n in human.limb_names]), limits)
    np.testing.assert_allclose(forward, 0.0, atol=1e-9)
    np.testing.assert_allclose(outward, 0.0, atol=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_random_hip_swings_end_inside_the_range_with_the_hip_in_place(human, seed):
    """Any hip rotation: afterwards both angles are in range, a thigh already inside is untouched, the
    thigh's origin keeps its distance to the joint point, and limiting again changes nothing."""
    rng = np.random.default_rng(seed)
    limits = SwingLimits.of(human)
    for _ in range(20):
        rotvecs = {name: rng.normal(0.0, 1.2, 3) for name in ("l_hip", "r_hip")}
        posed = pose_body(human, facing_camera(yaw_rad=rng.uniform(-np.pi, np.pi)), rotvecs)
        T = np.stack([posed[n] for n in human.limb_names])
        f0, o0 = _angles(T, limits)
        inside = ((f0 >= limits.forward_lo) & (f0 <= limits.forward_hi)
                  & (o0 >= limits.outward_lo) & (o0 <= limits.outward_hi))  # fmt: skip
        before = T.copy()
        reach = np.linalg.norm(T[limits.child, :3, 3] - _pivots(T, limits), axis=1)
        limit_swings(T, limits)
        f, o = _angles(T, limits)
        assert np.all(f >= limits.forward_lo - 1e-9) and np.all(f <= limits.forward_hi + 1e-9)
        assert np.all(o >= limits.outward_lo - 1e-9) and np.all(o <= limits.outward_hi + 1e-9)
        np.testing.assert_allclose(T[limits.child[inside]], before[limits.child[inside]], atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(T[limits.child, :3, 3] - _pivots(T, limits), axis=1), reach,
                                   atol=1e-9)  # fmt: skip
        _only_the_children_turned_once(T, before, limits.child, lambda P: limit_swings(P, limits))


def test_a_thigh_swung_out_level_with_the_hip_comes_back_to_sixty_degrees(human):
    limits = SwingLimits.of(human)
    rest = pose_body(human, facing_camera())
    i = human.limb_names.index("l_upper_leg")
    # 85 degrees out: about the body's forward axis (anchor frames differ per joint: turn the limb directly)
    T = np.stack([rest[n] for n in human.limb_names])
    pivot = _pivots(T, limits)[0]
    fwd = T[0, :3, 0]
    R = Rotation.from_rotvec(np.radians(85.0) * fwd).as_matrix()  # the left leg out to the left
    T[i, :3, :3] = R @ T[i, :3, :3]
    T[i, :3, 3] = R @ (T[i, :3, 3] - pivot) + pivot
    f, o = _angles(T, limits)
    assert np.degrees(o[0]) == pytest.approx(85.0, abs=1e-6)
    limit_swings(T, limits)
    f, o = _angles(T, limits)
    assert o[0] == pytest.approx(limits.outward_hi[0], abs=1e-9)
    assert f[0] == pytest.approx(0.0, abs=1e-9)


# --- bend limits (the elbows) ---------------------------------------------------------------------------
def _lead(T, limits):
    """(B,) sine of how far each child leads forwards off its parent's axis, and (B,) usable."""
    forward, child, usable = bend_forward(T, limits)
    return np.einsum("bi,bi->b", forward, child), usable


def _arms(human, rotvecs, yaw_rad=0.0):
    posed = pose_body(human, facing_camera(yaw_rad=yaw_rad), rotvecs)
    return np.stack([posed[n] for n in human.limb_names])


def test_the_default_human_bends_both_elbows_forwards_only(human):
    """Straight arms lead nowhere; a forearm flexed forwards (a negative turn about the elbow's line, to the
    body's left) leads by the sine of the flexion and is left alone; flexed as far backwards it is turned
    back to the limit."""
    limits = BendLimits.of(human)
    assert [human.limb_names[i] for i in limits.child] == ["l_lower_arm", "r_lower_arm"]
    assert [human.limb_names[i] for i in limits.grand] == ["torso", "torso"]
    lead, usable = _lead(_arms(human, {}), limits)
    np.testing.assert_allclose(lead, 0.0, atol=1e-9)
    assert usable.all()
    for flex, moved in ((-1.0, False), (1.0, True)):
        T = _arms(human, {"l_elbow": np.array([flex, 0.0, 0.0]), "r_elbow": np.array([flex, 0.0, 0.0])})
        lead, _ = _lead(T, limits)
        np.testing.assert_allclose(lead, -np.sin(flex), atol=1e-9)
        before = T.copy()
        limit_bends(T, limits)
        assert (not np.allclose(T, before)) == moved
        if moved:
            np.testing.assert_allclose(_lead(T, limits)[0], limits.min_forward, atol=1e-9)


def test_the_bend_limit_does_not_depend_on_the_upper_arms_roll(human):
    """A cylinder looks the same turned about its axis, so the ICP may roll the upper arm anyhow: with the
    upper arm rolled half a turn, the same forward bend in the room (now a positive turn about the
    elbow's line) is still allowed, and the backward one is still not."""
    limits = BendLimits.of(human)
    roll = np.array([0.0, 0.0, np.pi])  # the shoulder anchor's z is up, the hanging upper arm's axis
    forward = _arms(human, {"l_shoulder": roll, "l_elbow": np.array([1.0, 0.0, 0.0])})
    backward = _arms(human, {"l_shoulder": roll, "l_elbow": np.array([-1.0, 0.0, 0.0])})
    assert _lead(forward, limits)[0][0] == pytest.approx(np.sin(1.0), abs=1e-9)
    assert _lead(backward, limits)[0][0] == pytest.approx(-np.sin(1.0), abs=1e-9)
    before = forward.copy()
    limit_bends(forward, limits)
    np.testing.assert_array_equal(forward, before)
    limit_bends(backward, limits)
    assert _lead(backward, limits)[0][0] == pytest.approx(limits.min_forward[0], abs=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_random_arm_poses_end_inside_the_bend_limit_with_the_elbow_in_place(human, seed):
    """Any shoulder and elbow rotation, any heading: afterwards no usable forearm leads backwards past the
    limit, a forearm inside it (or with its upper arm raised past 135 degrees) is untouched, the forearm's
    origin keeps its distance to the elbow point, nothing else moves, and limiting again changes nothing."""
    rng = np.random.default_rng(seed)
    limits = BendLimits.of(human)
    for _ in range(20):
        rotvecs = {name: rng.normal(0.0, 1.0, 3) for name in ("l_shoulder", "r_shoulder")}
        rotvecs.update({name: np.array([rng.uniform(-2.2, 1.5), rng.normal(0, 0.1), rng.normal(0, 0.1)])
                        for name in ("l_elbow", "r_elbow")})  # fmt: skip
        T = _arms(human, rotvecs, yaw_rad=rng.uniform(-np.pi, np.pi))
        lead0, usable = _lead(T, limits)
        inside = (lead0 >= limits.min_forward) | ~usable
        before = T.copy()
        pivot = np.einsum("bij,bj->bi", T[limits.parent, :3, :3], limits.pivot_parent) + T[limits.parent, :3, 3]
        reach = np.linalg.norm(T[limits.child, :3, 3] - pivot, axis=1)
        limit_bends(T, limits)
        lead, _ = _lead(T, limits)
        assert np.all(lead[usable] >= limits.min_forward[usable] - 1e-9)
        np.testing.assert_allclose(T[limits.child[inside]], before[limits.child[inside]], atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(T[limits.child, :3, 3] - pivot, axis=1), reach, atol=1e-9)
        _only_the_children_turned_once(T, before, limits.child, lambda P: limit_bends(P, limits))


def _frame_start_leads(human, monkeypatch, bend_back_max_rad: float | None) -> list[float]:
    """The left forearm's lead (`bend_forward`) in the start pose of each frame's ICP, for a tracker started
    (frame 0, `init`) from a left forearm bent 34 degrees backwards and seeing one bent 34 degrees forwards
    (the rest of the body in place), 3 frames. `bend_back_max_rad` None: the elbows without the limit."""
    from dataclasses import replace

    import voodoo_cli.tracking.tracker as tracker_module
    from voodoo_cli.tracking.settings import load_settings

    limits = BendLimits.of(human)
    body = replace(human, joints=[replace(j, bend_back_max_rad=bend_back_max_rad) if j.name.endswith("elbow")
                                  else j for j in human.joints])  # fmt: skip
    truth = pose_body(body, facing_camera(2.5), {"l_elbow": np.array([-0.6, 0.0, 0.0])})
    start = pose_body(body, facing_camera(2.5), {"l_elbow": np.array([0.6, 0.0, 0.0])})
    seen = measurements(render(body, truth))
    from voodoo_cli.tracking.icp import run_icp as real_icp

    leads = []

    def spy(limb2fixed, *args):
        leads.append(float(_lead(limb2fixed, limits)[0][0]))
        return real_icp(limb2fixed, *args)

    monkeypatch.setattr(tracker_module, "run_icp", spy)
    # no limb search (its trial fits would be recorded too)
    tracker = tracker_module.Tracker(body, load_settings(overrides={"search.min_unexplained": 10**9}))
    assert tracker.track(0, seen, init=start).status == "tracking"
    for i in range(1, 4):
        assert tracker.track(int(i * 66.7e6), seen).status == "tracking"
    return leads


def test_a_frame_starts_with_the_elbow_bent_no_further_back_than_the_limit(human, monkeypatch):
    """The given start (frame 0) is left as it is, and its fit keeps the forearm behind (the seen one is
    beyond its closest-point reach). The next frame's start, the prediction, carries that backward forearm
    on without the limit; with it the frame starts at the limit, and the seen forearm pulls it round from
    there. (Limited in every ICP step instead, a forearm fights wrongly assigned points: docs/tracker.md.)"""
    limit = human.joints[[j.name for j in human.joints].index("l_elbow")].bend_back_max_rad
    off = _frame_start_leads(human, monkeypatch, None)
    on = _frame_start_leads(human, monkeypatch, limit)
    assert len(off) == len(on) == 4
    assert off[0] == on[0] == pytest.approx(-np.sin(0.6), abs=1e-6)  # the given start
    assert off[1] < -0.25, off  # the prediction of the backward fit
    assert on[1] == pytest.approx(-np.sin(limit), abs=1e-6), on
    assert all(lead > -np.sin(limit) - 1e-6 for lead in on[1:]), on


def test_a_bend_limit_on_a_joint_of_the_root_limb_is_refused(human, tmp_path):
    import json

    from voodoo_cli.errors import ConfigError
    from voodoo_cli.model.io import shipped_body_path

    doc = json.loads(shipped_body_path().read_text())
    next(j for j in doc["joints"] if j["name"] == "l_shoulder")["bend_back_max_rad"] = 0.1
    path = tmp_path / "body.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match=r"l_shoulder.*bend_back_max_rad.*root"):
        load_body_model(path)


# --- the gap limit (joints.max_gap_m) ------------------------------------------------------------------


def _gaps(T, limits):
    on_parent = np.einsum("gij,gj->gi", T[limits.parent], limits.joint_parent)[:, :3]
    on_child = np.einsum("gij,gj->gi", T[limits.child], limits.joint_child)[:, :3]
    return np.linalg.norm(on_parent - on_child, axis=1)


def test_an_arm_slid_down_the_body_comes_back_with_its_forearm(human):
    arms = ("l_upper_arm", "l_lower_arm")
    limits = GapLimits.of(human, 0.09, arms)
    names = human.limb_names
    T = np.stack([human.rest_limb2body()[n] for n in names])
    assert np.all(_gaps(T, limits) < 1e-9)  # the rest pose is joined up
    arm = [names.index(n) for n in arms]
    T[arm, 2, 3] -= 0.25  # the whole arm 25 cm down the body (a hidden arm holding the thigh's points)
    before = T.copy()
    limit_gaps(T, limits)
    gaps = dict(zip([names[c] for c in limits.child], _gaps(T, limits)))
    assert gaps["l_upper_arm"] == pytest.approx(0.09) and gaps["l_lower_arm"] < 1e-9  # it came back whole
    np.testing.assert_allclose(T[:, :3, :3], before[:, :3, :3])  # nothing turned
    others = [i for i in range(len(names)) if i not in arm]
    np.testing.assert_array_equal(T[others], before[others])


@pytest.mark.parametrize("seed", range(5))
def test_random_gaps_end_within_the_limit_and_small_ones_are_left_alone(human, seed):
    rng = np.random.default_rng(seed)
    limits = GapLimits.of(human, 0.05)  # every limb with a parent
    T = np.stack([human.rest_limb2body()[n] for n in human.limb_names])
    T[:, :3, :3] = Rotation.random(len(T), random_state=seed).as_matrix()
    T[:, :3, 3] += rng.normal(scale=0.1, size=(len(T), 3))
    before = T.copy()
    limit_gaps(T, limits)
    assert np.all(_gaps(T, limits) <= 0.05 + 1e-9)
    np.testing.assert_allclose(T[:, :3, :3], before[:, :3, :3])
    again = T.copy()
    limit_gaps(again, limits)
    np.testing.assert_allclose(again, T, atol=1e-12)  # within the limit: nothing moves


def test_the_gap_limit_is_off_at_zero_and_refuses_an_unknown_limb(human):
    assert GapLimits.of(human, 0.0) is None
    limit_gaps(np.eye(4)[None], None)  # no limits: nothing to do
    for max_gap_m in (0.05, 0.0):  # a misspelt name is refused with the limit off too
        with pytest.raises(ConfigError, match="no limb l_flipper"):
            GapLimits.of(human, max_gap_m, ("l_flipper",))
