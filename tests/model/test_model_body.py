"""Body model loading, validation errors, the JSON round trip and joint band layouts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from voodoo_cli.errors import ConfigError
from voodoo_cli.model import BAND_LAYOUTS, body_from_json, joint_kind, load_body_model, shipped_body_path
from voodoo_cli.validation import schema_errors


@pytest.mark.parametrize("name", ["default-human", "arm-fig5", "human-with-box"])
def test_round_trip_through_to_json(name, tmp_path):
    body = load_body_model(shipped_body_path(name))
    doc = body.to_json()
    assert schema_errors(doc, "body-model") == []
    path = tmp_path / "body.json"
    path.write_text(json.dumps(doc))
    again = load_body_model(path)
    assert again.limb_names == body.limb_names and again.joint_names == body.joint_names
    for a, b in zip(body.limbs, again.limbs):
        np.testing.assert_allclose(a.rest_limb2body, b.rest_limb2body, atol=1e-6)
        np.testing.assert_allclose(a.params, b.params)
    for a, b in zip(body.joints, again.joints):
        np.testing.assert_allclose(a.anchor2parent, b.anchor2parent, atol=1e-6)


def test_box_body_adds_a_limb_and_two_grips():
    body = load_body_model(shipped_body_path("human-with-box"))
    assert len(body.limbs) == 11 and "box" in body.limb_names
    assert {j.name for j in body.joints} >= {"l_grip", "r_grip"}


def test_joint_kind_lookup_and_band_counts():
    assert joint_kind(np.array([0.0, 0.0])) == "universal"
    assert joint_kind(np.array([0.05, 0.0])) == "hinge" == joint_kind(np.array([0.0, 0.05]))
    assert joint_kind(np.array([0.05, 0.02])) == "elliptic"
    assert {k: len(v) for k, v in BAND_LAYOUTS.items()} == {"universal": 1, "hinge": 2, "elliptic": 4}
    body = load_body_model()
    elbow = next(j for j in body.joints if j.name == "l_elbow")
    pts = elbow.band_points_anchor()
    np.testing.assert_allclose(pts, [[0.04, 0, 0], [-0.04, 0, 0]])  # the ends of the hinge line


def _doc():
    return json.loads(shipped_body_path("arm-fig5").read_text())


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["limbs"][0].update(length_m=-1), "length_m"),
        (lambda d: d["limbs"][1].update(parent="nothing"), "unknown parent 'nothing'"),
        (lambda d: d["limbs"][1].update(parent=None), "exactly one root"),
        (lambda d: d["joints"][0].update(child_limb="ghost"), "unknown limb 'ghost'"),
        (lambda d: d["limbs"].append(dict(d["limbs"][1])), "unique"),
        (lambda d: d.update(hanim_joints={"l_pinky": {"limb": "upper_arm", "position_m": [0, 0, 0]}}), "l_pinky"),
        (lambda d: d["joints"][0].update(half_axes_m=[0.1]), "half_axes_m"),
    ],
)
def test_bad_body_files_name_the_file_and_the_problem(tmp_path, edit, message):
    doc = _doc()
    edit(doc)
    path = tmp_path / "bad-body.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match=r"bad-body\.json") as err:
        load_body_model(path)
    assert message in str(err.value)


def test_missing_and_non_json_files(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_body_model(tmp_path / "nope.json")
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(ConfigError, match="is not JSON"):
        load_body_model(tmp_path / "x.json")


def test_parent_cycle_is_rejected():
    doc = _doc()
    doc["limbs"].append({**doc["limbs"][1], "name": "a", "parent": "b"})
    doc["limbs"].append({**doc["limbs"][1], "name": "b", "parent": "a"})
    with pytest.raises(ConfigError, match="not connected"):
        body_from_json(doc, "cycle.json")


def test_joints_xyz_follow_limb_poses_and_scaling():
    body = load_body_model()
    rest = body.rest_limb2body()
    shift = np.eye(4)
    shift[:3, 3] = [1.0, 2.0, 0.0]
    moved = body.joints_xyz({n: shift @ T for n, T in rest.items()})
    for name, p in body.joints_xyz(rest).items():
        np.testing.assert_allclose(moved[name], p + np.array([1.0, 2.0, 0.0]))
    small = body.scaled(0.9)
    assert small.height_m() == pytest.approx(0.9 * body.height_m())
    assert list(small.joints_xyz(small.rest_limb2body())) == list(body.joint_names)
