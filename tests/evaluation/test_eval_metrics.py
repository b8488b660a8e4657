"""`voodoo eval`: exact errors on constructed poses and truth, truth file formats, matching, errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from voodoo_eval_testlib import (
    JOINT_NAMES,
    STANDING,
    truth_objects,
    write_poses,
    write_truth_jsonl,
    write_truth_log,
)

from voodoo_cli.errors import ConfigError, InputError, LogFormatError
from voodoo_cli.evaluation import evaluate, read_truth, run_eval
from voodoo_cli.evaluation.metrics import joint_group, match_by_time

PERIOD = 66_666_667
T0 = 1_700_000_000_000_000_000


def stamps(n, offset=0):
    return [T0 + i * PERIOD + offset for i in range(n)]


def moving(n, seed=0):
    """n frames of the standing pose, swaying a little (so frames differ)."""
    rng = np.random.default_rng(seed)
    frames = []
    for _ in range(n):
        d = rng.normal(0, 0.05, 3)
        frames.append({k: tuple(np.add(v, d)) for k, v in STANDING.items()})
    return frames


def shifted(frames, by_m, joints=None):
    return [{k: tuple(np.add(v, by_m if joints is None or k in joints else 0.0)) for k, v in f.items()} for f in frames]


def test_every_joint_shifted_by_30mm(tmp_path):
    truth = moving(10)
    poses = write_poses(tmp_path / "p.poses.jsonl", stamps(10), shifted(truth, (0.0, 0.018, 0.024)))  # |d| = 30 mm
    truth_path = write_truth_jsonl(tmp_path / "t.jsonl", truth_objects(stamps(10, offset=1_000_000), truth))
    report = evaluate(poses, truth_path)
    assert report.n_matched == 10 and report.unmatched_frames == () and report.n_unmatched_truth == 0
    assert round(report.mean_error_mm, 3) == 30.000
    assert report.overall.max_mm == pytest.approx(30.0, abs=1e-3)  # positions are stored to 1 µm
    assert report.within_10cm_pct == 100.0 and report.tracked_pct == 100.0
    assert set(report.per_joint) == set(JOINT_NAMES)
    assert all(s.mean_mm == pytest.approx(30.0, abs=1e-3) for s in report.per_joint.values())
    assert np.allclose(report.deltas_mm[..., 1], 18.0, atol=1e-3)
    assert report.tolerance_ns == PERIOD // 2


def test_within_10cm_percentage_and_groups_are_exact(tmp_path):
    truth = moving(8, seed=1)
    arms = ["l_elbow", "r_elbow", "l_radiocarpal"]  # 3 of 15 joints 150 mm off, the others 20 mm
    estimate = shifted(shifted(truth, (0.02, 0.0, 0.0)), (0.13, 0.0, 0.0), arms)
    poses = write_poses(tmp_path / "p.poses.jsonl", stamps(8), estimate, statuses=["lost", *["tracking"] * 7])
    truth_path = write_truth_jsonl(tmp_path / "t.jsonl", truth_objects(stamps(8), truth))
    report = evaluate(poses, truth_path)
    assert report.within_10cm_pct == pytest.approx(100.0 * 12 / 15)
    assert report.mean_error_mm == pytest.approx((12 * 20 + 3 * 150) / 15, abs=1e-3)
    assert report.per_group["legs"].mean_mm == pytest.approx(20.0, abs=1e-3)
    n_arm_joints = sum(joint_group(n) == "arms" for n in JOINT_NAMES)
    assert report.per_group["arms"].mean_mm == pytest.approx((3 * 150 + (n_arm_joints - 3) * 20) / n_arm_joints,
                                                             abs=1e-3)
    assert report.tracked_pct == pytest.approx(87.5)
    assert report.worst_frames[0].worst_error_mm == pytest.approx(150.0, abs=1e-3)


def test_unmatched_frames_and_joint_subset(tmp_path):
    truth = moving(6, seed=2)
    poses = write_poses(tmp_path / "p.poses.jsonl", stamps(6), shifted(truth, (0.0, 0.0, 0.05)))
    # truth for frames 0..3 only, frame 2's stamp off by 40 ms (> half a period): 2, 4, 5 unmatched
    objects = truth_objects(stamps(4), truth[:4])
    objects[2]["timestamp_ns"] += 40_000_000
    truth_path = write_truth_jsonl(tmp_path / "t.jsonl", objects)
    report = evaluate(poses, truth_path, joints=["l_knee", "skullbase"])
    assert report.joints == ("l_knee", "skullbase")
    assert report.n_matched == 3 and report.unmatched_frames == (2, 4, 5) and report.n_unmatched_truth == 1
    assert report.mean_error_mm == pytest.approx(50.0, abs=1e-3)
    loose = evaluate(poses, truth_path, tolerance_ns=45_000_000)
    assert loose.unmatched_frames == (4, 5)
    with pytest.raises(ConfigError, match="nose"):
        evaluate(poses, truth_path, joints=["nose"])


def test_match_by_time_picks_nearest_within_tolerance():
    truth = np.array([0, 100, 200, 300])
    assert match_by_time(np.array([-10, 40, 60, 149, 151, 420]), truth, 50).tolist() == [0, 0, 1, 1, 2, -1]


def test_frame_id_mismatch_and_no_overlap(tmp_path):
    truth = moving(3)
    poses = write_poses(tmp_path / "p.poses.jsonl", stamps(3), truth, frame_id="base_link")
    other = write_truth_jsonl(tmp_path / "t.jsonl", truth_objects(stamps(3), truth, frame_id="map"))
    with pytest.raises(InputError, match=r"t\.jsonl.*'map'.*'base_link'"):
        evaluate(poses, other)
    late = write_truth_jsonl(tmp_path / "late.jsonl", truth_objects(stamps(3, offset=10**12), truth))
    with pytest.raises(InputError, match="no pose frame"):
        evaluate(poses, late)


def test_truth_formats_read_the_same(tmp_path):
    truth = moving(4, seed=5)
    objects = truth_objects(stamps(4), truth)
    jsonl = write_truth_jsonl(tmp_path / "t.jsonl", objects)
    array = tmp_path / "t.json"
    array.write_text(json.dumps(objects))
    log = write_truth_log(tmp_path / "t.mcap", objects)
    csv_path = tmp_path / "t.csv"
    rows = [{"t_ns": o["timestamp_ns"], "joint": j, "x": x, "y": y, "z": z, "frame_id": "base_link"}
            for o in objects for j, (x, y, z) in o["joints"].items()]  # fmt: skip
    pd.DataFrame(rows).to_csv(csv_path, index=False)
    bare_csv = tmp_path / "bare.csv"
    pd.DataFrame(rows).drop(columns=["frame_id"]).to_csv(bare_csv, index=False)
    read = {p.name: read_truth(p) for p in (jsonl, array, log, csv_path, bare_csv)}
    reference = read["t.jsonl"]
    assert [f.stamp_ns for f in reference] == stamps(4)
    for name, frames in read.items():
        assert [f.stamp_ns for f in frames] == stamps(4), name
        for a, b in zip(frames, reference):
            assert a.joints_xyz.keys() == b.joints_xyz.keys()
            assert np.allclose([a.joints_xyz[k] for k in b.joints_xyz], [b.joints_xyz[k] for k in b.joints_xyz])
    assert read["bare.csv"][0].frame_id == "" and read["t.mcap"][0].frame_id == "base_link"
    poses = write_poses(tmp_path / "p.poses.jsonl", stamps(4), truth)
    assert evaluate(poses, bare_csv).mean_error_mm == pytest.approx(0.0, abs=1e-3)  # frame assumed the same


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("a.jsonl", '{"timestamp_ns": 1, "joints": {"l_knee": [1, 2]}}\n', r"line 1: joint 'l_knee'"),
        ("b.jsonl", '{"timestamp_ns": 1, "joints": {}}\nnot json\n', "line 2 is not JSON"),
        ("c.json", '[{"t_ns": "soon", "joints": {}}]', "array item 1: 'timestamp_ns' must be an integer"),
        ("d.csv", "t_ns,joint,x,y\n1,a,0,0\n", "missing column z"),
        ("e.csv", "t_ns,joint,x,y,z\n1,a,0,zero,0\n", "line 2"),
        ("f.txt", "", "empty"),
        ("g.mcap", "\x89MCAP0\r\n garbage", "MCAP"),
    ],
)
def test_bad_truth_files(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(content.encode("latin-1"))
    with pytest.raises(InputError, match=message):
        read_truth(path)


def test_a_log_cut_short_gives_the_truth_before_the_cut(tmp_path):
    """A simulated log cut mid-file (a recorder killed, a cut download) has no summary: its truth is read
    record by record up to the cut, as `voodoo track` reads its sensor data (before, the whole file was
    refused as "not a readable MCAP log"); a file cut before any truth is still refused in one line."""
    from mcap.writer import Writer

    path = tmp_path / "truth.mcap"
    stamps = [T0 + i * PERIOD for i in range(60)]
    objects = truth_objects(stamps, [STANDING] * 60)
    with open(path, "wb") as handle:
        writer = Writer(handle, chunk_size=4096)  # many chunks, as a real log has
        writer.start(profile="", library="voodoo-tests")
        schema = writer.register_schema(name="voodoo.GroundTruth", encoding="jsonschema", data=b"{}")
        channel = writer.register_channel(topic="/voodoo/ground_truth", message_encoding="json", schema_id=schema)
        for obj in objects:
            t = int(obj["timestamp_ns"])
            writer.add_message(channel, log_time=t, publish_time=t, data=json.dumps(obj).encode())
        writer.finish()
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    frames = read_truth(cut)
    assert 20 <= len(frames) < 60
    assert [f.stamp_ns for f in frames] == stamps[: len(frames)]
    assert frames[-1].joints_xyz["l_knee"] == pytest.approx(STANDING["l_knee"])
    cut.write_bytes(data[:200])
    with pytest.raises(LogFormatError, match=r"not a readable MCAP log.*truncated"):
        read_truth(cut)


def test_log_without_truth_channel(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "empty.mcap"
    with open(path, "wb") as handle:
        writer = Writer(handle)
        writer.start()
        writer.finish()
    with pytest.raises(InputError, match="no ground truth"):
        read_truth(path)


def test_files_and_command_line(tmp_path):
    truth = moving(12, seed=7)
    poses = write_poses(tmp_path / "run" / "wave.poses.jsonl", stamps(12), shifted(truth, (0.03, 0.0, 0.0)))
    log = write_truth_log(tmp_path / "wave.mcap", truth_objects(stamps(12), truth))
    report = run_eval(poses, log)
    assert {p.split("/")[-1] for p in report.files} == {"wave.joint_errors.csv", "wave.joint_errors.png",
                                                         "wave.eval.json"}
    table = pd.read_csv(tmp_path / "run" / "wave.joint_errors.csv")
    assert len(table) == 12 * len(JOINT_NAMES)
    assert list(table.columns[:6]) == ["frame", "t_ns", "truth_t_ns", "status", "joint", "group"]
    assert np.allclose(table["error_mm"], 30.0, atol=1e-3) and np.allclose(table["dx_mm"], 30.0, atol=1e-3)
    assert (tmp_path / "run" / "wave.joint_errors.png").read_bytes()[:4] == b"\x89PNG"

    run = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "eval", str(poses), "--truth", str(log), "-o", str(tmp_path / "e"),
         "--format", "json", "--joints", "l_elbow,r_knee"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    data = json.loads(run.stdout)
    assert data["joints"] == ["l_elbow", "r_knee"] and data["mean_error_mm"] == pytest.approx(30.0, abs=1e-3)
    assert data["matched_frames"] == 12 and data["within_10cm_pct"] == 100.0
    assert (tmp_path / "e" / "wave.eval.json").is_file()
    text = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "eval", str(poses), "--truth", str(log), "-o", str(tmp_path / "e")],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert text.returncode == 0 and "mean joint error 30.0 mm" in text.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "eval", str(poses), "--truth", str(tmp_path / "none.jsonl")],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert bad.returncode == 3 and "none.jsonl" in bad.stderr and "Traceback" not in bad.stderr


def _turned(joints, yaw, about):
    """The joints turned by `yaw` (rad) about the vertical line through `about` (the fixture's up is -y)."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])  # about y
    return {k: tuple(R @ (np.asarray(v) - about) + about) for k, v in joints.items()}


def test_a_constant_offset_in_the_body_frame_is_found_as_the_person_turns(tmp_path):
    """Every estimate 20 mm in front of, 10 mm right of and 15 mm above its true joint, in the turning
    person's own frame: the offset is found exactly, and nothing is left once it is taken away."""
    about = np.asarray(STANDING["humanoid_root"])
    truth, estimate = [], []
    for i in range(12):
        yaw = np.deg2rad(15.0 * i)
        frame = _turned(STANDING, yaw, about)
        hips = np.subtract(frame["l_hip"], frame["r_hip"])
        left = hips / np.linalg.norm(hips)
        up = np.array([0.0, -1.0, 0.0])
        forward = np.cross(left, up)
        d = 0.020 * forward - 0.010 * left + 0.015 * up
        truth.append(frame)
        estimate.append({k: tuple(np.add(v, d)) for k, v in frame.items()})
    poses = write_poses(tmp_path / "p.poses.jsonl", stamps(12), estimate)
    report = evaluate(poses, write_truth_jsonl(tmp_path / "t.jsonl", truth_objects(stamps(12), truth)))
    off = report.offsets
    assert off.frame == "body" and off.axes == ("forward", "left", "up")
    for name in JOINT_NAMES:
        assert off.offset_mm[name] == pytest.approx((20.0, -10.0, 15.0), abs=0.01)
        assert off.without_offset_mm[name] == pytest.approx(0.0, abs=0.01)
    assert report.mean_error_mm == pytest.approx(np.sqrt(20**2 + 10**2 + 15**2), abs=0.01)
    assert off.mean_without_offset_mm == pytest.approx(0.0, abs=0.01)
    data = json.loads(report.to_json())["constant_offsets"]
    assert data["frame"] == "body"
    assert data["per_joint"]["l_elbow"]["offset_mm"] == pytest.approx([20, -10, 15], abs=0.01)
    assert "without each joint's constant offset (body frame: forward, left, up): 0.0 mm" in report.to_text()


def test_what_varies_is_left_once_the_offsets_are_taken_away(tmp_path):
    """A seeded jitter on top of a constant shift: the error without the offsets is the jitter's alone,
    below the error with them."""
    rng = np.random.default_rng(11)
    truth = moving(40, seed=3)
    estimate = [{k: tuple(np.add(v, (0.03, 0.0, 0.0)) + rng.normal(0.0, 0.01, 3)) for k, v in f.items()} for f in truth]
    report = evaluate(write_poses(tmp_path / "p.poses.jsonl", stamps(40), estimate),
                      write_truth_jsonl(tmp_path / "t.jsonl", truth_objects(stamps(40), truth)))  # fmt: skip
    jitter = np.linalg.norm(report.deltas_mm - report.deltas_mm.mean(axis=0), axis=2).mean()
    assert report.offsets.mean_without_offset_mm == pytest.approx(jitter, rel=1e-6)
    assert report.offsets.mean_without_offset_mm < 20.0 < report.mean_error_mm


def test_without_the_hips_the_offsets_stay_in_the_poses_frame(tmp_path):
    truth = [{k: v for k, v in f.items() if k not in ("l_hip", "r_hip")} for f in moving(6)]
    poses = write_poses(tmp_path / "p.poses.jsonl", stamps(6), shifted(moving(6), (0.0, 0.018, 0.024)))
    report = evaluate(poses, write_truth_jsonl(tmp_path / "t.jsonl", truth_objects(stamps(6), truth)))
    assert report.offsets.frame == "base_link" and report.offsets.axes == ("x", "y", "z")
    assert report.offsets.offset_mm["l_elbow"] == pytest.approx((0.0, 18.0, 24.0), abs=0.01)
