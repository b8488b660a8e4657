"""The depth sensor's field of view in the fit score: a person partly outside the view is scored on what
the sensor could see (fit_quality.FieldOfView), so the tracker can start on and keep a person walking in
at the side of the view."""

from __future__ import annotations

import numpy as np
import pytest
from tracking_synth import SAME_SIZE, facing_camera, in_image, measurements, pose_body, render, surface_points

from voodoo_cli.model import load_body_model
from voodoo_cli.tracking import Tracker, load_settings
from voodoo_cli.tracking.fit_quality import FieldOfView, ViewGrid, fit_score, surface_samples
from voodoo_cli.tracking.init import horizontal_basis

BASIS = horizontal_basis(np.array([0.0, 0.0, 1.0]))


def _cone(half_az_deg: float, half_el_deg: float, n: int = 5000, seed: int = 0) -> np.ndarray:
    """Points (3, n) of a wall seen by a sensor at the origin looking along +x over the given half-angles."""
    rng = np.random.default_rng(seed)
    az = np.radians(rng.uniform(-half_az_deg, half_az_deg, n))
    el = np.radians(rng.uniform(-half_el_deg, half_el_deg, n))
    r = rng.uniform(2.0, 5.0, n)
    return np.stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)])


@pytest.mark.parametrize("look_deg", [0.0, 90.0, 180.0, -150.0])
def test_field_of_view_from_points_has_the_sensors_extent(look_deg):
    """Any viewing direction, also one across the +-180 degree line of the azimuth."""
    R = np.array([[np.cos(np.radians(look_deg)), -np.sin(np.radians(look_deg)), 0.0],
                  [np.sin(np.radians(look_deg)), np.cos(np.radians(look_deg)), 0.0], [0.0, 0.0, 1.0]])  # fmt: skip
    field = FieldOfView.of_points(R @ _cone(22.0, 17.0), BASIS)
    assert field is not None and not field.full_turn
    assert np.degrees(np.diff(field.azimuth_rad)[0]) == pytest.approx(44.0, abs=0.5)
    assert np.degrees(field.elevation_rad) == pytest.approx((-17.0, 17.0), abs=0.5)
    probe = np.array([[3.0, 3.0, 3.0, 3.0], [0.0, 3.0 * np.tan(np.radians(30.0)), 0.0, 0.0], [0.0, 0.0, 1.5, -0.3]])
    assert field.inside(R @ probe, BASIS).tolist() == [True, False, False, True]


def test_full_turn_sensor_has_no_sides():
    field = FieldOfView.of_points(_cone(179.0, 10.0), BASIS)
    assert field.full_turn
    assert field.inside(np.array([[-3.0], [0.1], [0.0]]), BASIS).all()


def test_too_few_points_give_no_field():
    assert FieldOfView.of_points(np.zeros((3, 3)), BASIS) is None


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_person_half_out_of_view_keeps_its_support_with_the_field(seed):
    """A body seen only up to the view's side: without the field the unseen half counts as unsupported."""
    human = load_body_model()
    rng = np.random.default_rng(seed)
    lateral = rng.uniform(0.9, 1.1)  # the body's centre close to the view's side at 3 m (tan 20 deg * 3 = 1.09)
    posed = pose_body(human, facing_camera(3.0, lateral_m=lateral))
    T = np.stack([posed[n] for n in human.limb_names])
    pts = surface_points(human, posed)
    toward = pts[:, 0] < np.median(pts[:, 0])
    wall = _cone(20.0, 17.0, seed=seed)
    wall = wall[:, wall[0] > 3.6]  # the room behind the person
    everything = np.concatenate([pts[toward].T, wall], axis=1)
    field = FieldOfView.of_points(wall, BASIS)
    seen = field.inside(everything, BASIS)
    cloud = np.ascontiguousarray(everything[:, seen])
    person = np.ascontiguousarray(pts[toward].T[:, field.inside(pts[toward].T, BASIS)])
    assert 0.2 < person.shape[1] / toward.sum() < 0.8  # part of the person is outside the view
    view = ViewGrid(cloud, BASIS)
    samples = surface_samples(human.params())
    blind = fit_score(person, view, T, human.params(), samples, 0.1)
    aware = fit_score(person, view, T, human.params(), samples, 0.1, field)
    assert aware.support > 0.8
    assert blind.support < aware.support - 0.1
    moved = T.copy()
    moved[:, 0, 3] -= 0.25  # 25 cm nearer the sensor than the person: still poorly supported
    assert fit_score(person, view, moved, human.params(), samples, 0.1, field).support < 0.5


