"""`voodoo bench` on generated timing reports with the columns of docs/contracts.md."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from voodoo_cli.bench import fit_linear, run_bench
from voodoo_cli.errors import InputError

# Pinned from docs/contracts.md "Timing reports" (not imported: the test checks the contract).
TIMING_COLUMNS = (
    "frame,t_ns,status,n_tof,n_laser,n_camera_features,n_background,n_after_body_box,n_after_limb_boxes,"
    "n_after_downsampling,n_correspondences,icp_steps,residual_m,s_measurements,s_background,s_body_box,s_limb_boxes,"
    "s_downsampling,s_closest_point,s_rays,s_joints,s_fit,s_limb_search,s_total"
).split(",")
STEPS_COLUMNS = (
    "frame,step,n_measurements,n_measured_correspondences,n_artificial_correspondences,error_m,s_closest_point,"
    "s_rays,s_joints,s_fit,s_step"
).split(",")

SLOPE_S = 2.5e-6  # seconds per measurement per ICP step
INTERCEPT_S = 1.5e-3
SHARES = {"s_closest_point": 0.6, "s_rays": 0.05, "s_joints": 0.15, "s_fit": 0.2}
FIXED = {"s_measurements": 0.004, "s_background": 0.0015, "s_body_box": 0.001, "s_limb_boxes": 0.002,
         "s_downsampling": 0.0005, "s_limb_search": 0.0}


def make_reports(folder: Path, name: str = "wave", frames: int = 120, seed: int = 0, noise_s: float = 0.0,
                 lost: int = 0) -> tuple[Path, Path]:
    """NAME.timing.csv + NAME.steps.csv where time per step = INTERCEPT_S + SLOPE_S * n (+ noise)."""
    rng = np.random.default_rng(seed)
    rows, step_rows = [], []
    for f in range(frames):
        k = int(rng.integers(1, 7))
        stages = dict.fromkeys(SHARES, 0.0)
        counts = []
        for s in range(k):
            n = int(rng.integers(300, 4000))
            counts.append(n)
            t = INTERCEPT_S + SLOPE_S * n + (rng.normal(0, noise_s) if noise_s else 0.0)
            parts = {c: t * w for c, w in SHARES.items()}
            for c in stages:
                stages[c] += parts[c]
            step_rows.append({"frame": f, "step": s, "n_measurements": n, "n_measured_correspondences": n - 5,
                              "n_artificial_correspondences": 40, "error_m": 0.01, **parts, "s_step": t})
        total = sum(stages.values()) + sum(FIXED.values())
        rows.append({"frame": f, "t_ns": 10**18 + f * 66_666_667, "status": "lost" if f < lost else "tracking",
                     "n_tof": 5000, "n_laser": 60, "n_camera_features": 3, "n_background": 1500,
                     "n_after_body_box": 3000,
                     "n_after_limb_boxes": 2900, "n_after_downsampling": round(np.mean(counts)) - 3,
                     "n_correspondences": 1400,
                     "icp_steps": k, "residual_m": 0.012, **FIXED, **stages, "s_total": total})
    folder.mkdir(parents=True, exist_ok=True)
    timing = folder / f"{name}.timing.csv"
    steps = folder / f"{name}.steps.csv"
    pd.DataFrame(rows)[TIMING_COLUMNS].to_csv(timing, index=False)
    pd.DataFrame(step_rows)[STEPS_COLUMNS].to_csv(steps, index=False)
    return timing, steps


def test_fit_recovers_a_known_linear_relation(tmp_path):
    make_reports(tmp_path / "in", noise_s=1e-5, seed=3)
    report = run_bench([tmp_path / "in"], tmp_path / "out", plots=False)
    fit = report.overall.fit
    assert fit is not None and fit.source == "steps"
    assert fit.slope_us_per_measurement == pytest.approx(SLOPE_S * 1e6, rel=0.01)
    assert fit.intercept_ms == pytest.approx(INTERCEPT_S * 1e3, abs=0.02)
    assert fit.r_squared > 0.99


def test_fit_exact_and_degenerate():
    x = np.array([100.0, 200.0, 400.0, 800.0])
    fit = fit_linear(x, 0.001 + 3e-6 * x)
    assert fit.slope_us_per_measurement == pytest.approx(3.0, rel=1e-9)
    assert fit.intercept_ms == pytest.approx(1.0, rel=1e-9)
    assert fit.r_squared == pytest.approx(1.0)
    assert fit_linear(np.array([5.0, 5.0]), np.array([1.0, 2.0])) is None  # one distinct count: no slope


def test_plots_and_summary_are_written(tmp_path):
    timing, _ = make_reports(tmp_path / "in", frames=60, lost=6)
    out = tmp_path / "out"
    report = run_bench([timing], out)  # the steps file beside it is picked up
    for stem in ("fig7_icp_steps", "fig8_time_vs_icp_steps", "fig9_step_time_vs_measurements", "stage_breakdown"):
        png, svg = out / f"{stem}.png", out / f"{stem}.svg"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
        assert "<svg" in svg.read_text()[:2000]
    assert not list(out.glob("*.partial"))
    s = report.overall
    frames = pd.read_csv(timing)
    assert s.frames == 60
    assert s.tracked_pct == pytest.approx(90.0)
    assert s.icp_steps_mean == pytest.approx(frames["icp_steps"].mean())
    assert s.time_median_ms == pytest.approx(1e3 * frames["s_total"].median())
    assert s.fps_median == pytest.approx(1.0 / frames["s_total"].median())
    assert s.time_p95_ms == pytest.approx(1e3 * np.percentile(frames["s_total"], 95))
    assert s.stage_median_ms["body_box"] == pytest.approx(1.0)
    assert sum(s.stage_share.values()) == pytest.approx(1.0)
    assert s.stage_share["other"] == pytest.approx(0.0, abs=1e-9)
    table = pd.read_csv(out / "summary.csv")
    assert list(table["log"]) == ["wave"]
    assert table["fit_slope_us_per_measurement"].iloc[0] == pytest.approx(SLOPE_S * 1e6, rel=1e-6)
    md = (out / "summary.md").read_text()
    assert "| wave | 60 |" in md and "µs" in md


def test_several_logs_and_a_directory(tmp_path):
    make_reports(tmp_path / "in", "a", frames=20, seed=1)
    make_reports(tmp_path / "in" / "sub", "b", frames=30, seed=2)
    report = run_bench([tmp_path / "in"], tmp_path / "out", plots=False)
    assert [s.name for s in report.logs] == ["a", "b"]
    assert report.overall.name == "all" and report.overall.frames == 50
    data = json.loads(report.to_json())
    assert [row["log"] for row in data["logs"]] == ["a", "b"] and data["overall"]["frames"] == 50
    assert list(pd.read_csv(tmp_path / "out" / "summary.csv")["log"]) == ["a", "b", "all"]


def test_steps_only_and_timing_only(tmp_path):
    timing, steps = make_reports(tmp_path / "in", frames=30)
    only_steps = tmp_path / "s"
    only_steps.mkdir()
    (only_steps / "x.steps.csv").write_bytes(steps.read_bytes())
    report = run_bench([only_steps / "x.steps.csv"], tmp_path / "o1", plots=False)
    assert report.overall.frames == 30 and report.overall.frames_source == "steps"
    assert report.overall.icp_steps_mean == pytest.approx(pd.read_csv(timing)["icp_steps"].mean())
    only_timing = tmp_path / "t"
    only_timing.mkdir()
    (only_timing / "x.timing.csv").write_bytes(timing.read_bytes())
    fit = run_bench([only_timing], tmp_path / "o2", plots=False).overall.fit
    assert fit is not None and fit.source == "frames"  # per-frame averages against points + rays


def test_missing_column_names_file_and_column(tmp_path):
    timing, _ = make_reports(tmp_path / "in", frames=5)
    pd.read_csv(timing).drop(columns=["s_fit"]).to_csv(timing, index=False)
    with pytest.raises(InputError, match=r"wave\.timing\.csv.*s_fit"):
        run_bench([timing], tmp_path / "out")


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("x.timing.csv", "", "empty"),
        ("x.steps.csv", "frame,step\n0,1\n", "n_measurements"),
        ("x.csv", "a,b\n", "neither"),
    ],
)
def test_bad_inputs(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(InputError, match=message):
        run_bench([path], tmp_path / "out")
    with pytest.raises(InputError, match="no such file"):
        run_bench([tmp_path / "nope.timing.csv"], tmp_path / "out")
    with pytest.raises(InputError, match=r"holds no \*\.timing\.csv"):
        (tmp_path / "empty").mkdir(exist_ok=True)
        run_bench([tmp_path / "empty"], tmp_path / "out")


def test_command_line(tmp_path):
    make_reports(tmp_path / "in", frames=20)
    run = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "bench", str(tmp_path / "in"), "-o", str(tmp_path / "out"),
         "--format", "json"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    data = json.loads(run.stdout)
    assert data["overall"]["frames"] == 20
    assert data["overall"]["fit_slope_us_per_measurement"] == pytest.approx(SLOPE_S * 1e6, rel=1e-6)
    assert (tmp_path / "out" / "fig9_step_time_vs_measurements.svg").is_file()
    bad = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "bench", str(tmp_path / "missing.timing.csv"), "-o", str(tmp_path)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert bad.returncode == 3
    assert bad.stderr.count("\n") == 1 and "missing.timing.csv" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.parametrize(
    "dropped",
    [["s_limb_search", "n_background", "s_background"], ["n_background", "s_background"]],
    ids=["0.1.0", "before-background"],
)
def test_a_timing_report_from_before_the_added_columns_is_read(tmp_path, dropped):
    """voodoo 0.1.0 wrote no s_limb_search, and later versions no n_background, s_background: such files
    are read, those columns 0 (there was no search, no static background)."""
    from voodoo_cli.outputs.timing import read_table_records, read_timing_csv

    timing, _ = make_reports(tmp_path / "in", frames=5)
    pd.read_csv(timing).drop(columns=dropped).to_csv(timing, index=False)
    frame = read_timing_csv(timing)
    assert list(frame.columns) == TIMING_COLUMNS and all((frame[c] == 0).all() for c in dropped)
    records = read_table_records(timing, "timing")
    assert all(r[c] == 0 for r in records for c in dropped)
    assert run_bench([tmp_path / "in"], tmp_path / "out", plots=False).overall.frames == 5


def test_a_timing_report_missing_a_column_that_was_always_there_is_refused(tmp_path):
    from voodoo_cli.outputs.timing import read_timing_csv

    timing, _ = make_reports(tmp_path / "in", frames=5)
    pd.read_csv(timing).drop(columns=["n_background", "s_rays"]).to_csv(timing, index=False)
    with pytest.raises(InputError, match="missing"):
        read_timing_csv(timing)


def test_reports_written_by_the_project_writer(tmp_path):
    from voodoo_cli.outputs.timing import STEPS_COLUMNS as WRITER_STEPS
    from voodoo_cli.outputs.timing import TIMING_COLUMNS as WRITER_TIMING
    from voodoo_cli.outputs.timing import CsvTableWriter

    assert list(WRITER_TIMING) == TIMING_COLUMNS and list(WRITER_STEPS) == STEPS_COLUMNS
    timing, steps = make_reports(tmp_path / "in", frames=10)
    rows = pd.read_csv(timing).to_dict("records")
    rows[3]["residual_m"] = None  # a frame without correspondences: an empty cell
    with CsvTableWriter(tmp_path / "w" / "x.timing.csv", WRITER_TIMING) as writer:
        writer.write_many(rows)
    with CsvTableWriter(tmp_path / "w" / "x.steps.csv", WRITER_STEPS) as writer:
        writer.write_many(pd.read_csv(steps).to_dict("records"))
    report = run_bench([tmp_path / "w"], tmp_path / "out", plots=False)
    assert report.overall.frames == 10 and report.overall.fit is not None
    with CsvTableWriter(tmp_path / "e" / "none.timing.csv", WRITER_TIMING):
        pass  # a log where no frame was tracked: header only
    empty = run_bench([tmp_path / "e"], tmp_path / "out2").overall
    assert empty.frames == 0 and empty.fit is None and np.isnan(empty.time_median_ms)
    data = json.loads(run_bench([tmp_path / "e"], tmp_path / "out2", plots=False).to_json())
    assert data["overall"]["fps_median"] is None
