"""The person's skin tone: a skin-coloured print on the shirt is no hand once the face has been seen.

Unit tests of `tracking/skin_tone.py` and `sensors.skin.chroma_crcb`, then the tracker on a synthetic view
(`tracking_synth`: a depth camera at 1.2 m looking along +x) of the default human with the arms hanging,
a face blob and a blob on the belly whose chroma is the real log's stripes (docs/tracker.md "Skin tone")."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from test_tracking_limb_search import _scene
from tracking_synth import CAMERA_XYZ, SAME_SIZE, facing_camera, measurements, pose_body

from voodoo_cli.model import load_body_model
from voodoo_cli.sensors.skin import chroma_crcb
from voodoo_cli.tracking import Tracker, load_settings
from voodoo_cli.tracking.skin_tone import WINDOW, SkinTone, off_tone, select_rays

FACE_CRCB = (139.0, 114.0)  # the real log's face (tue_hero_rgbd_person.mcap)
STRIPE_CRCB = (166.0, 109.0)  # its shirt's red-orange stripes


@pytest.mark.parametrize("rgb", [(129, 52, 38), (157, 137, 109), (224, 172, 140), (0, 0, 0), (255, 255, 255)])
def test_chroma_is_the_segmentations_ycrcb(rgb):
    ycrcb = cv2.cvtColor(np.uint8([[rgb]]), cv2.COLOR_RGB2YCrCb)[0, 0]
    assert np.allclose(chroma_crcb(np.array(rgb, float)), ycrcb[1:].astype(float), atol=0.6)


def _rays(features, chroma):
    m = len(features)
    rng = np.random.default_rng(0)
    d = rng.normal(size=(m, 3))
    return measurements(np.zeros((0, 3)), ray_origins_xyz=rng.normal(size=(m, 3)),
                        ray_directions_xyz=d / np.linalg.norm(d, axis=1, keepdims=True),
                        ray_weights=np.arange(m, dtype=float), ray_features=tuple(features),
                        ray_sizes_px=np.arange(m) + 100.0,
                        ray_ranges_m=np.arange(m) + 1.0, ray_top_directions_xyz=rng.normal(size=(m, 3)),
                        ray_chroma_crcb=np.asarray(chroma, float).reshape(m, 2))  # fmt: skip


def test_select_rays_slices_every_per_ray_field_alike():
    m = _rays(("skin", "face", "skin"), [FACE_CRCB, (np.nan, np.nan), STRIPE_CRCB])
    kept = select_rays(m, np.array([True, False, True]))
    assert kept.ray_features == ("skin", "skin")
    for name in ("ray_origins_xyz", "ray_directions_xyz", "ray_weights", "ray_sizes_px", "ray_ranges_m",
                 "ray_top_directions_xyz", "ray_chroma_crcb"):  # fmt: skip
        assert np.array_equal(getattr(kept, name), np.asarray(getattr(m, name))[[0, 2]], equal_nan=True), name
    assert select_rays(m, np.ones(3, bool)) is m


def test_only_skin_candidates_of_another_chroma_are_off_tone():
    m = _rays(("skin", "skin", "skin", "l_hand", "face"),
              [FACE_CRCB, STRIPE_CRCB, (np.nan, np.nan), STRIPE_CRCB, (np.nan, np.nan)])  # fmt: skip
    assert off_tone(m, np.array(FACE_CRCB), 15.0).tolist() == [False, True, False, False, False]
    assert not off_tone(m, None, 15.0).any()  # no face seen yet: every candidate
    assert not off_tone(m, np.array(FACE_CRCB), 0.0).any()  # off
    assert off_tone(m, np.array(FACE_CRCB), 40.0).sum() == 0  # a looser tolerance keeps the stripes
    # the boundary: a hand 14 units off is kept at 15, dropped at 13
    hand = _rays(("skin",), [(FACE_CRCB[0] + 14.0, FACE_CRCB[1])])
    assert not off_tone(hand, np.array(FACE_CRCB), 15.0).any() and off_tone(hand, np.array(FACE_CRCB), 13.0).all()


def test_the_reference_is_the_median_of_the_recent_faces():
    tone = SkinTone(15.0)
    assert tone.reference is None
    faces = _rays(("skin",) * 3, [FACE_CRCB, (141.0, 116.0), STRIPE_CRCB])
    tone.observe_face(faces, 0)
    assert np.allclose(tone.reference, FACE_CRCB)
    tone.observe_face(faces, 1)
    tone.observe_face(faces, 1)
    tone.observe_face(faces, 2)  # one wrong face (a stripe next to the head) does not move the median far
    assert np.allclose(tone.reference, (141.0, 115.0))  # per component: Cr 139 141 141 166, Cb 114 116 116 109
    tone.observe_face(faces, None)  # no face this frame
    assert tone.seen == 4
    for _ in range(WINDOW):
        tone.observe_face(faces, 0)
    assert tone.seen == WINDOW and np.allclose(tone.reference, FACE_CRCB)  # the window forgets
    keypoint = _rays(("face",), [(np.nan, np.nan)])
    tone.observe_face(keypoint, 0)  # a keypoint has no chroma: teaches nothing
    assert np.allclose(tone.reference, FACE_CRCB)
    off = SkinTone(0.0)
    off.observe_face(faces, 0)
    assert off.reference is None


def test_keep_drops_the_off_tone_candidates_and_counts_them():
    tone = SkinTone(15.0)
    m = _rays(("skin", "skin", "skin"), [FACE_CRCB, STRIPE_CRCB, (143.0, 112.0)])
    assert tone.keep(m) is m  # no face seen yet
    tone.observe_face(m, 0)
    kept = tone.keep(m)
    assert kept.n_rays == 2 and np.allclose(kept.ray_chroma_crcb, [FACE_CRCB, (143.0, 112.0)])
    assert tone.dropped == 1


# --- the tracker ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def human():
    return load_body_model()


def _skin_ray(point_xyz, chroma, range_offset_m=0.05):
    """A skin blob's ray from the camera through `point_xyz` (3,), its range `range_offset_m` short of it."""
    d = point_xyz - CAMERA_XYZ
    r = float(np.linalg.norm(d))
    return d / r, r - range_offset_m, np.asarray(chroma, float)


