"""What `voodoo track` shows while it runs: a progress bar on a terminal, one summary line per log.

The bar (on stderr) appears only when both stdout and stderr are terminals and `--quiet` is not
given. One log at a time: a bar over the log's frames (total from the log's message counts) with the
frames per second. Logs in parallel (a pool or Dask): a bar over the logs, since the frames advance
in other processes. Warnings and errors always go to stderr, one line each; the per-log summary lines
go to stdout unless `--quiet`.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import click

from voodoo_cli.pipeline import LogReport

__all__ = ["ConsoleProgress", "terminal_is_interactive"]


def terminal_is_interactive() -> bool:
    """True when stdout and stderr are both terminals (a bar would be seen, and not logged)."""
    try:
        return sys.stdout.isatty() and sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


class ConsoleProgress:
    """The `ProgressSink` of the command line."""

    def __init__(self, *, show_bar: bool, quiet: bool) -> None:
        self.show_bar = show_bar and not quiet
        self.quiet = quiet
        self._bar: Any = None
        self._parallel = False
        self._frames = 0
        self._t0 = 0.0

    # -- bar helpers --
    def _open_bar(self, length: int, label: str, unit: str) -> None:
        if not self.show_bar or length <= 0:
            return
        self._unit = unit
        self._t0 = time.perf_counter()
        self._frames = 0
        self._bar = click.progressbar(
            length=length,
            label=label,
            file=sys.stderr,
            show_eta=True,
            show_percent=True,
            item_show_func=lambda rate: rate,
        )
        self._bar.__enter__()

    def _close_bar(self) -> None:
        if self._bar is not None:
            self._bar.__exit__(None, None, None)
            self._bar = None

    def _rate(self) -> str:
        elapsed = time.perf_counter() - self._t0
        return f"{self._frames / elapsed:.1f} {self._unit}/s" if elapsed > 0 else ""

    def _echo_clear(self, text: str, err: bool) -> None:
        if self._bar is not None:  # wipe the bar's line first so the message does not run into it
            click.echo("\r\x1b[K", nl=False, err=True)
        click.echo(text, err=err)

    # -- ProgressSink --
    def batch_started(self, n_logs: int, *, parallel: bool) -> None:
        self._parallel = parallel
        if parallel:
            self._open_bar(n_logs, "logs", "logs")

    def log_started(self, log: str, total_frames: int) -> None:
        if not self._parallel:
            self._open_bar(total_frames, click.format_filename(log, shorten=True), "frames")

    def frame_done(self, log: str) -> None:
        if self._bar is not None and not self._parallel:
            self._frames += 1
            self._bar.update(1, self._rate())

    def log_finished(self, report: LogReport) -> None:
        if not self._parallel:
            self._close_bar()
        for warning in report.warnings:
            self._echo_clear(f"voodoo: warning: {warning}", err=True)
        if report.status == "failed":
            if report.traceback:
                self._echo_clear(report.traceback.rstrip(), err=True)
            self._echo_clear(f"voodoo: error: {report.error}", err=True)
        elif not self.quiet:
            self._echo_clear(report.summary(), err=False)
        if self._parallel and self._bar is not None:
            self._frames += 1
            self._bar.update(1, self._rate())

    def batch_finished(self) -> None:
        self._close_bar()
