"""Real third-party logs from ../shared/data/real (skipped with a reason when the folder is absent)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from voodoo_cli.errors import EXIT_BAD_INPUT, NoSensorDataError
from voodoo_cli.ingest import open_log

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real"
PERSON = REAL / "tue_hero_rgbd_person.mcap"
ROSBAGS = [REAL / "rosbag2_talker.mcap", REAL / "rosbag2_topics_and_services.mcap"]

needs_real = pytest.mark.skipif(not PERSON.exists(), reason=f"real test data not present at {REAL}")


@needs_real
def test_rgbd_person_gives_five_frames_with_colour_at_two_metres() -> None:
    reader = open_log(PERSON)
    inventory = reader.inventory
    assert inventory.fixed_frame == "head_rgbd_sensor_rgb_frame"  # the depth camera's (optical) frame: no TF
    assert inventory.tf_frames == ()
    sensors = {s.role: s for s in inventory.sensors}
    assert sensors["tof"].topic == "/hero/head_rgbd_sensor/depth_registered/image"
    assert sensors["tof"].calibration_topic == "/hero/head_rgbd_sensor/rgb/camera_info"
    assert sensors["camera"].topic == "/hero/head_rgbd_sensor/rgb/image_raw"
    frames = list(reader.frames())
    assert len(frames) == 5
    for frame in frames:
        assert frame.up_fixed == (0.0, -1.0, 0.0)
        assert frame.color is not None and frame.color.image_rgb.shape == (480, 640, 3)
        assert abs(frame.color.stamp_ns - frame.stamp_ns) < 500_000_000
        depth = frame.depth
        assert depth.image_shape == (480, 640) and len(depth.points_fixed_xyz) > 50_000
        np.testing.assert_array_equal(depth.sensor2fixed, np.eye(4))
        u, v = depth.pixel_uv[:, 0], depth.pixel_uv[:, 1]
        centre = (np.abs(u - 320) < 80) & (np.abs(v - 240) < 60)
        assert 1.5 < np.median(depth.points_fixed_xyz[centre, 2]) < 3.0
    assert reader.problems == []


@needs_real
@pytest.mark.parametrize("path", ROSBAGS, ids=lambda p: p.name)
def test_rosbag2_logs_have_no_usable_sensor_channels(path: Path) -> None:
    reader = open_log(path)
    assert any("no usable sensor channels" in p.message and p.severity == "error" for p in reader.problems)
    with pytest.raises(NoSensorDataError, match="no usable sensor channels"):
        reader.frames()
    result = subprocess.run([sys.executable, "-m", "voodoo_cli.cli", "info", "--format", "json", str(path)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == EXIT_BAD_INPUT
    assert "Traceback" not in result.stderr
    assert f"voodoo: error: {path}: no usable sensor channels" in result.stderr
    (log,) = json.loads(result.stdout)["logs"]
    assert log["ok"] is False and log["channels"] and log["sensors"] == []
