"""Skin blobs to face / hands (voodoo_cli/tracking/features.py): one blob per feature (Hungarian), gates
by the ray's distance and by the blob's measured range, measured candidates before unmeasured ones; the
laser's limb restriction; initialisation without the laser's points."""

from __future__ import annotations

import numpy as np
import pytest

from voodoo_cli.model import load_body_model
from voodoo_cli.sensors.types import Measurements
from voodoo_cli.tracking.features import associate_rays, depth_only, feature_table, sensor_limb_rows

CAMERA = np.array([0.1, 0.0, 1.4])


@pytest.fixture(scope="module")
def scene():
    """The default human standing 2.8 m in front of the camera, facing it: the feature table, its points
    in the fixed frame (F, 3), and the face / hand points by name."""
    body = load_body_model()
    T = np.eye(4)
    T[:3, :3] = np.diag([-1.0, -1.0, 1.0])  # turned to face -x (the camera)
    T[:3, 3] = [2.8, 0.0, 0.0]
    rest = body.rest_limb2body()
    limb2fixed = {n: T @ rest[n] for n in body.limb_names}
    table = feature_table(body, 30.0, 20.0)
    pos = dict(body.hanim_joints)
    pos.update(body.features)
    feats = body.features_xyz(limb2fixed)
    ref = np.zeros((len(table.names), 3))
    for i, name in enumerate(table.names):
        p = pos[name]
        ref[i] = (limb2fixed[p.limb] @ np.append(p.position_m, 1.0))[:3]
    return table, ref, feats


def _rays(targets: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    d = np.array([t - CAMERA for t in targets])
    return np.repeat(CAMERA[None], len(targets), 0), d / np.linalg.norm(d, axis=1, keepdims=True)


def _names(table, feat):
    return [table.names[f] for f in feat]


def test_one_blob_per_feature_nearest_overall(scene):
    table, ref, feats = scene
    # the face, both hands (1 cm off), and a second candidate 8 cm beside the right hand
    targets = [feats["face"] + [0, 0, 0.01], feats["l_hand"] + [0, 0.01, 0], feats["r_hand"] + [0, 0, 0.01],
               feats["r_hand"] + [0, 0.08, 0]]  # fmt: skip
    o, d = _rays(targets)
    rays, feat, w = associate_rays(table, ref, o, d, ("skin",) * 4, np.full(4, np.nan), 0.35)
    assert dict(zip(rays.tolist(), _names(table, feat))) == {0: "face", 1: "l_hand", 2: "r_hand"}
    assert w.tolist() == [30.0, 20.0, 20.0]  # NaN weights become the features' weights (paper section 7)


def test_far_blob_rejected_by_its_measured_range(scene):
    table, ref, feats = scene
    # a skin-coloured poster on the wall 5.6 m away, seen right behind the right hand (2 cm off its ray)
    o, d = _rays([feats["r_hand"] + [0, 0.02, 0]])
    hand_range = np.linalg.norm(feats["r_hand"] - CAMERA)
    for rng, expected in ((np.nan, ["r_hand"]), (5.6, []), (hand_range - 0.03, ["r_hand"])):
        _, feat, _ = associate_rays(table, ref, o, d, ("skin",), np.array([np.nan]), 0.35, np.array([rng]), 0.4)
        assert _names(table, feat) == expected, rng


def test_measured_candidate_preferred_to_unmeasured(scene):
    table, ref, feats = scene
    # the true hand 25 cm off the model (a fast hand), measured by the depth camera at its range; a
    # distractor outside the depth camera's view only 15 cm off: the measured one wins
    true_hand = feats["r_hand"] + [0, 0.25, 0.0]  # outwards (the body faces -x: its right is +y)
    o, d = _rays([true_hand, feats["r_hand"] + [0, 0.0, 0.15]])
    ranges = np.array([np.linalg.norm(true_hand - CAMERA), np.nan])
    rays, feat, _ = associate_rays(table, ref, o, d, ("skin", "skin"), np.full(2, np.nan), 0.35, ranges, 0.4)
    assert dict(zip(rays.tolist(), _names(table, feat))) == {0: "r_hand"}
    # without depth (2D only) the nearer ray is taken
    rays, feat, _ = associate_rays(table, ref, o, d, ("skin", "skin"), np.full(2, np.nan), 0.35)
    assert dict(zip(rays.tolist(), _names(table, feat))) == {1: "r_hand"}


def test_gate_and_labelled_rays(scene):
    table, ref, feats = scene
    o, d = _rays([feats["r_hand"] + [0, 0.5, 0], feats["l_hand"], feats["face"]])
    rays, feat, w = associate_rays(table, ref, o, d, ("skin", "hand", "face"), np.array([np.nan, 5.0, np.nan]), 0.35)
    # the first is beyond the gate; "hand" goes to the nearer hand with its own weight; a labelled face
    # ray serves the face, so no skin blob is given to it
    assert dict(zip(rays.tolist(), _names(table, feat))) == {1: "l_hand", 2: "face"}
    assert w.tolist() == [5.0, 30.0]
    empty = associate_rays(table, ref, np.zeros((0, 3)), np.zeros((0, 3)), (), np.zeros(0), 0.35)
    assert [a.size for a in empty] == [0, 0, 0]


def test_sensor_limb_rows_and_depth_only():
    limbs = ("torso", "l_lower_leg", "r_lower_leg")
    ok = sensor_limb_rows(("tof", "laser"), {"laser": ("l_lower_leg", "r_lower_leg")}, limbs,
                          np.array([0, 0, 1, 1, 1]), np.array([0, 1, 0, 1, 2]))  # fmt: skip
    assert ok.tolist() == [True, True, False, True, True]
    assert sensor_limb_rows(("tof", "laser"), {"laser": ("box",)}, limbs, np.array([1]), np.array([0])) is None
    m = Measurements(points_xyz=np.arange(12.0).reshape(4, 3), point_weights=np.array([1.0, 1.0, 2.0, 2.0]),
                     point_sensor=np.array([0, 0, 1, 1], np.int16), sensor_names=("tof", "laser"),
                     sensor_limbs={"laser": ("l_lower_leg",)})  # fmt: skip
    d = depth_only(m)
    assert d.n_points == 2 and d.point_weights.tolist() == [1.0, 1.0]
    free = Measurements(points_xyz=np.zeros((2, 3)), point_weights=np.ones(2), point_sensor=np.zeros(2, np.int16),
                        sensor_names=("tof",))  # fmt: skip
    assert depth_only(free) is free
