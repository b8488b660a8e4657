"""`voodoo bench`: timing reports in, the paper's Figs. 7–9, a stage breakdown and a summary table out.

Writes into the output directory: `fig7_icp_steps`, `fig8_time_vs_icp_steps`,
`fig9_step_time_vs_measurements` and `stage_breakdown` (each `.png` and `.svg`), `summary.csv` (one
row per log and a row "all" when there are several) and `summary.md` (the same as Markdown tables).
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from voodoo_cli.bench.summary import STAGE_NAMES, LogSummary, summarise
from voodoo_cli.bench.timing import LogTiming, find_timing_logs
from voodoo_cli.json_strict import finite
from voodoo_cli.outputs.atomic import atomic_output

__all__ = ["BenchReport", "run_bench", "summary_markdown", "summary_rows"]


@dataclass(frozen=True)
class BenchReport:
    """What `run_bench` measured and wrote. `overall` pools every log (it is the only log's summary
    when there is one)."""

    logs: tuple[LogSummary, ...]
    overall: LogSummary
    files: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        rows = summary_rows(self)
        return {"logs": rows[:-1] if len(self.logs) > 1 else rows, "overall": rows[-1], "files": list(self.files)}

    def to_json(self) -> str:
        return json.dumps(finite(self.to_dict()), indent=2)

    def to_text(self) -> str:
        return summary_markdown(self)


def _row(s: LogSummary) -> dict[str, Any]:
    row: dict[str, Any] = {
        "log": s.name,
        "frames": s.frames,
        "tracked_pct": s.tracked_pct,
        "fps_median": s.fps_median,
        "time_median_ms": s.time_median_ms,
        "time_p95_ms": s.time_p95_ms,
        "time_mean_ms": s.time_mean_ms,
        "icp_steps_mean": s.icp_steps_mean,
        "icp_steps_max": s.icp_steps_max,
    }
    for stage in STAGE_NAMES:
        row[f"median_ms_{stage}"] = s.stage_median_ms[stage]
    for stage in STAGE_NAMES:
        row[f"share_{stage}"] = s.stage_share[stage]
    fit = s.fit
    row["fit_slope_us_per_measurement"] = fit.slope_us_per_measurement if fit else math.nan
    row["fit_intercept_ms"] = fit.intercept_ms if fit else math.nan
    row["fit_r2"] = fit.r_squared if fit else math.nan
    row["fit_points"] = fit.n_points if fit else 0
    row["fit_source"] = fit.source if fit else ""
    return row


def summary_rows(report: BenchReport) -> list[dict[str, Any]]:
    """One flat row per log, then the overall row when there are several logs."""
    rows = [_row(s) for s in report.logs]
    if len(report.logs) > 1:
        rows.append(_row(report.overall))
    return rows


def _fmt(value: Any, digits: int = 3) -> str:
    if isinstance(value, float):
        return "–" if not math.isfinite(value) else f"{value:.{digits}g}"
    return str(value)


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def summary_markdown(report: BenchReport) -> str:
    """The summary as two Markdown tables: per log, and per stage."""
    summaries = list(report.logs) + ([report.overall] if len(report.logs) > 1 else [])
    overview = _table(
        ["log", "frames", "fps (median)", "median ms/frame", "p95 ms/frame", "mean ICP steps",
         "µs per measurement", "intercept ms", "R²"],
        [
            [s.name, str(s.frames), _fmt(s.fps_median), _fmt(s.time_median_ms), _fmt(s.time_p95_ms),
             _fmt(s.icp_steps_mean), _fmt(s.fit.slope_us_per_measurement) if s.fit else "–",
             _fmt(s.fit.intercept_ms) if s.fit else "–", _fmt(s.fit.r_squared) if s.fit else "–"]
            for s in summaries
        ],
    )  # fmt: skip
    o = report.overall
    stages = _table(
        ["stage", "median ms/frame", "share of total"],
        [
            [stage, _fmt(o.stage_median_ms[stage]), "–" if not math.isfinite(o.stage_share[stage])
             else f"{100 * o.stage_share[stage]:.1f} %"]
            for stage in STAGE_NAMES
        ],
    )  # fmt: skip
    fit_note = (
        f"Time per ICP step ≈ {o.fit.intercept_ms:.3g} ms + {o.fit.slope_us_per_measurement:.3g} µs × measurements "
        f"(least squares over {o.fit.n_points} {'ICP steps' if o.fit.source == 'steps' else 'points'}, "
        f"R² = {o.fit.r_squared:.3f})."
        if o.fit
        else "No linear fit: fewer than two distinct measurement counts."
    )
    scope = "all logs pooled" if len(report.logs) > 1 else o.name
    return f"{overview}\n\nStages ({scope}):\n\n{stages}\n\n{fit_note}\n"


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with atomic_output(path) as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()})


def run_bench(
    inputs: Iterable[str | os.PathLike[str]], out_dir: str | os.PathLike[str], *, plots: bool = True
) -> BenchReport:
    """Read the timing reports named by `inputs` (files or directories), write figures and summaries
    into `out_dir`, and return the report. `InputError` for a missing or malformed CSV."""
    logs: list[LogTiming] = find_timing_logs(inputs)
    out = Path(out_dir)
    summaries = tuple(summarise(log.name, [log]) for log in logs)
    overall = summaries[0] if len(logs) == 1 else summarise("all", logs)
    files: list[Path] = []
    if plots:
        from voodoo_cli.bench.plots import plot_all

        files += plot_all(logs, overall.fit, out)
    report = BenchReport(logs=summaries, overall=overall, files=())
    _write_csv(out / "summary.csv", summary_rows(report))
    files.append(out / "summary.csv")
    with atomic_output(out / "summary.md") as handle:
        handle.write("# voodoo bench summary\n\n" + summary_markdown(report))
    files.append(out / "summary.md")
    return BenchReport(logs=summaries, overall=overall, files=tuple(str(p) for p in files))
