"""`voodoo info`: text and JSON reports, exit codes, overrides, through the real command."""

from __future__ import annotations

import json
import subprocess
import sys

from ingest_builders import write_ros2_scene

from voodoo_cli.errors import EXIT_BAD_CONFIG, EXIT_OK
from voodoo_cli.info import info_logs


def _voodoo(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "voodoo_cli.cli", *args], capture_output=True, text=True, timeout=60)


def test_text_report_lists_everything(tmp_path) -> None:
    scene = write_ros2_scene(tmp_path / "both.mcap", depth="both", color="both")
    result = _voodoo("info", str(scene.path))
    assert result.returncode == EXIT_OK, result.stderr
    out = result.stdout
    for text in ["duration   ", "/camera/depth/points", "sensor_msgs/msg/PointCloud2", "cdr",
                 "tof     /camera/depth/image_raw: depth image 16UC1 8x6, calibration /camera/depth/camera_info",
                 "not used (one source per sensor): /camera/depth/points",
                 "camera  /camera/color/image_raw: image rgb8 8x6",
                 "laser   /scan: laser scan [frame laser]",
                 "TF frames  base_link, camera_link, camera_optical_frame, laser",
                 "fixed      base_link", "up +z", "frames     5 read: 5 with colour, 5 with laser",
                 "problems   none"]:
        assert text in out, text
    assert result.stderr == ""


def test_json_report_and_quick(tmp_path) -> None:
    scene = write_ros2_scene(tmp_path / "scene.mcap", color="jpeg")
    result = _voodoo("info", "--format", "json", "--quick", str(scene.path))
    assert result.returncode == EXIT_OK, result.stderr
    (log,) = json.loads(result.stdout)["logs"]
    assert log["ok"] and log["fixed_frame"] == "base_link" and log["up_fixed"] == [0.0, 0.0, 1.0]
    assert log["frames"] is None  # --quick reads no frames
    roles = {s["role"]: s["topic"] for s in log["sensors"]}
    assert roles == {"tof": "/camera/depth/image_raw", "camera": "/camera/color/image_raw/compressed",
                     "laser": "/scan"}
    channel = next(c for c in log["channels"] if c["topic"] == "/camera/depth/image_raw")
    assert channel["count"] == 5 and channel["message_encoding"] == "cdr" and channel["schema_encoding"] == "ros2msg"
    assert 5 < channel["rate_hz"] < 15


def test_overrides_reach_the_report(tmp_path) -> None:
    scene = write_ros2_scene(tmp_path / "both.mcap", depth="both")
    result = info_logs([str(scene.path)], tof_topic="/camera/depth/points", fixed_frame="camera_link", up="x")
    assert result.exit_code == EXIT_OK
    inventory = result.reports[0].inventory
    assert {s.role: s.topic for s in inventory.sensors}["tof"] == "/camera/depth/points"
    assert inventory.fixed_frame == "camera_link" and inventory.up_fixed == (1.0, 0.0, 0.0)
    bad = _voodoo("info", "--tof-topic", "/nope", str(scene.path))
    assert bad.returncode == EXIT_BAD_CONFIG
    assert bad.stderr.strip().startswith("voodoo: error: --tof-topic /nope: no such topic")
    assert "Traceback" not in bad.stderr
