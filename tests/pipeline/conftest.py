from __future__ import annotations

import pipeline_fakes
import pytest


@pytest.fixture
def fakes(monkeypatch):
    """The pipeline with fake ingest, sensors, model and tracker (see pipeline_fakes.py)."""
    pipeline_fakes.install(monkeypatch)
    return pipeline_fakes
