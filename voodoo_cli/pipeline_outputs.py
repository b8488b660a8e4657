"""The three output files of one log: their names, the rerun check, and writing them together.

`LogOutputs` enters the pose-sequence writer and the two CSV writers together; every file streams to
`NAME.partial` and all three are renamed only on a clean exit, the poses file last (so a poses file
with the current fingerprint is never beside reports of another run). `outputs_complete` is the
rerun rule of docs/track.md: all three files exist and the poses header's `run.settings_sha256` is
the fingerprint of the current run.
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from voodoo_cli.pipeline_config import ALL_SENSORS, ResolvedRun

if TYPE_CHECKING:
    from voodoo_cli.tracking.settings import Smoothing

__all__ = ["LogOutputs", "OutputPaths", "log_identity", "output_paths", "outputs_complete", "run_header"]

POSES_SUFFIX = ".poses.jsonl"
TIMING_SUFFIX = ".timing.csv"
STEPS_SUFFIX = ".steps.csv"


@dataclass(frozen=True)
class OutputPaths:
    """The three output files of one log."""

    poses: Path
    timing: Path
    steps: Path

    def all(self) -> tuple[Path, Path, Path]:
        return (self.poses, self.timing, self.steps)


def output_paths(log: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> OutputPaths:
    """`out_dir/STEM.poses.jsonl` etc., STEM being the log's file name without `.mcap`."""
    stem = Path(log).name
    if stem.lower().endswith(".mcap"):
        stem = stem[: -len(".mcap")]
    out_dir = Path(out_dir)
    return OutputPaths(
        poses=out_dir / f"{stem}{POSES_SUFFIX}",
        timing=out_dir / f"{stem}{TIMING_SUFFIX}",
        steps=out_dir / f"{stem}{STEPS_SUFFIX}",
    )


def log_identity(log: Path) -> dict[str, Any]:
    """What fingerprints the input log itself: its size and modification time (cheap; no hashing)."""
    st = Path(log).stat()
    return {"size_bytes": st.st_size, "mtime_ns": st.st_mtime_ns}


def _read_header(path: Path) -> dict[str, Any] | None:
    try:
        with open(path, encoding="utf-8") as handle:
            header = json.loads(handle.readline())
    except (OSError, ValueError):
        return None
    return header if isinstance(header, dict) else None


def outputs_complete(paths: OutputPaths, settings_sha256: str) -> bool:
    """True when all three files exist and the poses header carries `settings_sha256`."""
    if not all(p.is_file() for p in paths.all()):
        return False
    header = _read_header(paths.poses)
    run = (header or {}).get("run") or {}
    return isinstance(run, dict) and run.get("settings_sha256") == settings_sha256


class LogOutputs:
    """The three writers of one log, entered together; renamed together (poses last) on a clean exit."""

    def __init__(self, paths: OutputPaths, header: dict[str, Any], smoothing: Smoothing | None = None) -> None:
        from voodoo_cli.outputs.smoothing import PoseSmoother

        self.paths = paths
        self.header = header
        # the poses are written smoothed in time, a few frames behind (`outputs/smoothing.py`; `smoothing`
        # the tracker settings' group, None: as tracked)
        self._smoother = PoseSmoother(0.0) if smoothing is None else PoseSmoother(
            smoothing.sigma_s, smoothing.reach_sigmas, smoothing.degree)
        self._stack = contextlib.ExitStack()
        self.frames = 0
        self.tracked = 0
        self.icp_steps = 0

    def __enter__(self) -> LogOutputs:
        from voodoo_cli.outputs.poses import PoseSequenceWriter
        from voodoo_cli.outputs.timing import STEPS_COLUMNS, TIMING_COLUMNS, CsvTableWriter

        # Entered poses first, so that ExitStack closes (renames) it last.
        self._poses = self._stack.enter_context(PoseSequenceWriter(self.paths.poses, self.header))
        self._timing = self._stack.enter_context(CsvTableWriter(self.paths.timing, TIMING_COLUMNS))
        self._steps = self._stack.enter_context(CsvTableWriter(self.paths.steps, STEPS_COLUMNS))
        return self

    def write(self, index: int, result, measurements, s_measurements: float) -> None:
        from voodoo_cli.outputs.poses import frame_record
        from voodoo_cli.outputs.timing import step_rows, timing_row

        counts = dict(getattr(measurements, "counts", {}) or {})
        if getattr(result, "skin_off_tone", 0):  # of counts["skin"], the blobs not of the person's skin tone
            counts["skin_off_tone"] = int(result.skin_off_tone)
        record = frame_record(
            t_ns=result.stamp_ns,
            frame=index,
            status=result.status,
            icp_steps=result.icp_steps,
            residual_m=result.residual_m,
            inlier_ratio=result.inlier_ratio,
            measurements=counts,
            limb2fixed=result.limb2fixed,
            shapes=result.shapes,
            joints_xyz=result.joints_xyz,
            skin_tone_crcb=getattr(result, "skin_tone_crcb", None),
        )
        for ready in self._smoother.push(record):
            self._poses.write(ready)
        self._timing.write(
            timing_row(
                frame=index,
                result=result,
                counts=counts,
                n_camera_features=int(getattr(measurements, "n_rays", 0)),
                s_measurements=s_measurements,
            )
        )
        self._steps.write_many(step_rows(frame=index, result=result))
        self.frames += 1
        self.tracked += int(result.status != "lost")
        self.icp_steps += int(result.icp_steps)

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:  # the frames the smoother still holds (the last run's end)
            try:
                for ready in self._smoother.flush():
                    self._poses.write(ready)
            except BaseException as error:  # the files are discarded as for any other failure
                if not self._stack.__exit__(type(error), error, error.__traceback__):
                    raise
                return False
        return bool(self._stack.__exit__(exc_type, exc, tb))


def run_header(
    run: ResolvedRun,
    log: Path,
    fixed_frame: str,
    sensors_used: dict[str, str | None],
    sha: str,
    calibration: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The poses header (docs/contracts.md) of `log` tracked in `fixed_frame` with the sensors' topics
    `sensors_used`, plus `sensor_settings` and `run` (carrying the fingerprint `sha`). `run` holds the
    body and tracker settings actually used (the calibrated ones under `--calibrate`); `calibration` is
    the shape calibration's report (`voodoo_cli.tracking.calibrate`), None without `--calibrate`."""
    from voodoo_cli.outputs.poses import make_header

    body = run.body
    joint_names = list(getattr(body, "joint_names", []) or [])
    header = make_header(
        source_log=str(log),
        frame_id=fixed_frame,
        body_model=run.body_json,
        tracker_settings=run.tracker_json,
        joint_names=joint_names,
        sensors=sensors_used,
        calibration=calibration,
    )
    o = run.options
    # Extra keys beyond docs/contracts.md (the header schema allows them): the sensor settings used and
    # what a rerun compares (docs/track.md "Reruns").
    header["sensor_settings"] = run.sensor_json
    header["run"] = {
        "settings_sha256": sha,
        "sensors_fused": sorted(o.sensors or ALL_SENSORS),
        "window_s": [o.start_s, o.end_s],
        "up": o.up,
        "init": None if run.init is None else {"path": run.init.path, "frame": run.init.frame},
        "calibrate": o.calibrate,
        "fixed_sizes": o.fixed_sizes,
        "ensemble": o.ensemble,
    }
    return header
