"""The package as installed: subpackages listed, schemas and defaults shipped, the console script runs."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from voodoo_cli import __version__
from voodoo_cli.validation import load_schema

ROOT = Path(__file__).resolve().parents[1]


def test_every_subpackage_is_listed_in_pyproject():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    on_disk = {
        ".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "voodoo_cli").rglob("__init__.py")
    } | {"voodoo_cli.schemas"}
    assert on_disk <= listed, f"add to [tool.setuptools] packages: {sorted(on_disk - listed)}"


@pytest.mark.parametrize("path", sorted((ROOT / "schemas").glob("*.schema.json")), ids=lambda p: p.name)
def test_schemas_load_through_the_package(path):
    import jsonschema

    schema = load_schema(path.name.removesuffix(".schema.json"))
    jsonschema.validators.validator_for(schema).check_schema(schema)


def test_version_and_help_are_instant_and_name_every_command():
    out = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "--help"], capture_output=True, text=True, check=True
    ).stdout
    for command in ("info", "track", "bench", "convert", "simulate", "eval", "render"):
        assert f"voodoo {command}" in out
    version = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "--version"], capture_output=True, text=True, check=True
    ).stdout
    assert __version__ in version


def test_help_does_not_import_heavy_libraries():
    code = (
        "import sys; from voodoo_cli.cli import main; "
        "import contextlib, io\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    main(['--help'])\n"
        "heavy = [m for m in ('cv2', 'open3d', 'matplotlib', 'dask', 'pandas') if m in sys.modules]\n"
        "print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == ""
