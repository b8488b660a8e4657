"""H-Anim X3D export: valid X3D 4.0 (offline schema), H-Anim 2.0 LOA 1 names, and a motion that, evaluated
as X3D evaluates it (nested joint transforms driven by the interpolators), reproduces the tracked joints."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from _convert_bodies import arm_body, box_body, motion_file, shipped_body
from scipy.spatial.transform import Rotation

from voodoo_cli.outputs.hanim import write_hanim
from voodoo_cli.outputs.poses import read_pose_sequence
from voodoo_cli.outputs.skeleton import HANIM_LOA1_PARENTS, HANIM_LOA1_SEGMENTS, skeleton_motion

SCHEMA_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "x3d-schema"
needs_schema = pytest.mark.skipif(
    not (SCHEMA_DIR / "x3d-4.0.xsd").is_file(), reason="../shared/data/x3d-schema (the X3D 4.0 XSD) is absent"
)
XS = "{http://www.w3.org/2001/XMLSchema}"


@cache
def _schema():
    import xmlschema

    return xmlschema.XMLSchema(str(SCHEMA_DIR / "x3d-4.0.xsd"), allow="local")  # no network


@cache
def _schema_names(simple_type: str) -> frozenset[str]:
    root = ET.parse(SCHEMA_DIR / "x3d-4.0.xsd").getroot()
    for st in root.iter(f"{XS}simpleType"):
        if st.get("name") == simple_type:
            return frozenset(e.get("value") for e in st.iter(f"{XS}enumeration"))
    raise AssertionError(f"{simple_type} not in the schema")


def _export(tmp_path, body, n_frames=10, positions=None, seed=4):
    seq = read_pose_sequence(motion_file(tmp_path / "m.poses.jsonl", body, n_frames=n_frames, seed=seed))
    positions = list(range(n_frames)) if positions is None else positions
    write_hanim(seq, tmp_path / "m.x3d", positions)
    return seq, tmp_path / "m.x3d"


def _floats(text: str) -> np.ndarray:
    return np.array(text.replace(",", " ").split(), dtype=float)


def _rotation(values) -> np.ndarray:
    x, y, z, angle = values
    return Rotation.from_rotvec(np.array([x, y, z]) / np.linalg.norm([x, y, z]) * angle).as_matrix()


def _evaluate_x3d(path: Path) -> tuple[list[dict[str, np.ndarray]], list[str]]:
    """World joint centres per interpolator key, computed from the X3D file alone."""
    root = ET.parse(path).getroot()
    scene = root.find("Scene")
    joints = {e.get("DEF"): e for e in scene.iter("HAnimJoint") if e.get("DEF")}
    interps = {e.get("DEF"): e for e in scene if e.tag in ("OrientationInterpolator", "PositionInterpolator")}
    driven: dict[tuple[str, str], np.ndarray] = {}
    n_keys = 1
    for route in scene.iter("ROUTE"):
        if route.get("fromNode") in interps:
            values = _floats(interps[route.get("fromNode")].get("keyValue"))
            width = 4 if route.get("toField") == "set_rotation" else 3
            driven[(route.get("toNode"), route.get("toField")[4:])] = values.reshape(-1, width)
            n_keys = len(values) // width
    out = []
    for k in range(n_keys):
        positions: dict[str, np.ndarray] = {}

        def walk(element, parent_T, k=k, positions=positions):
            name = element.get("DEF")
            c = _floats(element.get("center", "0 0 0"))
            t = driven.get((name, "translation"), [_floats(element.get("translation", "0 0 0"))] * n_keys)[k]
            r = driven.get((name, "rotation"), [_floats(element.get("rotation", "0 0 1 0"))] * n_keys)[k]
            local = np.eye(4)
            local[:3, :3] = _rotation(r)
            local[:3, 3] = t + c - local[:3, :3] @ c  # T(translation) T(center) R T(-center)
            T = parent_T @ local
            positions[element.get("name")] = (T @ np.append(c, 1.0))[:3]
            for child in element.findall("HAnimJoint"):
                walk(child, T)

        walk(joints["hanim_humanoid_root"], np.eye(4))
        out.append(positions)
    return out, list(joints)


@needs_schema
@pytest.mark.parametrize("make_body", [shipped_body, arm_body, box_body], ids=["default-human", "arm", "box"])
@pytest.mark.parametrize("single", [False, True], ids=["animated", "frame"])
def test_hanim_export_is_valid_x3d_4(tmp_path, make_body, single):
    _, path = _export(tmp_path, make_body(), positions=[3] if single else None)
    errors = list(_schema().iter_errors(str(path)))
    assert errors == [], str(errors[0])[:2000]


@needs_schema
def test_the_schema_check_would_catch_a_broken_file(tmp_path):
    _, path = _export(tmp_path, arm_body(), n_frames=3)
    text = path.read_text().replace('loa="1"', 'loa="one"')
    (tmp_path / "bad.x3d").write_text(text)
    assert not _schema().is_valid(str(tmp_path / "bad.x3d"))


@needs_schema
def test_every_loa1_joint_and_segment_with_hanim_2_names(tmp_path):
    _, path = _export(tmp_path, arm_body(), n_frames=3)
    scene = ET.parse(path).getroot().find("Scene")
    joint_names = [e.get("name") for e in scene.iter("HAnimJoint") if e.get("name")]
    segment_names = [e.get("name") for e in scene.iter("HAnimSegment") if e.get("name")]
    assert sorted(joint_names) == sorted(HANIM_LOA1_PARENTS)
    assert sorted(segment_names) == sorted(HANIM_LOA1_SEGMENTS.values())
    assert set(joint_names) <= _schema_names("hanimJointNameValues")
    assert set(segment_names) <= _schema_names("hanimSegmentNameValues")
    # The humanoid lists every joint and segment by USE, after their DEF.
    humanoid = scene.find("HAnimHumanoid")
    assert humanoid.get("version") == "2.0" and humanoid.get("loa") == "1"
    uses = [e.get("USE") for e in humanoid if e.get("USE")]
    assert len(uses) == 36 and set(uses) <= {e.get("DEF") for e in scene.iter() if e.get("DEF")}
    # The robot arm's untracked joints are present with the identity rotation.
    elements = {e.get("name"): e for e in scene.iter("HAnimJoint") if e.get("name")}
    assert elements["l_knee"].get("rotation") is None and elements["skullbase"].get("rotation") is None


@pytest.mark.parametrize("make_body", [shipped_body, arm_body, box_body], ids=["default-human", "arm", "box"])
def test_the_x3d_motion_reproduces_the_tracked_joints(tmp_path, make_body):
    seq, path = _export(tmp_path, make_body(), n_frames=12)
    motion = skeleton_motion(seq)
    keys, _ = _evaluate_x3d(path)
    assert len(keys) == 12
    W = motion.fixed2hanim
    for k, f in enumerate(seq.frames):
        for name in motion.joint_names:
            expected = W[:3, :3] @ f.joints_xyz[name] + W[:3, 3]
            assert np.linalg.norm(keys[k][name] - expected) < 1e-4, (k, name)


def test_the_routes_and_timing(tmp_path):
    _, path = _export(tmp_path, shipped_body(), n_frames=10)
    scene = ET.parse(path).getroot().find("Scene")
    clock = scene.find("TimeSensor")
    assert clock.get("loop") == "true"
    assert float(clock.get("cycleInterval")) == pytest.approx(9 * 0.066666667, abs=1e-6)
    defs = {e.get("DEF") for e in scene.iter() if e.get("DEF")}
    routes = scene.findall("ROUTE")
    assert all(r.get("fromNode") in defs and r.get("toNode") in defs for r in routes)
    for interp in scene:
        if interp.tag.endswith("Interpolator"):
            keys = _floats(interp.get("key"))
            assert len(keys) == 10 and keys[0] == 0 and keys[-1] == 1 and np.all(np.diff(keys) > 0)
    names = {i.get("DEF") for i in scene.findall("OrientationInterpolator")}
    # Every joint that turns a limb is animated; the ones that turn nothing are not.
    assert {"rot_humanoid_root", "rot_l_elbow", "rot_r_knee", "rot_skullbase"} <= names
    assert not names & {"rot_sacroiliac", "rot_vl5", "rot_l_radiocarpal"}
    assert {i.get("DEF") for i in scene.findall("PositionInterpolator")} == {"pos_humanoid_root", "pos_skullbase"}


def test_single_frame_is_a_static_pose(tmp_path):
    seq, path = _export(tmp_path, shipped_body(), n_frames=6, positions=[4])
    scene = ET.parse(path).getroot().find("Scene")
    assert scene.find("TimeSensor") is None and scene.find("ROUTE") is None
    keys, _ = _evaluate_x3d(path)
    motion = skeleton_motion(seq, [4])
    for name in motion.joint_names:
        W = motion.fixed2hanim
        expected = W[:3, :3] @ seq.frames[4].joints_xyz[name] + W[:3, 3]
        assert np.linalg.norm(keys[0][name] - expected) < 1e-4


def test_figure_stands_in_the_hanim_frame(tmp_path):
    """Feet near the floor (y = 0), head up, left side at +X, limbs drawn as extrusions."""
    body = shipped_body()
    _, path = _export(tmp_path, body, n_frames=2)
    keys, _ = _evaluate_x3d(path)
    j = keys[0]
    assert j["skullbase"][1] > 1.3 and abs(j["l_talocrural"][1]) < 0.25
    assert j["l_shoulder"][0] > j["r_shoulder"][0]
    text = path.read_text()
    assert text.count("<Extrusion") == len(body["limbs"])
    assert 'xmlns:xsd="http://www.w3.org/2001/XMLSchema-instance"' in text
