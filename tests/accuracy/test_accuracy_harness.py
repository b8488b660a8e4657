"""The evaluation harness (evaluation/run_matrix.py) plans what issue 4 asks for and writes its tables."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def matrix():
    spec = importlib.util.spec_from_file_location("run_matrix", REPO / "evaluation" / "run_matrix.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["run_matrix"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("quick", [False, True])
def test_plan_covers_the_issue(matrix, quick):
    plan = matrix.build_plan(quick=quick, sensors=None, calibrate=False, with_bvh=True)
    again = matrix.build_plan(quick=quick, sensors=None, calibrate=False, with_bvh=True)
    assert plan.logs == again.logs  # deterministic, seeds included
    seeds = [log.seed for log in plan.logs.values() if not log.across]
    assert len(set(seeds)) == len(seeds)
    for log in plan.logs.values():  # a walk across has the noise of the same motion in place
        if log.across:
            assert log.seed == plan.logs[log.name.replace("_across", "")].seed
    motions = {run.log.motion for run in plan.accuracy}
    if not quick:
        assert motions == {"bow", "wave", "walk", "cmu_walk", "cmu_hop", "meredith_walk"}
    for run in plan.accuracy + plan.across:
        log = run.log
        assert 1.575 - 1e-9 <= log.height_m <= 1.925 + 1e-9  # +-10 % of 1.75 m
        assert 0.8 <= log.girth <= 1.2
        assert 2.0 <= log.distance_m <= 4.0
        base = matrix.ALL_MOTIONS[log.motion][1]
        assert abs(log.yaw_deg - base) <= 30.0
    for run in plan.accuracy:  # the issue's matrix: the person faces the robot within +-30 degrees ...
        if run.log.motion != "walk":  # (... but for the built-in walk to and fro across the view)
            assert abs(run.log.yaw_deg) <= 30.0
    if not quick:
        assert {run.log.motion for run in plan.across} == {"cmu_walk_across", "cmu_hop_across",
                                                            "meredith_walk_across"}
    assert [label for label, _ in plan.fusion[:3]] == ["3D only", "2D only", "3D + 2D"]
    assert [run.sensors for _, run in plan.fusion[:3]] == ["tof", "camera", "tof,camera"]
    for fixed, without, with_ in plan.calibration:
        assert fixed.fixed_sizes and not fixed.calibrate
        assert not without.calibrate and not without.fixed_sizes and with_.calibrate and not with_.fixed_sizes
        assert abs(with_.log.height_m / 1.75 - 1) >= 0.1 - 1e-9
    for without, with_ in plan.laser:
        assert "laser" not in without.sensors and "laser" in with_.sensors
    # the walks across: accuracy on the stretch in view, and the whole log besides; the rest stays in view
    assert not any(run.in_view_only for run in plan.accuracy)
    assert all(run.in_view_only and run.log.across for run in plan.across)
    assert {whole.log.name for whole, _ in plan.whole} == {r.log.name for r in plan.across}
    kinds = {e.split(":")[0] for run in plan.recovery for e in run.log.events}
    assert kinds == {"leave", "jump"}
    # every run's log is planned; the 2D-only run starts from the fused run, which is planned too
    keys = {r.key for r in plan.runs(matrix.TABLES)}
    assert all(r.init_from.key in keys for r in plan.runs(matrix.TABLES) if r.init_from)


def test_the_ensemble_option_reaches_the_accuracy_runs_only(matrix, monkeypatch, tmp_path):
    plan = matrix.build_plan(quick=True, sensors=None, calibrate=False, with_bvh=True, ensemble=True)
    assert plan.accuracy and all(run.ensemble and run.tag.endswith("-ensemble") for run in plan.accuracy)
    assert not any(run.ensemble for _, run in plan.fusion) and not any(r.ensemble for r in plan.recovery)
    plain = matrix.build_plan(quick=True, sensors=None, calibrate=False, with_bvh=True)
    assert {r.key for r in plain.accuracy}.isdisjoint(r.key for r in plan.accuracy)  # saved apart
    seen = []
    failed = SimpleNamespace(returncode=1, stderr="stop here", stdout="")
    monkeypatch.setattr(matrix, "_run", lambda args, lines: seen.append(args) or failed)
    result = matrix._track_and_eval(plan.accuracy[0], tmp_path / "x.mcap", tmp_path / "out", tmp_path)
    assert "--ensemble" in seen[0] and "stop here" in result["error"]


def test_simulate_arguments(matrix):
    plan = matrix.build_plan(quick=False, sensors=None, calibrate=False, with_bvh=True)
    args = plan.logs["cmu_walk-A"].simulate_args(Path("x.mcap"))
    assert args[:2] == ["simulate", "--bvh"] and args[2].endswith("cmu_131_01_walk.bvh")
    assert args[3] == "--in-place"  # a treadmill in front of the robot
    assert "--duration" not in args  # the whole file
    assert args[args.index("--yaw") + 1] == "30"
    assert args[-2:] == ["-o", "x.mcap"]
    across = plan.logs["cmu_walk_across-A"].simulate_args(Path("x.mcap"))
    assert "--in-place" not in across and across[across.index("--yaw") + 1] == "120"
    leave = next(r.log for r in plan.recovery if "leave" in r.log.events[0])
    assert "--event" in leave.simulate_args(Path("y.mcap"))


def _fake_eval(mean_mm, n=10, tracked=100.0):
    stats = {"mean_mm": mean_mm, "median_mm": mean_mm, "max_mm": 2 * mean_mm, "within_10cm_pct": 99.0, "n": n}
    joints = ["r_radiocarpal", "l_radiocarpal", "l_knee", "skullbase"]
    return {"poses": "work/tracks/x/y/x.poses.jsonl", "pose_frames": 10, "mean_error_mm": mean_mm,
            "median_error_mm": mean_mm, "max_error_mm": 2 * mean_mm, "within_10cm_pct": 99.0, "tracked_pct": tracked,
            "per_joint": {j: dict(stats) for j in joints},
            "per_group": {g: dict(stats) for g in ("torso/head", "arms", "legs")}}


def test_tables_from_fake_results(matrix, tmp_path):
    plan = matrix.build_plan(quick=False, sensors=None, calibrate=False, with_bvh=True)
    results = {}
    for k, run in enumerate(plan.runs(matrix.TABLES)):
        in_view = {**_fake_eval(30.0 + k), "all_frames": 12, "out_of_view_frames": 2, "out_of_view_lost_pct": 50.0}
        results[run.key] = {"run": run, "eval": _fake_eval(30.0 + k), "in_view": in_view, "warnings": [],
                            "commands": [], "header": {"stature_m": 1.75, "torso_half_width_m": 0.17,
                                                       "calibration": None}}
        if run.log.events:
            results[run.key]["recovery"] = [{"event": "leave", "event_start_s": 1.0, "reference_s": 2.0,
                                             "frames_lost": 3, "lost_detected": True, "first_lost_s": 1.2,
                                             "reinitialised_s": 2.1, "recovered_s": 2.4, "recovery_s": 0.4,
                                             "error_after_mm": 40.0, "error_at_1s_mm": 35.0}]
    path = matrix.write_results(plan, results, matrix.TABLES, tmp_path, [], ["$ voodoo simulate ..."])
    text = path.read_text()
    for title in ("## Accuracy per log", "## Fusion", "## Laser", "## Shape calibration", "## Recovery",
                  "| mean joint error |", "3D only", "2D only", "3D + 2D", "| cmu_walk_across-B | 10 / 12 |",
                  "### Walking across the view"):
        assert title in text
    for name in matrix.TABLES:
        rows = (tmp_path / f"{name}.csv").read_text().splitlines()
        assert len(rows) >= 2


def test_laser_table_covers_the_matrix_and_pools_the_leg_errors(matrix):
    """Every accuracy log gets a with/without laser pair; the summary pools the leg estimates by their count."""
    plan = matrix.build_plan(quick=False, sensors=None, calibrate=False, with_bvh=True)
    assert [without.log.name for without, _ in plan.laser] == [run.log.name for run in plan.accuracy]
    results = {}
    for k, (without, with_) in enumerate(plan.laser):
        n = 30 if k == 0 else 10  # the first log has three times the leg estimates of the others
        legs_without, legs_with = (100.0, 70.0) if k == 0 else (50.0, 55.0)
        for run, legs in ((without, legs_without), (with_, legs_with)):
            ev = _fake_eval(40.0, n=n)
            ev["per_group"]["legs"] = {**ev["per_group"]["legs"], "mean_mm": legs, "n": n}
            results[run.key] = {"in_view": ev}
    _, lines, rows = matrix.laser_table(plan, results)
    assert len(rows) == len(plan.laser) and rows[0][3] == -30.0  # legs change %
    others = len(plan.laser) - 1
    assert f"lower with the laser on 1 of {len(plan.laser)} logs" in lines[1]
    mean_without = (100.0 + 50.0 * others) / len(plan.laser)
    mean_with = (70.0 + 55.0 * others) / len(plan.laser)
    pooled_without = (100.0 * 30 + 50.0 * 10 * others) / (30 + 10 * others)
    pooled_with = (70.0 * 30 + 55.0 * 10 * others) / (30 + 10 * others)
    assert f"{mean_without:.1f} mm without, {mean_with:.1f} mm with" in lines[2]
    assert f"{pooled_without:.1f} -> {pooled_with:.1f} mm" in lines[2]


def test_the_overall_figures_pool_the_error_without_constant_offsets(matrix):
    plan = matrix.build_plan(quick=True, sensors=None, calibrate=False, with_bvh=True)
    runs = plan.accuracy[:2]
    results = {}
    for run, mean, n, steady in zip(runs, (30.0, 40.0), (10, 30), (20.0, 25.0)):
        ev = {**_fake_eval(mean, n=n), "constant_offsets": {"mean_error_without_offsets_mm": steady}}
        in_view = {**_fake_eval(mean, n=n), "all_frames": 10, "out_of_view_frames": 0, "out_of_view_lost_pct": None}
        results[run.key] = {"eval": ev, "in_view": in_view}
    text = "\n".join(matrix._overall_lines(runs, results))
    # weighted by joint estimates: (20 x 40 + 25 x 120) / 160
    assert "in view or not: 37.5 mm mean (23.8 mm without each log's constant offset per joint)." in text
    del results[runs[1].key]["eval"]["constant_offsets"]  # an eval from before the offsets: no figure
    assert "without each log's constant offset" not in "\n".join(matrix._overall_lines(runs, results))
