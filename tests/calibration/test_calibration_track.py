"""`voodoo track --calibrate` end to end on a short generated log of a small, thin person (1.55 m, girth 0.8).

One log (2 s of `wave`: the right arm rises and starts waving), tracked once with the height-scaled
default body (library; the tracker's own size learning off: the proportion trials, the girth reading and
the refined start, which `--calibrate` replaces) and once with calibration (the real command, as a
subprocess); both scored against the log's ground truth.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from voodoo_cli.evaluation import evaluate
from voodoo_cli.model import body_from_json
from voodoo_cli.outputs.poses import read_pose_sequence
from voodoo_cli.pipeline import track_log
from voodoo_cli.pipeline_config import TrackOptions, resolve
from voodoo_cli.sim import SimOptions, simulate_log

CALIBRATION = ["--set", "calibration.window_s=1.5", "--set", "calibration.max_frames=8"]
# The default body scaled to the person's height only. The tracker's own learning does better on this short
# log: 25.7 mm without it, 23.3 with the trials and the girth reading, 13.9 with the refined start as well,
# against 18.4 calibrated (2026-12-24; docs/calibration.md "Against the tracker's own sizes").
HEIGHT_SCALED = (("tracker.proportions.trials", "0"), ("tracker.girth.frames", "0"),
                 ("tracker.refine.enabled", "false"))


@pytest.fixture(scope="module")
def small_person(tmp_path_factory):
    """(log, poses without calibration, poses with calibration)."""
    root = tmp_path_factory.mktemp("calibration")
    log = root / "small.mcap"
    simulate_log(log, SimOptions(motion="wave", duration_s=2.0, height_m=1.55, girth_scale=0.8, seed=4,
                                 laser_rate_hz=15.0))  # fmt: skip
    plain = track_log(log, root / "plain", TrackOptions(overrides=HEIGHT_SCALED))
    done = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "track", str(log), "-o", str(root / "calibrated"), "--calibrate",
         "-q", *CALIBRATION],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    return log, plain.poses_path, root / "calibrated" / "small.poses.jsonl"


def test_calibration_lowers_the_error_of_a_smaller_thinner_person(small_person):
    log, plain, calibrated = small_person
    before = evaluate(plain, log)
    after = evaluate(calibrated, log)
    mean_before = float(np.nanmean(before.errors_mm))
    mean_after = float(np.nanmean(after.errors_mm))
    # measured: 25.7 -> 18.4 mm (2026-12-24)
    assert mean_after < mean_before, (mean_before, mean_after)


def test_the_fitted_sizes_are_in_the_header(small_person):
    _, _, calibrated = small_person
    sequence = read_pose_sequence(calibrated)
    header = sequence.header
    body = body_from_json(header["body_model"], "<poses header>")  # the schema checks it
    report = header["calibration"]
    assert report["status"] == "calibrated" and report["frames_used"]
    assert header["tracker_settings"]["init"]["scale_to_height"] is False  # the sizes are the calibration's
    for name, limb in report["limbs"].items():
        assert limb["fitted"]["length_m"] == pytest.approx(body.limb(name).length_m, abs=1e-4)
        assert set(limb["default"]) == {"bottom_radii_m", "top_radii_m", "length_m"}
    assert report["scale"] < 0.95  # a 1.55 m person against the 1.75 m body model
    # the girth from the outline: the simulated half-axes are the default's x 1.55 / 1.75 x 0.8 = 0.71 (the
    # simulated waist is 9 % narrower than the model's torso there: measured thighs 0.68, torso 0.62)
    for name, rel in (("l_upper_leg", 0.12), ("torso", 0.2)):
        assert report["groups"][name.removeprefix("l_")]["radii"] == "width"
        assert np.mean(report["limbs"][name]["ratio"][:4]) == pytest.approx(1.55 / 1.75 * 0.8, rel=rel)
    assert report["residual_m"]["after"] <= report["residual_m"]["before"]
    first = json.loads(calibrated.read_text().splitlines()[1])
    for name, limb in first["limbs"].items():  # every frame carries the calibrated sizes
        assert limb["length_m"] == pytest.approx(body.limb(name).length_m, abs=1e-5)


def test_the_rerun_fingerprint_includes_calibration():
    identity = {"size_bytes": 1, "mtime_ns": 2}
    plain = resolve(TrackOptions()).settings_sha256(identity)
    calibrating = resolve(TrackOptions(calibrate=True)).settings_sha256(identity)
    other = resolve(TrackOptions(calibrate=True, overrides=(("calibration.window_s", "2"),))).settings_sha256(identity)
    assert len({plain, calibrating, other}) == 3
    unused = resolve(TrackOptions(overrides=(("calibration.window_s", "2"),)))
    assert unused.settings_sha256(identity) == plain
    assert any("--calibrate is not" in w for w in unused.warnings)


def test_bad_calibration_settings_are_a_config_error(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "track", str(tmp_path / "none.mcap"), "--calibrate",
         "--set", "calibration.iterations=-1"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 4
    assert "calibration" in done.stderr and "iterations" in done.stderr


def test_too_short_a_window_tracks_with_the_body_models_sizes(small_person, tmp_path):
    log, _, _ = small_person
    options = TrackOptions(calibrate=True, overrides=(("calibration.window_s", "0.1"),))
    report = track_log(log, tmp_path, options)
    assert report.status == "tracked"
    assert any("--calibrate: the calibration window holds 2 frames" in w for w in report.warnings)
    header = read_pose_sequence(report.poses_path).header
    assert header["calibration"]["status"] == "failed" and "at least 3" in header["calibration"]["reason"]
    assert header["body_model"]["name"] == "default-human"


def test_a_calibration_that_keeps_the_height_scaled_body_tracks_as_without_it(small_person, tmp_path):
    """No fitted round (iterations 0, no proportion search): status kept_height_scaled, and the log is
    tracked with the run's own settings, the tracker's girth reading and proportion trials on, so its
    frames are those of the track without --calibrate (until 2026-12-22 both were off there: the matrix's
    walk-B went 51.8 -> 55.3 mm with --calibrate)."""
    log, _, _ = small_person
    options = TrackOptions(calibrate=True,
                           overrides=(("calibration.iterations", "0"), ("calibration.proportions", "[]")))
    report = track_log(log, tmp_path / "kept", options)
    assert report.status == "tracked"
    assert any("tracking as without --calibrate" in w for w in report.warnings), report.warnings
    plain = track_log(log, tmp_path / "own", TrackOptions()).poses_path  # the run's own settings, learning on
    kept, own = read_pose_sequence(report.poses_path), read_pose_sequence(plain)
    assert kept.header["calibration"]["status"] == "kept_height_scaled"
    assert kept.header["tracker_settings"] == own.header["tracker_settings"]
    assert kept.header["tracker_settings"]["girth"]["frames"] > 0
    assert kept.header["tracker_settings"]["proportions"]["trials"] > 0
    assert [f.record["joints"] for f in kept.frames] == [f.record["joints"] for f in own.frames]


def test_fixed_sizes_keep_the_body_models_sizes_and_calibration_beats_them(small_person, tmp_path):
    """`--fixed-sizes` (the real command): every frame has the body model's sizes, the header says so, and
    the calibrated track of the small, thin person is better than it (measured 2026-12-24: 56.1 -> 18.4 mm;
    the tracker's own size learning, without either flag: 13.9)."""
    log, _, calibrated = small_person
    done = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "track", str(log), "-o", str(tmp_path), "--fixed-sizes", "-q"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    fixed = tmp_path / "small.poses.jsonl"
    sequence = read_pose_sequence(fixed)
    header = sequence.header
    assert header["run"]["fixed_sizes"] is True and header["calibration"] is None
    settings = header["tracker_settings"]
    assert settings["init"]["scale_to_height"] is False
    assert settings["proportions"]["trials"] == 0 and settings["girth"]["frames"] == 0
    model = body_from_json(header["body_model"], "<poses header>")
    for line in fixed.read_text().splitlines()[1:]:
        for name, limb in json.loads(line)["limbs"].items():
            assert limb["length_m"] == pytest.approx(model.limb(name).length_m, abs=1e-6)
            assert limb["bottom_radii_m"] == pytest.approx(list(model.limb(name).bottom_radii_m), abs=1e-6)
    mean_fixed = float(np.nanmean(evaluate(fixed, log).errors_mm))
    mean_calibrated = float(np.nanmean(evaluate(calibrated, log).errors_mm))
    assert mean_calibrated < 0.8 * mean_fixed, (mean_fixed, mean_calibrated)


def test_fixed_sizes_and_calibrate_exclude_each_other(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "track", str(tmp_path / "none.mcap"), "-o", str(tmp_path),
         "--fixed-sizes", "--calibrate"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 4
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "--fixed-sizes and --calibrate exclude each other" in lines[0]
    assert not list(tmp_path.iterdir())
