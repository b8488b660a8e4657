"""Many logs: one after another, over a local process pool (`jobs`), or on a Dask cluster (`scheduler`).

Logs are independent and frames within a log sequential (DESIGN.md "Many logs, many machines"), so
the unit of work is one whole log. The process pool and Dask distributed are driven through the same
small executor interface (`submit`, `as_completed`), both `concurrent.futures`-like; Dask is an
optional extra (`pip install 'voodoo[dask]'`), imported only when `scheduler` is given. Workers
receive the `TrackOptions` (plain paths and strings) and resolve them again; on a cluster every
worker needs voodoo installed and the logs and the output folder at the same paths.

A log that fails is one failed `LogReport`; the others go on. The settings are resolved once in the
calling process first, so a bad configuration fails the whole batch at once (exit 4) before any work.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from voodoo_cli.errors import EXIT_OK, EXIT_SOME_FAILED, ConfigError
from voodoo_cli.pipeline import (
    LogReport,
    ProgressSink,
    check_options,
    failed_report,
    output_paths,
    track_resolved,
)
from voodoo_cli.pipeline_config import TrackOptions, resolve

__all__ = ["BatchReport", "exit_on_sigterm", "track_logs"]


@dataclass(frozen=True)
class BatchReport:
    """The reports of every log, in the order the logs were given."""

    logs: tuple[LogReport, ...]

    @property
    def failed(self) -> tuple[LogReport, ...]:
        return tuple(r for r in self.logs if not r.ok)

    @property
    def exit_code(self) -> int:
        """0 when every log went well; a single log's own code; 6 when some of several failed.

        When all of several logs failed, their common code if they share one, else 6.
        """
        failed = self.failed
        if not failed:
            return EXIT_OK
        if len(self.logs) == 1:
            return failed[0].exit_code
        codes = {r.exit_code for r in failed}
        if len(failed) == len(self.logs) and len(codes) == 1:
            return codes.pop()
        return EXIT_SOME_FAILED


def _track_in_worker(log: str, out_dir: str, options: TrackOptions) -> LogReport:
    """One log in a pool or Dask worker: resolve the options there, never raise for a bad log."""
    try:
        run = resolve(options)
        return track_resolved(Path(log), Path(out_dir), run)
    except SystemExit as stop:
        # SIGTERM from an interrupted parent (see `_process_pool`): the partial files were removed on the
        # way here; leave now, since concurrent.futures would hand this worker the next queued log.
        os._exit(stop.code if isinstance(stop.code, int) else 1)
    except Exception as error:
        return failed_report(Path(log), error)


class _Executor:
    """`submit(fn, *args) -> future` and `as_completed(futures)`, over a pool or a Dask client."""

    def __init__(self, submit: Callable[..., Any], as_completed: Callable[[Iterable[Any]], Iterable[Any]], close):
        self.submit = submit
        self.as_completed = as_completed
        self.close = close


def exit_on_sigterm() -> None:
    """Turn SIGTERM into `SystemExit(143)`, so that a terminated run (a batch scheduler, the pool
    shutting down its workers) unwinds like Ctrl-C and removes its partial files."""

    def _exit(signum, frame):
        # once: a second SIGTERM (the pool terminates the other workers again when one of them has left)
        # must not cut the unwinding short, or its partial files stay behind
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, _exit)


def _pool_worker_init() -> None:
    # Ctrl-C reaches the whole process group; only the parent acts on it (it terminates the
    # workers), so that a worker's clean-up of its partial files is never cut short by a second signal.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    exit_on_sigterm()


def _process_pool(jobs: int) -> _Executor:
    import concurrent.futures as cf

    pool = cf.ProcessPoolExecutor(max_workers=jobs, initializer=_pool_worker_init)

    def close(cancel: bool = False) -> None:
        if cancel:
            # Interrupted: stop the workers now rather than let them finish the logs already queued
            # to them. concurrent.futures has no public call for it before Python 3.14.
            for process in list((getattr(pool, "_processes", None) or {}).values()):
                if process.is_alive():
                    process.terminate()
        pool.shutdown(wait=True, cancel_futures=cancel)

    return _Executor(pool.submit, cf.as_completed, close)


def _dask(address: str) -> _Executor:
    try:
        import distributed
    except ImportError:
        raise ConfigError(
            f"--scheduler {address}: Dask distributed is not installed; install it with pip install 'voodoo[dask]'"
        ) from None
    try:
        client = distributed.Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as error:
        raise ConfigError(f"--scheduler {address}: cannot connect to the Dask scheduler ({error})") from None

    def submit(fn, *args):
        # pure=False: two runs of one log are two tasks (a rerun after --force must not hit Dask's cache).
        return client.submit(fn, *args, pure=False)

    def close(cancel: bool = False) -> None:
        client.close()

    return _Executor(submit, distributed.as_completed, close)


def _check_names(logs: Sequence[Path], out_dir: Path) -> None:
    seen: dict[Path, Path] = {}
    for log in logs:
        poses = output_paths(log, out_dir).poses
        if poses in seen and seen[poses] != log:
            raise ConfigError(
                f"logs {seen[poses]} and {log} would both write {poses}; track them into different -o folders"
            )
        seen[poses] = log


def track_logs(
    logs: Sequence[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    options: TrackOptions | None = None,
    *,
    progress: ProgressSink | None = None,
) -> BatchReport:
    """Track every log into `out_dir`; sequentially, or over `options.jobs` processes, or on the Dask
    scheduler `options.scheduler`. Raise `ConfigError` (bad settings) / `InputError` (bad --init)
    before any log is touched; a bad log only makes its own report fail."""
    options = options or TrackOptions()
    paths = list(dict.fromkeys(Path(p) for p in logs))  # a log given twice is tracked once
    out = Path(out_dir)
    check_options(options)
    _check_names(paths, out)
    run = resolve(options)
    if progress is not None and hasattr(progress, "batch_started"):
        progress.batch_started(len(paths), parallel=bool(options.scheduler or (options.jobs > 1 and len(paths) > 1)))

    if options.scheduler:
        executor = _dask(options.scheduler)
    elif options.jobs > 1 and len(paths) > 1:
        executor = _process_pool(min(options.jobs, len(paths)))
    else:
        return BatchReport(tuple(track_resolved(p, out, run, progress) for p in paths))

    reports: dict[int, LogReport] = {}
    clean = False
    try:
        futures = {executor.submit(_track_in_worker, str(p), str(out), options): i for i, p in enumerate(paths)}
        for future in executor.as_completed(list(futures)):
            i = futures[future]
            try:
                report = future.result()
            except Exception as error:  # the worker itself died (killed, out of memory): that log failed
                report = failed_report(paths[i], error)
            reports[i] = report
            if progress is not None and hasattr(progress, "log_finished"):
                progress.log_finished(report)
        clean = True
    finally:
        executor.close(cancel=not clean)
    return BatchReport(tuple(reports[i] for i in range(len(paths))))
