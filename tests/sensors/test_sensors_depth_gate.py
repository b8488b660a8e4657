"""The skin depth gate: with depth registered to the colour image, a face in front of a
skin-coloured wall is its own blob; far and depth-less skin is dropped. Real RGB-D frames too."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest
from sensors_synth import BACKGROUND_RGB, SKIN_RGB, camera, frame

from voodoo_cli.ingest.types import ColorObservation, DepthObservation
from voodoo_cli.sensors import build_measurements, detect_skin_blobs, load_sensor_settings
from voodoo_cli.sensors.depth import projected_depth_image, registered_depth_image

REAL_LOG = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "real" / "tue_hero_rgbd_person.mcap"


def _scene():
    """A face (2.5 m) touching a skin-coloured wall panel (4.5 m) on its right, and a far panel (7 m)."""
    img = np.full((480, 640, 3), BACKGROUND_RGB, np.uint8)
    depth = np.full((480, 640), 4.5, np.float32)
    cv2.rectangle(img, (350, 100), (500, 300), SKIN_RGB, -1)  # wall panel, touches the face
    cv2.ellipse(img, (320, 200), (32, 42), 0, 0, 360, SKIN_RGB, -1)
    face = np.zeros((480, 640), np.uint8)
    cv2.ellipse(face, (320, 200), (32, 42), 0, 0, 360, 1, -1)
    depth[face > 0] = 2.5
    cv2.rectangle(img, (40, 350), (140, 450), SKIN_RGB, -1)  # far panel
    depth[350:451, 40:141] = 7.0
    return img, depth


def test_gate_splits_face_from_wall_and_drops_far_skin():
    img, depth = _scene()
    s = load_sensor_settings()
    merged = detect_skin_blobs(img, s)
    assert all(np.hypot(b.centroid_uv[0] - 320, b.centroid_uv[1] - 200) > 10 for b in merged)  # face lost in wall
    gated = detect_skin_blobs(img, s, depth)
    assert min(np.hypot(b.centroid_uv[0] - 320, b.centroid_uv[1] - 200) for b in gated) < 3.0
    assert all(b.centroid_uv[0] > 150 for b in gated)  # the 7 m panel is gone
    off = load_sensor_settings(overrides={"skin.depth_gate.enabled": False})
    assert len(detect_skin_blobs(img, off, depth)) == len(merged)


def test_gate_unknown_depth():
    img, depth = _scene()
    depth[:] = np.nan
    assert detect_skin_blobs(img, load_sensor_settings(), depth) == []
    keep = load_sensor_settings(overrides={"skin.depth_gate.drop_unknown": False})
    assert len(detect_skin_blobs(img, keep, depth)) == len(detect_skin_blobs(img, keep))


def test_gate_needs_registered_depth():
    img, depth = _scene()
    with pytest.raises(ValueError, match="registered"):
        detect_skin_blobs(img, load_sensor_settings(), depth[:100])


def test_build_measurements_uses_registered_depth():
    img, depth = _scene()
    intr = camera()
    K = intr.K
    vv, uu = np.mgrid[0:480, 0:640]
    z = depth.ravel().astype(np.float64)
    xyz = np.stack([(uu.ravel() - K[0, 2]) / K[0, 0] * z, (vv.ravel() - K[1, 2]) / K[1, 1] * z, z], 1)
    cam2fixed = np.eye(4)
    uv = np.stack([uu.ravel(), vv.ravel()], 1).astype(np.int32)
    d = DepthObservation("/rgbd/depth_registered", "rgb_optical", 0, xyz, cam2fixed, uv, (480, 640), intr)
    c = ColorObservation("/rgbd/rgb", "rgb_optical", 0, img, intr, cam2fixed)
    np.testing.assert_allclose(registered_depth_image(d, c), depth, atol=1e-5)
    assert registered_depth_image(dataclasses.replace(d, frame_id="other"), c) is None
    f = dataclasses.replace(frame(with_laser=False), depth=d, color=c)
    m = build_measurements(f, load_sensor_settings(), frozenset({"tof", "camera"}))
    # the face ray passes through the face centre (optical axis through pixel (320, 200))
    o, dirs = m.ray_origins_xyz, m.ray_directions_xyz
    expected = np.array([(320 - K[0, 2]) / K[0, 0], (200 - K[1, 2]) / K[1, 1], 1.0])
    expected /= np.linalg.norm(expected)
    assert np.max(dirs @ expected) > np.cos(np.deg2rad(0.3))
    assert np.allclose(o, 0.0)


def _scene_observations(step: int = 1, frame_id: str = "rgb_optical"):
    """The scene as a colour observation and a depth observation (every `step`-th pixel)."""
    img, depth = _scene()
    intr = camera()
    K = intr.K
    vv, uu = np.mgrid[0:480:step, 0:640:step]
    z = depth[::step, ::step].ravel().astype(np.float64)
    xyz = np.stack([(uu.ravel() - K[0, 2]) / K[0, 0] * z, (vv.ravel() - K[1, 2]) / K[1, 1] * z, z], 1)
    uv = np.stack([uu.ravel() // step, vv.ravel() // step], 1).astype(np.int32)
    shape = (vv.shape[0], vv.shape[1])
    d = DepthObservation("/depth", frame_id, 0, xyz, np.eye(4), uv, shape, None)
    c = ColorObservation("/rgb", "rgb_optical", 0, img, intr, np.eye(4))
    return d, c, depth


def test_unregistered_depth_is_projected_into_the_image():
    d, c, depth = _scene_observations(step=4, frame_id="tof_optical")  # a 160 x 120 "ToF" camera
    assert registered_depth_image(d, c) is None
    projected = projected_depth_image(d, c)
    known = np.isfinite(projected)
    assert known.mean() > 0.97  # the sparse projections are closed by the minimum filter
    close = np.abs(projected[known] - depth[known]) < 0.01
    assert close.mean() > 0.97  # only a band of about 2 px around the face takes the face's depth
    f = dataclasses.replace(frame(with_laser=False), depth=d, color=c)
    m = build_measurements(f, load_sensor_settings(), frozenset({"tof", "skin"}))
    expected = np.array([(320 - c.intrinsics.K[0, 2]) / 525.0, (200 - c.intrinsics.K[1, 2]) / 525.0, 1.0])
    expected /= np.linalg.norm(expected)
    assert np.max(m.ray_directions_xyz @ expected) > np.cos(np.deg2rad(0.3))  # the face is its own blob
    off = load_sensor_settings(overrides={"skin.depth_gate.project_unregistered": False})
    for settings, sensors in ((off, {"tof", "skin"}), (load_sensor_settings(), {"skin"})):  # no depth fused: no gate
        m = build_measurements(f, settings, frozenset(sensors))
        assert np.max(m.ray_directions_xyz @ expected) < np.cos(np.deg2rad(1.0))  # merged with the wall


@pytest.mark.skipif(not REAL_LOG.exists(), reason="../shared/data/real is not present (third-party test data)")
def test_real_rgbd_frames_face_found_with_gate():
    from voodoo_cli.ingest import open_log

    s = load_sensor_settings()
    found = 0
    for f in open_log(REAL_LOG).frames():
        depth_m = registered_depth_image(f.depth, f.color)
        assert depth_m is not None  # depth_registered: same size and frame as the colour image
        # The person is the largest region at 1.5..2.7 m; the head is the top 0.3 m of it.
        _n, labels, stats, _ = cv2.connectedComponentsWithStats(((depth_m > 1.5) & (depth_m < 2.7)).astype(np.uint8))
        person = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        top = stats[person, cv2.CC_STAT_TOP]
        head = labels == person
        head[top + int(0.3 * f.color.intrinsics.K[1, 1] / 2.1):] = False
        ys, xs = np.nonzero(head)
        blobs = detect_skin_blobs(f.color.image_rgb, s, depth_m)
        for b in blobs:  # every gated blob is skin that the depth camera saw within range
            x, y, w, h = b.bbox_xywh
            assert np.nanmedian(depth_m[y : y + h, x : x + w]) <= s.skin.depth_gate.max_range_m
        found += any(xs.min() <= b.centroid_uv[0] <= xs.max() and ys.min() <= b.centroid_uv[1] <= ys.max()
                     for b in blobs)
    assert found >= 2
