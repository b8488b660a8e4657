"""Bad input: a clear one-line message naming the file, exit code 3 from `voodoo info`, no traceback, and
whatever was readable still used."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from ingest_builders import MS, XYZ, Ros2Log, depth_stamp, ros2_cloud, ros2_image, write_ros2_scene

from voodoo_cli.errors import EXIT_BAD_INPUT, EXIT_SOME_FAILED, InputError, LogFormatError, NoSensorDataError
from voodoo_cli.ingest import open_log


def run_info(*args: str | Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "voodoo_cli.cli", "info", *map(str, args)], capture_output=True,
                          text=True, timeout=120)


def assert_clean_failure(result: subprocess.CompletedProcess, path: Path, needle: str, code: int = EXIT_BAD_INPUT):
    assert result.returncode == code, result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    lines = [line for line in result.stderr.splitlines() if needle in line]
    assert lines, result.stderr
    assert all(line.startswith("voodoo: ") for line in result.stderr.splitlines())
    assert str(path) in lines[0]


def _long_scene(tmp_path: Path, frames: int = 20) -> Path:
    path = tmp_path / "long.mcap"
    write_ros2_scene(path, frames=frames, color="png", chunk_size=1024)
    return path


def test_truncated_log_reads_what_is_there(tmp_path) -> None:
    full = _long_scene(tmp_path)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    reader = open_log(cut)
    assert not reader.inventory.indexed
    frames = list(reader.frames())
    assert 3 <= len(frames) < 20
    assert all(f.color is not None for f in frames)
    errors = [p for p in reader.problems if p.severity == "error"]
    assert len(errors) == 1 and errors[0].message.startswith("truncated after ")
    assert "reading stopped" in errors[0].message
    assert_clean_failure(run_info(cut), cut, "truncated after")


def test_truncated_inside_the_first_chunk(tmp_path) -> None:
    full = _long_scene(tmp_path, frames=3)
    cut = tmp_path / "cut_early.mcap"
    cut.write_bytes(full.read_bytes()[:200])
    reader = open_log(cut)
    assert any("truncated" in p.message and p.severity == "error" for p in reader.problems)
    assert_clean_failure(run_info(cut), cut, "truncated")


def test_corrupt_chunk_is_skipped_with_an_error(tmp_path) -> None:
    full = _long_scene(tmp_path)
    data = bytearray(full.read_bytes())
    from mcap.reader import make_reader

    with open(full, "rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert len(chunks) >= 4
    chunk = chunks[len(chunks) // 2]
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle:middle + 16] = bytes(16)  # damage inside a chunk's compressed records
    bad = tmp_path / "corrupt.mcap"
    bad.write_bytes(bytes(data))
    reader = open_log(bad)
    frames = list(reader.frames())
    # the damaged chunk is skipped; the chunks after it are still read
    assert 10 < len(frames) < 20
    assert frames[-1].stamp_ns == depth_stamp(19)
    assert any(p.severity == "error" and p.message.startswith("corrupt chunk at byte") for p in reader.problems)
    assert_clean_failure(run_info(bad), bad, "corrupt chunk at byte")


@pytest.mark.parametrize("content", [b"", b"hello, not a log\n", b"\x89MCAP0\r"])
def test_not_mcap(tmp_path, content: bytes) -> None:
    path = tmp_path / "not.mcap"
    path.write_bytes(content)
    with pytest.raises(LogFormatError, match="not an MCAP file"):
        open_log(path)
    assert_clean_failure(run_info(path), path, "not an MCAP file")


def test_missing_file_and_mixed_results(tmp_path) -> None:
    missing = tmp_path / "missing.mcap"
    with pytest.raises(InputError, match="no such file"):
        open_log(missing)
    good = write_ros2_scene(tmp_path / "good.mcap").path
    result = run_info(good, missing)
    assert_clean_failure(result, missing, "no such file", code=EXIT_SOME_FAILED)
    assert "5 read: 5 with colour, 5 with laser" in result.stdout


def _cloud_log(path: Path, short_message: int | None, count: int = 5) -> None:
    with Ros2Log(path) as log:
        for i in range(count):
            pts = np.ones((1, 100, 3)) * (i + 1)
            msg = ros2_cloud(depth_stamp(i), "tof", pts, XYZ)
            if short_message is None or i == short_message:
                msg["data"] = msg["data"][:1000]
            log.write("/tof/points", "sensor_msgs/msg/PointCloud2", msg, depth_stamp(i))


def test_point_cloud_shorter_than_declared(tmp_path) -> None:
    path = tmp_path / "short_cloud.mcap"
    _cloud_log(path, short_message=2)
    reader = open_log(path)
    frames = list(reader.frames())
    assert [f.depth.points_fixed_xyz[0, 0] for f in frames] == [1.0, 2.0, 4.0, 5.0]
    (problem,) = reader.problems
    assert problem.severity == "warning"
    assert problem.message == ("message 2 on /tof/points (t=0.20 s): data is 1000 bytes, expected 1200 "
                               "(height*row_step = 1*1200); skipped")
    assert_clean_failure(run_info(path), path, "data is 1000 bytes, expected 1200")


def test_unknown_image_encoding(tmp_path) -> None:
    def yuv_camera(log: Ros2Log, i: int, stamp: int) -> None:
        image = ros2_image(stamp + 10 * MS, "camera_optical_frame", np.zeros((6, 8, 2), np.uint8), "yuv422")
        log.write("/camera/yuv/image_raw", "sensor_msgs/msg/Image", image, stamp + 12 * MS)

    path = tmp_path / "yuv.mcap"
    write_ros2_scene(path, color=None, extra=yuv_camera)
    reader = open_log(path)
    frames = list(reader.frames())
    assert len(frames) == 5 and all(f.color is None for f in frames)
    assert any("'yuv422' is not supported" in p.message and "/camera/yuv/image_raw" in p.message
               for p in reader.problems)
    assert_clean_failure(run_info(path), path, "'yuv422' is not supported")


def test_unknown_encoding_in_one_message(tmp_path) -> None:
    def odd_frame(log: Ros2Log, i: int, stamp: int) -> None:
        encoding = "bayer_rggb8" if i == 3 else "rgb8"
        array = np.full((6, 8, 1 if i == 3 else 3), 90, np.uint8)
        log.write("/camera/color/image_raw", "sensor_msgs/msg/Image",
                  ros2_image(stamp + 10 * MS, "camera_optical_frame", array, encoding), stamp + 12 * MS)

    path = tmp_path / "odd.mcap"
    write_ros2_scene(path, color=None, extra=odd_frame)
    reader = open_log(path)
    frames = list(reader.frames())
    assert [f.color is not None for f in frames] == [True, True, True, False, True]
    assert any("message 3 on /camera/color/image_raw" in p.message and "'bayer_rggb8' is not supported" in p.message
               for p in reader.problems)


def test_depth_without_calibration(tmp_path) -> None:
    path = tmp_path / "nocalib.mcap"
    with Ros2Log(path) as log:
        for i in range(3):
            mm = np.full((6, 8), 2000, "<u2")
            log.write("/depth/image_raw", "sensor_msgs/msg/Image", ros2_image(depth_stamp(i), "depth_optical", mm,
                                                                              "16UC1"), depth_stamp(i))
    reader = open_log(path)
    assert any(p.severity == "error" and "/depth/image_raw" in p.message and "no calibration" in p.message
               for p in reader.problems)
    with pytest.raises(NoSensorDataError, match="no usable depth channel"):
        reader.frames()
    result = run_info(path)
    assert_clean_failure(result, path, "no calibration channel")
    assert "/depth/image_raw" in result.stdout  # the readable part is still shown


def test_calibration_arriving_after_the_first_depth_images_is_used(tmp_path) -> None:
    path = tmp_path / "late_calib.mcap"
    write_ros2_scene(path, calibration_from=2)
    frames = list(open_log(path).frames())
    assert len(frames) == 5  # the first two waited for the calibration (it does not change)


def test_repeated_warnings_are_capped(tmp_path) -> None:
    path = tmp_path / "many_short.mcap"
    _cloud_log(path, short_message=None, count=12)
    reader = open_log(path)
    assert list(reader.frames()) == []
    messages = [p.message for p in reader.problems]
    assert len(messages) == 6 and messages[-1] == "... and 7 more warnings on /tof/points (messages skipped)"
    result = run_info(path)
    assert_clean_failure(result, path, "no tracking frames could be read")
    assert "0 read" in result.stdout
