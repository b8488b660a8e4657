"""build_measurements: selection by --sensors, weights, counts, laser, skin rays and keypoints."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sensors_synth import FACE_XYZ, L_HAND_XYZ, R_HAND_XYZ, frame, organized_depth

from voodoo_cli.errors import ConfigError
from voodoo_cli.sensors import build_measurements, load_sensor_settings, parse_sensor_selection


@pytest.fixture(scope="module")
def settings():
    # The synthetic depth (a box before a wall) is not the scene of the synthetic colour image:
    # projecting it into the image for the skin depth gate would cut the blobs at its edges.
    return load_sensor_settings(overrides={"skin.depth_gate.project_unregistered": False})


def _dist_to_ray(p, o, d):
    rel = p - o
    return float(np.linalg.norm(rel - (rel @ d) * d))


def test_all_sensors(settings):
    f = frame()
    m = build_measurements(f, settings)
    assert m.sensor_names == ("tof", "laser")
    assert m.counts == {"tof": 144 * 176, "laser": 41, "skin": 4, "face": 0, "hand": 0, "keypoint": 0}
    assert m.n_points == 144 * 176 + 41
    assert m.points_xyz.dtype == np.float64 and m.point_sensor.dtype == np.int16
    laser = m.point_sensor == m.sensor_names.index("laser")
    np.testing.assert_array_equal(m.points_xyz[laser], f.lasers[0].points_fixed_xyz)
    assert np.all(m.point_weights[laser] == settings.weights.laser)
    assert np.all(m.point_weights[~laser] == settings.weights.tof)
    # The scan plane for the tracker's leg sections: the scanner's position and its frame's z axis.
    laser2fixed = f.lasers[0].sensor2fixed
    np.testing.assert_array_equal(m.laser_plane_xyz, [laser2fixed[:3, 3], laser2fixed[:3, 2]])
    assert build_measurements(f, settings, frozenset({"tof"})).laser_plane_xyz is None
    # Every skin candidate is a ray named "skin" with NaN weight and its blob area.
    assert m.ray_features == ("skin",) * 4
    assert np.isnan(m.ray_weights).all()
    assert (m.ray_sizes_px > 500).all() and m.ray_sizes_px[0] == m.ray_sizes_px.max()
    assert m.feature_weights == {"face": 30.0, "hand": 20.0}
    # The face and both hands lie on one of the rays (within 1 cm at 2.5 m).
    for p in (FACE_XYZ, L_HAND_XYZ, R_HAND_XYZ):
        dist = min(_dist_to_ray(p, o, d) for o, d in zip(m.ray_origins_xyz, m.ray_directions_xyz))
        assert dist < 0.01


@pytest.mark.parametrize(("sensors", "points", "rays", "keys"), [
    ({"tof"}, 144 * 176, 0, {"tof"}),
    ({"laser"}, 41, 0, {"laser"}),
    ({"camera"}, 0, 6, {"skin", "face", "hand", "keypoint"}),
    ({"skin"}, 0, 4, {"skin"}),
    ({"keypoints"}, 0, 2, {"face", "hand", "keypoint"}),
    ({"tof", "laser"}, 144 * 176 + 41, 0, {"tof", "laser"}),
])
def test_selection(settings, sensors, points, rays, keys):
    m = build_measurements(frame(with_keypoints=True), settings, frozenset(sensors))
    assert (m.n_points, m.n_rays, set(m.counts)) == (points, rays, keys)
    assert m.point_weights.shape == (points,) and m.ray_sizes_px.shape == (rays,) and len(m.ray_features) == rays


def test_keypoints_weighted_by_class_and_confidence(settings):
    m = build_measurements(frame(with_color=False, with_keypoints=True), settings, frozenset({"camera"}))
    assert m.ray_features == ("face", "l_hand")  # r_hand's confidence 0.05 is below min_confidence
    np.testing.assert_allclose(m.ray_weights, [30.0 * 0.9, 20.0 * 0.5])
    assert m.counts == {"skin": 0, "face": 1, "hand": 1, "keypoint": 0}
    assert (m.ray_sizes_px == 0).all()
    for p, o, d in zip((FACE_XYZ, L_HAND_XYZ), m.ray_origins_xyz, m.ray_directions_xyz):
        assert _dist_to_ray(p, o, d) < 1e-6
    flat = load_sensor_settings(overrides={"keypoints.weight_by_confidence": False, "keypoints.min_confidence": 0})
    m = build_measurements(frame(with_color=False, with_keypoints=True), flat, frozenset({"camera"}))
    np.testing.assert_allclose(m.ray_weights, [30.0, 20.0, 20.0])


def test_other_keypoint_labels_get_the_keypoint_weight(settings):
    f = frame(with_color=False, with_keypoints=True)
    kps = tuple(dataclasses.replace(k, label=lab, confidence=1.0) for k, lab in zip(f.keypoints, ("l_elbow",) * 3))
    m = build_measurements(dataclasses.replace(f, keypoints=kps), settings, frozenset({"camera"}))
    assert m.ray_features == ("l_elbow",) * 3 and m.counts["keypoint"] == 3
    np.testing.assert_allclose(m.ray_weights, settings.weights.keypoint)


def test_stereo_depth_weight_and_range_weighting():
    stereo = organized_depth(sensor_id="/stereo/points2")
    s = load_sensor_settings()
    m = build_measurements(frame(depth=stereo), s, frozenset({"tof"}))
    assert m.sensor_names == ("stereo",) and m.counts == {"tof": 144 * 176}
    assert np.all(m.point_weights == s.weights.stereo)
    s = load_sensor_settings(overrides={"depth.range_weighting.enabled": True})
    m = build_measurements(frame(), s, frozenset({"tof"}))
    rng = np.linalg.norm(m.points_xyz - frame().depth.sensor2fixed[:3, 3], axis=1)
    near, far = rng < 2.2, rng > 3.9
    assert np.all(m.point_weights[near] > 0.8) and np.all(m.point_weights[far] < 0.3)


def test_flying_pixel_filter_setting(settings):
    depth = organized_depth()
    pts = depth.points_fixed_xyz.copy()
    sel = depth.pixel_uv[:, 0] == 110
    o = depth.sensor2fixed[:3, 3]
    pts[sel] = o + (pts[sel] - o) * 0.75  # 4 m wall pixels pulled to 3 m: mixed pixels
    f = frame(depth=dataclasses.replace(depth, points_fixed_xyz=pts))
    assert build_measurements(f, settings, frozenset({"tof"})).counts["tof"] == 144 * 176 - 144
    off = load_sensor_settings(overrides={"depth.flying_pixels.enabled": False})
    assert build_measurements(f, off, frozenset({"tof"})).counts["tof"] == 144 * 176
    unorganized = dataclasses.replace(depth, points_fixed_xyz=pts, pixel_uv=None, image_shape=None)
    assert build_measurements(frame(depth=unorganized), settings, frozenset({"tof"})).counts["tof"] == 144 * 176


def test_range_median_setting(settings):
    depth = organized_depth(noise_m=0.02, seed=7)
    f = frame(depth=depth)
    o = depth.sensor2fixed[:3, 3]
    on = build_measurements(f, settings, frozenset({"tof"}))
    off = build_measurements(f, load_sensor_settings(overrides={"depth.range_median.enabled": False}),
                             frozenset({"tof"}))
    assert on.counts["tof"] == off.counts["tof"] == 144 * 176  # it moves points, it drops none
    # off: the recorded points; on: the same rays at other ranges
    np.testing.assert_array_equal(off.points_xyz, depth.points_fixed_xyz)
    r_on, r_off = np.linalg.norm(on.points_xyz - o, axis=1), np.linalg.norm(off.points_xyz - o, axis=1)
    assert np.mean(np.abs(r_on - r_off)) > 0.005
    np.testing.assert_allclose((on.points_xyz - o) / r_on[:, None], (off.points_xyz - o) / r_off[:, None], atol=1e-12)
    # an unorganized cloud has no image windows: its points stay as recorded
    unorganized = dataclasses.replace(depth, pixel_uv=None, image_shape=None)
    np.testing.assert_array_equal(
        build_measurements(frame(depth=unorganized), settings, frozenset({"tof"})).points_xyz, depth.points_fixed_xyz)


def test_empty_frame(settings):
    depth = dataclasses.replace(organized_depth(), points_fixed_xyz=np.zeros((0, 3)),
                                pixel_uv=np.zeros((0, 2), np.int32))
    m = build_measurements(frame(with_color=False, with_laser=False, depth=depth), settings)
    assert (m.n_points, m.n_rays) == (0, 0)
    assert m.points_xyz.shape == (0, 3) and m.ray_origins_xyz.shape == (0, 3)
    assert m.counts == {"tof": 0, "laser": 0, "skin": 0, "face": 0, "hand": 0, "keypoint": 0}


def test_skin_disabled(settings):
    off = load_sensor_settings(overrides={"skin.enabled": False})
    assert build_measurements(frame(), off).n_rays == 0


def test_parse_sensor_selection():
    assert parse_sensor_selection("tof, Camera,laser") == frozenset({"tof", "camera", "laser"})
    assert parse_sensor_selection(["tof"]) == frozenset({"tof"})
    with pytest.raises(ConfigError, match=r"--sensors: unknown sensor 'sonar'; expected a comma-separated subset"):
        parse_sensor_selection("tof,sonar")
    with pytest.raises(ConfigError, match="no sensor given"):
        parse_sensor_selection(" , ")
    with pytest.raises(ConfigError, match="unknown sensor"):
        build_measurements(frame(), load_sensor_settings(), frozenset({"radar"}))


def test_calibration_for_another_resolution_is_scaled(settings):
    f = frame(with_laser=False)
    full = build_measurements(f, settings, frozenset({"skin"}))
    import cv2

    half = cv2.resize(f.color.image_rgb, (320, 240), interpolation=cv2.INTER_AREA)
    g = dataclasses.replace(f, color=dataclasses.replace(f.color, image_rgb=half))
    m = build_measurements(g, settings, frozenset({"skin"}))
    assert m.n_rays == full.n_rays == 4
    cos = np.max(m.ray_directions_xyz @ full.ray_directions_xyz.T, axis=1)
    assert np.all(cos > np.cos(np.deg2rad(0.2)))


def test_keypoints_with_nan_pixels_are_dropped(settings):
    f = frame(with_color=False, with_keypoints=True)
    kps = (dataclasses.replace(f.keypoints[0], uv=(float("nan"), 3.0)), f.keypoints[1])
    m = build_measurements(dataclasses.replace(f, keypoints=kps), settings, frozenset({"keypoints"}))
    assert m.ray_features == ("l_hand",)
