"""timing.csv / steps.csv: columns as docs/contracts.md and the schema say, round trips, atomic writes."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from voodoo_cli.errors import InputError
from voodoo_cli.outputs.timing import (
    STEPS_COLUMNS,
    TIMING_COLUMNS,
    CsvTableWriter,
    read_steps_csv,
    read_table_records,
    read_timing_csv,
    step_rows,
    timing_row,
)
from voodoo_cli.tracking.types import STAGES, STEP_STAGES, FrameResult, FrameTiming, StepTiming
from voodoo_cli.validation import load_schema

ROOT = Path(__file__).resolve().parents[2]


def _contract_columns(name: str) -> tuple[str, ...]:
    text = (ROOT / "docs" / "contracts.md").read_text()
    line = re.search(rf"`{re.escape(name)}`, one row per .*?\n`([^`]+)`", text, re.S).group(1)
    return tuple(line.split(","))


def test_columns_are_the_contract_and_the_schema():
    schema = load_schema("timing")
    assert TIMING_COLUMNS == _contract_columns("NAME.timing.csv") == tuple(schema["$defs"]["timing_row"]["required"])
    assert STEPS_COLUMNS == _contract_columns("NAME.steps.csv") == tuple(schema["$defs"]["steps_row"]["required"])
    for definition, columns in (("timing_row", TIMING_COLUMNS), ("steps_row", STEPS_COLUMNS)):
        assert tuple(schema["$defs"][definition]["properties"]) == columns


def _result(residual: float, n_steps: int) -> FrameResult:
    seconds = {stage: 0.001 * (i + 1) for i, stage in enumerate(STAGES)}
    seconds["total"] = 0.05
    steps = tuple(
        StepTiming(step=s, n_measurements=900, n_measured_correspondences=850, n_artificial_correspondences=36,
                   error_m=float("nan") if s == 0 else 0.01, seconds={k: 0.0002 for k in STEP_STAGES})
        for s in range(n_steps)
    )
    return FrameResult(
        stamp_ns=1_700_000_000_123_456_789, status="tracking", icp_steps=n_steps, residual_m=residual,
        inlier_ratio=0.9, limb2fixed={}, shapes={}, joints_xyz={},
        timing=FrameTiming(2000, 2100, 900, 850, seconds), steps=steps,
    )


def test_round_trip_with_missing_values_and_big_stamps(tmp_path):
    rows = [
        timing_row(frame=0, result=_result(0.012, 2), counts={"tof": 2500, "laser": 40, "face": 1}, n_camera_features=3,
                   s_measurements=0.004),
        timing_row(frame=1, result=_result(np.nan, 0), counts={"stereo": 10}, n_camera_features=0, s_measurements=0.0),
    ]
    with CsvTableWriter(tmp_path / "a.timing.csv", TIMING_COLUMNS) as writer:
        writer.write_many(rows)
    with CsvTableWriter(tmp_path / "a.steps.csv", STEPS_COLUMNS) as writer:
        writer.write_many(step_rows(frame=0, result=_result(0.012, 2)))
    records = read_table_records(tmp_path / "a.timing.csv", "timing")
    assert records[0]["t_ns"] == 1_700_000_000_123_456_789  # integer nanoseconds survive exactly
    assert records[0]["n_tof"] == 2500 and records[0]["n_laser"] == 40 and records[0]["n_camera_features"] == 3
    assert records[0]["s_total"] == pytest.approx(0.054)
    assert records[1]["residual_m"] is None and records[1]["n_tof"] == 10
    steps = read_table_records(tmp_path / "a.steps.csv", "steps")
    assert [s["step"] for s in steps] == [0, 1] and steps[0]["error_m"] is None
    assert steps[1]["s_step"] == pytest.approx(0.0008)
    frame = read_timing_csv(tmp_path / "a.timing.csv")
    assert str(frame["t_ns"].dtype) == "int64" and frame["t_ns"][0] == 1_700_000_000_123_456_789
    assert np.isnan(frame["residual_m"][1])
    assert list(read_steps_csv(tmp_path / "a.steps.csv")["n_measurements"]) == [900, 900]


def test_an_exception_while_writing_leaves_nothing(tmp_path):
    target = tmp_path / "b.timing.csv"
    with pytest.raises(RuntimeError), CsvTableWriter(target, TIMING_COLUMNS) as writer:
        writer.write(timing_row(frame=0, result=_result(0.01, 1), counts={}, n_camera_features=0, s_measurements=0))
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_readers_name_the_file_and_what_is_wrong(tmp_path):
    wrong = tmp_path / "c.timing.csv"
    wrong.write_text("frame,t_ns\n0,1\n")
    with pytest.raises(InputError, match=r"c\.timing\.csv: columns do not match .*missing \['status'"):
        read_timing_csv(wrong)
    with pytest.raises(InputError, match="missing"):
        read_table_records(wrong, "timing")
    bad = tmp_path / "d.steps.csv"
    bad.write_text(",".join(STEPS_COLUMNS) + "\n0,0,10,10,4,-1,0,0,0,0,0\n")
    with pytest.raises(InputError, match=r"line 2 does not match timing\.schema\.json at /error_m"):
        read_table_records(bad, "steps")
    with pytest.raises(InputError, match="no such file"):
        read_steps_csv(tmp_path / "none.steps.csv")
