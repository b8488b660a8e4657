"""The view knows the static background (fit_quality.ViewGrid with `background`): a model surface seen on the
scene is no fit of the person. The limb search and the support score against it, so an arm laid onto a
shelf beside the walker neither explains the shelf nor keeps the track's support up, while the person
standing in front of the same shelf is scored as without the map."""

from __future__ import annotations

import numpy as np
import pytest
from tracking_synth import facing_camera, pose_body, render

from voodoo_cli.model import load_body_model
from voodoo_cli.tracking.fit_quality import ViewGrid, fit_score, surface_samples
from voodoo_cli.tracking.init import horizontal_basis

BASIS = horizontal_basis(np.array([0.0, 0.0, 1.0]))


@pytest.fixture(scope="module")
def human():
    return load_body_model()


def _shelf(distance_m: float, lateral_m: float, rng: np.random.Generator) -> np.ndarray:
    """(3, N) a shelf front 0.8 m wide facing the sensor, at `distance_m`, centred `lateral_m` to the side."""
    n = 3000
    return np.stack([distance_m + rng.normal(0.0, 0.01, n), lateral_m + rng.uniform(-0.4, 0.4, n),
                     rng.uniform(0.0, 1.9, n)])  # fmt: skip


def _scene(human, seed: int, distance_m: float = 3.0):
    """Person facing the sensor at `distance_m`, a shelf front 0.7 m to their left at the same range, a wall
    1.5 m behind. Returns (person poses (L, 4, 4), person points, all points, background mask)."""
    rng = np.random.default_rng(seed)
    posed = pose_body(human, facing_camera(distance_m))
    person = render(human, posed, rng=rng, noise_m=0.01).T
    shelf = _shelf(distance_m, 0.75, rng)
    wall = np.stack([np.full(4000, distance_m + 1.5), rng.uniform(-2, 2, 4000), rng.uniform(0, 2.2, 4000)])
    points = np.ascontiguousarray(np.concatenate([person, shelf, wall], axis=1))
    background = np.concatenate([np.zeros(person.shape[1], bool), np.ones(shelf.shape[1] + wall.shape[1], bool)])
    T = np.stack([posed[n] for n in human.limb_names])
    return T, np.ascontiguousarray(person), points, background


def test_cells_whose_nearest_point_is_background_are_static_and_the_person_in_front_is_not():
    rng = np.random.default_rng(3)
    wall = np.stack([np.full(2000, 4.0), rng.uniform(-1, 1, 2000), rng.uniform(0, 2, 2000)])
    person = np.stack([np.full(300, 2.5), rng.uniform(-0.1, 0.1, 300), rng.uniform(0.5, 1.5, 300)])
    pts = np.ascontiguousarray(np.concatenate([wall, person], axis=1))
    background = np.concatenate([np.ones(2000, bool), np.zeros(300, bool)])
    view = ViewGrid(pts, BASIS, background)
    probes = np.array([[4.0, 2.5, 4.0], [0.5, 0.0, 0.0], [1.0, 1.0, 1.0]])  # wall aside, person, wall behind
    rng_m, seen, static = view.seen(probes)
    np.testing.assert_allclose(rng_m, np.hypot(probes[0], probes[1]))
    assert static[0], "the wall where no person stands is static"
    assert not static[1], "the person in front of the wall is not"
    assert not static[2] and seen[2] == pytest.approx(2.5, abs=0.05), "nor the wall behind the person"
    # without a map (or an all-person mask) nothing is static, and seen_range is unchanged
    for plain in (ViewGrid(pts, BASIS), ViewGrid(pts, BASIS, np.zeros(pts.shape[1], bool))):
        assert not plain.seen(probes)[2].any()
        np.testing.assert_array_equal(plain.seen_range(probes)[1], view.seen_range(probes)[1])


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_model_on_the_person_scores_the_same_with_the_map(human, seed):
    T, person, points, background = _scene(human, seed)
    params = human.params()
    samples = surface_samples(params)
    plain = fit_score(person, ViewGrid(points, BASIS), T, params, samples, 0.1)
    mapped = fit_score(person, ViewGrid(points, BASIS, background), T, params, samples, 0.1)
    assert mapped.total_m == pytest.approx(plain.total_m, rel=1e-9)
    assert mapped.support == pytest.approx(plain.support, rel=1e-9)
    assert mapped.support > 0.6


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_model_moved_onto_the_shelf_is_not_supported_by_it(human, seed):
    """Without the map the shelf front (as near as the person) supports a model standing on it about as
    well as the person does; with it, that model stands on nothing and scores clearly worse than on the
    person."""
    T, person, points, background = _scene(human, seed)
    params = human.params()
    samples = surface_samples(params)
    on_shelf = T.copy()
    on_shelf[:, 1, 3] += 0.75
    plain_view, mapped_view = ViewGrid(points, BASIS), ViewGrid(points, BASIS, background)
    plain = fit_score(person, plain_view, on_shelf, params, samples, 0.1)
    mapped = fit_score(person, mapped_view, on_shelf, params, samples, 0.1)
    on_person = fit_score(person, mapped_view, T, params, samples, 0.1)
    assert plain.support > 0.5, "the shelf alone holds up the model when the view does not know it"
    assert mapped.support < 0.1
    assert mapped.model_to_data_m > plain.model_to_data_m + 0.03
    assert mapped.total_m > 1.5 * on_person.total_m