def _frame(body, truth, blobs):
    """Measurements of `truth` rendered on a floor before a wall, with the skin blobs `blobs` [(direction,
    range, chroma)]."""
    dirs = np.array([b[0] for b in blobs])
    # the face blob's top edge: 10 cm above the skull base (a face reaches up to the hairline)
    skull = body.joints_xyz(truth)["skullbase"]
    tops = dirs.copy()
    top = np.array([*body.features_xyz(truth)["face"][:2], skull[2] + 0.10]) - CAMERA_XYZ
    tops[0] = top / np.linalg.norm(top)
    n = len(blobs)
    return measurements(_scene(body, truth),
                        ray_origins_xyz=np.tile(CAMERA_XYZ, (n, 1)), ray_directions_xyz=dirs,
                        ray_weights=np.full(n, np.nan), ray_features=("skin",) * n, ray_sizes_px=np.full(n, 300.0),
                        ray_ranges_m=np.array([b[1] for b in blobs]), ray_top_directions_xyz=tops,
                        ray_chroma_crcb=np.array([b[2] for b in blobs]))  # fmt: skip


def test_a_print_on_the_shirt_stops_pulling_a_hand_once_the_face_is_seen(human):
    """The arms hang; the right hand has no blob, and a stripe blob on the belly lies 13 cm from the model's
    right hand point, within the feature gate. Taken for the right hand, it pulls the arm in front of the
    belly (wrist 22 cm off); of another chroma than the face, it is dropped and the wrist ends 1.2 cm off
    after six frames (5 cm in the first: its fit starts from the initialisation's)."""
    truth = pose_body(human, facing_camera(2.5))
    joints = human.joints_xyz(truth)
    feats = human.features_xyz(truth)
    belly = 0.5 * (joints["sacroiliac"] + joints["vl5"]) + np.array([-0.12, -0.06, -0.05])  # on the front
    stripe = _skin_ray(belly, STRIPE_CRCB)
    assert 0.08 < np.linalg.norm(belly - feats["r_hand"]) < load_settings().features.gate_m
    face = _skin_ray(feats["face"], FACE_CRCB)
    left = _skin_ray(feats["l_hand"], (141.0, 117.0))  # the person's own hand: kept
    frame = _frame(human, truth, [face, left, stripe])

    def run(tolerance):
        tracker = Tracker(human, load_settings(overrides={"features.skin_tone_tolerance": tolerance, **SAME_SIZE}))
        return tracker, [tracker.track(k * 66_666_667, frame) for k in range(6)]

    _, results = run(15.0)
    # frame 0 learns the tone from the face where its fit starts (the initialisation, from the depth)
    assert all(r.skin_off_tone == 1 for r in results)
    assert all(np.allclose(r.skin_tone_crcb, FACE_CRCB) for r in results)
    assert all(r.status != "lost" for r in results)
    _, pulled = run(0.0)
    assert all(r.skin_off_tone == 0 and r.skin_tone_crcb is None for r in pulled)

    def wrist_error(result):
        return float(np.linalg.norm(result.joints_xyz["r_radiocarpal"] - joints["r_radiocarpal"]))

    kept, dragged = wrist_error(results[-1]), wrist_error(pulled[-1])
    assert dragged > 0.1, dragged  # the stripe does pull the hand when taken for one ...
    assert kept < 0.03, kept  # ... and not once it is known to be no skin of theirs
    left_error = float(np.linalg.norm(results[-1].joints_xyz["l_radiocarpal"] - joints["l_radiocarpal"]))
    assert left_error < 0.05, left_error
