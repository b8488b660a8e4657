"""The leg proportions found while tracking (tracking/proportions.py): the shoulder gap on posed bodies, the
bookkeeping and both rules, and the tracker on short generated logs of a long-legged motion-capture subject
and of a subject with the default proportions."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from voodoo_cli.evaluation import evaluate
from voodoo_cli.model import load_body_model
from voodoo_cli.outputs.poses import read_pose_sequence
from voodoo_cli.pipeline import track_log
from voodoo_cli.pipeline_config import TrackOptions
from voodoo_cli.sim import SimOptions, simulate_log
from voodoo_cli.tracking.icp import body_tables
from voodoo_cli.tracking.proportions import ProportionTrials, shoulder_gap_m
from voodoo_cli.tracking.settings import Proportions, load_settings

CMU_WALK = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "bvh" / "cmu_131_01_walk.bvh"
SETTINGS = Proportions(trials=3, ratios=(0.94, 1.12, 1.24), start_frames=2, tie_rel=0.025)


@pytest.fixture(scope="module")
def body():
    return load_body_model()


def test_the_trials_take_turns_and_start_after_the_settling_frames(body):
    trials = ProportionTrials(SETTINGS, body)
    assert trials.limbs == ("l_upper_leg", "r_upper_leg", "l_lower_leg", "r_lower_leg")
    assert trials.next_ratio() is None  # the track is still settling
    trials.count_tracked()
    trials.count_tracked()
    seen = []
    for _ in range(9):
        ratio = trials.next_ratio()
        seen.append(ratio)
        trials.record(ratio, 0.02, 0.02)
    assert sorted(seen) == sorted([0.94, 1.12, 1.24] * 3)
    assert trials.chosen == 1.0 and trials.next_ratio() is None and not trials.active


@pytest.mark.parametrize(
    ("scores", "chosen"),
    [
        ({0.94: 0.99, 1.12: 0.95, 1.24: 0.94}, 1.12),  # 1.12 within 2.5 % of the best, and nearer 1
        ({0.94: 0.98, 1.12: 1.01, 1.24: 1.03}, 1.0),  # 2 % better is a tie: the body's own proportions
        ({0.94: 0.96, 1.12: 1.01, 1.24: 1.03}, 0.94),
        ({0.94: np.inf, 1.12: 0.90, 1.24: 1.2}, 1.12),  # a trial that lost the person counts as no fit
    ],
)
def test_the_ratio_kept_is_the_nearest_to_1_among_the_best(body, scores, chosen):
    trials = ProportionTrials(replace(SETTINGS, start_frames=0), body)
    rng = np.random.default_rng(3)
    while trials.chosen is None:
        ratio = trials.next_ratio()
        own = rng.uniform(0.015, 0.03)  # the frame's own residual varies; the pair's ratio is what counts
        trials.record(ratio, own * scores[ratio], own)
    assert trials.chosen == chosen
    assert trials.report()["chosen_ratio"] == chosen


def _rest_poses(body, yaw_rad: float, xyz) -> np.ndarray:
    """(L, 4, 4) the rest posture turned by `yaw_rad` about z and moved to `xyz` (fixed frame)."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    place = np.eye(4)
    place[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    place[:3, 3] = xyz
    rest = body.rest_limb2body()
    return np.stack([place @ rest[n] for n in body.limb_names])


def test_the_shoulder_gap_is_zero_at_rest_and_follows_the_arms_along_the_torso(body):
    tables = body_tables(body, load_settings())
    arms = [body.limb_names.index(n) for n in ("l_upper_arm", "r_upper_arm")]
    args = (tables.joint_in_limb, tables.joint_in_parent, tables.parent, arms)
    rng = np.random.default_rng(7)
    for _ in range(5):
        poses = _rest_poses(body, rng.uniform(-np.pi, np.pi), rng.uniform(-3, 3, 3))
        assert shoulder_gap_m(poses, *args) == pytest.approx(0.0, abs=1e-12)
        moved = poses.copy()
        up_torso = poses[body.limb_names.index("torso"), :3, 2]
        moved[arms[0], :3, 3] += 0.008 * up_torso  # one arm 8 mm up the torso's axis: the mean gap 4 mm
        side = np.cross(up_torso, rng.normal(size=3))
        moved[arms[1], :3, 3] += 0.02 * side / np.linalg.norm(side)  # across the axis: no gap along it
        assert shoulder_gap_m(moved, *args) == pytest.approx(0.004, abs=1e-9)


SHOULDERS = replace(SETTINGS, ratios=(1.06, 1.12, 1.24), start_frames=0, rule="shoulders", shoulder_above_m=-0.003)


@pytest.mark.parametrize(
    ("own_mm", "change_mm", "chosen"),
    [
        (4.0, {1.06: -1.0, 1.12: -3.0, 1.24: -8.0}, 1.12),  # expected 3, 1, -4 mm: 1.24 is the first below -3
        (-1.0, {1.06: -3.0, 1.12: -6.0, 1.24: -9.0}, 1.0),  # the default subject: short of -3 at once
        (2.0, {1.06: -1.0, 1.12: -8.0, 1.24: -1.0}, 1.06),  # the scan stops at the first ratio below
        (6.0, {1.06: -1.0, 1.12: -2.0, 1.24: -4.0}, 1.24),
    ],
)
def test_the_shoulder_rule_keeps_the_longest_legs_whose_arms_still_hang_high(body, own_mm, change_mm, chosen):
    trials = ProportionTrials(SHOULDERS, body)
    rng = np.random.default_rng(5)
    while trials.chosen is None:
        ratio = trials.next_ratio()
        own = own_mm * 1e-3 + rng.normal(0.0, 0.002)  # the frame's own gap varies; the pair's change counts
        trials.record(ratio, 0.02, 0.02, own + change_mm[ratio] * 1e-3, own)
    # the own gaps' median is near `own_mm`: with 9 frames of 2 mm noise the expected gaps here lie at
    # least 1 mm from the threshold
    assert trials.chosen == chosen
    report = trials.report()
    assert report["rule"] == "shoulders" and report["chosen_ratio"] == chosen
    assert report["mean_shoulder_gap_change_m"]["1.12"] == pytest.approx(change_mm[1.12] * 1e-3, abs=1e-5)


@pytest.mark.parametrize(("seen_2d", "tried"), [(True, {1.12, 1.24}), (False, {0.94, 1.12, 1.24})])
def test_the_shoulder_rule_tries_only_longer_legs_and_without_2d_every_ratio(body, seen_2d, tried):
    trials = ProportionTrials(replace(SHOULDERS, ratios=(0.94, 1.12, 1.24)), body)
    seen = set()
    while trials.chosen is None:
        ratio = trials.next_ratio(seen_2d)
        seen.add(ratio)
        trials.record(ratio, 0.02, 0.02, -0.01, 0.0, seen_2d)
    assert seen == tried and trials.attempts == 3 * len(tried)  # `trials` (3) frames of each, no more


def test_without_2d_features_the_residual_rule_decides_instead(body):
    trials = ProportionTrials(SHOULDERS, body)
    while trials.chosen is None:  # arms hanging high (the shoulder rule: 1.24), the residual best at 1.0
        ratio = trials.next_ratio(seen_2d=False)
        trials.record(ratio, 0.03, 0.02, 0.006, 0.006, seen_2d=False)
    assert not trials.shoulder_rule and trials.chosen == 1.0 and trials.report()["rule"] == "residual"


def test_the_shoulder_rule_counts_no_trial_that_lost_the_person(body):
    trials = ProportionTrials(SHOULDERS, body)
    for _ in range(3 * 3 * 3 - 1):  # every trial lost: no gap, no sample; the search gives up in the end
        assert trials.record(trials.next_ratio(), np.inf, 0.02, float("nan"), 0.001) is None
    assert trials.record(trials.next_ratio(), np.inf, 0.02, float("nan"), 0.001) == 1.0
    assert not trials.own_gaps and all(not v for v in trials.gap_changes.values())


def test_frames_without_a_residual_give_no_sample_and_the_search_gives_up(body):
    trials = ProportionTrials(replace(SETTINGS, start_frames=0), body)
    for _ in range(3 * 3 * 3 - 1):
        assert trials.record(trials.next_ratio(), 0.02, float("nan")) is None
    assert trials.record(trials.next_ratio(), 0.02, float("nan")) == 1.0
    assert not trials.active and all(not v for v in trials.samples.values())


def test_no_search_without_trials_or_legs(body):
    assert not ProportionTrials(Proportions(trials=0), body).active
    assert not ProportionTrials(replace(SETTINGS, groups=("tail",)), body).active


def _thigh_lengths(poses: Path) -> list[float]:
    """Per frame, the thigh's length against the trunk's (the stature is kept: both change)."""
    limbs = [f.record["limbs"] for f in read_pose_sequence(poses).frames]
    return [x["l_upper_leg"]["length_m"] / x["torso"]["length_m"] for x in limbs]


OFF = (("tracker.proportions.trials", "0"),)


@pytest.mark.skipif(not CMU_WALK.is_file(), reason=f"the CMU walk (real motion capture) is not present at {CMU_WALK}")
def test_the_tracker_finds_a_long_legged_subjects_legs(tmp_path):
    log = tmp_path / "cmu.mcap"
    simulate_log(log, SimOptions(bvh_path=CMU_WALK, in_place=True, duration_s=4.0, seed=11, height_m=1.75,
                                 laser_rate_hz=15.0))  # fmt: skip
    plain = track_log(log, tmp_path / "plain", TrackOptions(overrides=OFF))
    # (the first frames as first tracked: `tracker.refine` would write them again with the chosen legs)
    searched = track_log(log, tmp_path / "searched", TrackOptions(overrides=(("tracker.refine.enabled", "false"),)))
    thighs = _thigh_lengths(searched.poses_path)
    # the trials end after 5 + 5 x 4 tracked frames: the legs grew then, and stayed
    assert thighs[-1] > 1.05 * thighs[0], (thighs[0], thighs[-1])
    assert thighs[-1] == pytest.approx(thighs[-20])
    assert _thigh_lengths(plain.poses_path)[-1] == pytest.approx(_thigh_lengths(plain.poses_path)[0])
    error_mm = {name: float(np.nanmean(evaluate(run.poses_path, log).errors_mm))
                for name, run in (("without", plain), ("with", searched))}  # fmt: skip
    assert error_mm["with"] < error_mm["without"], error_mm


def test_a_subject_with_the_default_proportions_keeps_them(tmp_path):
    log = tmp_path / "wave.mcap"
    simulate_log(log, SimOptions(motion="wave", duration_s=3.0, seed=5, laser_rate_hz=15.0))
    searched = track_log(log, tmp_path / "searched", TrackOptions())
    thighs = _thigh_lengths(searched.poses_path)
    assert thighs[-1] == pytest.approx(thighs[0], rel=1e-6)
