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


def test_a_half_turn_is_written_with_one_axis_sign():
    """A half turn about an axis equals one about its opposite; which one scipy returns varied between
    versions (this golden file's signs flipped on a new machine): the text is canonical."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    from voodoo_cli.outputs.hanim import _axis_angle

    axis = np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)
    texts = {_axis_angle(Rotation.from_rotvec(sign * np.pi * axis).as_matrix()) for sign in (1.0, -1.0)}
    assert texts == {"0.707107 0 0.707107 3.141593"}
    assert _axis_angle(Rotation.from_rotvec([0.0, -0.5, 0.0]).as_matrix()) == "0 -1 0 0.5"
