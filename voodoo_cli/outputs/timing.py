"""The timing reports `NAME.timing.csv` (one row per frame) and `NAME.steps.csv` (one row per ICP step).

Columns are fixed by docs/contracts.md and described, with types, by `schemas/timing.schema.json`.
Both files are streamed row by row to `NAME.partial` and renamed when complete
(`voodoo_cli/outputs/atomic.py`), so an interrupted run leaves no half file. Seconds are wall clock
(the tracker's clock, `time.perf_counter`); an empty cell is a missing value (a residual of a frame
without correspondences).
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from voodoo_cli.errors import InputError
from voodoo_cli.outputs.atomic import atomic_output
from voodoo_cli.sensors.types import DEPTH_SENSORS
from voodoo_cli.tracking.types import STAGES, STEP_STAGES, FrameResult
from voodoo_cli.validation import load_schema, schema_errors

__all__ = [
    "STEPS_COLUMNS",
    "TIMING_COLUMNS",
    "CsvTableWriter",
    "read_steps_csv",
    "read_table_records",
    "read_timing_csv",
    "step_rows",
    "timing_row",
]

TIMING_COLUMNS: tuple[str, ...] = (
    "frame",
    "t_ns",
    "status",
    "n_tof",
    "n_laser",
    "n_camera_features",
    "n_background",
    "n_after_body_box",
    "n_after_limb_boxes",
    "n_after_downsampling",
    "n_correspondences",
    "icp_steps",
    "residual_m",
    "s_measurements",
    *(f"s_{stage}" for stage in STAGES),
    "s_total",
)

STEPS_COLUMNS: tuple[str, ...] = (
    "frame",
    "step",
    "n_measurements",
    "n_measured_correspondences",
    "n_artificial_correspondences",
    "error_m",
    *(f"s_{stage}" for stage in STEP_STAGES),
    "s_step",
)

# timing.csv columns added after the first release, with the value an older file's rows get (0.1.0 wrote
# no s_limb_search: there was no limb search; no n_background, s_background: there was no static background)
_ADDED_COLUMNS: dict[str, Any] = {"s_limb_search": 0.0, "n_background": 0, "s_background": 0.0}

# Which schema definition describes which file.
_KIND_DEF = {"timing": ("timing_row", TIMING_COLUMNS), "steps": ("steps_row", STEPS_COLUMNS)}

# Sensor names (Measurements.counts keys) summed into each count column; the camera's features are
# counted as rays (Measurements.n_rays), whatever produced them.
_LASER_SENSORS = ("laser",)


def _finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(float(value)) else float(value)


def timing_row(
    *,
    frame: int,
    result: FrameResult,
    counts: Mapping[str, int],
    n_camera_features: int,
    s_measurements: float,
) -> dict[str, Any]:
    """One row of timing.csv for frame index `frame`.

    `counts` is `Measurements.counts` (sensor name -> measurements after validity filtering),
    `n_camera_features` the frame's ray count, `s_measurements` the seconds spent building the
    measurements. `s_total` = `s_measurements` + the tracker's own total for the frame.
    """
    timing = result.timing
    seconds = timing.seconds
    row: dict[str, Any] = {
        "frame": int(frame),
        "t_ns": int(result.stamp_ns),
        "status": result.status,
        "n_tof": int(sum(counts.get(name, 0) for name in DEPTH_SENSORS)),
        "n_laser": int(sum(counts.get(name, 0) for name in _LASER_SENSORS)),
        "n_camera_features": int(n_camera_features),
        "n_background": int(timing.n_background),
        "n_after_body_box": int(timing.n_after_body_box),
        "n_after_limb_boxes": int(timing.n_after_limb_boxes),
        "n_after_downsampling": int(timing.n_after_downsampling),
        "n_correspondences": int(timing.n_correspondences),
        "icp_steps": int(result.icp_steps),
        "residual_m": _finite_or_none(result.residual_m),
        "s_measurements": float(s_measurements),
    }
    for stage in STAGES:
        row[f"s_{stage}"] = float(seconds.get(stage, 0.0))
    tracker_total = seconds.get("total")
    if tracker_total is None:  # a tracker that does not time itself whole: the stages are the total
        tracker_total = sum(float(seconds.get(stage, 0.0)) for stage in STAGES)
    row["s_total"] = float(s_measurements) + float(tracker_total)
    return row


def step_rows(*, frame: int, result: FrameResult) -> list[dict[str, Any]]:
    """The steps.csv rows of one frame, one per ICP step (`result.steps`)."""
    rows = []
    for step in result.steps:
        row: dict[str, Any] = {
            "frame": int(frame),
            "step": int(step.step),
            "n_measurements": int(step.n_measurements),
            "n_measured_correspondences": int(step.n_measured_correspondences),
            "n_artificial_correspondences": int(step.n_artificial_correspondences),
            "error_m": _finite_or_none(step.error_m),
        }
        stage_seconds = [float(step.seconds.get(stage, 0.0)) for stage in STEP_STAGES]
        for stage, value in zip(STEP_STAGES, stage_seconds):
            row[f"s_{stage}"] = value
        row["s_step"] = sum(stage_seconds)
        rows.append(row)
    return rows


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.7g}"
    return str(value)


class CsvTableWriter:
    """Stream rows with fixed `columns` to `path` atomically; use as a context manager.

    >>> with CsvTableWriter(path, TIMING_COLUMNS) as w:   # doctest: +SKIP
    ...     w.write(timing_row(...))
    """

    def __init__(self, path: str | os.PathLike[str], columns: Sequence[str]) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        self.rows_written = 0
        self._stack: contextlib.ExitStack | None = None
        self._writer: Any = None

    def __enter__(self) -> CsvTableWriter:
        stack = contextlib.ExitStack()
        handle: IO[str] = stack.enter_context(atomic_output(self.path))
        self._stack = stack
        self._writer = csv.writer(handle, lineterminator="\n")
        self._writer.writerow(self.columns)
        return self

    def write(self, row: Mapping[str, Any]) -> None:
        """Append one row; `row` holds exactly the table's columns."""
        self._writer.writerow([_cell(row[name]) for name in self.columns])
        self.rows_written += 1

    def write_many(self, rows: Sequence[Mapping[str, Any]]) -> None:
        for row in rows:
            self.write(row)

    def __exit__(self, exc_type, exc, tb) -> bool:
        assert self._stack is not None
        # atomic_output renames on a clean exit and removes the partial file on an exception.
        return bool(self._stack.__exit__(exc_type, exc, tb))


