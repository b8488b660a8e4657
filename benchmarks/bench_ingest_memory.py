"""Peak memory and speed of ingest on a long log: streaming must keep memory flat whatever the length.

Writes a synthetic ROS 2 log (default 10 minutes): 16UC1 depth 176x144 at 15 Hz with its CameraInfo,
JPEG colour 640x480 at 15 Hz with its CameraInfo, a laser at 25 Hz, the rig on /tf_static. Then, in
a fresh process (so the writer's memory does not count), reads every frame with `open_log().frames()`
and prints the reader's peak RSS and frames per second. Run:

    /work/venv/bin/python benchmarks/bench_ingest_memory.py [--minutes 10] [--keep LOG]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

T0 = 1_700_000_000_000_000_000
DEPTH_HZ, COLOR_HZ, LASER_HZ = 15, 15, 25
TOF_W, TOF_H = 176, 144
CAM_W, CAM_H = 640, 480


def _header(stamp_ns: int, frame: str) -> dict:
    return {"stamp": {"sec": stamp_ns // 1_000_000_000, "nanosec": stamp_ns % 1_000_000_000}, "frame_id": frame}


def _camera_info(stamp_ns: int, frame: str, width: int, height: int, f: float) -> dict:
    return {"header": _header(stamp_ns, frame), "height": height, "width": width, "distortion_model": "plumb_bob",
            "d": [0.0] * 5, "k": [f, 0, width / 2, 0, f, height / 2, 0, 0, 1], "r": [1, 0, 0, 0, 1, 0, 0, 0, 1],
            "p": [f, 0, width / 2, 0, 0, f, height / 2, 0, 0, 0, 1, 0], "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}}


def generate(path: Path, minutes: float, seed: int = 0) -> None:
    """Write the synthetic log (a handful of noisy frames, cycled, so that writing stays quick)."""
    import cv2
    from mcap_ros2.writer import Writer

    from voodoo_cli.ingest.msgdefs import ROS2_MSGDEFS

    rng = np.random.default_rng(seed)
    depths = [(2000 + rng.normal(0, 30, (TOF_H, TOF_W))).clip(0, 7500).astype("<u2").tobytes() for _ in range(8)]
    yy, xx = np.mgrid[:CAM_H, :CAM_W]
    jpegs = []
    for k in range(8):
        rgb = np.stack([(xx + 10 * k) % 256, yy * 255 // CAM_H, np.full_like(xx, 128)], axis=-1)
        rgb = np.clip(rgb + rng.normal(0, 3, rgb.shape), 0, 255).astype(np.uint8)
        jpegs.append(cv2.imencode(".jpg", rgb, [cv2.IMWRITE_JPEG_QUALITY, 80])[1].tobytes())
    beams = 361
    with open(path, "wb") as stream:
        writer = Writer(stream)
        schemas = {name: writer.register_msgdef(name, text) for name, text in ROS2_MSGDEFS.items()}
        rig = [("base_link", "tof_optical", (0.1, 0.0, 1.0), (-0.5, 0.5, -0.5, 0.5)),
               ("base_link", "camera_optical", (0.1, 0.05, 1.0), (-0.5, 0.5, -0.5, 0.5)),
               ("base_link", "laser", (0.2, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0))]
        writer.write_message("/tf_static", schemas["tf2_msgs/msg/TFMessage"], {"transforms": [
            {"header": _header(T0, p), "child_frame_id": c, "transform": {
                "translation": dict(zip("xyz", t)), "rotation": dict(zip("xyzw", q))}} for p, c, t, q in rig]},
            log_time=T0)
        events = []
        duration_ns = int(minutes * 60e9)
        for hz, kind in ((DEPTH_HZ, "depth"), (COLOR_HZ, "color"), (LASER_HZ, "laser")):
            period = 1_000_000_000 // hz
            offset = {"depth": 0, "color": 7_000_000, "laser": 3_000_000}[kind]
            events.extend((T0 + offset + i * period, kind, i) for i in range(duration_ns // period))
        events.sort()
        for stamp, kind, i in events:
            if kind == "depth":
                writer.write_message("/tof/camera_info", schemas["sensor_msgs/msg/CameraInfo"],
                                     _camera_info(stamp, "tof_optical", TOF_W, TOF_H, 150.0), log_time=stamp)
                writer.write_message("/tof/depth", schemas["sensor_msgs/msg/Image"], {
                    "header": _header(stamp, "tof_optical"), "height": TOF_H, "width": TOF_W, "encoding": "16UC1",
                    "is_bigendian": 0, "step": 2 * TOF_W, "data": depths[i % len(depths)]}, log_time=stamp + 1)
            elif kind == "color":
                writer.write_message("/camera/camera_info", schemas["sensor_msgs/msg/CameraInfo"],
                                     _camera_info(stamp, "camera_optical", CAM_W, CAM_H, 525.0), log_time=stamp)
                writer.write_message("/camera/image/compressed", schemas["sensor_msgs/msg/CompressedImage"], {
                    "header": _header(stamp, "camera_optical"), "format": "jpeg", "data": jpegs[i % len(jpegs)]},
                    log_time=stamp + 1)
            else:
                ranges = (2.0 + 0.01 * rng.standard_normal(beams)).astype(np.float32).tolist()
                writer.write_message("/scan", schemas["sensor_msgs/msg/LaserScan"], {
                    "header": _header(stamp, "laser"), "angle_min": -np.pi / 2, "angle_max": np.pi / 2,
                    "angle_increment": np.pi / (beams - 1), "time_increment": 0.0, "scan_time": 0.04,
                    "range_min": 0.05, "range_max": 30.0, "ranges": ranges, "intensities": []}, log_time=stamp + 1)
        writer.finish()


def _peak_rss_mb() -> float:
    """Peak resident memory of this process (VmHWM: reset by exec, unlike ru_maxrss, which a child
    inherits from the parent that wrote the log)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def read(path: Path) -> dict:
    """Read every frame; peak RSS of this process and frames per second."""
    import cv2  # noqa: F401 - imported up front so that "before" includes the libraries

    from voodoo_cli.ingest import open_log

    before = _peak_rss_mb()
    start = time.perf_counter()
    reader = open_log(path)
    frames = with_color = with_laser = points = 0
    for frame in reader.frames():
        frames += 1
        with_color += frame.color is not None
        with_laser += bool(frame.lasers)
        points += len(frame.depth.points_fixed_xyz)
    seconds = time.perf_counter() - start
    peak = _peak_rss_mb()
    return {"frames": frames, "expected": reader.expected_frames(), "with_color": with_color,
            "with_laser": with_laser, "mean_points": points / max(frames, 1), "seconds": seconds,
            "frames_per_s": frames / seconds, "peak_rss_mb": peak, "rss_after_import_mb": before,
            "problems": [str(p) for p in reader.problems]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--keep", type=Path, default=None, help="write the log here and keep it")
    parser.add_argument("--read-only", type=Path, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.read_only is not None:
        print(json.dumps(read(args.read_only)))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        path = args.keep or Path(tmp) / "long.mcap"
        t = time.perf_counter()
        generate(path, args.minutes)
        size_mb = os.path.getsize(path) / 1e6
        print(f"wrote {path}: {args.minutes:g} min, {size_mb:.0f} MB in {time.perf_counter() - t:.0f} s")
        out = subprocess.run([sys.executable, __file__, "--read-only", str(path)], check=True, capture_output=True,
                             text=True).stdout
        result = json.loads(out)
    print(f"frames read       {result['frames']} (expected {result['expected']}); "
          f"{result['with_color']} with colour, {result['with_laser']} with laser")
    print(f"frames per second {result['frames_per_s']:.0f} ({result['seconds']:.1f} s in all)")
    print(f"peak RSS          {result['peak_rss_mb']:.0f} MB (of which {result['rss_after_import_mb']:.0f} MB "
          "before opening the log)")
    if result["problems"]:
        print("problems:", *result["problems"], sep="\n  ")
    return 0 if result["peak_rss_mb"] < 500 else 1


if __name__ == "__main__":
    sys.exit(main())
