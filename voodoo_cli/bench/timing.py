"""Read the tracker's timing reports: `NAME.timing.csv` (one row per frame) and `NAME.steps.csv`
(one row per ICP step), columns as fixed in docs/contracts.md "Timing reports".

Inputs may be single files of either kind or directories (searched recursively); the sibling of a
given file (`NAME.steps.csv` beside `NAME.timing.csv` and the other way round) is picked up too, so
that one log's two reports always travel together.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from voodoo_cli.errors import InputError
from voodoo_cli.outputs.timing import STEPS_COLUMNS, TIMING_COLUMNS, read_timing_csv
from voodoo_cli.outputs.timing import read_steps_csv as _read_steps_csv
from voodoo_cli.tracking.types import STAGES, STEP_STAGES

__all__ = [
    "FRAME_COLUMNS",
    "FRAME_STAGE_COLUMNS",
    "STEP_COLUMNS",
    "STEP_STAGE_COLUMNS",
    "LogTiming",
    "find_timing_logs",
    "read_frames_csv",
    "read_steps_csv",
]

TIMING_SUFFIX = ".timing.csv"
STEPS_SUFFIX = ".steps.csv"

# One reader for the format: the writer's module (voodoo_cli/outputs/timing.py) checks the header
# against schemas/timing.schema.json and types the columns.
FRAME_COLUMNS = TIMING_COLUMNS
STEP_COLUMNS = STEPS_COLUMNS
# Per-frame stages in loop order (paper Fig. 4); `s_total` is the whole frame.
FRAME_STAGE_COLUMNS = ("s_measurements", *(f"s_{stage}" for stage in STAGES))
STEP_STAGE_COLUMNS = tuple(f"s_{stage}" for stage in STEP_STAGES)


@dataclass(frozen=True)
class LogTiming:
    """The timing reports of one log. `frames` has FRAME_COLUMNS (one row per frame), `steps`
    STEP_COLUMNS (one row per ICP step) or is None when the log has no steps report."""

    name: str
    frames_path: str | None
    steps_path: str | None
    frames: pd.DataFrame | None
    steps: pd.DataFrame | None


def read_frames_csv(path: str | os.PathLike[str]) -> pd.DataFrame:
    """A `NAME.timing.csv` as a DataFrame; `InputError` naming the file and the problem if it is not one."""
    return read_timing_csv(path)


def read_steps_csv(path: str | os.PathLike[str]) -> pd.DataFrame:
    """A `NAME.steps.csv` as a DataFrame; `InputError` naming the file and the problem if it is not one."""
    return _read_steps_csv(path)


def _log_key(path: Path) -> tuple[Path, str] | None:
    for suffix in (TIMING_SUFFIX, STEPS_SUFFIX):
        if path.name.endswith(suffix):
            return path.parent, path.name[: -len(suffix)]
    return None


def find_timing_logs(inputs: Iterable[str | os.PathLike[str]]) -> list[LogTiming]:
    """Read every log's timing reports named by `inputs` (files or directories), in input order.

    A directory contributes every `*.timing.csv` / `*.steps.csv` below it. A file must end in one of
    those two suffixes. Logs with the same name in different folders keep their folder in the name.
    """
    keys: list[tuple[Path, str]] = []
    for item in inputs:
        path = Path(item)
        if path.is_dir():
            found = sorted(
                {k for p in path.rglob("*.csv") if (k := _log_key(p)) is not None}, key=lambda k: (str(k[0]), k[1])
            )
            if not found:
                raise InputError(f"holds no *{TIMING_SUFFIX} or *{STEPS_SUFFIX} files", path=path)
            keys.extend(found)
        else:
            key = _log_key(path)
            if key is None:
                raise InputError(
                    f"is neither a NAME{TIMING_SUFFIX} nor a NAME{STEPS_SUFFIX} file nor a directory", path=path
                )
            if not path.exists():
                raise InputError("no such file", path=path)
            keys.append(key)
    unique = list(dict.fromkeys(keys))
    names = [name for _, name in unique]
    logs = []
    for folder, name in unique:
        frames_path = folder / (name + TIMING_SUFFIX)
        steps_path = folder / (name + STEPS_SUFFIX)
        label = name if names.count(name) == 1 else f"{folder.name}/{name}"
        logs.append(
            LogTiming(
                name=label,
                frames_path=str(frames_path) if frames_path.is_file() else None,
                steps_path=str(steps_path) if steps_path.is_file() else None,
                frames=read_frames_csv(frames_path) if frames_path.is_file() else None,
                steps=read_steps_csv(steps_path) if steps_path.is_file() else None,
            )
        )
    return logs
