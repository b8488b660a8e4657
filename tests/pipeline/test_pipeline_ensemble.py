"""The ensemble (pipeline_ensemble.py): which member's fit each frame takes, the merge of members whose
start refiners release frames at different times, the members' settings, and the whole pipeline with
stand-in trackers that say in their settings where they put the model and how well it fits."""

from __future__ import annotations

import json
import subprocess
import sys
from types import SimpleNamespace

import pytest

from voodoo_cli.errors import ConfigError
from voodoo_cli.outputs.poses import read_pose_sequence
from voodoo_cli.pipeline import track_log
from voodoo_cli.pipeline_config import TrackOptions, parse_overrides
from voodoo_cli.pipeline_ensemble import FrameMerger, member_settings, pick_member
from voodoo_cli.tracking import load_settings


def _result(residual_m, status="tracking"):
    return SimpleNamespace(residual_m=residual_m, status=status)


def test_the_lowest_residual_not_lost_is_picked():
    assert pick_member([_result(0.02), _result(0.01), _result(0.03)]) == 1
    assert pick_member([_result(0.02), _result(0.001, "lost")]) == 0  # a lost fit is never taken
    assert pick_member([_result(float("nan")), _result(0.05)]) == 1  # no residual: no evidence for it
    assert pick_member([_result(0.01), _result(0.01)]) == 0  # a tie: the run's own tracker
    assert pick_member([_result(0.01, "lost"), _result(0.02, "lost")]) == 0
    assert pick_member([_result(0.02, "reinitialised"), _result(0.01, "lost")]) == 0


def _held(index, residual_m):
    return SimpleNamespace(index=index, result=_result(residual_m))


def test_frames_are_written_in_read_order_once_every_member_has_finished_them():
    merger = FrameMerger(2)
    for i in range(3):
        merger.read(i)
        merger.finished(1, _held(i, 0.02 if i == 1 else 0.005))  # the second member writes as it goes
    assert list(merger.ready()) == []  # the first still holds its start
    merger.finished(0, _held(0, 0.01))
    merger.finished(0, _held(2, 0.01))
    out = list(merger.ready())
    assert [(h.index, h.result.residual_m) for h in out] == [(0, 0.005)]  # frame 1 waits for the first member
    merger.finished(0, _held(1, 0.01))
    out = list(merger.ready())
    assert [(h.index, h.result.residual_m) for h in out] == [(1, 0.01), (2, 0.005)]
    assert merger.picked == [1, 2]
    assert list(merger.ready()) == []


def test_each_member_is_the_run_s_settings_with_its_overrides():
    settings = load_settings()
    assert member_settings(settings) == [settings]  # shipped: off
    on = settings.replace({"ensemble.enabled": True, "ensemble.members": [{"joints.max_gap_m": 0.05},
                                                                          {"ensemble.enabled": True}]})
    members = member_settings(on)
    assert len(members) == 3
    assert [m.joints.max_gap_m for m in members] == [0.0, 0.05, 0.0]
    assert not any(m.ensemble.enabled for m in members)  # a member is one tracker
    assert members[0].icp == members[1].icp == on.icp
    with pytest.raises(ConfigError, match="max_gap_m"):
        member_settings(settings.replace({"ensemble.enabled": True, "ensemble.members": [{"joints.max_gap_m": -1}]}))
    alone = settings.replace({"ensemble.enabled": True, "ensemble.members": []})
    assert member_settings(alone) == [alone]  # no further member: the run's tracker alone


def test_the_shipped_members_are_valid_tracker_settings():
    members = member_settings(load_settings(overrides={"ensemble": {"enabled": True}}))
    assert len(members) == 3
    assert members[1].joints.max_gap_m > 0 and set(members[1].joints.gap_limbs) == {
        "l_upper_arm", "r_upper_arm", "l_lower_arm", "r_lower_arm"}  # fmt: skip
    assert members[2].joints.posture_relax < members[0].joints.posture_relax


def test_the_pipeline_writes_each_frame_from_the_member_that_fits_it_best(fakes, tmp_path):
    log = fakes.write_fake_log(tmp_path / "walk.mcap", frames=5)
    members = [{"y_m": 1.0, "residuals_m": [0.005, 0.005, 0.02, 0.02, 0.005]},
               {"y_m": 2.0, "residuals_m": [0.02, 0.02, 0.02, 0.001, 0.02]}]  # fmt: skip
    overrides = parse_overrides(["tracker.residuals_m=[0.01, 0.01, 0.01, 0.01, 0.01]",
                                 f"tracker.ensemble.members={json.dumps(members)}"])  # fmt: skip
    report = track_log(log, tmp_path / "out", TrackOptions(ensemble=True, overrides=overrides))
    assert report.status == "tracked" and report.frames == 5
    assert report.ensemble_picks == (2, 2, 1)
    assert "ensemble of 3: frames from each 2/2/1" in report.summary()
    poses = read_pose_sequence(report.poses_path)
    # frame 1 is lost in every member (the stand-in loses its second frame): the run's own tracker's
    assert [round(f.joints_xyz["skullbase"][1], 3) for f in poses.frames] == [1.0, 0.0, 0.0, 2.0, 1.0]
    assert poses.header["run"]["ensemble"] is True
    single = track_log(log, tmp_path / "single", TrackOptions(overrides=overrides))
    assert single.ensemble_picks == () and "ensemble" not in single.summary()


@pytest.fixture(scope="module")
def short_walk(tmp_path_factory):
    """A generated 1.5 s walk, seen at 30 degrees: (log, root folder)."""
    from voodoo_cli.sim import SimOptions, simulate_log

    root = tmp_path_factory.mktemp("ensemble")
    log = root / "walk.mcap"
    simulate_log(log, SimOptions(motion="walk", duration_s=1.5, yaw_deg=30.0, seed=7, laser_rate_hz=15.0))
    return log, root


def test_voodoo_track_ensemble_never_writes_a_worse_fit_than_its_own_tracker(short_walk):
    log, root = short_walk
    runs = {}
    for name, extra in (("single", []), ("ensemble", ["--ensemble"])):
        done = subprocess.run([sys.executable, "-m", "voodoo_cli.cli", "track", str(log), "-o", str(root / name),
                               "--sensors", "tof,camera,laser", *extra],
                              capture_output=True, text=True, timeout=300)  # fmt: skip
        assert done.returncode == 0, done.stderr
        runs[name] = (done.stdout + done.stderr, read_pose_sequence(root / name / "walk.poses.jsonl"))
    text, ensemble = runs["ensemble"]
    _, single = runs["single"]
    assert "ensemble of 3: frames from each" in text and "ensemble of" not in runs["single"][0]
    assert ensemble.header["run"]["ensemble"] is True and single.header["run"]["ensemble"] is False
    assert ensemble.header["tracker_settings"]["ensemble"]["enabled"] is True
    assert len(ensemble.frames) == len(single.frames) > 0
    # the first member is the single run's tracker, so no frame of the ensemble fits worse than it
    residuals = [(a.index, a.record["residual_m"], b.record["residual_m"])
                 for a, b in zip(ensemble.frames, single.frames) if a.status != "lost" and b.status != "lost"]
    assert residuals
    worse = [r for r in residuals if r[1] > r[2] + 1e-9]
    assert not worse
