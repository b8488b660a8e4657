"""Depth points: flying-pixel filter, range median, range weighting, ToF or stereo."""

from __future__ import annotations

import numpy as np
import pytest
from sensors_synth import organized_depth

from voodoo_cli.sensors import load_sensor_settings
from voodoo_cli.sensors.depth import depth_kind, flying_pixel_mask, median_range_points, range_weight_factors


@pytest.fixture(scope="module")
def fp():
    return load_sensor_settings().depth.flying_pixels


def _mask(depth, fp):
    return flying_pixel_mask(depth.points_fixed_xyz, depth.pixel_uv, depth.image_shape, depth.sensor2fixed[:3, 3], fp)


def _with_mixed_pixels(depth, columns, fractions):
    """Replace the pixels in `columns` by mixed pixels between the box (2 m) and the wall (4 m)."""
    uv = depth.pixel_uv
    pts = depth.points_fixed_xyz.copy()
    origin = depth.sensor2fixed[:3, 3]
    for col, frac in zip(columns, fractions):
        sel = uv[:, 0] == col
        # keep the pixel's viewing direction, set its z-depth (along the optical axis) to 2 + 2 frac metres
        z_now = (pts[sel] - origin) @ depth.sensor2fixed[:3, 2]
        pts[sel] = origin + (pts[sel] - origin) * ((2.0 + 2.0 * frac) / z_now)[:, None]
    return type(depth)(depth.sensor_id, depth.frame_id, 0, pts, depth.sensor2fixed, uv, depth.image_shape)


def test_clean_step_keeps_every_point(fp):
    depth = organized_depth()
    assert _mask(depth, fp).all()  # both sides of a silhouette are real surfaces


def test_mixed_pixels_between_box_and_wall_are_dropped(fp):
    depth = _with_mixed_pixels(organized_depth(), [110, 111], [1 / 3, 2 / 3])
    keep = _mask(depth, fp)
    cols = depth.pixel_uv[:, 0]
    assert not keep[(cols == 110) | (cols == 111)].any()
    assert keep[(cols == 109) | (cols == 112)].all()  # the box's and the wall's edge stay
    assert keep.sum() == keep.size - 2 * 144


def test_isolated_points_are_dropped(fp):
    depth = organized_depth()
    sel = (depth.pixel_uv[:, 1] % 3 == 0) & (depth.pixel_uv[:, 0] % 3 == 0)  # a sparse lattice: no neighbours
    keep = flying_pixel_mask(depth.points_fixed_xyz[sel], depth.pixel_uv[sel], depth.image_shape,
                             depth.sensor2fixed[:3, 3], fp)
    assert not keep.any()
    lenient = type(fp)(enabled=True, min_angle_deg=fp.min_angle_deg, min_support=0)
    assert flying_pixel_mask(depth.points_fixed_xyz[sel], depth.pixel_uv[sel], depth.image_shape,
                             depth.sensor2fixed[:3, 3], lenient).all()


def test_noisy_frontal_surface_is_kept(fp):
    depth = organized_depth(noise_m=0.01, seed=4)
    keep = _mask(depth, fp)
    assert keep.mean() > 0.99


def _tilted_plane(tilt_deg, h=60, w=80, f=2000.0):
    """Pixels of a plane through (0, 0, 2) whose normal is tilted by `tilt_deg` from the optical axis
    (a narrow field of view, so that every ray meets the plane at about that angle)."""
    vv, uu = np.mgrid[0:h, 0:w]
    rays = np.stack([(uu - w / 2) / f, (vv - h / 2) / f, np.ones((h, w))], -1).reshape(-1, 3)
    t = np.deg2rad(tilt_deg)
    normal = np.array([np.sin(t), 0.0, np.cos(t)])
    pts = rays * (2.0 * normal[2] / (rays @ normal))[:, None]
    return pts, np.stack([uu, vv], -1).reshape(-1, 2)


@pytest.mark.parametrize(("tilt_deg", "kept"), [(0, True), (60, True), (78, True), (87, False)])
def test_steep_surfaces(fp, tilt_deg, kept):
    # min_angle_deg 6: surfaces seen at more than 84 degrees from their normal are mixed-pixel-like.
    pts, uv = _tilted_plane(tilt_deg)
    keep = flying_pixel_mask(pts, uv, (60, 80), np.zeros(3), fp)
    assert (keep.mean() > 0.95) if kept else (keep.mean() < 0.05)


def test_out_of_image_pixels_are_kept_and_empty_input(fp):
    pts = np.array([[0.0, 0.0, 2.0]])
    assert flying_pixel_mask(pts, np.array([[500, 500]]), (10, 10), np.zeros(3), fp).tolist() == [True]
    assert flying_pixel_mask(np.zeros((0, 3)), np.zeros((0, 2), int), (10, 10), np.zeros(3), fp).shape == (0,)


def _median(depth, kernel_px=3):
    return median_range_points(depth.points_fixed_xyz, depth.pixel_uv, depth.image_shape, depth.sensor2fixed[:3, 3],
                               kernel_px)


