"""The person's height at the initialisation (`tracking/stature.py`): the top of the head from the highest
depth points and the pixel pitch, a head above the view's upper edge, and the tracker scaling to it.

Synthetic views (`tracking_synth`: a depth camera at 1.2 m looking along +x, 0.25 degree pixels) of the
default human scaled to a known stature; the surface is sampled on a pixel grid as a depth camera does."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm
from tracking_synth import CAMERA_XYZ, facing_camera, measurements, pose_body, surface_points

from voodoo_cli.model import load_body_model
from voodoo_cli.tracking import Tracker, load_settings
from voodoo_cli.tracking.init import horizontal_basis
from voodoo_cli.tracking.stature import expected_stature, head_top

UP = np.array([0.0, 0.0, 1.0])
BASIS = horizontal_basis(UP)
PIXEL_RAD = np.deg2rad(0.25)


def _pixel_view(body, poses, view_top_deg=14.0, seed=0):
    """The visible surface of `poses` sampled as a depth camera at `CAMERA_XYZ` with square `PIXEL_RAD`
    pixels sees it: per pixel (azimuth, elevation) the nearest surface sample, none above `view_top_deg`.
    The pixel straddling the outline (the mixed pixel a filter drops) is left out too, as the tracker gets
    it: each kept pixel has all four neighbours on the person."""
    rng = np.random.default_rng(seed)
    pts = surface_points(body, poses, density=6) + rng.normal(scale=0.001, size=(1, 3))
    d = pts - CAMERA_XYZ
    az = np.arctan2(d[:, 1], d[:, 0])
    el = np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))
    ia, ie = np.floor(az / PIXEL_RAD).astype(int), np.floor(el / PIXEL_RAD).astype(int)
    r = np.linalg.norm(d, axis=1)
    best = {}
    for k in np.argsort(r):  # nearest first: the first sample of a pixel wins
        best.setdefault((ia[k], ie[k]), k)
    keys = set(best)
    kept = []
    for (a, e), k in best.items():
        if e * PIXEL_RAD + PIXEL_RAD > np.deg2rad(view_top_deg):
            continue
        if all((a + da, e + de) in keys for da, de in ((1, 0), (-1, 0), (0, 1), (0, -1))):
            # the pixel's centre ray at the sample's range (pixels sample the image evenly)
            ca, ce = (a + 0.5) * PIXEL_RAD, (e + 0.5) * PIXEL_RAD
            ray = np.array([np.cos(ce) * np.cos(ca), np.cos(ce) * np.sin(ca), np.sin(ce)])
            kept.append(CAMERA_XYZ + r[k] * ray)
    return np.array(kept)


@pytest.fixture(scope="module")
def human():
    return load_body_model()


def test_expected_stature_is_the_truncated_normal_mean():
    mean, sd = 1.72, 0.09
    for bound in (1.5, 1.72, 1.84, 1.95):
        samples = norm(mean, sd).rvs(size=400_000, random_state=np.random.default_rng(1))
        assert expected_stature(bound, mean, sd) == pytest.approx(samples[samples >= bound].mean(), abs=0.002)
    assert expected_stature(1.84, mean, sd) > 1.84  # above what is seen
    assert expected_stature(1.5, mean, sd) == pytest.approx(mean, abs=0.002)  # a low bound says little
    assert expected_stature(2.6, mean, sd) == pytest.approx(2.6, abs=0.01)  # far beyond the prior: the bound
    assert expected_stature(1.6, mean, 0.0) == 1.72


@pytest.mark.parametrize("height_m, distance_m", [(1.75, 2.8), (1.575, 4.0), (1.925, 4.0)])
def test_the_head_top_is_read_within_a_pixel_of_the_person_s_top(human, height_m, distance_m):
    body = human.scaled(height_m / human.height_m())
    poses = pose_body(body, facing_camera(distance_m))
    cloud = _pixel_view(body, poses)
    true_top = float(body.height_m())  # standing on z = 0
    head = head_top(cloud, BASIS, CAMERA_XYZ, np.deg2rad(14.0), 2.0)
    pitch = PIXEL_RAD * distance_m
    assert head.pitch_m == pytest.approx(pitch, rel=0.25)
    assert not head.cut
    assert abs(head.height - true_top) < 1.5 * pitch, (head.height, true_top)
    # the highest point alone (and the 99.5th percentile used before) reads low
    assert np.sort(cloud @ UP)[-3] < true_top - 0.3 * pitch  # a flat-topped model head (a round head: 1-3 pitches)
    assert np.percentile(cloud @ UP, 99.5) < head.height - pitch


def test_a_head_above_the_view_is_a_lower_bound(human):
    """1.93 m tall, 2 m from a camera 1.2 m up whose view ends 14 degrees up (1.70 m at that range)."""
    body = human.scaled(1.925 / human.height_m())
    poses = pose_body(body, facing_camera(2.0))
    cloud = _pixel_view(body, poses, view_top_deg=14.0)
    head = head_top(cloud, BASIS, CAMERA_XYZ, np.deg2rad(14.0), 2.0)
    assert head.cut
    assert head.height < 1.80
    unseen = head_top(cloud, BASIS, CAMERA_XYZ, None, 2.0)  # no view known: never judged cut
    assert not unseen.cut
    # judged against the scene: the wall beside the head reaches the view's edge too -> cut; in a hall with
    # nothing measured above the person (the ceiling beyond the sensor's range) the head is only the
    # highest thing seen
    walled = _frame(body, poses, 14.0).points_xyz
    assert head_top(cloud, BASIS, CAMERA_XYZ, np.deg2rad(14.0), 2.0, scene_xyz=walled).cut
    hall = np.concatenate([cloud, walled[walled[:, 2] < 1.0]])
    assert not head_top(cloud, BASIS, CAMERA_XYZ, np.deg2rad(14.0), 2.0, scene_xyz=hall).cut


def _frame(body, poses, view_top_deg):
    person = _pixel_view(body, poses, view_top_deg)
    gx, gy = np.meshgrid(np.arange(1.5, 5.0, 0.04), np.arange(-1.5, 1.5, 0.04))
    floor = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    # the wall behind, across the whole view and up to its top edge at its range: the view's extent is
    # read from the points, and a top edge the scene does not fill is no edge of the sensor's
    wz = np.arange(0.0, 6.0 * np.tan(np.deg2rad(view_top_deg)) + 1.2, 0.04)
    wy, wz = np.meshgrid(np.arange(-8.0, 8.0, 0.04), wz)
    wall = np.column_stack([np.full(wy.size, 6.0), wy.ravel(), wz.ravel()])
    wall = wall[np.arctan2(wall[:, 2] - CAMERA_XYZ[2], 6.0) < np.deg2rad(view_top_deg)]
    return measurements(np.concatenate([person, floor, wall]))


@pytest.mark.parametrize("height_m, distance_m, cut", [(1.75, 2.8, False), (1.925, 2.0, True)])
def test_the_tracker_scales_the_body_to_the_person(human, height_m, distance_m, cut):
    truth = human.scaled(height_m / human.height_m())
    poses = pose_body(truth, facing_camera(distance_m))
    frame = _frame(truth, poses, 14.0)
    tracker = Tracker(human, load_settings())
    result = tracker.track(0, frame)
    assert result.status != "lost"
    scale = result.shapes["torso"][2] / human.limb("torso").length_m
    measured_m = scale * human.height_m()
    if not cut:
        assert measured_m == pytest.approx(height_m, abs=0.02)
    else:
        # what is seen ends at the view's edge (about 1.70 m): the expected stature of one at least that tall
        edge_m = CAMERA_XYZ[2] + distance_m * np.tan(np.deg2rad(14.0))
        blind = Tracker(human, load_settings(overrides={"init.stature_prior_m": None}))
        seen_m = blind.track(0, frame).shapes["torso"][2] / human.limb("torso").length_m * human.height_m()
        assert seen_m == pytest.approx(edge_m, abs=0.03)  # without the prior: the cut height itself
        assert measured_m == pytest.approx(expected_stature(seen_m, *load_settings().init.stature_prior_m), abs=0.005)
        assert seen_m + 0.05 < measured_m < height_m
