"""The pipeline's own behaviour, with fake ingest/sensors/tracker: files, atomicity, reruns, batches."""

from __future__ import annotations

import json
import os

import pytest

from voodoo_cli.batch import track_logs
from voodoo_cli.errors import EXIT_BAD_CONFIG, EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_OK, EXIT_SOME_FAILED, ConfigError
from voodoo_cli.outputs.poses import read_pose_sequence
from voodoo_cli.outputs.timing import STEPS_COLUMNS, TIMING_COLUMNS, read_steps_csv, read_table_records, read_timing_csv
from voodoo_cli.pipeline import output_paths, track_log
from voodoo_cli.pipeline_config import TrackOptions, parse_overrides


def _files(folder):
    return sorted(p.name for p in folder.iterdir()) if folder.exists() else []


def test_one_log_writes_three_complete_files(fakes, tmp_path):
    log = fakes.write_fake_log(tmp_path / "wave.mcap", frames=5)
    report = track_log(log, tmp_path / "out", TrackOptions())
    assert report.status == "tracked" and report.exit_code == EXIT_OK
    assert report.frames == 5 and report.tracked_frames == 4  # the fake loses frame 1
    assert report.mean_icp_steps == pytest.approx(3)
    assert _files(tmp_path / "out") == ["wave.poses.jsonl", "wave.steps.csv", "wave.timing.csv"]

    poses = read_pose_sequence(tmp_path / "out" / "wave.poses.jsonl")
    assert poses.header["frame_id"] == "base_link"
    assert poses.header["sensors"] == {"tof": "/tof/points", "camera": None, "laser": "/scan"}
    assert poses.header["tracker_settings"] == {"max_icp_steps": 3}
    assert poses.header["sensor_settings"]["format"] == "voodoo-sensor-settings"
    assert len(poses.header["run"]["settings_sha256"]) == 64
    assert [f.index for f in poses.frames] == [0, 1, 2, 3, 4]
    for frame in poses.frames:
        assert set(frame.joints_xyz) == set(poses.joint_names)
        assert frame.record["measurements"] == {"tof": 50 + frame.index, "laser": 7}

    timing = read_table_records(tmp_path / "out" / "wave.timing.csv", "timing")
    assert [r["frame"] for r in timing] == [0, 1, 2, 3, 4]
    assert timing[0]["n_tof"] == 50 and timing[0]["n_laser"] == 7 and timing[0]["n_camera_features"] == 0
    assert timing[1]["status"] == "lost"
    assert all(r["s_total"] >= 2e-3 for r in timing)  # tracker total plus s_measurements
    steps = read_table_records(tmp_path / "out" / "wave.steps.csv", "steps")
    assert len(steps) == 15 and steps[0]["s_step"] == pytest.approx(4e-4)
    assert tuple(read_timing_csv(tmp_path / "out" / "wave.timing.csv").columns) == TIMING_COLUMNS
    assert tuple(read_steps_csv(tmp_path / "out" / "wave.steps.csv").columns) == STEPS_COLUMNS


def test_a_crash_midway_leaves_no_file_at_all(fakes, tmp_path):
    log = fakes.write_fake_log(tmp_path / "crash.mcap", frames=6, crash_at=3)
    report = track_log(log, tmp_path / "out", TrackOptions())
    assert report.status == "failed" and report.exit_code == EXIT_INTERNAL
    assert "fake crash at frame 3" in report.error and report.traceback
    assert _files(tmp_path / "out") == []


def test_ctrl_c_midway_leaves_no_file_and_keeps_earlier_outputs(fakes, tmp_path, monkeypatch):
    log = fakes.write_fake_log(tmp_path / "wave.mcap", frames=4)
    out = tmp_path / "out"
    track_log(log, out, TrackOptions())
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupt(frame, settings, sensors):
        if frame.index == 2:
            raise KeyboardInterrupt
        return fakes.fake_build_measurements(frame, settings, sensors)

    import voodoo_cli.pipeline as pipeline

    monkeypatch.setattr(pipeline, "_build_measurements", interrupt)
    with pytest.raises(KeyboardInterrupt):
        track_log(log, out, TrackOptions(force=True))
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no .partial, old files intact


