"""Timing analysis of the tracker's reports and the paper's Figs. 7–9 (`voodoo bench`)."""

from voodoo_cli.bench.report import BenchReport, run_bench
from voodoo_cli.bench.summary import LinearFit, LogSummary, fit_linear
from voodoo_cli.bench.timing import FRAME_COLUMNS, STEP_COLUMNS, find_timing_logs

__all__ = [
    "FRAME_COLUMNS",
    "STEP_COLUMNS",
    "BenchReport",
    "LinearFit",
    "LogSummary",
    "find_timing_logs",
    "fit_linear",
    "run_bench",
]
