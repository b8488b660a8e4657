"""The shape fit on synthetic frames: points on a known person, poses as a perfect tracker would give them.

The person's upper arms are 10 % shorter and 25 % thinner than the body model's, the torso 20 % thinner;
the fit starts from the body model's sizes and must find the person's.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from voodoo_cli.model import load_body_model
from voodoo_cli.model.transforms import make_transform, rotation_about
from voodoo_cli.tracking.calibrate import _floor, load_calibration_settings
from voodoo_cli.tracking.calibrate_body import resized_body
from voodoo_cli.tracking.calibrate_fit import FitFrame, assign_points, fit_group, floor_limbs, joint_targets


@pytest.fixture(scope="module")
def scene():
    base = load_body_model()
    params = base.params()
    for name in ("l_upper_arm", "r_upper_arm"):
        i = base.limb_names.index(name)
        params[i, 4] *= 0.9
        params[i, :4] *= 0.75
    params[base.limb_names.index("torso"), :4] *= 0.8
    person = resized_body(base, params, 1.0)
    rng = np.random.default_rng(3)
    frames = []
    for k in range(6):
        body2fixed = make_transform(rotation_about([0, 0, 1], 0.3 * k - 0.8), [2.5 + 0.05 * k, 0.1 * k, 0.0])
        rest = person.rest_limb2body()
        poses = np.stack([body2fixed @ rest[n] for n in person.limb_names])
        pts = []
        for limb, T in zip(person.limbs, poses):
            s = limb.surface_samples(24, 16, 2)
            pts.append(s @ T[:3, :3].T + T[:3, 3])
        pts = np.concatenate(pts)
        pts = pts + rng.normal(0.0, 0.002, pts.shape)
        floor = np.column_stack([rng.uniform(1, 5, 3000), rng.uniform(-2, 2, 3000), rng.normal(0, 0.003, 3000)])
        frames.append(
            FitFrame(k, poses, person, np.concatenate([pts, floor]), np.ones(len(pts) + len(floor)),
                     np.array([0.0, 0.0, 1.0]), 0.0)
        )
    return base, person, frames


@pytest.fixture(scope="module")
def fit_settings():
    return dataclasses.replace(load_calibration_settings().fit, radii="free", max_points_per_limb=150)


def test_points_are_assigned_to_the_limb_they_lie_on(scene, fit_settings):
    _, person, frames = scene
    idx, limb = assign_points(frames[0], fit_settings)
    assert idx.size > 0 and np.all(idx < len(frames[0].points_xyz) - 3000)  # no floor point near the body
    counts = np.bincount(limb, minlength=len(person.limbs))
    assert np.all(counts > 20) and np.all(counts <= fit_settings.max_points_per_limb)


def test_joint_targets_coincide_for_a_perfect_pose(scene):
    _, _, frames = scene
    for on_parent, on_child in joint_targets(frames[2]).values():
        assert np.allclose(on_parent, on_child, atol=1e-9)


def test_the_fit_finds_a_shorter_thinner_arm(scene, fit_settings):
    base, person, frames = scene
    assigned = [assign_points(f, fit_settings) for f in frames]
    group = ("l_upper_arm", "r_upper_arm")
    fit = fit_group(group, frames, assigned, base, base.limb(group[0]).params, 1.0, fit_settings)
    truth = person.limb("l_upper_arm").params
    assert fit is not None and fit.instances == 12
    assert fit.params[4] == pytest.approx(truth[4], abs=0.01)  # length from the joint centres
    assert np.all(np.abs(fit.params[:4] / truth[:4] - 1.0) < 0.15)  # half-axes from the surface
    assert fit.median_distance_after_m < fit.median_distance_before_m


def test_the_girth_mode_fits_one_factor(scene, fit_settings):
    base, person, frames = scene
    assigned = [assign_points(f, fit_settings) for f in frames]
    s = dataclasses.replace(fit_settings, radii="girth")
    fit = fit_group(("torso",), frames, assigned, base, base.limb("torso").params, 1.0, s)
    ratio = fit.params[:4] / base.limb("torso").params[:4]
    assert np.allclose(ratio, ratio[0]) and ratio[0] == pytest.approx(0.8, abs=0.06)
    assert fit.params[4] == pytest.approx(person.limb("torso").length_m, abs=0.02)


def test_floor_is_found_only_when_seen(scene):
    _, _, frames = scene
    up = np.array([0.0, 0.0, 1.0])
    assert _floor(frames[0].points_xyz, up) == pytest.approx(0.0, abs=0.005)
    body_only = frames[0].points_xyz[:-3000]
    assert _floor(body_only[body_only[:, 2] > 0.3], up) is None
    assert floor_limbs(base := scene[0]) == ("l_lower_leg", "r_lower_leg") and base.root == "torso"