def test_the_field_is_seen_from_the_sensors_height():
    """A camera 1.35 m up sees the floor only from 3.5 m on and the person's legs 2 m away only above 0.57
    m: from the frame's origin on the floor the far floor sits at elevation 0 and the shins seem in view."""
    rng = np.random.default_rng(5)
    sensor = np.array([0.1, 0.0, 1.35])
    el = np.radians(rng.uniform(-17.3 - 4.0, 17.3 - 4.0, 6000))  # tilted 4 degrees down
    az = np.radians(rng.uniform(-21.8, 21.8, 6000))
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    t_floor = np.where(d[2] < 0, -sensor[2] / np.minimum(d[2], -1e-9), np.inf)
    t = np.minimum(t_floor, 6.0 / d[0])  # the floor, or a wall 6 m ahead
    pts = sensor[:, None] + d * t
    shin, chest = np.array([[2.1], [0.0], [0.3]]), np.array([[2.1], [0.0], [1.2]])
    seen_from_sensor = FieldOfView.of_points(pts, BASIS, sensor)
    assert not seen_from_sensor.inside(shin, BASIS)[0] and seen_from_sensor.inside(chest, BASIS)[0]
    assert FieldOfView.of_points(pts, BASIS).inside(shin, BASIS)[0]  # the floor origin's mistake


def _close_scene(human, truth) -> np.ndarray:
    """(N, 3) the person rendered with the floor and a wall 4.5 m away, all cut to the camera's image."""
    gx, gy = np.meshgrid(np.arange(0.3, 4.5, 0.04), np.arange(-2.5, 2.5, 0.04))
    floor = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    wy, wz = np.meshgrid(np.arange(-2.5, 2.5, 0.03), np.arange(0.0, 3.0, 0.03))
    wall = np.column_stack([np.full(wy.size, 4.5), wy.ravel(), wz.ravel()])
    room = np.concatenate([floor, wall])
    person = render(human, truth, noise_m=0.005, rng=np.random.default_rng(3))
    return np.concatenate([person, room[in_image(room)]])


def test_a_track_goes_on_with_less_of_the_person_in_view_than_a_start_needs():
    """A person 1.2 m from the camera and 0.5 m to its side: the head, the legs and one side are outside
    the view, 34-42 % of the model's sensor-facing surface is inside (`FitScore.in_view`). A track that
    holds them goes on (`loss.min_in_view` 0.3; at 0.5 it is lost in its first frame), while a start on
    that view is refused (`init.min_in_view` 0.5), as a start on a sliver of a person stepping in is."""
    human = load_body_model()
    truth = pose_body(human, facing_camera(1.2, 0.5))
    frame = measurements(_close_scene(human, truth))
    shipped = load_settings(overrides=SAME_SIZE)
    assert (shipped.loss.min_in_view, shipped.init.min_in_view) == (0.3, 0.5)

    def statuses(overrides, init):
        tracker = Tracker(human, load_settings(overrides={**SAME_SIZE, **overrides}))
        out, in_view = [], []
        for k in range(6):
            out.append(tracker.track(k * 66_000_000, frame, init=init if k == 0 else None).status)
            in_view.append(np.nan if tracker.last_fit is None else tracker.last_fit.in_view)
        return out, np.array(in_view)

    kept, in_view = statuses({}, truth)
    assert kept == ["tracking"] * 6
    assert np.all((in_view > 0.3) & (in_view < 0.5)), in_view
    assert statuses({"loss.min_in_view": 0.5}, truth)[0] == ["lost"] * 6
    assert statuses({}, None)[0][0] == "lost"  # no start on this view
    assert statuses({"init.min_in_view": 0.3}, None)[0][0] == "tracking"
