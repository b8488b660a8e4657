"""Frames per second of `track_log` on the sample logs, with the median seconds of every stage.

    python benchmarks/bench_track.py                      # sample_logs/*.mcap
    python benchmarks/bench_track.py my.mcap --repeat 3   # other logs; best of 3 runs

Every log is tracked fifteen times in the same process: the baseline (ToF only, `--sensors tof`), all
sensors at the paper's at most 6 ICP steps a frame (`--set tracker.icp.max_steps=6`; the default is 20),
all sensors without the limb search (`--set tracker.search.min_unexplained=0`), all sensors without the
proportion trials of the first seconds (`--set tracker.proportions.trials=0`; 20 frames fitted twice with
the camera, 24 without), all sensors without the static background (`--set tracker.background.voxel_m=0`),
all sensors without the laser's leg sections (`--set tracker.laser_legs.weight=0`), all sensors without
the girth reading of the first seconds (`--set tracker.girth.frames=0`), all sensors with the elbows free
(`--body` the shipped human without its elbows' `bend_back_max_rad`), all sensors with the limb search
started from its postures only (`--set tracker.search.keep_bend=[]`), all sensors with the poses written
as fitted (`--set tracker.smoothing.sigma_s=0`), all sensors with the recorded depth ranges (`--set
sensors.depth.range_median.enabled=false`), all sensors with the first frames' fits kept (`--set
tracker.refine.enabled=false`: nothing is tracked again; on a log whose body changes, the first 27 or so
frames are tracked twice with it), all sensors with the start refined forwards only (`--set
tracker.refine.direction=forward`: one pass over those frames, not two), all sensors with the ensemble
(`--ensemble`: three trackers on the same measurements, each frame written from the best; the stage
figures are the written member's) and all sensors (the default). The
figures are ratios against the baseline of the same run, so they compare across machines; absolute
frames per second are printed too. Per-stage figures are medians over the frames of
the timing CSV the run wrote (milliseconds per frame), and per ICP step from the steps CSV. The limb
search fits postures in few frames: its mean per frame, the median (the check every frame makes) and the
share of frames it searched in are printed too.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

VARIANTS = {
    "tof only (baseline)": {"sensors": frozenset({"tof"})},
    "all, 6 ICP steps": {"overrides": (("tracker.icp.max_steps", "6"),)},
    "all, no limb search": {"overrides": (("tracker.search.min_unexplained", "0"),)},
    "all, no proportion trials": {"overrides": (("tracker.proportions.trials", "0"),)},
    "all, no static background": {"overrides": (("tracker.background.voxel_m", "0"),)},
    "all, no laser legs": {"overrides": (("tracker.laser_legs.weight", "0"),)},
    "all, no girth reading": {"overrides": (("tracker.girth.frames", "0"),)},
    "all, elbows free": {"body": "elbows free"},  # written into the run's temporary folder (`_free_elbows`)
    "all, postures only": {"overrides": (("tracker.search.keep_bend", "[]"),)},
    "all, no smoothing": {"overrides": (("tracker.smoothing.sigma_s", "0"),)},
    "all, no range median": {"overrides": (("sensors.depth.range_median.enabled", "false"),)},
    "all, first fits kept": {"overrides": (("tracker.refine.enabled", "false"),)},
    "all, start refined forwards only": {"overrides": (("tracker.refine.direction", "forward"),)},
    "all, ensemble": {"ensemble": True},
    "all sensors": {},
}
BASELINE = "tof only (baseline)"
_SEARCHED_S = 0.005  # a frame whose limb search took longer fitted postures (the check alone: under 1 ms)


def _median(values) -> float:
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else float("nan")


def _free_elbows(folder: Path) -> Path:
    """The shipped body model without the elbows' bend limit, written to `folder`; its path."""
    import json

    from voodoo_cli.model.io import shipped_body_path

    doc = json.loads(shipped_body_path().read_text(encoding="utf-8"))
    for joint in doc["joints"]:
        joint.pop("bend_back_max_rad", None)
    path = folder / "elbows-free.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def _run(log: Path, out: Path, options) -> tuple[object, list[dict], list[dict]]:
    from voodoo_cli.outputs.timing import read_table_records
    from voodoo_cli.pipeline import output_paths, track_log

    report = track_log(log, out, options)
    if report.status == "failed":
        raise SystemExit(f"bench_track: {report.error}")
    paths = output_paths(log, out)
    return report, read_table_records(paths.timing, "timing"), read_table_records(paths.steps, "steps")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="*", type=Path, help="MCAP logs (default: sample_logs/*.mcap)")
    parser.add_argument("--repeat", type=int, default=1, help="runs per variant; the fastest counts")
    parser.add_argument("--end", type=float, default=None, help="track only the first END seconds of each log")
    parser.add_argument("--only", action="append", default=[], metavar="TEXT",
                        help="run only the variants whose name contains TEXT (repeatable; the baseline always runs)")
    args = parser.parse_args(argv)

    from voodoo_cli.pipeline_config import TrackOptions
    from voodoo_cli.tracking.types import STAGES, STEP_STAGES

    logs = args.logs or sorted((ROOT / "sample_logs").glob("*.mcap"))
    if not logs:
        print("bench_track: no logs (sample_logs/*.mcap is empty; make them with `voodoo simulate`)", file=sys.stderr)
        return 1
    stage_cols = ["s_measurements", *(f"s_{s}" for s in STAGES), "s_total"]
    print(f"{'log':<16} {'variant':<20} {'frames':>6} {'fps':>7} {'ratio':>6} {'steps':>5} "
          + " ".join(f"{c[2:]:>9}" for c in stage_cols) + "   (median ms per frame)")
    with tempfile.TemporaryDirectory(prefix="bench_track_") as tmp:
        free_elbows = _free_elbows(Path(tmp))
        for log in logs:
            baseline_fps = None
            for name, changes in VARIANTS.items():
                if args.only and name != BASELINE and not any(text in name for text in args.only):
                    continue
                if changes.get("body") == "elbows free":
                    changes = {**changes, "body": free_elbows}
                options = TrackOptions(force=True, end_s=args.end, **changes)
                best = None
                for _ in range(max(1, args.repeat)):
                    run = _run(log, Path(tmp) / name.replace(" ", "_"), options)
                    if best is None or run[0].fps > best[0].fps:
                        best = run
                report, frames, steps = best
                baseline_fps = baseline_fps or report.fps
                ratio = report.fps / baseline_fps if baseline_fps else float("nan")
                medians = [1e3 * _median(r[c] for r in frames) for c in stage_cols]
                print(f"{log.stem:<16} {name:<20} {report.frames:>6} {report.fps:>7.1f} {ratio:>6.2f} "
                      f"{report.mean_icp_steps:>5.2f} " + " ".join(f"{m:>9.3f}" for m in medians))
                search = [r["s_limb_search"] for r in frames]
                if search and any(search):
                    # every frame counts the unexplained points (the median); a search fits postures (> 5 ms)
                    ran = sum(1 for v in search if v > _SEARCHED_S) / len(search)
                    total_ms = 1e3 * statistics.fmean(r["s_total"] for r in frames)
                    print(f"{'':<16} {'  limb search':<20} mean {1e3 * statistics.fmean(search):.1f} ms per frame "
                          f"(check {1e3 * _median(search):.2f} ms), searched in {100 * ran:.0f} % of the frames; "
                          f"mean total {total_ms:.1f} ms")
                if steps:
                    per_step = {c: 1e6 * _median(r[f"s_{c}"] for r in steps) for c in STEP_STAGES}
                    n = _median(r["n_measurements"] for r in steps)
                    us = 1e6 * _median(r["s_step"] for r in steps)
                    print(f"{'':<16} {'  per ICP step':<20} median {n:.0f} measurements, {us:.0f} us/step: "
                          + ", ".join(f"{k} {v:.0f} us" for k, v in per_step.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