def test_truncated_log_keeps_what_was_read_and_exits_3(fakes, tmp_path):
    log = fakes.write_fake_log(tmp_path / "cut.mcap", frames=6, truncate_at=3)
    report = track_log(log, tmp_path / "out", TrackOptions())
    assert report.status == "truncated" and report.exit_code == EXIT_BAD_INPUT
    assert any("truncated after frame 2" in w for w in report.warnings)
    assert len(read_pose_sequence(tmp_path / "out" / "cut.poses.jsonl").frames) == 3
    assert len(read_table_records(tmp_path / "out" / "cut.timing.csv", "timing")) == 3


def test_rerun_skips_complete_outputs_force_and_new_settings_redo(fakes, tmp_path):
    log = fakes.write_fake_log(tmp_path / "wave.mcap", frames=3)
    out = tmp_path / "out"
    assert track_log(log, out, TrackOptions()).status == "tracked"
    stamps = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert track_log(log, out, TrackOptions()).status == "skipped"
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == stamps
    assert track_log(log, out, TrackOptions(force=True)).status == "tracked"
    changed = TrackOptions(overrides=parse_overrides(["tracker.max_icp_steps=2"]))
    assert track_log(log, out, changed).status == "tracked"
    assert read_pose_sequence(out / "wave.poses.jsonl").header["tracker_settings"] == {"max_icp_steps": 2}
    assert track_log(log, out, changed).status == "skipped"
    # An incomplete set (a report deleted) is redone.
    (out / "wave.steps.csv").unlink()
    assert track_log(log, out, changed).status == "tracked"


def test_bad_logs_are_one_failed_report_each(fakes, tmp_path):
    (tmp_path / "text.mcap").write_text("hello")
    fakes.write_fake_log(tmp_path / "empty.mcap", frames=0)
    for name, expected in (("missing.mcap", "no such file"), ("text.mcap", "not an MCAP"), ("empty.mcap", "no depth")):
        report = track_log(tmp_path / name, tmp_path / "out", TrackOptions())
        assert report.status == "failed" and report.exit_code == EXIT_BAD_INPUT
        assert name in report.error and expected in report.error
    assert _files(tmp_path / "out") == []


@pytest.mark.parametrize("jobs", [1, 2])
def test_batch_with_one_bad_log_exits_6_and_writes_the_good_one(fakes, tmp_path, jobs):
    good = fakes.write_fake_log(tmp_path / "good.mcap", frames=3)
    bad = tmp_path / "bad.mcap"
    bad.write_text("not a log")
    report = track_logs([bad, good], tmp_path / "out", TrackOptions(jobs=jobs))
    assert [r.status for r in report.logs] == ["failed", "tracked"]
    assert report.exit_code == EXIT_SOME_FAILED
    assert all(p.is_file() for p in output_paths(good, tmp_path / "out").all())
    only_bad = track_logs([bad], tmp_path / "out", TrackOptions(jobs=jobs))
    assert only_bad.exit_code == EXIT_BAD_INPUT


def test_batch_on_a_dask_local_cluster(fakes, tmp_path):
    distributed = pytest.importorskip("distributed", reason="Dask distributed is an optional extra (voodoo[dask])")
    logs = [fakes.write_fake_log(tmp_path / f"log{i}.mcap", frames=2 + i) for i in range(3)]
    with distributed.LocalCluster(
        processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None
    ) as cluster:
        report = track_logs(logs, tmp_path / "out", TrackOptions(scheduler=cluster.scheduler_address))
    assert report.exit_code == EXIT_OK
    assert [r.frames for r in report.logs] == [2, 3, 4]
    assert len(_files(tmp_path / "out")) == 9


