"""The model support weighs each surface sample by how squarely it faces the sensor (fit_quality.fit_score):
a person thinner than the model leaves the model's outline on the wall behind, which should not read as
the model standing on nothing (the loss threshold is 0.45), while a model beside the person still does."""

from __future__ import annotations

import numpy as np
import pytest
from tracking_synth import facing_camera, pose_body, render

from voodoo_cli.model import load_body_model
from voodoo_cli.tracking.calibrate_body import resized_body
from voodoo_cli.tracking.fit_quality import ViewGrid, fit_score, surface_samples
from voodoo_cli.tracking.init import horizontal_basis

BASIS = horizontal_basis(np.array([0.0, 0.0, 1.0]))


def _scene(distance_m: float, yaw_rad: float, seed: int):
    """(model, thin person's posed limbs, their points (3, N), the view with a wall 1.5 m behind)."""
    model = load_body_model()
    params = model.params()
    params[:, :4] *= 0.75  # a person a quarter thinner than the model
    thin = resized_body(model, params, 1.0)
    posed = pose_body(thin, facing_camera(distance_m, yaw_rad=yaw_rad))
    rng = np.random.default_rng(seed)
    pts = render(thin, posed, rng=rng, noise_m=0.01).T
    wall = np.stack([np.full(4000, distance_m + 1.5), rng.uniform(-2, 2, 4000), rng.uniform(0, 2.2, 4000)])
    view = ViewGrid(np.ascontiguousarray(np.concatenate([pts, wall], axis=1)), BASIS)
    return model, thin, posed, np.ascontiguousarray(pts), view


@pytest.mark.parametrize(("distance_m", "yaw_rad", "seed"), [(2.0, 0.0, 1), (2.0, 0.5, 2), (2.8, -0.4, 3)])
def test_a_model_thicker_than_the_person_keeps_its_support(distance_m, yaw_rad, seed):
    model, thin, posed, pts, view = _scene(distance_m, yaw_rad, seed)
    on_person = pose_body(model, facing_camera(distance_m, yaw_rad=yaw_rad))
    T = np.stack([on_person[n] for n in model.limb_names])
    T_thin = np.stack([posed[n] for n in thin.limb_names])
    fat = fit_score(pts, view, T, model.params(), surface_samples(model.params()), 0.1)
    right = fit_score(pts, view, T_thin, thin.params(), surface_samples(thin.params()), 0.1)
    # measured at 2 m facing: 0.72 against 0.81 (counting every sample alike: 0.64 against 0.78)
    assert fat.support > 0.65
    assert fat.support > 0.85 * right.support
    beside = T.copy()
    beside[:, 1, 3] += 0.6  # the model 60 cm beside the person, in front of the wall: on nothing
    assert fit_score(pts, view, beside, model.params(), surface_samples(model.params()), 0.1).support < 0.1
