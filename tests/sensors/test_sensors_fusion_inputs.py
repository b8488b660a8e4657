"""What the sensors hand the tracker for fusion: a depth gate that keeps thin near blobs (a hand seen
edge-on), blob depths and ray ranges, the laser's limb restriction and nearest scan, and the depth
points of an unfused depth camera for initialisation (docs/sensors.md)."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from sensors_synth import BACKGROUND_RGB, SKIN_RGB, camera, frame, laser

from voodoo_cli.ingest.types import ColorObservation, DepthObservation
from voodoo_cli.sensors import build_measurements, detect_skin_blobs, load_sensor_settings
from voodoo_cli.sensors.depth import projected_depth_image


def _thin_hand_scene():
    """A 6 px wide skin bar (a hand edge-on, 2.5 m) in front of a skin-coloured wall panel (4.5 m) that
    it touches, and a face (2.5 m) on a plain background."""
    img = np.full((480, 640, 3), BACKGROUND_RGB, np.uint8)
    depth = np.full((480, 640), 4.5, np.float32)
    cv2.rectangle(img, (300, 150), (420, 300), SKIN_RGB, -1)  # wall panel
    cv2.rectangle(img, (294, 180), (299, 240), SKIN_RGB, -1)  # the hand, touching the panel on its left
    depth[180:241, 294:300] = 2.5
    cv2.ellipse(img, (150, 200), (32, 42), 0, 0, 360, SKIN_RGB, -1)
    depth[158:243, 118:183] = 2.5
    return img, depth


def test_gate_cuts_the_far_side_only_so_a_thin_hand_survives():
    img, depth = _thin_hand_scene()
    blobs = detect_skin_blobs(img, load_sensor_settings(), depth)
    hand = [b for b in blobs if abs(b.centroid_uv[0] - 296.5) < 2 and abs(b.centroid_uv[1] - 210) < 3]
    assert len(hand) == 1, [b.centroid_uv for b in blobs]  # its own blob, cut off the panel
    assert hand[0].area_px > 0.6 * 6 * 61  # a 6 px bar keeps most of its pixels (a two-sided cut left none)
    assert hand[0].depth_m == pytest.approx(2.5, abs=0.01)
    wall = [b for b in blobs if b.centroid_uv[0] > 320]
    assert len(wall) == 1 and wall[0].depth_m == pytest.approx(4.5, abs=0.01)


def test_blob_depth_unknown_without_enough_depth():
    img, depth = _thin_hand_scene()
    assert all(np.isnan(b.depth_m) for b in detect_skin_blobs(img, load_sensor_settings()))  # no depth given
    depth[:, :200] = np.nan  # the face outside the depth camera's view
    keep = load_sensor_settings(overrides={"skin.depth_gate.drop_unknown": False})
    face = [b for b in detect_skin_blobs(img, keep, depth) if b.centroid_uv[0] < 200]
    assert len(face) == 1 and np.isnan(face[0].depth_m)


def test_projected_depth_grows_near_surfaces_by_the_motion_allowance():
    intr = camera()
    vv, uu = np.mgrid[0:480:4, 0:640:4]
    z = np.where((abs(uu - 320) < 20) & (abs(vv - 240) < 20), 2.0, 5.0).ravel().astype(float)
    K = intr.K
    xyz = np.stack([(uu.ravel() - K[0, 2]) / K[0, 0] * z, (vv.ravel() - K[1, 2]) / K[1, 1] * z, z], 1)
    d = DepthObservation("/depth", "tof_optical", 0, xyz, np.eye(4), None, None, None)
    c = ColorObservation("/rgb", "rgb_optical", 0, np.zeros((480, 640, 3), np.uint8), intr, np.eye(4))
    still = projected_depth_image(d, c)
    moving = projected_depth_image(d, c, motion_m=0.04)  # 4 cm at 2 m: about 10 px more on every side
    assert np.nansum(moving < 3.0) > np.nansum(still < 3.0) * 1.4


def test_ray_ranges_from_the_depth_camera():
    img, depth = _thin_hand_scene()
    intr = camera()
    K = intr.K
    vv, uu = np.mgrid[0:480, 0:640]
    z = depth.ravel().astype(np.float64)
    xyz = np.stack([(uu.ravel() - K[0, 2]) / K[0, 0] * z, (vv.ravel() - K[1, 2]) / K[1, 1] * z, z], 1)
    uv = np.stack([uu.ravel(), vv.ravel()], 1).astype(np.int32)
    d = DepthObservation("/rgbd/depth", "rgb_optical", 0, xyz, np.eye(4), uv, (480, 640), intr)
    c = ColorObservation("/rgbd/rgb", "rgb_optical", 0, img, intr, np.eye(4))
    m = build_measurements(dataclasses.replace(frame(with_laser=False), depth=d, color=c),
                           load_sensor_settings(), frozenset({"tof", "camera"}))  # fmt: skip
    assert m.ray_ranges_m.shape == (m.n_rays,)
    # range along each ray = depth / cos(angle to the optical axis): the blob's surface point
    surface = m.ray_origins_xyz + m.ray_ranges_m[:, None] * m.ray_directions_xyz
    assert sorted(np.round(surface[:, 2], 1)) == [2.5, 2.5, 4.5]
    assert m.range_tolerance_m == load_sensor_settings().skin.depth_gate.range_tolerance_m
    camera_only = build_measurements(frame(with_laser=False), load_sensor_settings(), frozenset({"camera"}))
    assert np.all(np.isnan(camera_only.ray_ranges_m))  # no depth fused: no range, no gate (2D only)


def test_ray_top_directions_point_at_each_blobs_top_edge():
    """The tracker tells a face (skin up to the hairline) from a nape (skin below the hair) by the blob's
    top edge: each skin ray comes with the direction through the top row of its blob, at its column."""
    img, _ = _thin_hand_scene()
    intr = camera()
    c = ColorObservation("/rgb", "rgb_optical", 0, img, intr, np.eye(4))
    m = build_measurements(dataclasses.replace(frame(with_laser=False), color=c), load_sensor_settings(),
                           frozenset({"camera"}))  # fmt: skip
    assert m.ray_top_directions_xyz.shape == (m.n_rays, 3)
    K = intr.K
    uv_top = (m.ray_top_directions_xyz[:, :2] / m.ray_top_directions_xyz[:, 2:]) * K[[0, 1], [0, 1]] + K[:2, 2]
    uv_mid = (m.ray_directions_xyz[:, :2] / m.ray_directions_xyz[:, 2:]) * K[[0, 1], [0, 1]] + K[:2, 2]
    face = int(np.argmin(np.abs(uv_mid[:, 0] - 150)))
    assert uv_top[face] == pytest.approx([uv_mid[face, 0], 200 - 42], abs=1.5)  # the ellipse's top row
    assert np.allclose(np.linalg.norm(m.ray_top_directions_xyz, axis=1), 1.0)


def test_unfused_depth_points_are_kept_for_initialisation_only():
    f = frame()
    s = load_sensor_settings()
    fused = build_measurements(f, s, frozenset({"tof", "camera"}))
    camera_only = build_measurements(f, s, frozenset({"camera"}))
    assert fused.init_points_xyz.shape == (0, 3)
    assert camera_only.n_points == 0
    np.testing.assert_array_equal(camera_only.init_points_xyz, fused.points_xyz)


def test_laser_points_restricted_to_the_lower_legs_and_nearest_scan():
    f = frame()
    early, late = laser(), laser()
    late = dataclasses.replace(late, stamp_ns=f.depth.stamp_ns + 30_000_000,
                               points_fixed_xyz=late.points_fixed_xyz[:5])  # fmt: skip
    f = dataclasses.replace(f, lasers=(late, early))
    s = load_sensor_settings()
    m = build_measurements(f, s, frozenset({"tof", "laser"}))
    assert m.sensor_limbs == {"laser": ("l_lower_leg", "r_lower_leg")}
    assert m.counts["laser"] == early.points_fixed_xyz.shape[0]  # the scan nearest to the depth stamp
    every = build_measurements(f, load_sensor_settings(overrides={"laser.scans": "all"}), frozenset({"laser"}))
    assert every.counts["laser"] == early.points_fixed_xyz.shape[0] + 5
    free = load_sensor_settings(overrides={"sensor_limbs": {"laser": []}})
    assert build_measurements(f, free, frozenset({"laser"})).sensor_limbs == {"laser": ()}
    doc = s.to_json()
    assert doc["sensor_limbs"] == {"laser": ["l_lower_leg", "r_lower_leg"]} and doc["laser"] == {"scans": "nearest"}
