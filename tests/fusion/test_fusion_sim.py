"""The paper's Fig. 6 conclusion (section 7) on short simulated logs, through the real `voodoo track`
pipeline and `voodoo eval`: fusing the skin-colour rays with the ToF points tracks the fast waving wrist
better than 3D alone; 2D alone runs but cannot hold the body configuration (torso, legs); the laser at
shin height lowers the leg error. Full-size figures: docs/tracker.md "Fusion"."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from voodoo_cli.evaluation import evaluate
from voodoo_cli.pipeline import TrackOptions, track_log
from voodoo_cli.sensors import parse_sensor_selection
from voodoo_cli.sim import simulate_log
from voodoo_cli.sim.options import SimOptions

WRISTS = ("l_radiocarpal", "r_radiocarpal")


def _track(log: Path, out: Path, sensors: str):
    out = out / sensors.replace(",", "+")
    report = track_log(log, out, TrackOptions(sensors=parse_sensor_selection(sensors)))
    assert report.ok, report
    return evaluate(out / f"{log.stem}.poses.jsonl", log)


def _mean(report, joints) -> float:
    stats = [report.per_joint[j] for j in joints]
    return sum(s.mean_mm * s.n for s in stats) / sum(s.n for s in stats)


@pytest.fixture(scope="module")
def wave(tmp_path_factory):
    """3 s of the fast wave (raise 0.6-1.4 s, then waving with the hand at up to 3 m/s), 15 Hz."""
    d = tmp_path_factory.mktemp("fusion_wave")
    log = d / "wave.mcap"
    simulate_log(log, SimOptions(motion="wave", duration_s=3.0, seed=5, jpeg_quality=70))
    return log, {s: _track(log, d, s) for s in ("tof", "tof,camera", "camera")}


def test_fusion_beats_3d_only_on_the_waving_wrist(wave):
    _, r = wave
    only_3d, fused = _mean(r["tof"], WRISTS), _mean(r["tof,camera"], WRISTS)
    assert fused < 0.85 * only_3d, (fused, only_3d)  # measured 29 vs 47 mm
    assert r["tof,camera"].mean_error_mm < r["tof"].mean_error_mm
    assert r["tof,camera"].tracked_pct == 100.0


def test_2d_only_runs_but_cannot_hold_the_body_configuration(wave):
    _, r = wave
    camera = r["camera"]
    assert camera.tracked_pct == 100.0 and camera.n_matched == r["tof"].n_matched
    # 2D-only drifts from its start; in 3 s the drift has had little time to grow (measured 1.37x on the legs
    # of this log after the walking round of tracker changes; 7.7x on the 10 s sample wave, docs/tracker.md).
    for group in ("torso/head", "legs"):
        assert camera.per_group[group].mean_mm > 1.25 * r["tof,camera"].per_group[group].mean_mm, group


def test_camera_only_through_the_command_line(wave, tmp_path):
    log, _ = wave
    out = tmp_path / "cam"
    run = subprocess.run([sys.executable, "-m", "voodoo_cli.cli", "track", str(log), "-o", str(out), "--sensors",
                          "camera", "-q"], capture_output=True, text=True, timeout=120)  # fmt: skip
    assert run.returncode == 0, run.stderr
    poses = out / "wave.poses.jsonl"
    ev = subprocess.run([sys.executable, "-m", "voodoo_cli.cli", "eval", str(poses), "--truth", str(log), "--format",
                         "json", "-o", str(tmp_path / "ev")], capture_output=True, text=True, timeout=120)  # fmt: skip
    assert ev.returncode == 0, ev.stderr
    summary = json.loads(ev.stdout)
    assert summary["tracked_pct"] == 100.0 and summary["matched_frames"] > 40
    frames = [json.loads(line) for line in poses.read_text().splitlines()[1:]]
    assert frames and all(f["measurements"].get("tof", 0) == 0 for f in frames)  # no depth point was fused


def test_laser_lowers_the_leg_error_of_a_close_person(tmp_path):
    """At 2.3 m the ToF camera (1.35 m high, 18 degrees below its axis) no longer sees below the knees;
    the laser at 0.3 m still sees the shins."""
    log = tmp_path / "close.mcap"
    simulate_log(log, SimOptions(motion="wave", duration_s=2.0, seed=6, distance_m=2.3, tof_rate_hz=10.0,
                                 camera_rate_hz=10.0, jpeg_quality=70))  # fmt: skip
    r = {s: _track(log, tmp_path, s) for s in ("tof", "tof,laser")}
    legs = {s: rep.per_group["legs"].mean_mm for s, rep in r.items()}
    assert legs["tof,laser"] < 0.95 * legs["tof"], legs  # measured 36.4 vs 42.3 mm
    assert r["tof,laser"].tracked_pct == 100.0
