"""Load the JSON Schemas shipped in `schemas/` and check documents against them at the boundary."""

from __future__ import annotations

import json
from functools import cache
from importlib import resources
from typing import Any

from voodoo_cli.errors import VoodooError

__all__ = ["load_schema", "schema_errors", "validate"]


@cache
def load_schema(name: str) -> dict[str, Any]:
    """The schema `schemas/NAME.schema.json` as a dict (`name` without the suffix)."""
    text = resources.files("voodoo_cli.schemas").joinpath(f"{name}.schema.json").read_text("utf-8")
    return json.loads(text)


@cache
def _validator(name: str, ref: str | None):
    import jsonschema

    schema = load_schema(name)
    if ref is not None:
        schema = {"$ref": f"#/$defs/{ref}", "$defs": schema["$defs"]}
    cls = jsonschema.validators.validator_for(schema)
    return cls(schema)


def schema_errors(instance: Any, name: str, ref: str | None = None) -> list[str]:
    """All violations of schema `name` (or of its `$defs/ref`), as 'at /json/path: message' strings."""
    out = []
    for err in sorted(_validator(name, ref).iter_errors(instance), key=lambda e: list(e.absolute_path)):
        where = "/" + "/".join(str(p) for p in err.absolute_path)
        out.append(f"at {where}: {err.message}")
    return out


def validate(instance: Any, name: str, *, error: type[VoodooError], path: object, ref: str | None = None) -> None:
    """Raise `error` naming `path` and the first violation when `instance` fails schema `name`."""
    errors = schema_errors(instance, name, ref)
    if errors:
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise error(f"does not match {name}.schema.json {errors[0]}{more}", path=path)
