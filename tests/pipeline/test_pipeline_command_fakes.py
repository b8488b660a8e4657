"""`voodoo track` as a subprocess (with the fake pieces): messages, exit codes, the progress bar."""

from __future__ import annotations

import os
import pty
import signal
import subprocess
import sys
import time
from pathlib import Path

import pipeline_fakes

HERE = Path(__file__).resolve().parent


def _run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, str(HERE / "run_with_fakes.py"), "track", *map(str, args)],
        capture_output=True, text=True, cwd=cwd, timeout=120,
    )


def test_summary_line_and_no_bar_when_not_a_terminal(tmp_path):
    log = pipeline_fakes.write_fake_log(tmp_path / "wave.mcap", frames=4)
    done = _run(log, "-o", tmp_path / "out")
    assert done.returncode == 0, done.stderr
    assert "wave.mcap: 4 frames, 75.0% tracked, 3.00 ICP steps/frame" in done.stdout
    assert "wave.poses.jsonl" in done.stdout
    assert done.stderr == ""  # no bar, no warning
    again = _run(log, "-o", tmp_path / "out")
    assert again.returncode == 0 and "skipped" in again.stdout
    quiet = _run(log, "-o", tmp_path / "out", "--force", "--quiet")
    assert quiet.returncode == 0 and quiet.stdout == "" and quiet.stderr == ""


def test_default_output_folder(tmp_path):
    log = pipeline_fakes.write_fake_log(tmp_path / "wave.mcap", frames=2)
    assert _run(log, cwd=tmp_path).returncode == 0
    assert (tmp_path / "voodoo-out" / "wave.poses.jsonl").is_file()


def test_exit_codes_one_line_per_problem(tmp_path):
    good = pipeline_fakes.write_fake_log(tmp_path / "good.mcap", frames=2)
    bad = tmp_path / "bad.mcap"
    bad.write_text("nope")
    only_bad = _run(bad, "-o", tmp_path / "out")
    assert only_bad.returncode == 3
    assert only_bad.stderr.strip().splitlines() == [f"voodoo: error: {bad}: not an MCAP file (bad magic)"]
    mixed = _run(bad, good, "-o", tmp_path / "out", "--jobs", "2")
    assert mixed.returncode == 6, mixed.stderr
    assert "good.mcap: 2 frames" in mixed.stdout and "bad.mcap" in mixed.stderr
    assert (tmp_path / "out" / "good.timing.csv").is_file()
    cut = pipeline_fakes.write_fake_log(tmp_path / "cut.mcap", frames=5, truncate_at=2)
    truncated = _run(cut, "-o", tmp_path / "out")
    assert truncated.returncode == 3
    assert "voodoo: warning:" in truncated.stderr and "(log truncated)" in truncated.stdout
    config = _run(good, "-o", tmp_path / "out", "--set", "tracker.max_icp_steps=0")
    assert config.returncode == 4 and "max_icp_steps" in config.stderr and "Traceback" not in config.stderr
    usage = _run(good, "--sensors", "tof,sonar")
    assert usage.returncode == 4 and "sonar" in usage.stderr


def test_progress_bar_on_a_terminal_only(tmp_path):
    log = pipeline_fakes.write_fake_log(tmp_path / "wave.mcap", frames=30)
    args = [sys.executable, str(HERE / "run_with_fakes.py"), "track", str(log), "-o", str(tmp_path / "out")]
    leader, follower = pty.openpty()
    proc = subprocess.Popen(args, stdin=follower, stdout=follower, stderr=follower, close_fds=True)
    os.close(follower)
    chunks = []
    while True:
        try:
            data = os.read(leader, 4096)
        except OSError:  # the other end closed
            break
        if not data:
            break
        chunks.append(data)
    assert proc.wait(timeout=120) == 0
    os.close(leader)
    text = b"".join(chunks).decode(errors="replace")
    assert "frames/s" in text and "100%" in text
    quiet = subprocess.run([*args, "--quiet", "--force"], capture_output=True, text=True, timeout=120)
    assert quiet.returncode == 0 and "frames/s" not in quiet.stderr + quiet.stdout


def test_ctrl_c_during_a_parallel_batch_leaves_no_partial_or_half_file(tmp_path):
    logs = [pipeline_fakes.write_fake_log(tmp_path / f"slow{i}.mcap", frames=400, slow_s=0.02) for i in range(3)]
    out = tmp_path / "out"
    args = [sys.executable, str(HERE / "run_with_fakes.py"), "track", *map(str, logs), "-o", str(out), "--jobs", "2"]
    # (a child inherits an ignored SIGINT, e.g. from a worker pool an earlier test started: Python then keeps
    # ignoring it; a terminal's Ctrl-C reaches a normally started `voodoo`, so restore the default first)
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # fmt: skip
    deadline = time.monotonic() + 60
    while not list(out.glob("*.partial")) and time.monotonic() < deadline:  # wait until logs are mid-way
        time.sleep(0.05)
    assert list(out.glob("*.partial")), "the batch never started writing"
    time.sleep(0.5)  # well into the logs (8 s each), past every worker's start-up on a loaded machine
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C on a terminal does: the whole process group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert sorted(p.name for p in out.iterdir()) == []  # no .partial, and no log was complete yet
