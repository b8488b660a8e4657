"""Skin-colour segmentation: drawn face and hands on a non-skin background, plus a distractor."""

from __future__ import annotations

import numpy as np
import pytest
from sensors_synth import SKIN_RGB, camera, person_image

from voodoo_cli.sensors import detect_skin_blobs, load_sensor_settings, skin_mask


@pytest.fixture(scope="module")
def settings():
    return load_sensor_settings()


def _nearest(blobs, uv):
    d = [np.hypot(b.centroid_uv[0] - uv[0], b.centroid_uv[1] - uv[1]) for b in blobs]
    return blobs[int(np.argmin(d))], float(min(d))


def test_face_hands_and_distractor_found_at_their_centres(settings):
    img, centres = person_image()
    blobs = detect_skin_blobs(img, settings)
    assert len(blobs) == 4  # all candidates are handed on (paper 3.1), the distractor too
    for name, uv in centres.items():
        blob, dist = _nearest(blobs, uv)
        assert dist < 1.0, (name, blob.centroid_uv, uv)
        assert np.allclose(blob.mean_rgb, SKIN_RGB if name != "distractor" else (200, 150, 110), atol=6)
    face, _ = _nearest(blobs, centres["face"])
    assert face.area_px == pytest.approx(np.pi * 32 * 42, rel=0.1)
    x, y, w, h = face.bbox_xywh
    assert abs(x - (centres["face"][0] - 32)) <= 3 and abs(w - 65) <= 4
    assert abs(y - (centres["face"][1] - 42)) <= 3 and abs(h - 85) <= 4
    assert [b.area_px for b in blobs] == sorted((b.area_px for b in blobs), reverse=True)


def test_full_resolution_and_downscaled_agree(settings):
    img, _ = person_image()
    full = load_sensor_settings(overrides={"skin.max_width_px": 640})
    a = detect_skin_blobs(img, full)
    b = detect_skin_blobs(img, settings)  # 320 px working width
    assert len(a) == len(b) == 4
    for blob_a, blob_b in zip(a, b):
        assert np.hypot(*np.subtract(blob_a.centroid_uv, blob_b.centroid_uv)) < 1.0
        assert blob_b.area_px == pytest.approx(blob_a.area_px, rel=0.05)


def test_area_limits_and_max_blobs(settings):
    img, _ = person_image()
    assert len(detect_skin_blobs(img, load_sensor_settings(overrides={"skin.min_area_px": 3000}))) == 2
    assert len(detect_skin_blobs(img, load_sensor_settings(overrides={"skin.max_blobs": 1}))) == 1
    assert detect_skin_blobs(img, load_sensor_settings(overrides={"skin.max_blobs": 0})) == []
    # A skin-coloured wall filling the image is no face: dropped by max_area_fraction.
    wall = np.full((480, 640, 3), SKIN_RGB, np.uint8)
    assert detect_skin_blobs(wall, settings) == []


def test_speckle_is_opened_away(settings):
    rng = np.random.default_rng(3)
    img = np.full((480, 640, 3), (40, 90, 160), np.uint8)
    ys, xs = rng.integers(0, 480, 400), rng.integers(0, 640, 400)
    img[ys, xs] = SKIN_RGB  # isolated skin-coloured pixels
    assert detect_skin_blobs(img, settings) == []


def test_mono_image_has_no_skin(settings):
    img, _ = person_image()
    grey = np.repeat(img.mean(axis=2, keepdims=True).astype(np.uint8), 3, axis=2)
    assert detect_skin_blobs(grey, settings) == []


def test_mask_shape_and_scale(settings):
    img, _ = person_image(camera(1280, 960))
    mask, work, scale = skin_mask(img, settings)
    assert mask.shape == (240, 320) and work.shape == (240, 320, 3) and scale == pytest.approx(4.0)
    assert set(np.unique(mask)) <= {0, 255}


def test_rejects_bad_image(settings):
    with pytest.raises(ValueError, match=r"\(H, W, 3\) uint8"):
        detect_skin_blobs(np.zeros((10, 10), np.uint8), settings)


def _small_hand(depth_m: float):
    """A 640 x 480 image with one skin patch of about 96 pixels (a hand 4 m away) and its depth image."""
    img = np.full((480, 640, 3), (40, 90, 160), np.uint8)
    img[200:208, 300:312] = SKIN_RGB
    return img, np.full((480, 640), depth_m)


@pytest.mark.parametrize(("depth_m", "kept"), [(4.0, True), (2.0, False)])
def test_a_small_blob_far_away_is_kept_by_the_area_it_covers(settings, depth_m, kept):
    img, depth = _small_hand(depth_m)
    assert settings.skin.min_area_px > 96 and settings.skin.min_area_cm2 > 0
    blobs = detect_skin_blobs(img, settings, depth, focal_px=554.0)
    # 96 px at 4 m with f = 554 px cover 50 cm2 (over the 35 cm2 floor); at 2 m, 12.5 cm2
    assert len(blobs) == int(kept)
    if kept:
        assert blobs[0].depth_m == pytest.approx(depth_m)
        assert np.hypot(blobs[0].centroid_uv[0] - 305.5, blobs[0].centroid_uv[1] - 203.5) < 1.0


def test_the_area_rule_needs_depth_a_focal_length_and_the_setting(settings):
    img, depth = _small_hand(4.0)
    assert detect_skin_blobs(img, settings, depth) == []  # no focal length
    assert detect_skin_blobs(img, settings, None, focal_px=554.0) == []  # no depth: the pixel floor alone
    off = load_sensor_settings(overrides={"skin.min_area_cm2": 0})
    assert detect_skin_blobs(img, off, depth, focal_px=554.0) == []
