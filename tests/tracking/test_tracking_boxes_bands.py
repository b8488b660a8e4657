"""Box filters, overlap policies, downsampling, and the band correspondences (paper 4.3, 5.2)."""

from __future__ import annotations

import numpy as np
import pytest

from voodoo_cli.model import load_body_model
from voodoo_cli.tracking import load_settings
from voodoo_cli.tracking.bands import band_rows, band_table
from voodoo_cli.tracking.boxes import assign_to_limbs, body_box_mask, downsample


@pytest.fixture(scope="module")
def human():
    body = load_body_model()
    rest = body.rest_limb2body()
    return body, np.stack([rest[n] for n in body.limb_names])


def _assign(body, poses, pts, policy):
    li, pi = assign_to_limbs(np.asarray(pts, float).T, poses, body.params(), 0.1, policy, body.adjacency(), 0.03)
    names = body.limb_names
    return {int(p): sorted(names[i] for i in li[pi == p]) for p in np.unique(pi)}


def test_overlap_policies(human):
    body, poses = human
    knee = poses[body.limb_names.index("l_lower_leg")][:3, 3] + [0.07, 0.0, 0.0]  # in front of the knee
    between_thighs = [0.0, 0.0, 0.75]  # inside both thighs' boxes, not adjacent to each other
    pts = [knee, between_thighs]
    shared = _assign(body, poses, pts, "shared")
    assert shared[0] == ["l_lower_leg", "l_upper_leg"]
    assert {"l_upper_leg", "r_upper_leg"} <= set(shared[1])
    exclusive = _assign(body, poses, pts, "exclusive")
    assert all(len(v) == 1 for v in exclusive.values())
    adjacent = _assign(body, poses, pts, "adjacent")
    assert adjacent[0] == ["l_lower_leg", "l_upper_leg"]  # adjacent limbs share a point about equally near
    assert not {"l_upper_leg", "r_upper_leg"} <= set(adjacent[1])  # the two thighs never do


def test_body_box_drops_far_points(human):
    body, poses = human
    pts = np.array([[0.0, 0.0, 1.0], [3.0, 0.0, 1.0], [0.0, 0.0, 2.1], [0.0, 0.0, 1.9]]).T
    mask = body_box_mask(pts, poses, body.params(), 0.2)
    assert mask.tolist() == [True, False, False, True]


def test_downsampling_respects_factor_min_and_max():
    counts = [5, 100, 1000, 0, 30]
    limb = np.repeat(np.arange(5), counts)
    keep = downsample(limb, 5, 0.5, 20, 300)
    kept = np.bincount(limb[keep], minlength=5)
    assert kept.tolist() == [5, 50, 300, 0, 20]
    assert np.array_equal(keep, downsample(limb, 5, 0.5, 20, 300))  # deterministic
    # evenly strided: the kept ranks of the big limb span it
    ranks = np.flatnonzero(keep[limb == 2])
    assert ranks[0] < 5 and ranks[-1] > 995


def test_bands_are_one_row_each_and_their_weight_keeps_the_ratio(human):
    body, poses = human
    table = band_table(body)
    n_bands = sum(len(j.band_points_anchor()) for j in body.joints)
    assert table.limb.size == 2 * n_bands  # each band once per side, whatever the weights
    s = load_settings().joints
    joint_weight = np.zeros(len(body.limbs))
    for j in body.joints:
        for limb in (j.parent_limb, j.child_limb):
            joint_weight[body.limb_names.index(limb)] += j.weight
    for measured in (30.0, 300.0, 3000.0):
        M = np.full(len(body.limbs), measured)
        _, _, w = band_rows(table, poses, M, s.artificial_per_measured, s.min_limb_weight, s.band_target)
        assert w.size == table.limb.size
        artificial = np.bincount(table.limb, weights=w, minlength=len(body.limbs))
        np.testing.assert_allclose(artificial / M, s.ratio * joint_weight)  # r constant across counts


def test_both_ratio_readings():
    a = load_settings(overrides={"joints.ratio": 0.5}).joints
    b = load_settings(overrides={"joints.ratio": 0.5, "joints.ratio_reading": "measured_per_artificial"}).joints
    assert a.artificial_per_measured == 0.5 and b.artificial_per_measured == 2.0


def test_band_targets_pull_limbs_together(human):
    body, poses = human
    moved = poses.copy()
    head = body.limb_names.index("head")
    moved[head, :3, 3] += [0.05, 0.0, 0.0]
    table = band_table(body)
    for target, frac in (("partner", 1.0), ("midpoint", 0.5)):
        x, p, _ = band_rows(table, moved, np.full(len(poses), 100.0), 0.5, 20.0, target)
        rows = table.limb == head
        # in the head's frame, its band points are asked to move back by the gap (or half of it)
        np.testing.assert_allclose((p - x)[:, rows].T, np.tile([-0.05 * frac, 0, 0], (rows.sum(), 1)), atol=1e-12)


def test_the_root_is_pulled_by_a_band_as_much_as_the_weaker_limb_is_measured(human):
    """`root_weight` "weaker": a torso row scales with the smaller of the torso's and the partner's measured
    weight (a hidden arm, guessed, hardly moves a well-measured torso); every other row, and "own" (paper),
    with the acting limb's own weight."""
    body, poses = human
    table = band_table(body)
    torso, l_arm = body.limb_names.index("torso"), body.limb_names.index("l_upper_arm")
    measured = np.full(len(body.limbs), 100.0)
    measured[torso], measured[l_arm] = 1000.0, 0.0
    own = band_rows(table, poses, measured, 0.5, 20.0, "partner")[2]
    weaker = band_rows(table, poses, measured, 0.5, 20.0, "partner", root_weight="weaker")[2]
    assert table.on_root.sum() and np.array_equal(table.on_root, table.limb == torso)
    to_arm = table.on_root & (table.partner == l_arm)
    to_head = table.on_root & (table.partner == body.limb_names.index("head"))
    np.testing.assert_allclose(own[to_arm], 0.5 * 1000.0 * table.unit_weight[to_arm])
    np.testing.assert_allclose(weaker[to_arm], 0.5 * 20.0 * table.unit_weight[to_arm])  # min_limb_weight
    np.testing.assert_allclose(weaker[to_head], 0.5 * 100.0 * table.unit_weight[to_head])
    np.testing.assert_array_equal(weaker[~table.on_root], own[~table.on_root])
