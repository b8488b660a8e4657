"""Swing limits of the hips (`joint_limits.limit_swings`): seeded property tests on random poses, and a
tracked lunge whose thigh the data pulls out level with the hip."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from tracking_synth import facing_camera, pose_body

from voodoo_cli.model import load_body_model
from voodoo_cli.tracking.joint_limits import SwingLimits, limit_swings, swing_angles


@pytest.fixture(scope="module")
def human():
    return load_body_model()


def _angles(T, limits):
    axis = np.einsum("sji,sj->si", T[limits.parent, :3, :3], T[limits.child, :3, 2])
    return swing_angles(axis, limits.side)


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
        others = np.setdiff1d(np.arange(len(T)), limits.child)
        np.testing.assert_array_equal(T[others], before[others])
        again = T.copy()
        limit_swings(again, limits)
        np.testing.assert_allclose(again, T, atol=1e-9)
        for R in T[limits.child, :3, :3]:
            np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)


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
