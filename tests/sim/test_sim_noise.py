"""Sensor noise has the statistics the rig documents: ToF range sigma(d) = noise x (3 mm + 0.8 % of d),
laser 1 cm, colour 3 grey levels; `--noise 0` gives ideal sensors; flying pixels sit between the
surfaces at depth edges."""

from __future__ import annotations

import numpy as np
import pytest
from sim_testlib import depth_image_m, intrinsics_K, make_log, read_messages

from voodoo_cli.sim.primitives import Box, InsidePlane, Material
from voodoo_cli.sim.render import cast_view, laser_measure, static_view, tof_measure
from voodoo_cli.sim.rig import make_rig, tof_sigma_m

WALL = Material((0.7, 0.7, 0.7), 0.7)


def _tof_of(scene, noise_scale: float, seed: int = 1):
    rig = make_rig()
    view = static_view(scene, rig.tof.origin_base, rig.tof.rays_base(), rig.tof)
    cast = cast_view(view, [], len(scene))
    nir = np.array([p.material.nir_reflectivity for p in scene])
    return view, tof_measure(view, cast, nir, np.random.default_rng(seed), noise_scale)


@pytest.mark.parametrize("distance_m", [1.5, 3.0, 5.0, 6.5])
@pytest.mark.parametrize("noise_scale", [1.0, 2.0])
def test_tof_range_noise_matches_sigma_of_distance_on_a_flat_wall(distance_m, noise_scale):
    view, frame = _tof_of([InsidePlane(0, distance_m, -1.0, WALL, "wall")], noise_scale)
    valid = (frame.range_m > 0) & ~frame.flying
    error = frame.range_m[valid] - view.t_m[valid]
    normalised = error / tof_sigma_m(view.t_m[valid], 1.0)
    assert abs(normalised.mean()) < 0.05 * noise_scale  # unbiased
    assert normalised.std() == pytest.approx(noise_scale, rel=0.04)
    assert not frame.flying.any()  # a flat wall has no depth edges
    assert 0.0 < frame.dropout.mean() < 0.15  # more where the return is weak (far away)


def test_noise_zero_gives_an_ideal_tof():
    view, frame = _tof_of([InsidePlane(0, 3.0, -1.0, WALL, "wall"), Box(np.array([2.0, -0.3, 0.8]),
                                                                     np.array([2.3, 0.3, 1.6]), WALL, "box")], 0.0)
    assert np.array_equal(frame.range_m, view.t_m)
    assert not frame.flying.any() and not frame.dropout.any()


def test_flying_pixels_lie_between_foreground_and_background():
    box = Box(np.array([2.0, -0.3, 0.9]), np.array([2.3, 0.3, 1.6]), WALL, "box")
    view, frame = _tof_of([InsidePlane(0, 4.0, -1.0, WALL, "wall"), box], 1.0)
    assert frame.flying.sum() > 20  # along the box's silhouette
    r = frame.range_m[frame.flying & (frame.range_m > 0)]
    # mixed depths: clearly behind the box front (2.0 m) and in front of the wall (4 m)
    assert np.mean((r > 2.15) & (r < 3.85)) > 0.6
    # and only where the ideal image has a depth edge in the pixel's 3x3 neighbourhood
    h, w = view.t_m.shape
    padded = np.pad(view.t_m, 1, mode="edge")
    local = np.max([np.abs(padded[1 + dy:h + 1 + dy, 1 + dx:w + 1 + dx] - view.t_m)
                    for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=0)
    assert np.all(local[frame.flying] > 0.1)


def test_laser_range_noise_is_one_centimetre():
    rig = make_rig()
    scene = [InsidePlane(0, 4.0, -1.0, WALL, "wall")]
    view = static_view(scene, rig.laser.origin_base, rig.laser.rays_base(), None)
    cast = cast_view(view, [], 1)
    front = np.abs(rig.laser.angles_rad) < np.radians(60)
    errors = []
    for seed in range(20):
        ranges, _ = laser_measure(rig.laser, cast, np.array([0.7]), np.random.default_rng(seed), 1.0)
        ok = front & np.isfinite(ranges)
        errors.append(ranges[ok] - view.t_m[ok])
    errors = np.concatenate(errors)
    assert np.std(errors) == pytest.approx(0.01, rel=0.05)
    assert np.isinf(ranges[~front]).sum() > 0  # beams along the wall: no return


def test_log_depth_noise_matches_sigma_against_a_noiseless_render():
    """End to end: the same log rendered with --noise 1 and --noise 0 (same seed), compared in range."""
    options = {"motion": "wave", "duration_s": 0.8, "tof_rate_hz": 5.0, "seed": 3}
    noisy = read_messages(make_log(noise_scale=1.0, **options))
    ideal = read_messages(make_log(noise_scale=0.0, **options))
    K = intrinsics_K(noisy["/tof/depth/camera_info"][0].decoded)
    h, w = 144, 176
    uu, vv = np.meshgrid(np.arange(w), np.arange(h))
    ray_z = 1.0 / np.sqrt(((uu - K[0, 2]) / K[0, 0]) ** 2 + ((vv - K[1, 2]) / K[1, 1]) ** 2 + 1.0)
    errors, ranges = [], []
    for a, b in zip(noisy["/tof/depth/image_raw"], ideal["/tof/depth/image_raw"]):
        measured, truth = depth_image_m(a.decoded), depth_image_m(b.decoded)
        r_truth = truth / ray_z
        padded = np.pad(r_truth, 1, mode="edge")
        local = np.max([np.abs(padded[1 + dy:h + 1 + dy, 1 + dx:w + 1 + dx] - r_truth)
                        for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=0)
        ok = (measured > 0) & (truth > 0) & (local < 0.03)  # away from depth edges (flying pixels)
        errors.append((measured[ok] - truth[ok]) / ray_z[ok])
        ranges.append(r_truth[ok])
    errors, ranges = np.concatenate(errors), np.concatenate(ranges)
    for lo, hi in ((2.0, 3.5), (3.5, 5.0), (5.0, 6.5)):
        band = (ranges >= lo) & (ranges < hi)
        assert band.sum() > 2000
        measured_sigma = errors[band].std()
        expected = np.sqrt(np.mean(tof_sigma_m(ranges[band]) ** 2))
        assert measured_sigma == pytest.approx(expected, rel=0.06), (lo, hi)
    ideal_depth = depth_image_m(ideal["/tof/depth/image_raw"][0].decoded)
    assert (ideal_depth > 0).mean() > 0.99  # no dropouts without noise (only out-of-range pixels)


def test_colour_noise_is_three_grey_levels():
    options = {"motion": "wave", "duration_s": 0.4, "camera_rate_hz": 5.0, "color_format": "raw", "seed": 3}
    noisy = read_messages(make_log(noise_scale=1.0, **options))["/camera/color/image_raw"]
    ideal = read_messages(make_log(noise_scale=0.0, **options))["/camera/color/image_raw"]
    a = np.frombuffer(noisy[0].decoded.data, np.uint8).astype(float)
    b = np.frombuffer(ideal[0].decoded.data, np.uint8).astype(float)
    inside = (b > 10) & (b < 245)  # away from clipping
    assert (a - b)[inside].std() == pytest.approx(3.0, rel=0.06)
