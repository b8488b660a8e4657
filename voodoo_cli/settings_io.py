"""Shared plumbing of every settings document: shipped defaults, user files, merging overrides.

The tracker, sensor and calibration settings (and `voodoo track --config`) all follow one rule: the
shipped JSON default in `voodoo_cli/data/` is the one source of defaults; a user file (JSON, or TOML by
its `.toml` suffix) and then `--set`-style overrides are merged over it, key by key; lists replace.
Each settings module then checks the merged document against its schema.
"""

from __future__ import annotations

import copy
import json
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from voodoo_cli.errors import ConfigError

__all__ = ["deep_merge", "read_settings_file", "shipped_document"]


def shipped_document(filename: str) -> dict[str, Any]:
    """A fresh copy of the shipped default `voodoo_cli/data/FILENAME`."""
    return json.loads(resources.files("voodoo_cli.data").joinpath(filename).read_text("utf-8"))


def deep_merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    """`base` with `update` merged in: dicts merge key by key, anything else (lists too) replaces.

    A dotted key means a nested one: {"icp.max_steps": 3} is {"icp": {"max_steps": 3}}. Neither input
    is modified.
    """
    out = copy.deepcopy(base)
    for key, value in update.items():
        head, _, rest = str(key).partition(".")
        if rest:
            value, key = {rest: value}, head
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        elif isinstance(value, dict):
            out[key] = deep_merge({}, value)  # expands dotted keys inside a new section too
        else:
            out[key] = copy.deepcopy(value)
    return out


def read_settings_file(path: str | Path, what: str) -> dict[str, Any]:
    """The object in a JSON or TOML (by suffix) settings file; `ConfigError` naming the file otherwise.

    `what` names the document in messages, e.g. "tracker settings".
    """
    path = Path(path)
    try:
        text = path.read_text("utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{what} file does not exist", path=path) from None
    except (OSError, UnicodeDecodeError) as error:
        raise ConfigError(f"cannot read {what} file: {error}", path=path) from None
    is_toml = path.suffix.lower() == ".toml"
    try:
        doc = tomllib.loads(text) if is_toml else json.loads(text)
    except ValueError as error:  # json.JSONDecodeError and tomllib.TOMLDecodeError are ValueErrors
        kind = "TOML" if is_toml else "JSON"
        raise ConfigError(f"is not valid {kind} ({error}); expected {what}", path=path) from None
    if not isinstance(doc, dict):
        raise ConfigError(f"{what} must be an object, got {type(doc).__name__}", path=path)
    return doc