def _column_types(kind: str) -> dict[str, str]:
    """Column -> 'integer' | 'number' | 'string' from the schema (null allowed where it says so)."""
    definition, _ = _KIND_DEF[kind]
    schema = load_schema("timing")
    defs = schema["$defs"]
    out = {}
    for name, prop in defs[definition]["properties"].items():
        if "$ref" in prop:
            prop = defs[prop["$ref"].rsplit("/", 1)[-1]]
        types = prop.get("type", "string")
        types = [types] if isinstance(types, str) else list(types)
        out[name] = next((t for t in types if t != "null"), "string")
    return out


def _columns_of(kind: str, header: list[str]) -> tuple[tuple[str, ...], dict[str, Any]]:
    """The columns a file with this header must have, and the added columns it may lack with their values:
    a timing.csv written before `_ADDED_COLUMNS` existed is read, those columns filled in."""
    _, columns = _KIND_DEF[kind]
    missing = [c for c in columns if c not in header]
    older = tuple(c for c in columns if c in header)
    if kind == "timing" and missing and tuple(header) == older and all(c in _ADDED_COLUMNS for c in missing):
        return older, {c: _ADDED_COLUMNS[c] for c in missing}
    return columns, {}


def _check_header(path: Path, header: list[str], columns: tuple[str, ...]) -> None:
    if tuple(header) != columns:
        missing = [c for c in columns if c not in header]
        extra = [c for c in header if c not in columns]
        detail = f"missing {missing}" if missing else ""
        detail += (", " if detail and extra else "") + (f"unexpected {extra}" if extra else "")
        raise InputError(
            f"columns do not match timing.schema.json ({detail or 'wrong order'}); expected {','.join(columns)}",
            path=path,
        )


def read_table_records(path: str | os.PathLike[str], kind: str) -> list[dict[str, Any]]:
    """Read a timing (`kind="timing"`) or steps (`kind="steps"`) CSV as typed row dicts.

    Every row is checked against `schemas/timing.schema.json`; raise `InputError` naming the file and
    the first bad line.
    """
    path = Path(path)
    definition, columns = _KIND_DEF[kind]
    types = _column_types(kind)
    try:
        handle = open(path, encoding="utf-8", newline="")
    except FileNotFoundError:
        raise InputError("no such file", path=path) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", path=path) from exc
    records = []
    with handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            raise InputError(f"is empty; expected a {kind} CSV with columns {','.join(columns)}", path=path)
        columns, filled = _columns_of(kind, header)
        _check_header(path, header, columns)
        for number, cells in enumerate(reader, start=2):
            if len(cells) != len(columns):
                raise InputError(f"line {number} has {len(cells)} cells, expected {len(columns)}", path=path)
            record: dict[str, Any] = {}
            for name, cell in zip(columns, cells):
                try:
                    record[name] = _parse(cell, types[name])
                except ValueError:
                    raise InputError(
                        f"line {number}, column {name}: {cell!r} is not of type {types[name]}", path=path
                    ) from None
            record.update(filled)
            errors = schema_errors(record, "timing", definition)
            if errors:
                raise InputError(f"line {number} does not match timing.schema.json {errors[0]}", path=path)
            records.append(record)
    return records


def _parse(cell: str, kind: str) -> Any:
    if cell == "":
        return None
    if kind == "integer":
        return int(cell)
    if kind == "number":
        return float(cell)
    return cell


def _read_frame(path: str | os.PathLike[str], kind: str):
    import pandas as pd

    path = Path(path)
    _, columns = _KIND_DEF[kind]
    try:
        with open(path, encoding="utf-8", newline="") as handle:
            header = next(csv.reader(handle), None)
    except FileNotFoundError:
        raise InputError("no such file", path=path) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", path=path) from exc
    if header is None:
        raise InputError(f"is empty; expected a {kind} CSV with columns {','.join(columns)}", path=path)
    present, filled = _columns_of(kind, header)
    _check_header(path, header, present)
    types = _column_types(kind)
    dtypes = {name: {"integer": "int64", "number": "float64", "string": "string"}[t] for name, t in types.items()}
    try:
        frame = pd.read_csv(path, dtype={n: t for n, t in dtypes.items() if n in present})
    except (ValueError, pd.errors.ParserError) as exc:
        raise InputError(f"not a {kind} CSV ({exc})", path=path) from None
    for name, value in filled.items():
        frame[name] = value
    return frame[list(columns)]


def read_timing_csv(path: str | os.PathLike[str]):
    """`NAME.timing.csv` as a pandas DataFrame, one row per frame (columns `TIMING_COLUMNS`)."""
    return _read_frame(path, "timing")


def read_steps_csv(path: str | os.PathLike[str]):
    """`NAME.steps.csv` as a pandas DataFrame, one row per ICP step (columns `STEPS_COLUMNS`)."""
    return _read_frame(path, "steps")
