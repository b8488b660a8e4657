"""`python run_with_fakes.py ARGS...` = `voodoo ARGS...` with the pipeline's fake pieces installed."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import pipeline_fakes

from voodoo_cli.cli import main

pipeline_fakes.install(pytest.MonkeyPatch())
sys.exit(main(sys.argv[1:]))