def _z_depth(depth, pts):
    """(N,) metres along the depth camera's optical axis."""
    return (pts - depth.sensor2fixed[:3, 3]) @ depth.sensor2fixed[:3, 2]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_range_median_takes_out_range_noise_and_keeps_each_ray(seed):
    depth = organized_depth(noise_m=0.03, seed=seed)
    out = _median(depth)
    o = depth.sensor2fixed[:3, 3]
    before, after = depth.points_fixed_xyz - o, out - o
    # every point stays on its own viewing ray, only its range changes
    cos = np.einsum("ij,ij->i", before, after) / (np.linalg.norm(before, axis=1) * np.linalg.norm(after, axis=1))
    assert np.all(cos > 1.0 - 1e-12)
    cols = depth.pixel_uv[:, 0]
    inner = (cols >= 62) & (cols < 108) & (depth.pixel_uv[:, 1] > 1) & (depth.pixel_uv[:, 1] < 142)  # on the box
    z_before, z_after = _z_depth(depth, depth.points_fixed_xyz)[inner], _z_depth(depth, out)[inner]
    # the median of 9 has 0.4-0.5 times the spread of one sample (0.45 at a sample's own noise figure)
    assert 0.35 < np.std(z_after - 2.0) / np.std(z_before - 2.0) < 0.55
    assert abs(np.mean(z_after) - 2.0) < 0.003  # no bias on a flat surface


def test_range_median_keeps_a_depth_edge_where_it_is():
    depth = organized_depth(noise_m=0.01, seed=3)
    z = _z_depth(depth, _median(depth))
    on_box = (depth.pixel_uv[:, 0] >= 60) & (depth.pixel_uv[:, 0] < 110)
    # the box's border columns (60, 109) have 3 of 9 window pixels on the wall and stay on the box
    assert np.all(np.abs(z[on_box] - 2.0) < 0.05) and np.all(np.abs(z[~on_box] - 4.0) < 0.05)


def test_range_median_ignores_missing_pixels_and_leaves_lone_points():
    depth = organized_depth()
    sel = (depth.pixel_uv[:, 1] % 3 == 0) & (depth.pixel_uv[:, 0] % 3 == 0)  # no point has a neighbour
    pts = depth.points_fixed_xyz[sel]
    np.testing.assert_allclose(
        median_range_points(pts, depth.pixel_uv[sel], depth.image_shape, depth.sensor2fixed[:3, 3]), pts,
        atol=1e-6)  # ranges in float32
    # two points in one window: their mean; an even count takes the two middle ranges
    two = np.array([[0.0, 0.0, 2.0], [0.01, 0.0, 3.0]])
    out = median_range_points(two, np.array([[5, 5], [6, 5]]), (10, 10), np.zeros(3))
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), [2.500025] * 2, rtol=1e-5)


def test_range_median_out_of_image_points_and_kernel_size():
    pts = np.array([[0.0, 0.0, 2.0], [0.0, 0.01, 2.5]])
    uv = np.array([[500, 500], [-1, 0]])
    np.testing.assert_array_equal(median_range_points(pts, uv, (10, 10), np.zeros(3)), pts)
    assert median_range_points(np.zeros((0, 3)), np.zeros((0, 2), int), (10, 10), np.zeros(3)).shape == (0, 3)
    # a 5 x 5 window takes out more noise than 3 x 3
    depth = organized_depth(noise_m=0.03, seed=5)
    inner = (depth.pixel_uv[:, 0] >= 64) & (depth.pixel_uv[:, 0] < 106)
    spread = {k: np.std(_z_depth(depth, _median(depth, k))[inner]) for k in (3, 5)}
    assert spread[5] < 0.8 * spread[3]


def test_range_weight_factors():
    rw = load_sensor_settings(overrides={"depth.range_weighting.enabled": True}).depth.range_weighting
    pts = np.array([[2.0, 0, 0], [4.0, 0, 0], [1.0, 0, 0], [0.1, 0, 0], [100.0, 0, 0]])
    np.testing.assert_allclose(range_weight_factors(pts, np.zeros(3), rw), [1.0, 0.25, 4.0, 4.0, 0.25])


@pytest.mark.parametrize(("sensor_id", "frame_id", "kind", "expected"), [
    ("/tof/points", "tof_optical", "auto", "tof"),
    ("/stereo/points2", "cam", "auto", "stereo"),
    ("/camera/depth", "Stereo_Left_Optical", "auto", "stereo"),
    ("/stereo/points2", "cam", "tof", "tof"),
    ("/tof/points", "cam", "stereo", "stereo"),
])
def test_depth_kind(sensor_id, frame_id, kind, expected):
    settings = load_sensor_settings(overrides={"depth.kind": kind}).depth
    depth = organized_depth(sensor_id=sensor_id)
    depth = type(depth)(sensor_id, frame_id, 0, depth.points_fixed_xyz, depth.sensor2fixed)
    assert depth_kind(depth, settings) == expected
