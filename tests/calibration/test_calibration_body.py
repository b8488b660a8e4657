"""The calibrated body model: new limb sizes, everything on the limbs moved with them, checked by the schema."""

from __future__ import annotations

import numpy as np
import pytest

from voodoo_cli.model import body_from_json, load_body_model, shipped_body_path
from voodoo_cli.tracking.calibrate_body import limb_groups, resized_body, side_free_name


@pytest.fixture(scope="module")
def body():
    return load_body_model()


def test_same_sizes_give_the_same_body(body):
    same = resized_body(body, body.params(), 1.0)
    for name in body.limb_names:
        assert np.allclose(same.rest_limb2body()[name], body.rest_limb2body()[name], atol=1e-9)
    assert same.to_json()["joints"] == body.to_json()["joints"]
    assert same.to_json()["hanim_joints"] == body.to_json()["hanim_joints"]


def test_uniform_resize_equals_uniform_scaling(body):
    factor = 0.9
    resized = resized_body(body, body.params() * factor, factor)
    scaled = body.scaled(factor)
    for name in body.limb_names:
        assert np.allclose(resized.rest_limb2body()[name], scaled.rest_limb2body()[name], atol=1e-6)
    assert resized.height_m() == pytest.approx(scaled.height_m(), abs=1e-6)
    rest = {n: resized.rest_limb2body()[n] for n in resized.limb_names}
    want = scaled.joints_xyz({n: scaled.rest_limb2body()[n] for n in scaled.limb_names})
    for joint, xyz in resized.joints_xyz(rest).items():
        assert np.allclose(xyz, want[joint], atol=1e-6)


def test_a_longer_thigh_moves_the_knee_and_keeps_the_feet_on_the_floor(body):
    params = body.params()
    i = body.limb_names.index("l_upper_leg")
    params[i, 4] *= 1.1
    params[i, :4] *= 0.8  # thinner: lateral joint offsets do not follow the girth
    resized = resized_body(body, params, 1.0)
    rest = {n: resized.rest_limb2body()[n] for n in resized.limb_names}
    joints = resized.joints_xyz(rest)
    thigh = np.linalg.norm(joints["l_knee"] - joints["l_hip"])
    assert thigh == pytest.approx(body.limb("l_upper_leg").length_m * 1.1, abs=1e-6)
    # the longer leg now reaches lowest: the body is stood on it
    lowest = min(
        float((limb.surface_samples(16, 4, 1) @ limb.rest_limb2body[:3, :3].T + limb.rest_limb2body[:3, 3])[:, 2].min())
        for limb in resized.limbs
    )
    assert lowest == pytest.approx(0.0, abs=1e-9)
    assert joints["l_hip"][1] == pytest.approx(0.09555, abs=1e-6)
    assert resized.limb("l_upper_leg").bottom_radii_m == pytest.approx([0.064, 0.064])


def test_the_resized_body_passes_the_schema_as_a_file(body):
    resized = resized_body(body, body.params() * 1.07, 1.07, name="tall")
    again = body_from_json(resized.to_json(), "<round trip>")
    assert again.name == "tall"
    assert np.allclose(again.params(), resized.params())


def test_other_bodies_resize_too():
    arm = load_body_model(shipped_body_path("arm-fig5"))
    resized = resized_body(arm, arm.params() * 1.2, 1.0)
    assert np.allclose(resized.params(), arm.params() * 1.2)
    box = load_body_model(shipped_body_path("human-with-box"))  # a loop of joints (the box held in both hands)
    assert resized_body(box, box.params(), 1.0).limb_names == box.limb_names


def test_left_and_right_limbs_are_one_group(body):
    groups = limb_groups(body)
    assert groups["upper_arm"] == ("l_upper_arm", "r_upper_arm")
    assert groups["torso"] == ("torso",)
    assert len(groups) == 6
    assert side_free_name("r_lower_leg") == "lower_leg" and side_free_name("box") == "box"


@pytest.mark.parametrize("stretch", [0.9, 1.0, 1.08, 1.2])
def test_the_fitted_stature_stays_within_the_tolerance_of_the_measured_height(body, stretch):
    from voodoo_cli.tracking.calibrate import _within_stature

    rng = np.random.default_rng(7)
    params = body.params().copy()
    params[:, 4] *= stretch * rng.uniform(0.97, 1.03, size=len(body.limb_names))  # uneven lengths
    measured_m = body.height_m()
    fitted_m = resized_body(body, params, stretch).height_m()
    model, scale = _within_stature(params, stretch, body, measured_m, 0.04)
    want_m = float(np.clip(fitted_m, 0.96 * measured_m, 1.04 * measured_m))
    assert model.height_m() == pytest.approx(want_m, rel=1e-4)
    # one factor on every length: the fitted proportions are kept
    ratio = model.params()[:, 4] / params[:, 4]
    assert np.allclose(ratio, ratio[0]) and scale == pytest.approx(stretch * ratio[0])
    # radii untouched; no measured height or no tolerance: the fit as it came
    assert np.allclose(model.params()[:, :4], params[:, :4])
    for height, tolerance in ((None, 0.04), (measured_m, None)):
        free, free_scale = _within_stature(params, stretch, body, height, tolerance)
        assert free.height_m() == pytest.approx(fitted_m) and free_scale == stretch


@pytest.mark.parametrize("ratio", [0.94, 1.12, 1.24])
def test_a_proportion_candidate_keeps_the_stature_and_the_girth(body, ratio):
    from voodoo_cli.tracking.calibrate_body import with_length_ratio

    legs = ("l_upper_leg", "r_upper_leg", "l_lower_leg", "r_lower_leg")
    model = with_length_ratio(body, legs, ratio)
    assert model.height_m() == pytest.approx(body.height_m(), abs=1e-4)
    assert np.allclose(model.params()[:, :4], body.params()[:, :4])  # radii untouched
    lengths = model.params()[:, 4] / body.params()[:, 4]
    leg_rows = [body.limb_names.index(n) for n in legs]
    others = [i for i in range(len(body.limb_names)) if i not in leg_rows]
    # the legs against the rest of the body by `ratio`; the rest all alike
    assert np.allclose(lengths[others], lengths[others[0]])
    assert lengths[leg_rows] == pytest.approx(ratio * lengths[others[0]], rel=1e-9)
    rest = {n: model.rest_limb2body()[n] for n in model.limb_names}
    hips = model.joints_xyz(rest)["l_hip"][2]
    base_rest = {n: body.rest_limb2body()[n] for n in body.limb_names}
    # longer legs put the hips higher on a body of the same height
    assert (hips - body.joints_xyz(base_rest)["l_hip"][2]) * (ratio - 1.0) > 0.0
