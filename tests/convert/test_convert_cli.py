"""`voodoo convert` as a subprocess: outputs, defaults, one-line errors and exit codes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from _convert_bodies import human_body, motion_file

GOLDEN_INPUT = Path(__file__).parent / "golden" / "walk3.poses.jsonl"


def _voodoo(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "voodoo_cli.cli", "convert", *map(str, args)],
                          capture_output=True, text=True, timeout=120, cwd=cwd)


def test_convert_writes_every_format(tmp_path):
    poses = motion_file(tmp_path / "walk.poses.jsonl", human_body(), n_frames=4)
    for fmt, name in (("hanim", "walk.x3d"), ("bvh", "walk.bvh"), ("mcap", "walk.mcap"), ("tum", "walk.tum"),
                      ("csv", "walk.joints.csv")):
        run = _voodoo(poses, "--to", fmt)  # no -o: beside the poses file
        assert run.returncode == 0, run.stderr
        assert run.stdout.startswith(f"wrote {tmp_path / name} ({fmt}, 4 frames")
        assert (tmp_path / name).stat().st_size > 0
    assert not list(tmp_path.glob("*.partial"))
    run = _voodoo(poses, "--to", "hanim", "--frame", "2", "-o", tmp_path / "one" / "pose.x3d")
    assert run.returncode == 0 and "static pose" in run.stdout and (tmp_path / "one" / "pose.x3d").exists()


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("not json at all\n", "line 1 is not JSON"),
        ('{"format": "voodoo-body-model"}\n', "expected 'voodoo-pose-sequence'"),
        ("", "is empty"),
    ],
    ids=["text", "other-json", "empty"],
)
def test_a_file_that_is_not_a_poses_file_is_one_line_exit_3(tmp_path, content, message):
    bad = tmp_path / "bad.poses.jsonl"
    bad.write_text(content)
    run = _voodoo(bad, "--to", "bvh", "-o", tmp_path / "out.bvh")
    assert run.returncode == 3
    assert run.stderr.count("\n") == 1 and run.stderr.startswith("voodoo: error: ") and message in run.stderr
    assert not (tmp_path / "out.bvh").exists()


def test_a_truncated_poses_file_is_exit_3(tmp_path):
    text = GOLDEN_INPUT.read_text()
    bad = tmp_path / "cut.poses.jsonl"
    bad.write_text(text[: len(text) - 200])
    run = _voodoo(bad, "--to", "csv", "-o", tmp_path / "out.csv")
    assert run.returncode == 3 and "line 4" in run.stderr and run.stderr.count("\n") == 1


def test_errors_and_exit_codes(tmp_path):
    run = _voodoo(GOLDEN_INPUT, "--to", "fbx")
    assert run.returncode == 2 and "'fbx' is not one of" in run.stderr
    run = _voodoo(tmp_path / "missing.poses.jsonl", "--to", "csv")
    assert run.returncode == 3 and "no such file" in run.stderr
    run = _voodoo(GOLDEN_INPUT, "--to", "csv", "--frame", "7", "-o", tmp_path / "x.csv")
    assert run.returncode == 3 and "has no frame 7 (frames 0..2)" in run.stderr
    run = _voodoo(GOLDEN_INPUT, "--to", "csv", "--with-points", GOLDEN_INPUT, "-o", tmp_path / "x.csv")
    assert run.returncode == 4 and "--with-points applies to --to mcap only" in run.stderr
    (tmp_path / "a_file").write_text("")
    run = _voodoo(GOLDEN_INPUT, "--to", "bvh", "-o", tmp_path / "a_file" / "x.bvh")
    assert run.returncode == 5 and run.stderr.startswith("voodoo: error: ") and run.stderr.count("\n") == 1


def test_help_lists_the_formats():
    run = _voodoo("--help")
    assert run.returncode == 0
    for fmt in ("hanim", "bvh", "mcap", "tum", "csv", "--frame", "--with-points"):
        assert fmt in run.stdout