def test_colliding_output_names_and_bad_settings_fail_before_any_work(fakes, tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = fakes.write_fake_log(tmp_path / "a" / "x.mcap")
    b = fakes.write_fake_log(tmp_path / "b" / "x.mcap")
    with pytest.raises(ConfigError, match="would both write"):
        track_logs([a, b], tmp_path / "out", TrackOptions())
    with pytest.raises(ConfigError, match="max_icp_steps") as info:
        track_logs([a], tmp_path / "out", TrackOptions(overrides=parse_overrides(["tracker.max_icp_steps=0"])))
    assert info.value.exit_code == EXIT_BAD_CONFIG
    assert _files(tmp_path / "out") == []


def test_config_file_json_and_toml_sections_and_set_overrides(fakes, tmp_path):
    log = fakes.write_fake_log(tmp_path / "wave.mcap", frames=2)
    toml = tmp_path / "c.toml"
    toml.write_text('[tracker]\nmax_icp_steps = 4\n\n[sensors.weights]\nlaser = 3.5\n')
    out = tmp_path / "out"
    track_log(log, out, TrackOptions(config=toml, overrides=parse_overrides(["sensors.weights.face=25"])))
    header = read_pose_sequence(out / "wave.poses.jsonl").header
    assert header["tracker_settings"] == {"max_icp_steps": 4}
    assert header["sensor_settings"]["weights"]["laser"] == 3.5
    assert header["sensor_settings"]["weights"]["face"] == 25
    bad = tmp_path / "c.json"
    bad.write_text(json.dumps({"sensors": {"weights": {"laser": -1}}}))
    with pytest.raises(ConfigError, match=r"c\.json"):
        track_log(log, out, TrackOptions(config=bad))
    bad.write_text(json.dumps({"trackr": {}}))
    with pytest.raises(ConfigError, match="unknown config section"):
        track_log(log, out, TrackOptions(config=bad))
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        parse_overrides(["max_icp_steps=3"])


def test_init_from_a_poses_file_reaches_the_first_frame_only(fakes, tmp_path, monkeypatch):
    log = fakes.write_fake_log(tmp_path / "wave.mcap", frames=3)
    track_log(log, tmp_path / "first", TrackOptions())
    seen = []

    class Recording(fakes.FakeTracker):
        def track(self, stamp_ns, measurements, init=None):
            seen.append(None if init is None else sorted(init))
            return super().track(stamp_ns, measurements, init)

    import voodoo_cli.pipeline as pipeline

    monkeypatch.setattr(pipeline, "_make_tracker", lambda body, settings, up, clock: Recording(body, settings))
    init = f"{tmp_path / 'first' / 'wave.poses.jsonl'}:2"
    report = track_log(log, tmp_path / "second", TrackOptions(init=init))
    assert report.status == "tracked"
    assert seen == [["head", "torso"], None, None]
    with pytest.raises(Exception, match="no frame 9"):
        track_log(log, tmp_path / "third", TrackOptions(init=f"{tmp_path / 'first' / 'wave.poses.jsonl'}:9"))


def test_window_and_sensor_options_reach_the_run(fakes, tmp_path):
    log = fakes.write_fake_log(tmp_path / "wave.mcap", frames=2)
    report = track_log(log, tmp_path / "out", TrackOptions(sensors=frozenset({"tof", "camera"}), calibrate=True))
    assert any("no camera channel" in w for w in report.warnings)
    assert any("--calibrate" in w for w in report.warnings)
    header = read_pose_sequence(tmp_path / "out" / "wave.poses.jsonl").header
    assert header["run"]["sensors_fused"] == ["camera", "tof"] and header["run"]["calibrate"] is True
    assert header["sensors"]["laser"] is None
    with pytest.raises(ConfigError, match="--end"):
        track_log(log, tmp_path / "out", TrackOptions(start_s=2.0, end_s=1.0))


def test_no_partial_files_are_left_anywhere(fakes, tmp_path):
    logs = [fakes.write_fake_log(tmp_path / "ok.mcap"), fakes.write_fake_log(tmp_path / "crash.mcap", 5, crash_at=2)]
    track_logs(logs, tmp_path / "out", TrackOptions())
    assert not [p for p in os.listdir(tmp_path / "out") if p.endswith(".partial")]


def test_unwritable_output_is_exit_5_and_missing_dask_a_clear_message(fakes, tmp_path, monkeypatch):
    log = fakes.write_fake_log(tmp_path / "wave.mcap", frames=2)
    blocker = tmp_path / "file"
    blocker.write_text("")
    report = track_log(log, blocker, TrackOptions())
    assert report.status == "failed" and report.exit_code == 5 and "cannot write" in report.error
    import sys

    monkeypatch.setitem(sys.modules, "distributed", None)  # as if voodoo[dask] were not installed
    with pytest.raises(ConfigError, match=r"pip install 'voodoo\[dask\]'"):
        track_logs([log], tmp_path / "out", TrackOptions(scheduler="tcp://127.0.0.1:1"))
