"""The pipeline over the real ingest and sensors on real third-party logs (../shared/data/real),
with the fake tracker: the wiring, the header's sensors, the measurement counts, the time window."""

from __future__ import annotations

from pathlib import Path

import pipeline_fakes
import pytest

from voodoo_cli.batch import track_logs
from voodoo_cli.errors import EXIT_BAD_INPUT, EXIT_SOME_FAILED
from voodoo_cli.outputs.poses import read_pose_sequence
from voodoo_cli.outputs.timing import read_table_records
from voodoo_cli.pipeline import track_log
from voodoo_cli.pipeline_config import TrackOptions

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real"
pytestmark = pytest.mark.skipif(not REAL.is_dir(), reason=f"third-party logs not present at {REAL}")
RGBD = REAL / "tue_hero_rgbd_person.mcap"
NO_SENSORS = REAL / "rosbag2_talker.mcap"


@pytest.fixture
def fake_tracker(monkeypatch):
    pipeline_fakes.install(monkeypatch, fake_ingest=False)


def test_real_rgbd_log_through_real_ingest_and_sensors(fake_tracker, tmp_path):
    report = track_log(RGBD, tmp_path, TrackOptions())
    assert report.status == "tracked" and report.frames == 5
    poses = read_pose_sequence(tmp_path / "tue_hero_rgbd_person.poses.jsonl")
    assert poses.header["sensors"]["tof"].endswith("depth_registered/image")
    assert poses.header["sensors"]["laser"] is None
    timing = read_table_records(tmp_path / "tue_hero_rgbd_person.timing.csv", "timing")
    for frame, row in zip(poses.frames, timing):
        assert frame.record["measurements"]["tof"] == row["n_tof"] > 10_000
        assert row["t_ns"] == frame.t_ns and row["s_measurements"] > 0


def test_time_window_counts_from_the_first_message(fake_tracker, tmp_path):
    whole = read_pose_sequence(track_log(RGBD, tmp_path / "all", TrackOptions()).poses_path)
    t0 = whole.frames[0].t_ns
    # The five frames are spread over 57 s; 45 s after the start cuts off the first one or more.
    report = track_log(RGBD, tmp_path / "late", TrackOptions(start_s=45.0))
    late = read_pose_sequence(report.poses_path)
    assert 0 < len(late.frames) < len(whole.frames)
    assert all(f.t_ns >= t0 for f in late.frames)
    assert late.header["run"]["window_s"] == [45.0, None]


def test_a_log_without_sensor_channels_fails_alone(fake_tracker, tmp_path):
    only = track_logs([NO_SENSORS], tmp_path, TrackOptions())
    assert only.exit_code == EXIT_BAD_INPUT
    assert "no usable sensor channels" in only.logs[0].error and "rosbag2_talker.mcap" in only.logs[0].error
    both = track_logs([NO_SENSORS, RGBD], tmp_path, TrackOptions(jobs=2))
    assert both.exit_code == EXIT_SOME_FAILED
    assert [r.status for r in both.logs] == ["failed", "tracked"]
