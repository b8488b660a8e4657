"""The `voodoo` command line: options, messages and exit codes, nothing else.

Each command parses its options, calls one library function, prints what it returns, and turns a
`VoodooError` into one line on stderr and the documented exit code (see `voodoo_cli/errors.py`).
Heavy libraries (OpenCV, open3d, matplotlib, Dask) are imported inside the commands that use them,
so `voodoo --help` stays instant.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from voodoo_cli import __version__
from voodoo_cli.errors import EXIT_INTERNAL, VoodooError

__all__ = ["cli", "main"]

CONTEXT_SETTINGS = {"help_option_names": ["-h", "--help"], "max_content_width": 100}


def _warn(message: str) -> None:
    click.echo(f"voodoo: warning: {message}", err=True)


@click.group(context_settings=CONTEXT_SETTINGS)
@click.version_option(__version__, "-V", "--version", prog_name="voodoo")
def cli() -> None:
    """Track the 3D posture of a person in recorded robot sensor logs (MCAP).

    \b
    Examples:
      voodoo info sample_logs/wave.mcap                 what a log holds
      voodoo track sample_logs/wave.mcap -o out/        poses + timing reports
      voodoo bench out/ -o out/bench/                   timing plots (paper Figs. 7-9)
      voodoo convert out/wave.poses.jsonl --to hanim -o wave.x3d
      voodoo simulate --motion bow -o bow.mcap          a synthetic log with ground truth
      voodoo eval out/wave.poses.jsonl --truth sample_logs/wave.mcap
      voodoo render out/wave.poses.jsonl sample_logs/wave.mcap -o wave.mp4

    Exit codes: 0 ok, 1 internal error, 2 usage, 3 bad input file, 4 bad configuration,
    5 output not writable, 6 some of several logs failed.
    """


# --- command: info (owner: ingest) ---
# --- end info ---

# --- command: simulate (owner: sim) ---
# --- end simulate ---

# --- command: track (owner: pipeline) ---
# --- end track ---

# --- command: bench (owner: bench) ---
# --- end bench ---

# --- command: convert (owner: convert) ---
# --- end convert ---

# --- command: eval (owner: evaluation) ---
# --- end eval ---

# --- command: render (owner: evaluation) ---
# --- end render ---


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point: run the group, map errors to exit codes."""
    try:
        result = cli.main(args=argv, prog_name="voodoo", standalone_mode=False)
    except VoodooError as error:
        click.echo(f"voodoo: error: {error}", err=True)
        return error.exit_code
    except click.exceptions.Exit as done:
        return done.exit_code
    except click.ClickException as error:
        error.show()
        return error.exit_code
    except click.exceptions.Abort:
        click.echo("voodoo: aborted", err=True)
        return 130
    except KeyboardInterrupt:
        click.echo("voodoo: interrupted; completed outputs were kept, partial ones removed", err=True)
        return 130
    except BrokenPipeError:
        return 0
    return int(result or 0) if isinstance(result, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

_ = (Path, EXIT_INTERNAL, _warn)  # used by the command blocks
