"""One error tree for the whole package.

Every error a user can cause (a bad file, a bad option value, an unwritable output) is a
`VoodooError`; the command line turns it into one line on stderr and the exit code of its class.
Anything else is a bug and keeps its traceback.

Exit codes (documented in the README):

====  =====================================================================
0     success
1     internal error (a bug: please report it with the traceback)
2     usage error (unknown option, missing argument: click's own code)
3     bad input data: a log, pose or truth file that is missing, not of its format, truncated,
      corrupt, or holds no usable sensor channels (whatever could be read was still used)
4     bad configuration: a body model or tracker settings file that fails its schema
5     an output could not be written
6     several logs were given and some of them failed (the others were processed)
====  =====================================================================
"""

from __future__ import annotations

__all__ = [
    "EXIT_BAD_CONFIG",
    "EXIT_BAD_INPUT",
    "EXIT_EXPORT",
    "EXIT_INTERNAL",
    "EXIT_OK",
    "EXIT_SOME_FAILED",
    "EXIT_USAGE",
    "ConfigError",
    "ExportError",
    "InputError",
    "LogFormatError",
    "NoSensorDataError",
    "VoodooError",
]

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_BAD_INPUT = 3
EXIT_BAD_CONFIG = 4
EXIT_EXPORT = 5
EXIT_SOME_FAILED = 6


class VoodooError(Exception):
    """Base of every error the user can cause; `str()` is the one-line message."""

    exit_code: int = EXIT_INTERNAL

    def __init__(self, message: str, *, path: object | None = None) -> None:
        self.path = None if path is None else str(path)
        text = message if self.path is None or self.path in message else f"{self.path}: {message}"
        super().__init__(text)


class InputError(VoodooError):
    """An input file (log, poses, truth, BVH) is missing or unreadable."""

    exit_code = EXIT_BAD_INPUT


class LogFormatError(InputError):
    """An MCAP log is not MCAP, truncated, corrupt, or has a message that cannot be decoded."""


class NoSensorDataError(InputError):
    """A log holds no channel the tracker can use (no depth, no colour, no laser)."""


class ConfigError(VoodooError):
    """A body model, tracker settings file or option value is invalid."""

    exit_code = EXIT_BAD_CONFIG


class ExportError(VoodooError):
    """An output file could not be written."""

    exit_code = EXIT_EXPORT
