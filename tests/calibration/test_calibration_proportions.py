"""The proportion search of `--calibrate` on short generated logs: a real motion-capture subject, whose legs
are longer against the rest of the body than the default human's, and a built-in subject who has the
default proportions.

Measured on the accuracy matrix (docs/calibration.md "Proportions"): the CMU and Meredith subjects' thighs
and shins are 13-15 % longer than the height-scaled default's, their trunk 10 % shorter; tracked with the
default proportions their hips sit 6 cm low and their ankles 5 cm high.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from voodoo_cli.evaluation import evaluate
from voodoo_cli.outputs.poses import read_pose_sequence
from voodoo_cli.pipeline import track_log
from voodoo_cli.pipeline_config import TrackOptions
from voodoo_cli.sim import SimOptions, simulate_log

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "bvh"
CMU_WALK = DATA / "cmu_131_01_walk.bvh"
# a short window keeps the test small: 1.5 s of 15 Hz depth, the fit skipped (the search alone is tested)
WINDOW = (("calibration.window_s", "1.5"), ("calibration.iterations", "0"))


def _legs_step(poses: Path) -> dict:
    report = read_pose_sequence(poses).header["calibration"]
    return next(step for step in report["proportions"] if step["name"] == "legs")


@pytest.mark.skipif(not CMU_WALK.is_file(), reason=f"the CMU walk (real motion capture) is not present at {CMU_WALK}")
def test_a_long_legged_subject_gets_longer_legs_and_a_lower_error(tmp_path):
    log = tmp_path / "cmu.mcap"
    simulate_log(log, SimOptions(motion="bvh", bvh_path=CMU_WALK, in_place=True, duration_s=3.0, seed=11,
                                 laser_rate_hz=15.0))  # fmt: skip
    plain = track_log(log, tmp_path / "plain", TrackOptions())
    searched = track_log(log, tmp_path / "searched", TrackOptions(calibrate=True, overrides=WINDOW))
    legs = _legs_step(searched.poses_path)
    # measured: legs 1.18 chosen (window residual 19.6 -> 18.4 mm), the 3 s log 155.4 -> 43.8 mm
    assert legs["chosen_ratio"] >= 1.12, legs
    before = float(np.nanmean(evaluate(plain.poses_path, log).errors_mm))
    after = float(np.nanmean(evaluate(searched.poses_path, log).errors_mm))
    assert after < before, (before, after)


def test_a_subject_with_the_default_proportions_keeps_them(tmp_path):
    """With the shipped 3 s window. (In a 1.5 s window of this log the legs at 0.94 fitted 1.1 % better,
    just past the 1 % tie: measured since each frame starts with the elbows' bend limit; seeds 6 and 7
    kept 1.0 there. The matrix's full-length nominal logs keep 1.0: wave-N 0.7 %.)"""
    log = tmp_path / "wave.mcap"
    simulate_log(log, SimOptions(motion="wave", duration_s=3.0, seed=5, laser_rate_hz=15.0))
    searched = track_log(log, tmp_path / "searched",
                         TrackOptions(calibrate=True, overrides=(("calibration.iterations", "0"),)))  # fmt: skip
    report = read_pose_sequence(searched.poses_path).header["calibration"]
    legs = _legs_step(searched.poses_path)
    # every ratio was tried, and none fitted the window clearly better than the body model's own
    assert legs["ratios"][0] == 1.0 and len(legs["ratios"]) > 4
    assert legs["chosen_ratio"] == 1.0, legs
    assert report["status"] in ("kept_height_scaled", "calibrated")


def test_the_calibration_windows_are_tracked_without_the_laser_leg_pull():
    """The windows that rank the bodies leave the leg sections' pull out (its target depends on each body's
    shin radius); the settings the log is then tracked with keep it."""
    from voodoo_cli.model import load_body_model
    from voodoo_cli.tracking import load_settings
    from voodoo_cli.tracking.calibrate import CalibrationFrame, _track_window

    seen = []

    class Stub:
        def __init__(self, settings):
            seen.append(settings)

        def track(self, stamp_ns, measurements, init=None):
            return None

    shipped = load_settings()
    assert shipped.laser_legs.weight > 0
    frame = CalibrationFrame(index=0, stamp_ns=0, measurements=None)
    _track_window([frame], load_body_model(), shipped, lambda body, settings, up: Stub(settings))
    assert seen[0].laser_legs.weight == 0.0
    assert seen[0].replace({"laser_legs.weight": shipped.laser_legs.weight}) == shipped
