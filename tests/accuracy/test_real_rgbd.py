"""The real RGB-D log (../shared/data/real/tue_hero_rgbd_person.mcap, 5 frames of a real person, no
ground truth): `voodoo track` runs on it, every frame has every joint, and the model lies on the person:
the median distance from the assigned depth points to the model surface is at most 3 cm in every frame
(issue 4's target; `voodoo_cli.evaluation.surface_fit`)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from voodoo_cli.evaluation.angles import arm_angles
from voodoo_cli.evaluation.surface_fit import surface_fit_log

REPO = Path(__file__).resolve().parents[2]
REAL_LOG = REPO.parent / "shared" / "data" / "real" / "tue_hero_rgbd_person.mcap"
TARGET_MM = 30.0

pytestmark = pytest.mark.skipif(
    not REAL_LOG.exists(), reason=f"real data not present: {REAL_LOG} (../shared/data is not part of the repo)"
)


@pytest.fixture(scope="module")
def poses_path(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("real")
    proc = subprocess.run([sys.executable, "-m", "voodoo_cli.cli", "track", str(REAL_LOG), "-o", str(out), "-q"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return out / "tue_hero_rgbd_person.poses.jsonl"


@pytest.fixture(scope="module")
def fits(poses_path):
    return surface_fit_log(poses_path, REAL_LOG)


def _frames(poses_path: Path) -> tuple[dict, list[dict]]:
    lines = poses_path.read_text().splitlines()
    return json.loads(lines[0]), [json.loads(line) for line in lines[1:]]


def test_every_frame_has_every_joint(poses_path):
    header, frames = _frames(poses_path)
    assert len(frames) == 5
    assert header["frame_id"] == "head_rgbd_sensor_rgb_frame"  # no TF: the depth sensor's frame
    for frame in frames:
        assert set(frame["joints"]) == set(header["joint_names"])
        assert all(np.all(np.isfinite(v)) for v in frame["joints"].values())
        angles = arm_angles({k: np.asarray(v) for k, v in frame["joints"].items()})
        assert all(np.isfinite(v) for v in angles.values())


def test_points_are_assigned_in_every_frame(fits):
    assert len(fits) == 5
    for fit in fits:
        # the person is about 2 m away and fills a fifth of the 640x480 image: tens of thousands of points
        assert fit.n_assigned > 5000, fit.to_dict()


def test_median_surface_distance_at_most_3cm(fits):
    medians = [round(f.median_mm, 1) for f in fits]
    assert all(m <= TARGET_MM for m in medians), f"median surface distance per frame (mm): {medians}"
