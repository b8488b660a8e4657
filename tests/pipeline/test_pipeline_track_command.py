"""`voodoo track` end to end with every real piece, on short logs made by `voodoo simulate`."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from voodoo_cli.batch import track_logs
from voodoo_cli.outputs.poses import read_pose_sequence
from voodoo_cli.outputs.timing import read_table_records
from voodoo_cli.pipeline_config import TrackOptions


def _rechunk(src: Path, dst: Path, chunk_size: int = 64 * 1024) -> None:
    """Copy an MCAP log with small chunks, so that cutting it keeps its first chunks readable."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(src, "rb") as stream, open(dst, "wb") as out:
        writer = Writer(out, chunk_size=chunk_size)
        writer.start()
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schemas.get(channel.schema_id, 0), channel.metadata
                )
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time,
                               message.sequence)
        writer.finish()


def voodoo(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", *map(str, args)], capture_output=True, text=True, cwd=cwd,
        timeout=300,
    )


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, Path]:
    """A 1 s simulated wave (15 depth frames) and a copy in small chunks cut off at 60 % of its bytes."""
    folder = tmp_path_factory.mktemp("logs")
    wave = folder / "wave.mcap"
    done = voodoo("simulate", "--motion", "wave", "--duration", "1", "-o", wave)
    assert done.returncode == 0, done.stderr
    cut = folder / "cut.mcap"
    _rechunk(wave, cut)
    data = cut.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.6)])
    bad = folder / "notes.mcap"
    bad.write_text("not a log\n")
    return {"wave": wave, "cut": cut, "bad": bad}


def test_track_writes_valid_poses_and_reports(logs, tmp_path):
    out = tmp_path / "out"
    done = voodoo("track", logs["wave"], "-o", out)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr and "\r" not in done.stderr  # no progress bar: not a terminal
    assert done.stdout.startswith(f"{logs['wave']}: 15 frames, ") and "frames/s -> " in done.stdout

    poses = read_pose_sequence(out / "wave.poses.jsonl")
    assert len(poses.frames) == 15
    assert poses.header["sensors"] == {
        "tof": "/tof/depth/image_raw", "camera": "/camera/color/image_raw/compressed", "laser": "/scan"}
    assert len(poses.joint_names) >= 14
    limbs = {limb["name"] for limb in poses.header["body_model"]["limbs"]}
    for frame in poses.frames:
        assert set(frame.joints_xyz) == set(poses.joint_names)
        assert set(frame.limb2fixed) == limbs
        assert frame.record["measurements"]["tof"] > 1000
    timing = read_table_records(out / "wave.timing.csv", "timing")
    steps = read_table_records(out / "wave.steps.csv", "steps")
    assert [r["frame"] for r in timing] == [f.index for f in poses.frames]
    assert [r["t_ns"] for r in timing] == [f.t_ns for f in poses.frames]
    assert sum(r["icp_steps"] for r in timing) == len(steps)
    assert all(r["n_laser"] > 0 and r["n_tof"] >= r["n_after_body_box"] for r in timing)


def test_rerun_skips_force_and_settings_redo(logs, tmp_path):
    out = tmp_path / "out"
    assert voodoo("track", logs["wave"], "-o", out, "--sensors", "tof").returncode == 0
    again = voodoo("track", logs["wave"], "-o", out, "--sensors", "tof")
    assert again.returncode == 0 and "skipped" in again.stdout
    forced = voodoo("track", logs["wave"], "-o", out, "--sensors", "tof", "--force")
    assert forced.returncode == 0 and "15 frames" in forced.stdout
    one_step = voodoo("track", logs["wave"], "-o", out, "--sensors", "tof", "--set", "tracker.icp.max_steps=1")
    assert one_step.returncode == 0 and "15 frames" in one_step.stdout
    poses = read_pose_sequence(out / "wave.poses.jsonl")
    assert poses.header["tracker_settings"]["icp"]["max_steps"] == 1
    assert poses.header["sensors"]["laser"] is None and poses.header["sensors"]["camera"] is None
    timing = read_table_records(out / "wave.timing.csv", "timing")
    assert all(r["n_laser"] == 0 and r["n_camera_features"] == 0 for r in timing)
    assert not list(out.glob("*.partial"))


