"""Golden files: a small fixed poses file and the exact text every text format makes of it.

Regenerate (after a deliberate format change) with `VOODOO_UPDATE_GOLDEN=1 pytest tests/convert`; review the
diff before committing it.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from _convert_bodies import human_body, motion_file

from voodoo_cli.convert import convert

GOLDEN = Path(__file__).parent / "golden"
INPUT = GOLDEN / "walk3.poses.jsonl"
OUTPUTS = {"csv": "walk3.joints.csv", "tum": "walk3.tum", "bvh": "walk3.bvh", "hanim": "walk3.x3d"}
UPDATE = os.environ.get("VOODOO_UPDATE_GOLDEN") == "1"


def _regenerate_input() -> None:
    motion_file(INPUT, human_body(), n_frames=3, seed=11)


@pytest.mark.parametrize("fmt", sorted(OUTPUTS))
def test_golden(tmp_path, fmt):
    if UPDATE and fmt == sorted(OUTPUTS)[0]:
        _regenerate_input()
    if not INPUT.exists():
        pytest.fail(f"{INPUT} is missing: run with VOODOO_UPDATE_GOLDEN=1 to create it")
    out = tmp_path / OUTPUTS[fmt]
    convert(INPUT, fmt, out)
    expected = GOLDEN / OUTPUTS[fmt]
    if UPDATE:
        expected.write_bytes(out.read_bytes())
    assert out.read_text(encoding="utf-8") == expected.read_text(encoding="utf-8")
