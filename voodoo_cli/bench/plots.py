"""The paper's timing figures (section 7) drawn with matplotlib, each saved as PNG and SVG.

- Fig. 7: ICP steps per frame over the frame index;
- Fig. 8: time per frame against the number of ICP steps (every frame, and the median per step count);
- Fig. 9: time per ICP step against the number of measurements, with the least-squares line;
- a per-stage breakdown: mean time per frame of each stage, stacked, per ICP step count.

matplotlib is imported inside the functions (Agg backend: no display needed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from voodoo_cli.bench.summary import STAGE_NAMES, LinearFit, frames_table, step_cost_points
from voodoo_cli.bench.timing import FRAME_STAGE_COLUMNS, LogTiming
from voodoo_cli.outputs.atomic import atomic_output

__all__ = ["FIGURES", "plot_all", "save_figure"]

FIGURES = ("fig7_icp_steps", "fig8_time_vs_icp_steps", "fig9_step_time_vs_measurements", "stage_breakdown")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, base: Path) -> list[Path]:
    """Write `base.png` and `base.svg` atomically; close the figure. Returns the two paths."""
    paths = []
    for ext in ("png", "svg"):
        target = base.with_suffix(f".{ext}")
        with atomic_output(target, "wb") as handle:
            fig.savefig(handle, format=ext, dpi=120, bbox_inches="tight")
        paths.append(target)
    _pyplot().close(fig)
    return paths


def _legend(ax, n: int) -> None:
    if 1 < n <= 12:
        _legend_if_any(ax, fontsize="small")


def _legend_if_any(ax, **kw) -> None:
    if ax.get_legend_handles_labels()[0]:  # an empty log has nothing to name
        ax.legend(**kw)


def fig7_icp_steps(logs: list[LogTiming]):
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for log in logs:
        frames = frames_table(log)
        if frames is None or frames.empty:
            continue
        ax.plot(frames["frame"], frames["icp_steps"], drawstyle="steps-mid", lw=1, label=log.name)
    ax.set_xlabel("frame")
    ax.set_ylabel("ICP steps")
    ax.set_title("Fig. 7: ICP steps per frame")
    ax.yaxis.get_major_locator().set_params(integer=True)
    ax.grid(alpha=0.3)
    _legend(ax, len(logs))
    return fig


def fig8_time_vs_steps(logs: list[LogTiming]):
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    rng = np.random.default_rng(0)  # horizontal jitter only, so equal step counts do not hide each other
    pooled = []
    for log in logs:
        frames = frames_table(log)
        if frames is None or frames.empty:
            continue
        steps = frames["icp_steps"].to_numpy(float)
        ms = frames["s_total"].to_numpy(float) * 1e3
        ax.scatter(steps + rng.uniform(-0.12, 0.12, steps.size), ms, s=6, alpha=0.4, label=log.name)
        pooled.append(pd.DataFrame({"steps": steps, "ms": ms}))
    if pooled:
        median = pd.concat(pooled).groupby("steps")["ms"].median()
        ax.plot(median.index, median.to_numpy(), "k-o", ms=5, lw=1.5, label="median")
    ax.set_xlabel("ICP steps in the frame")
    ax.set_ylabel("time per frame [ms]")
    ax.set_title("Fig. 8: time per frame vs. ICP steps")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.grid(alpha=0.3)
    _legend_if_any(ax, fontsize="small")
    return fig


def fig9_step_time(logs: list[LogTiming], fit: LinearFit | None):
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    x_all = []
    for log in logs:
        x, seconds, source = step_cost_points(log)
        if x.size == 0:
            continue
        ax.scatter(x, seconds * 1e3, s=6, alpha=0.4, label=log.name if len(logs) > 1 else f"ICP {source}")
        x_all.append(x)
    if fit is not None and x_all:
        xs = np.array([0.0, float(np.max(np.concatenate(x_all)))])
        ax.plot(xs, (fit.intercept_s + fit.slope_s * xs) * 1e3, "k-", lw=1.5, label="least-squares fit")
        ax.text(
            0.02,
            0.97,
            f"slope {fit.slope_us_per_measurement:.3g} µs / measurement\n"
            f"intercept {fit.intercept_ms:.3g} ms\n$R^2$ = {fit.r_squared:.3f} (n = {fit.n_points})",
            transform=ax.transAxes,
            va="top",
            fontsize="small",
            bbox={"boxstyle": "round", "fc": "white", "alpha": 0.8},
        )
    ax.set_xlabel("measurements in the ICP step")
    ax.set_ylabel("time per ICP step [ms]")
    ax.set_title("Fig. 9: time per ICP step vs. measurements")
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    _legend_if_any(ax, fontsize="small", loc="lower right")
    return fig


def stage_breakdown(logs: list[LogTiming]):
    plt = _pyplot()
    tables = [t for t in (frames_table(log) for log in logs) if t is not None and not t.empty]
    fig, ax = plt.subplots(figsize=(7, 4))
    if tables:
        frames = pd.concat(tables, ignore_index=True)
        stages = frames[list(FRAME_STAGE_COLUMNS)].astype(float).fillna(0.0)
        stages["s_other"] = (frames["s_total"].astype(float) - stages.sum(axis=1)).clip(lower=0)
        mean_ms = stages.groupby(frames["icp_steps"].astype(int)).mean() * 1e3
        counts = frames.groupby(frames["icp_steps"].astype(int)).size()
        labels = [str(s) for s in mean_ms.index]
        bottom = np.zeros(len(mean_ms))
        colours = plt.get_cmap("tab10")
        for i, (column, stage) in enumerate(zip([*FRAME_STAGE_COLUMNS, "s_other"], STAGE_NAMES)):
            values = mean_ms[column].to_numpy()
            ax.bar(labels, values, bottom=bottom, label=stage, color=colours(i % 10))
            bottom += values
        for x, (top, count) in enumerate(zip(bottom, counts.to_numpy())):
            ax.annotate(f"n={count}", (x, top), ha="center", va="bottom", fontsize="x-small")
    ax.set_xlabel("ICP steps in the frame")
    ax.set_ylabel("mean time per frame [ms]")
    ax.set_title("Time per frame by stage")
    _legend_if_any(ax, fontsize="x-small", ncol=3)
    ax.grid(alpha=0.3, axis="y")
    return fig


def plot_all(logs: list[LogTiming], fit: LinearFit | None, out_dir: Path) -> list[Path]:
    """Draw and save every figure into `out_dir`; returns the written paths (PNG and SVG of each)."""
    figures = {
        "fig7_icp_steps": lambda: fig7_icp_steps(logs),
        "fig8_time_vs_icp_steps": lambda: fig8_time_vs_steps(logs),
        "fig9_step_time_vs_measurements": lambda: fig9_step_time(logs, fit),
        "stage_breakdown": lambda: stage_breakdown(logs),
    }
    paths: list[Path] = []
    for name in FIGURES:
        paths += save_figure(figures[name](), out_dir / name)
    return paths
