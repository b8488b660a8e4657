"""Numbers from the timing reports: frame rate, time per frame, ICP steps, per-stage shares, and the
linear model of the time per ICP step against the measurement count (paper section 7, Fig. 9:
"the time scales linearly with the number of measurements").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from voodoo_cli.bench.timing import FRAME_STAGE_COLUMNS, STEP_STAGE_COLUMNS, LogTiming

__all__ = ["LinearFit", "LogSummary", "fit_linear", "frames_table", "step_cost_points", "summarise"]

STAGE_NAMES = (*(c.removeprefix("s_") for c in FRAME_STAGE_COLUMNS), "other")


@dataclass(frozen=True)
class LinearFit:
    """Least-squares line `seconds = intercept_s + slope_s * n_measurements` over `n_points` ICP steps."""

    slope_s: float
    intercept_s: float
    r_squared: float
    n_points: int
    source: str  # "steps" (steps.csv rows) or "frames" (per-frame averages, when there is no steps.csv)

    @property
    def slope_us_per_measurement(self) -> float:
        return self.slope_s * 1e6

    @property
    def intercept_ms(self) -> float:
        return self.intercept_s * 1e3


@dataclass(frozen=True)
class LogSummary:
    """The summary of one log (or of all logs together, `name` "all"). Times in milliseconds;
    NaN where the reports do not hold the figure (e.g. an empty log)."""

    name: str
    frames: int
    tracked_pct: float  # frames whose status is not "lost"
    fps_median: float  # 1 / median time per frame
    time_median_ms: float
    time_p95_ms: float
    time_mean_ms: float
    icp_steps_mean: float
    icp_steps_max: int
    stage_median_ms: dict[str, float]  # STAGE_NAMES -> median per frame
    stage_share: dict[str, float]  # STAGE_NAMES -> share of the summed total time (0..1)
    fit: LinearFit | None
    frames_source: str  # "timing" (timing.csv) or "steps" (rebuilt from steps.csv)


def frames_table(log: LogTiming) -> pd.DataFrame | None:
    """One row per frame with at least frame, icp_steps, s_total and the stage columns.

    From timing.csv when present; else rebuilt from steps.csv (steps counted, step times summed;
    stages outside the ICP loop are then unknown: NaN).
    """
    if log.frames is not None:
        return log.frames
    if log.steps is None:
        return None
    grouped = log.steps.groupby("frame", sort=True)
    table = pd.DataFrame({"icp_steps": grouped.size(), "s_total": grouped["s_step"].sum()})
    for column in FRAME_STAGE_COLUMNS:
        table[column] = grouped[column].sum() if column in STEP_STAGE_COLUMNS else np.nan
    table["status"] = "tracking"
    return table.reset_index()


def step_cost_points(log: LogTiming) -> tuple[np.ndarray, np.ndarray, str]:
    """(n_measurements (K,), seconds per ICP step (K,), source) for Fig. 9.

    From steps.csv: one point per ICP step. Without it, one point per frame from timing.csv: the
    in-loop stage times divided by the ICP steps, against points after downsampling plus rays.
    """
    if log.steps is not None:
        return log.steps["n_measurements"].to_numpy(float), log.steps["s_step"].to_numpy(float), "steps"
    if log.frames is None:
        return np.zeros(0), np.zeros(0), "frames"
    f = log.frames[log.frames["icp_steps"] > 0]
    seconds = f[list(STEP_STAGE_COLUMNS)].sum(axis=1) / f["icp_steps"]
    n = f["n_after_downsampling"] + f["n_camera_features"]
    return n.to_numpy(float), seconds.to_numpy(float), "frames"


def fit_linear(n_measurements: np.ndarray, seconds: np.ndarray, source: str = "steps") -> LinearFit | None:
    """Ordinary least squares of seconds on measurement count; None with fewer than two distinct counts."""
    x = np.asarray(n_measurements, dtype=float)
    y = np.asarray(seconds, dtype=float)
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    if x.size < 2 or np.ptp(x) == 0:
        return None
    A = np.column_stack([x, np.ones_like(x)])
    (slope, intercept), *_ = np.linalg.lstsq(A, y, rcond=None)
    residual = y - (slope * x + intercept)
    total = float(np.sum((y - y.mean()) ** 2))
    r_squared = 1.0 - float(np.sum(residual**2)) / total if total > 0 else 1.0
    return LinearFit(float(slope), float(intercept), r_squared, int(x.size), source)


def _nan_stat(values: pd.Series, fn) -> float:
    values = values.dropna()
    return float(fn(values)) if len(values) else math.nan


def summarise(name: str, logs: list[LogTiming]) -> LogSummary:
    """Summary over the frames and steps of `logs` (one log, or several pooled)."""
    tables = [t for t in (frames_table(log) for log in logs) if t is not None]
    frames = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame(columns=["s_total", "icp_steps"])
    total = frames["s_total"].astype(float)
    n = len(frames)
    median_s = _nan_stat(total, np.median)
    stage_median: dict[str, float] = {}
    stage_share: dict[str, float] = {}
    total_sum = float(total.sum()) if n else math.nan
    stage_sum = 0.0
    for column in FRAME_STAGE_COLUMNS:
        values = frames[column].astype(float) if column in frames else pd.Series(dtype=float)
        stage = column.removeprefix("s_")
        stage_median[stage] = _nan_stat(values, np.median) * 1e3
        s = float(values.sum()) if values.notna().any() else math.nan
        stage_sum += 0.0 if math.isnan(s) else s
        stage_share[stage] = s / total_sum if total_sum and not math.isnan(s) else math.nan
    # Whatever the stages do not account for (bookkeeping, loss detection, writing): kept visible.
    in_stages = frames[list(FRAME_STAGE_COLUMNS)].astype(float).fillna(0).sum(axis=1) if n else 0.0
    other = (total - in_stages).clip(lower=0)
    stage_median["other"] = _nan_stat(other, np.median) * 1e3
    stage_share["other"] = max(0.0, total_sum - stage_sum) / total_sum if total_sum else math.nan

    xs, ys, sources = [], [], set()
    for log in logs:
        x, y, source = step_cost_points(log)
        xs.append(x)
        ys.append(y)
        if x.size:
            sources.add(source)
    fit = fit_linear(np.concatenate(xs), np.concatenate(ys), "+".join(sorted(sources)) or "steps") if xs else None
    status = frames["status"] if "status" in frames else pd.Series(dtype=str)
    steps = frames["icp_steps"].astype(float)
    return LogSummary(
        name=name,
        frames=n,
        tracked_pct=100.0 * float((status != "lost").mean()) if n else math.nan,
        fps_median=1.0 / median_s if median_s and not math.isnan(median_s) else math.nan,
        time_median_ms=median_s * 1e3,
        time_p95_ms=_nan_stat(total, lambda v: np.percentile(v, 95)) * 1e3,
        time_mean_ms=_nan_stat(total, np.mean) * 1e3,
        icp_steps_mean=_nan_stat(steps, np.mean),
        icp_steps_max=int(steps.max()) if n and steps.notna().any() else 0,
        stage_median_ms=stage_median,
        stage_share=stage_share,
        fit=fit,
        frames_source="timing" if all(log.frames is not None for log in logs) else "steps",
    )
