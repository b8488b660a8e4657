"""`voodoo simulate` as a user runs it: the real command, determinism with --seed, scripted events,
and one-line errors with documented exit codes."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from sim_testlib import make_log, read_messages

from voodoo_cli.errors import EXIT_BAD_CONFIG, EXIT_USAGE
from voodoo_cli.sim import SimOptions, parse_event, simulate_log
from voodoo_cli.sim.skeleton import HANIM_JOINTS

FAST_ARGS = ["--duration", "0.6", "--tof-rate", "5", "--camera-rate", "5", "--laser-rate", "10"]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "voodoo_cli.cli", "simulate", *args], capture_output=True,
                          text=True, timeout=120)


def test_command_writes_a_log_and_reports_it(tmp_path):
    out = tmp_path / "sub" / "bow.mcap"
    result = _run("--motion", "bow", "-o", str(out), "--encoding", "foxglove", "--event", "jump:0.3:0.2", *FAST_ARGS)
    assert result.returncode == 0, result.stderr
    assert out.is_file() and not (tmp_path / "sub" / "bow.mcap.partial").exists()
    assert f"wrote {out}" in result.stdout
    assert "/voodoo/ground_truth: 3 messages" in result.stdout
    truth = read_messages(out)["/voodoo/ground_truth"]
    assert truth[0].decoded["subject"]["motion"] == "bow"


@pytest.mark.parametrize(("args", "code", "match"), [
    (["--event", "leave:5-3"], EXIT_BAD_CONFIG, "--event 'leave:5-3'"),
    (["--tof-resolution", "320x240"], EXIT_BAD_CONFIG, "--tof-resolution '320x240'"),
    (["--girth", "5"], EXIT_BAD_CONFIG, "--girth 5.0"),
    (["--distance", "0.2"], EXIT_BAD_CONFIG, "--distance 0.2"),
    (["--motion", "dance"], EXIT_USAGE, "dance"),
])
def test_bad_options_give_one_line_errors(tmp_path, args, code, match):
    result = _run("-o", str(tmp_path / "x.mcap"), *FAST_ARGS, *args)
    assert result.returncode == code
    assert match in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "x.mcap").exists()


def test_bad_bvh_file_is_a_bad_input_error(tmp_path):
    bvh = tmp_path / "broken.bvh"
    bvh.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0\n")
    result = _run("--bvh", str(bvh), "-o", str(tmp_path / "x.mcap"), *FAST_ARGS)
    assert result.returncode == 3
    assert "broken.bvh" in result.stderr and "OFFSET needs 3 numbers" in result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1


def _payloads(path):
    return {topic: [m.data for m in items] for topic, items in read_messages(path).items()}


def test_same_seed_same_log_different_seed_different_noise(tmp_path):
    options = {"motion": "walk", "duration_s": 0.5, "tof_rate_hz": 6.0, "camera_rate_hz": 4.0, "laser_rate_hz": 8.0}
    a = simulate_log(tmp_path / "a.mcap", SimOptions(seed=7, **options))
    b = simulate_log(tmp_path / "b.mcap", SimOptions(seed=7, **options))
    c = simulate_log(tmp_path / "c.mcap", SimOptions(seed=8, **options))
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()
    assert a.message_counts == b.message_counts
    pa, pc = _payloads(a.out_path), _payloads(c.out_path)
    assert pa["/tof/depth/image_raw"][0] != pc["/tof/depth/image_raw"][0]
    assert pa["/scan"][0] != pc["/scan"][0]


def test_parse_event():
    assert parse_event("leave:3.0-4.5").end_s == 4.5
    assert parse_event("jump:5:0.4").offset_xy_m == (0.0, 0.4)
    assert parse_event("jump:5:0.1,-0.3").offset_xy_m == (0.1, -0.3)


def test_leave_event_takes_the_person_out_of_view_and_back():
    messages = read_messages(make_log(motion="wave", duration_s=4.0, tof_rate_hz=5.0, camera_rate_hz=2.0,
                                      laser_rate_hz=2.0, events=(parse_event("leave:1.5-2.5"),)))
    truth = [m.decoded for m in messages["/voodoo/ground_truth"]]
    t = np.array([(m["timestamp_ns"] - truth[0]["timestamp_ns"]) / 1e9 for m in truth])
    visible = np.array([m["tof_visible_fraction"] for m in truth])
    out = (t > 1.55) & (t < 2.45)
    assert out.any() and np.all(visible[out] == 0.0)
    assert np.all(visible[t < 0.8] > 0.5) and np.all(visible[t > 3.2] > 0.5)
    assert all("leave" in m["events"] for m, o in zip(truth, out) if o)
    # while out of view the depth image holds no person: nothing nearer than the room's furniture
    for message, is_out in zip(messages["/tof/depth/image_raw"], out):
        depth = np.frombuffer(message.decoded.data, "<u2").reshape(144, 176) / 1000.0
        centre = depth[20:110, 60:116]
        person_pixels = ((centre > 0.5) & (centre < 3.5)).mean()
        assert (person_pixels < 0.01) if is_out else True


def test_jump_event_displaces_the_person_between_two_frames():
    messages = read_messages(make_log(motion="wave", duration_s=2.0, tof_rate_hz=10.0, camera_rate_hz=2.0,
                                      laser_rate_hz=2.0, events=(parse_event("jump:1.0:0.4"),)))
    truth = [m.decoded for m in messages["/voodoo/ground_truth"]]
    root = np.array([m["joints"]["humanoid_root"] for m in truth])
    step = np.linalg.norm(np.diff(root[:, :2], axis=0), axis=1)
    k = int(np.argmax(step))
    assert step[k] == pytest.approx(0.4, abs=0.03)
    assert np.all(np.delete(step, k) < 0.02)  # otherwise the root only sways
    assert "jump" in truth[k + 1]["events"]
    assert root[-1, 1] - root[0, 1] == pytest.approx(0.4, abs=0.03)
    assert set(truth[0]["joints"]) == set(HANIM_JOINTS)