def test_batch_with_a_bad_and_a_truncated_log(logs, tmp_path):
    out = tmp_path / "out"
    done = voodoo("track", logs["bad"], logs["wave"], "-o", out, "--jobs", "2", "--sensors", "tof")
    assert done.returncode == 6
    assert f"voodoo: error: {logs['bad']}: " in done.stderr and "Traceback" not in done.stderr
    assert (out / "wave.poses.jsonl").is_file() and not (out / "notes.poses.jsonl").exists()
    cut = voodoo("track", logs["cut"], "-o", out, "--sensors", "tof")
    assert cut.returncode == 3 and "(log truncated)" in cut.stdout and "voodoo: warning:" in cut.stderr
    frames = read_pose_sequence(out / "cut.poses.jsonl").frames
    assert 0 < len(frames) < 15
    assert len(read_table_records(out / "cut.timing.csv", "timing")) == len(frames)


def test_real_pieces_on_a_dask_local_cluster(logs, tmp_path):
    distributed = pytest.importorskip("distributed", reason="Dask distributed is an optional extra (voodoo[dask])")
    with distributed.LocalCluster(
        processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None
    ) as cluster:
        report = track_logs(
            [logs["wave"], logs["bad"]], tmp_path, TrackOptions(scheduler=cluster.scheduler_address, end_s=0.5,
                                                                 sensors=frozenset({"tof"})),
        )
    assert report.exit_code == 6
    assert [r.status for r in report.logs] == ["tracked", "failed"]
    assert 5 <= report.logs[0].frames <= 9  # 0.5 s of a 15 Hz log


SAMPLE_LOGS = sorted((Path(__file__).resolve().parents[2] / "sample_logs").glob("*.mcap"))


@pytest.mark.skipif(not SAMPLE_LOGS, reason="sample_logs/*.mcap not generated yet (voodoo simulate)")
def test_every_sample_log_tracks_with_no_other_argument_than_the_output(tmp_path):
    # The first second of each, to keep the suite fast; the whole logs run in benchmarks/bench_track.py.
    done = voodoo("track", *SAMPLE_LOGS, "-o", tmp_path, "--end", "1", "--jobs", "2")
    assert done.returncode == 0, done.stderr
    for log in SAMPLE_LOGS:
        poses = read_pose_sequence(tmp_path / f"{log.stem}.poses.jsonl")
        assert poses.frames
        assert all(set(f.joints_xyz) == set(poses.joint_names) for f in poses.frames)
        read_table_records(tmp_path / f"{log.stem}.timing.csv", "timing")
        read_table_records(tmp_path / f"{log.stem}.steps.csv", "steps")


def test_a_person_too_close_to_start_on_is_reported(tmp_path):
    """1.2 m from the simulated rig the ToF sees the person from the hips to the neck: the start fits but
    less than half of the model lies in the view (`init.min_in_view`), so every frame stays lost. The run
    still succeeds and writes its outputs, and says why in one warning line instead of a bare "0.0 %
    tracked"; at the usual 2.8 m no such line."""
    near = tmp_path / "near.mcap"
    done = voodoo("simulate", "--motion", "wave", "--duration", "0.6", "--distance", "1.2", "-o", near)
    assert done.returncode == 0, done.stderr
    run = voodoo("track", near, "-o", tmp_path / "out", "--sensors", "tof")
    assert run.returncode == 0, run.stderr
    lines = [line for line in run.stderr.splitlines() if "left lost although a person was found" in line]
    assert len(lines) == 1 and str(near) in lines[0] and "50%" in lines[0], run.stderr
    assert "0.0% tracked" in run.stdout + run.stderr
    assert (tmp_path / "out" / "near.poses.jsonl").exists()


def test_no_out_of_view_warning_at_a_usual_distance(logs, tmp_path):
    run = voodoo("track", logs["wave"], "-o", tmp_path / "out", "--sensors", "tof")
    assert run.returncode == 0, run.stderr
    assert "left lost although a person was found" not in run.stderr
