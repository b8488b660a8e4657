"""Files `voodoo eval` writes beside its summary (names from the poses file's NAME):

- `NAME.joint_errors.csv`: one row per matched frame and joint:
  `frame,t_ns,truth_t_ns,status,joint,group,error_mm,dx_mm,dy_mm,dz_mm` (estimate minus truth,
  in the poses' frame_id; empty cells where the joint is missing in the estimate or the truth);
- `NAME.joint_errors.png`: error over time, one panel per joint group (torso/head, arms, legs),
  lost frames shaded;
- `NAME.eval.json`: the summary (`EvalReport.to_json()`).
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
from pathlib import Path

import numpy as np

from voodoo_cli.evaluation.metrics import JOINT_GROUPS, WITHIN_MM, EvalReport, evaluate, joint_group
from voodoo_cli.outputs.atomic import atomic_output

__all__ = ["output_stem", "plot_errors", "run_eval", "write_errors_csv"]

ERROR_COLUMNS = ("frame", "t_ns", "truth_t_ns", "status", "joint", "group", "error_mm", "dx_mm", "dy_mm", "dz_mm")


def output_stem(poses_path: str | os.PathLike[str]) -> str:
    """NAME of `NAME.poses.jsonl` (or of any other file name, without its last suffix)."""
    name = Path(poses_path).name
    for suffix in (".poses.jsonl", ".jsonl"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return Path(name).stem


def _cell(value: float) -> str:
    return "" if not math.isfinite(value) else f"{value:.3f}"


def write_errors_csv(report: EvalReport, path: str | os.PathLike[str]) -> Path:
    """The per-frame, per-joint error table (columns ERROR_COLUMNS)."""
    path = Path(path)
    groups = [joint_group(n) for n in report.joints]
    with atomic_output(path) as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(ERROR_COLUMNS)
        for row in range(report.n_matched):
            for j, name in enumerate(report.joints):
                dx, dy, dz = report.deltas_mm[row, j]
                writer.writerow([
                    int(report.frame_indices[row]), int(report.frame_t_ns[row]), int(report.truth_t_ns[row]),
                    report.frame_status[row], name, groups[j], _cell(float(report.errors_mm[row, j])),
                    _cell(float(dx)), _cell(float(dy)), _cell(float(dz)),
                ])  # fmt: skip
    return path


def plot_errors(report: EvalReport, path: str | os.PathLike[str]) -> Path:
    """PNG of the joint errors over time, one panel per joint group."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    path = Path(path)
    groups = [g for g in JOINT_GROUPS if any(joint_group(n) == g for n in report.joints)]
    t_s = (report.frame_t_ns - report.frame_t_ns[0]) / 1e9 if report.n_matched else np.zeros(0)
    lost = np.array([s == "lost" for s in report.frame_status])
    fig, axes = plt.subplots(len(groups), 1, figsize=(9, 2.4 * len(groups) + 0.6), sharex=True, squeeze=False)
    for ax, group in zip(axes[:, 0], groups):
        for j, name in enumerate(report.joints):
            if joint_group(name) == group:
                ax.plot(t_s, report.errors_mm[:, j], lw=1, label=name)
        ax.axhline(WITHIN_MM, color="grey", ls="--", lw=0.8)
        if lost.any():
            ax.fill_between(t_s, 0, 1, where=lost, transform=ax.get_xaxis_transform(), color="red", alpha=0.12, lw=0)
        stats = report.per_group[group]
        ax.set_title(f"{group}: mean {stats.mean_mm:.1f} mm", fontsize="medium", loc="left")
        ax.set_ylabel("error [mm]")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize="x-small", ncol=2, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1, 0].set_xlabel("time since the first matched frame [s]")
    fig.suptitle(
        f"{output_stem(report.poses_path)}: mean joint error {report.overall.mean_mm:.1f} mm, "
        f"{report.overall.within_10cm_pct:.1f} % within 10 cm (dashed)",
        fontsize="medium",
    )
    with atomic_output(path, "wb") as handle:
        fig.savefig(handle, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def run_eval(
    poses_path: str | os.PathLike[str],
    truth_path: str | os.PathLike[str],
    *,
    out_dir: str | os.PathLike[str] | None = None,
    joints: list[str] | None = None,
    tolerance_ns: int | None = None,
    plot: bool = True,
) -> EvalReport:
    """`evaluate`, then write NAME.joint_errors.csv, NAME.joint_errors.png and NAME.eval.json into
    `out_dir` (default: the poses file's folder). The returned report lists the files written."""
    report = evaluate(poses_path, truth_path, joints=joints, tolerance_ns=tolerance_ns)
    out = Path(poses_path).parent if out_dir is None else Path(out_dir)
    stem = output_stem(poses_path)
    files = [write_errors_csv(report, out / f"{stem}.joint_errors.csv")]
    if plot:
        files.append(plot_errors(report, out / f"{stem}.joint_errors.png"))
    summary = out / f"{stem}.eval.json"
    files.append(summary)
    report = dataclasses.replace(report, files=tuple(str(p) for p in files))
    with atomic_output(summary) as handle:
        handle.write(report.to_json() + "\n")
    return report
