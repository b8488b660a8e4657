"""The girth found while tracking (tracking/girth.py): the body with other radii, the reading's bookkeeping on
rendered views of a thicker person, and the tracker on a short generated log of a broad subject."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from tracking_synth import facing_camera, pose_body, render

from voodoo_cli.evaluation import evaluate
from voodoo_cli.model import load_body_model
from voodoo_cli.outputs.poses import read_pose_sequence
from voodoo_cli.pipeline import track_log
from voodoo_cli.pipeline_config import TrackOptions
from voodoo_cli.sim import SimOptions, simulate_log
from voodoo_cli.tracking.calibrate_fit import FitFrame
from voodoo_cli.tracking.girth import GirthEstimate, with_girth
from voodoo_cli.tracking.settings import Girth, load_settings

SETTINGS = Girth(frames=4, spacing_s=0.1, min_instances=8, dead_band_rel=0.05, min_ratio=0.75, max_ratio=1.3)
UP = np.array([0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def body():
    return load_body_model()


def test_with_girth_scales_every_radius_but_the_heads_and_keeps_the_skeleton(body):
    broad = with_girth(body, 1.2)
    for old, new in zip(body.limbs, broad.limbs):
        factor = 1.0 if old.name == "head" else 1.2
        np.testing.assert_allclose(new.bottom_radii_m, factor * old.bottom_radii_m)
        np.testing.assert_allclose(new.top_radii_m, factor * old.top_radii_m)
        assert new.length_m == pytest.approx(old.length_m)
    # the joints stand where they stood: the same skeleton in a thicker skin
    rest_old, rest_new = body.joints_xyz(body.rest_limb2body()), broad.joints_xyz(broad.rest_limb2body())
    for name in rest_old:
        np.testing.assert_allclose(rest_new[name], rest_old[name], atol=1e-9)
    assert [j.bend_back_max_rad for j in broad.joints] == [j.bend_back_max_rad for j in body.joints]


def _views(body, person, n: int, seed: int) -> list[tuple[int, FitFrame]]:
    """`n` frames 0.1 s apart of `person` (a body model) standing at 2.5-3 m, turned a little each frame, as
    a depth camera sees it, with the poses of `body` (the tracker's model) on the same skeleton."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        place = facing_camera(rng.uniform(2.5, 3.0), rng.uniform(-0.3, 0.3), rng.uniform(-0.4, 0.4))
        seen = render(person, pose_body(person, place), noise_m=0.01, rng=rng)
        poses = pose_body(body, place)
        limb2fixed = np.stack([poses[name] for name in body.limb_names])
        out.append((int(k * 1e8), FitFrame(k, limb2fixed, body, seen, np.ones(len(seen)), UP, 0.0)))
    return out


@pytest.mark.parametrize("girth", [0.8, 1.25])
def test_the_outline_of_a_person_of_another_girth_gives_their_girth(body, girth):
    estimate = GirthEstimate(SETTINGS, body)
    decisions = [estimate.offer(t, f) for t, f in _views(body, with_girth(body, girth), 4, seed=int(10 * girth))]
    assert decisions[:3] == [None, None, None]  # read once, from all the frames kept
    decision = decisions[3]
    assert decision.instances >= 8
    # toward the person's girth, never past it: an outline that touches a neighbour's (the arms hanging at
    # the torso's sides, the thighs together) is shared out to the nearest surface, and a too-thin model
    # gives the neighbour the points at the edge (0.8 reads 0.84, 1.25 reads 1.13)
    assert 0.45 * abs(girth - 1.0) <= abs(decision.ratio - 1.0) <= 1.05 * abs(girth - 1.0), decision
    assert np.sign(decision.ratio - 1.0) == np.sign(girth - 1.0)
    assert not estimate.active and not estimate.wants(int(1e9))


def test_a_person_of_the_models_girth_keeps_it(body):
    estimate = GirthEstimate(SETTINGS, body)
    for t, f in _views(body, body, 4, seed=3):
        decision = estimate.offer(t, f)
    assert abs(decision.measured - 1.0) <= SETTINGS.dead_band_rel and decision.ratio == 1.0


def test_the_ratio_applied_stays_within_the_limits(body):
    estimate = GirthEstimate(replace(SETTINGS, max_ratio=1.08), body)
    for t, f in _views(body, with_girth(body, 1.25), 4, seed=4):
        decision = estimate.offer(t, f)
    assert decision.measured > 1.1 and decision.ratio == 1.08


def test_too_few_views_keep_the_girth_and_frames_too_close_are_not_kept(body):
    estimate = GirthEstimate(replace(SETTINGS, min_instances=100), body)
    assert estimate.wants(0)
    views = _views(body, with_girth(body, 1.25), 4, seed=5)
    estimate.offer(0, views[0][1])
    assert not estimate.wants(int(0.05e9)) and estimate.wants(int(0.1e9))
    for t, f in views[1:]:
        decision = estimate.offer(t, f)
    assert decision.ratio == 1.0 and decision.instances < 100
    assert not GirthEstimate(Girth(frames=0), body).active  # off, as for a settings file from before
    assert not GirthEstimate(replace(SETTINGS, groups=("tail",)), body).active


def test_settings_files_from_before_read_no_girth():
    from voodoo_cli.tracking.settings import settings_from_json

    doc = load_settings().to_json()
    del doc["girth"]
    assert settings_from_json(doc).girth.frames == 0


def _torso_radius(poses) -> list[float]:
    return [f.record["limbs"]["torso"]["bottom_radii_m"][1] for f in read_pose_sequence(poses).frames]


def test_the_tracker_reads_a_slim_subjects_girth(tmp_path):
    """A subject 25 % slimmer than the default, facing the camera: after the reading the model's radii are
    about 20 % smaller for the rest of the log, and the torso's joints, which a too-thick model holds
    behind the person, lie nearer the truth."""
    log = tmp_path / "slim.mcap"
    simulate_log(log, SimOptions(motion="wave", duration_s=3.0, seed=21, girth_scale=0.75, laser_rate_hz=15.0))
    plain = track_log(log, tmp_path / "plain", TrackOptions(overrides=(("tracker.girth.frames", "0"),)))
    # (the first frames as first tracked: `tracker.refine` would write them again with the radii read)
    read = track_log(log, tmp_path / "read", TrackOptions(overrides=(("tracker.refine.enabled", "false"),)))
    radius, plain_radius = _torso_radius(read.poses_path), _torso_radius(plain.poses_path)
    assert radius[0] == pytest.approx(plain_radius[0])  # the height-scaled model at first
    assert plain_radius[-1] == pytest.approx(plain_radius[0])
    ratio = radius[-1] / radius[0]
    assert 0.72 <= ratio <= 0.85, ratio
    assert radius[-1] == pytest.approx(radius[-10])  # decided once
    torso = ("sacroiliac", "vl5", "skullbase", "humanoid_root")
    error_mm = {}
    for name, run in (("without", plain), ("with", read)):
        result = evaluate(run.poses_path, log)
        cols = [i for i, j in enumerate(result.joints) if j in torso]
        error_mm[name] = float(np.nanmean(result.errors_mm[-20:, cols]))
    assert error_mm["with"] < error_mm["without"] - 5.0, error_mm
