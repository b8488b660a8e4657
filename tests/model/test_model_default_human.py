"""The shipped body models: how the default human is derived from the H-Anim LOA 1 joint centres.

Run as a script to (re)write the three shipped body files:

    /work/venv/bin/python tests/model/test_model_default_human.py --write

The tests check that the shipped files are what this derivation gives (so the package never reads
`../shared` at run time, and the numbers in `default-human.json` stay explainable), that they load and
validate, and that the rest pose puts the H-Anim joints where the source file has them.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from voodoo_cli.model import load_body_model, shipped_body_path
from voodoo_cli.model.transforms import invert, make_transform, pose_to_json, rotation_about

HANIM_FILE = (
    Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "hanim" / "DiamondManLOA1_joint_centers.json"
)

# Girths are not in the H-Anim file (it has joint centres only): half-axes [x = forward, y = left] in
# metres, typical adult proportions chosen to enclose the joint centres (see docs/tracker.md).
RADII = {
    "torso": ([0.10, 0.16], [0.11, 0.17]),
    "head": ([0.06, 0.06], [0.095, 0.08]),
    "upper_arm": ([0.05, 0.05], [0.04, 0.04]),
    "lower_arm": ([0.04, 0.04], [0.045, 0.02]),  # ends at the hand tip: a flat hand, width forward
    "upper_leg": ([0.08, 0.08], [0.055, 0.055]),
    "lower_leg": ([0.05, 0.05], [0.035, 0.035]),
}
NECK_FRACTION = 0.2  # base of the neck: this fraction of the way from shoulder height to skullbase
ROT_DOWN = rotation_about([1, 0, 0], np.pi)  # limb +z pointing down, limb x still forward
ROT_LATERAL = rotation_about([0, 0, 1], np.pi / 2)  # anchor x along the body's left axis (hinge axis)


def hanim_centres(doc: dict) -> dict[str, np.ndarray]:
    """Joint centres and sites in the body frame (+x forward, +y left, +z up): body = (h_z, h_x, h_y)."""
    out = {j["name"]: np.array(j["center"], dtype=float) for j in doc["joints"]}
    out.update({n: np.array(v, dtype=float) for n, v in doc["sites"].items()})
    return {n: v[[2, 0, 1]] for n, v in out.items()}


def _sym(c: dict[str, np.ndarray], name: str) -> tuple[float, float]:
    """(|y|, z) of a left/right pair, averaged (the default body is symmetric)."""
    left, right = c[f"l_{name}"], c[f"r_{name}"]
    return (abs(left[1]) + abs(right[1])) / 2.0, (left[2] + right[2]) / 2.0


def derive_sizes(doc: dict) -> dict[str, float]:
    """Heights (z, m) and lateral offsets (y, m) of the default human, from the H-Anim centres.

    Limbs stand vertical in the rest pose, so lengths are differences of heights; left and right are
    averaged; the irregular H-Anim 1.1 spine (vl1, vc4) is not used.
    """
    c = hanim_centres(doc)
    hip_y, hip_z = _sym(c, "hip")
    _, knee_z = _sym(c, "knee")
    _, ankle_z = _sym(c, "talocrural")
    sh_y, sh_z = _sym(c, "shoulder")
    _, elbow_z = _sym(c, "elbow")
    _, wrist_z = _sym(c, "radiocarpal")
    _, tip_z = _sym(c, "hand_tip")
    root_z = c["humanoid_root"][2]
    skull_z = c["skullbase"][2]
    neck_z = sh_z + NECK_FRACTION * (skull_z - sh_z)
    # The torso's axis is the line from the hips' middle to the shoulders' (both at x = 0 in the model);
    # the trunk's centres lie off it: humanoid_root in front, vl5 (the spine is at the back) behind.
    hip_x = (c["l_hip"][0] + c["r_hip"][0]) / 2.0
    sh_x = (c["l_shoulder"][0] + c["r_shoulder"][0]) / 2.0

    def off_axis_x(name: str) -> float:
        z = c[name][2]
        return float(c[name][0] - (hip_x + (sh_x - hip_x) * (z - hip_z) / (sh_z - hip_z)))

    return {
        "root_x": off_axis_x("humanoid_root"),
        "sacroiliac_x": off_axis_x("sacroiliac"),
        "vl5_x": off_axis_x("vl5"),
        "root_z": root_z,
        "sacroiliac_z": c["sacroiliac"][2],
        "vl5_z": c["vl5"][2],
        "skullbase_z": skull_z,
        "crown_z": c["skull_tip"][2],
        "sellion_z": c["sellion_pt"][2],
        "sellion_x": c["sellion_pt"][0] - c["skullbase"][0],
        "supramenton_z": c["supramenton_pt"][2],
        "supramenton_x": c["supramenton_pt"][0] - c["skullbase"][0],
        "neck_z": neck_z,
        "hip_y": hip_y,
        "hip_z": hip_z,
        "knee_z": knee_z,
        "ankle_z": ankle_z,
        "shoulder_y": sh_y,
        "shoulder_z": sh_z,
        "elbow_z": elbow_z,
        "wrist_z": wrist_z,
        "hand_tip_z": tip_z,
    }


def _limb(name, parent, radii, length, limb2body):
    return {
        "name": name,
        "parent": parent,
        "bottom_radii_m": [round(v, 6) for v in radii[0]],
        "top_radii_m": [round(v, 6) for v in radii[1]],
        "length_m": round(float(length), 6),
        "rest_pose": pose_to_json(limb2body),
    }


def _joint(name, parent, child, half_axes, anchor2body, rest, weight=1.0, flexion=None, swing=None, bend_back=None):
    out = {
        "name": name,
        "parent_limb": parent,
        "child_limb": child,
        "half_axes_m": [float(v) for v in half_axes],
        "weight": weight,
        "parent_anchor": pose_to_json(invert(rest[parent]) @ anchor2body),
        "child_anchor": pose_to_json(invert(rest[child]) @ anchor2body),
    }
    if flexion is not None:
        out["flexion_range_rad"] = [float(v) for v in flexion]
    if swing is not None:
        out["swing_range_rad"] = {"forward": [float(v) for v in swing[0]], "outward": [float(v) for v in swing[1]]}
    if bend_back is not None:
        out["bend_back_max_rad"] = float(bend_back)
    return out


# knee range about the lateral anchor axis, from the straight rest pose: the shank bends backwards (positive),
# a few degrees of hyperextension allowed. (An elbow range about the hinge line made bowing worse on the
# simulator's logs, 63 -> 109 mm: the upper arm's roll is free, so "forwards" about its hinge line means
# nothing. The elbows get a bend limit instead, in the torso's forward carried along by the upper arm.)
KNEE_RANGE = (-0.05, 2.6)
# elbow: the forearm may lead backwards off the upper arm's axis by at most 0.1 rad (6 degrees; the BVH
# truth of the matrix never leads backwards at all once bent 20 degrees: 1.1 degrees forwards at least)
ELBOW_BEND_BACK = 0.1
# hip swing: the thigh 45 degrees back to 130 forward, 30 degrees across to 60 out (the three BVH files of
# ../shared/data/bvh reach -37..75 forward and -16..56 out; without a limit a thigh swung out level with
# the hip onto a box beside a lunging person: CMU 131_01 in place, the matrix's cmu_walk-N 264 -> 206 mm)
HIP_SWING = ((-0.79, 2.27), (-0.52, 1.05))


def _pt(limb, xyz):
    return {"limb": limb, "position_m": [round(float(v), 6) + 0.0 for v in xyz]}


def default_human(s: dict[str, float], forearms_forward: bool = False) -> dict:
    """The default-human body file from the sizes `s` (see `derive_sizes`)."""
    rest = {
        "torso": make_transform(None, [0, 0, s["root_z"]]),
        "head": make_transform(None, [0, 0, s["neck_z"]]),
    }
    lengths = {
        "torso": s["neck_z"] - s["root_z"],
        "head": s["crown_z"] - s["neck_z"],
        "upper_arm": s["shoulder_z"] - s["elbow_z"],
        "lower_arm": s["elbow_z"] - s["hand_tip_z"],
        "upper_leg": s["hip_z"] - s["knee_z"],
        "lower_leg": s["knee_z"],  # to the sole: the cylinder also takes the heel's points
    }
    fwd = rotation_about([0, 1, 0], np.pi / 2)  # limb +z forward (forearms of a person holding a box)
    for side, sign in (("l", 1.0), ("r", -1.0)):
        rest[f"{side}_upper_arm"] = make_transform(ROT_DOWN, [0, sign * s["shoulder_y"], s["shoulder_z"]])
        rest[f"{side}_lower_arm"] = make_transform(
            fwd if forearms_forward else ROT_DOWN, [0, sign * s["shoulder_y"], s["elbow_z"]]
        )
        rest[f"{side}_upper_leg"] = make_transform(ROT_DOWN, [0, sign * s["hip_y"], s["hip_z"]])
        rest[f"{side}_lower_leg"] = make_transform(ROT_DOWN, [0, sign * s["hip_y"], s["knee_z"]])
    parents = {"torso": None, "head": "torso"}
    for side in "lr":
        parents.update({f"{side}_upper_arm": "torso", f"{side}_lower_arm": f"{side}_upper_arm"})
        parents.update({f"{side}_upper_leg": "torso", f"{side}_lower_leg": f"{side}_upper_leg"})
    order = ["torso", "head"] + [f"{s_}_{p}" for s_ in "lr" for p in ("upper_arm", "lower_arm")]
    order += [f"{s_}_{p}" for s_ in "lr" for p in ("upper_leg", "lower_leg")]
    kind = {n: n[2:] if n[:2] in ("l_", "r_") else n for n in order}  # l_upper_arm -> upper_arm
    limbs = [_limb(n, parents[n], RADII[kind[n]], lengths[kind[n]], rest[n]) for n in order]

    joints = [_joint("neck", "torso", "head", [0.04, 0.05], make_transform(None, [0, 0, s["neck_z"]]), rest)]
    for side, sign in (("l", 1.0), ("r", -1.0)):
        sh = [0, sign * s["shoulder_y"], s["shoulder_z"]]
        el = [0, sign * s["shoulder_y"], s["elbow_z"]]
        hp = [0, sign * s["hip_y"], s["hip_z"]]
        kn = [0, sign * s["hip_y"], s["knee_z"]]
        joints += [
            _joint(f"{side}_shoulder", "torso", f"{side}_upper_arm", [0, 0], make_transform(None, sh), rest),
            _joint(
                f"{side}_elbow",
                f"{side}_upper_arm",
                f"{side}_lower_arm",
                [0.04, 0],
                make_transform(ROT_LATERAL, el),
                rest,
                bend_back=ELBOW_BEND_BACK,
            ),
            # paper 4.2: the hip is almost free forward/backward, highly restricted sideways: an ellipse
            # long along the lateral (flexion) axis with a small second axis
            _joint(f"{side}_hip", "torso", f"{side}_upper_leg", [0.08, 0.02], make_transform(ROT_LATERAL, hp), rest,
                   swing=HIP_SWING),
            _joint(
                f"{side}_knee",
                f"{side}_upper_leg",
                f"{side}_lower_leg",
                [0.05, 0],
                make_transform(ROT_LATERAL, kn),
                rest,
                flexion=KNEE_RANGE,
            ),
        ]
    wrist_on_arm = s["elbow_z"] - s["wrist_z"]
    hand_on_arm = s["elbow_z"] - (s["wrist_z"] + s["hand_tip_z"]) / 2.0
    hanim = {
        "humanoid_root": _pt("torso", [s["root_x"], 0, 0]),
        "sacroiliac": _pt("torso", [s["sacroiliac_x"], 0, s["sacroiliac_z"] - s["root_z"]]),
        "vl5": _pt("torso", [s["vl5_x"], 0, s["vl5_z"] - s["root_z"]]),
        "skullbase": _pt("head", [0, 0, s["skullbase_z"] - s["neck_z"]]),
    }
    for side in "lr":
        hanim[f"{side}_hip"] = _pt(f"{side}_upper_leg", [0, 0, 0])
        hanim[f"{side}_knee"] = _pt(f"{side}_lower_leg", [0, 0, 0])
        hanim[f"{side}_talocrural"] = _pt(f"{side}_lower_leg", [0, 0, s["knee_z"] - s["ankle_z"]])
        hanim[f"{side}_shoulder"] = _pt(f"{side}_upper_arm", [0, 0, 0])
        hanim[f"{side}_elbow"] = _pt(f"{side}_lower_arm", [0, 0, 0])
        hanim[f"{side}_radiocarpal"] = _pt(f"{side}_lower_arm", [0, 0, wrist_on_arm])
    features = {
        # The skin blob of a face is the face from the brow to the chin (and the neck below it): its centroid
        # is the middle of the face's front, halfway from the sellion to the supramenton, not the eye line
        # on the head's axis (that pulled the fitted head 3-5 cm down: skullbase 29-49 mm low when started
        # from the simulator's truth in every frame, 4-11 mm low with this point).
        "face": _pt("head", [(s["sellion_x"] + s["supramenton_x"]) / 2.0, 0,
                             (s["sellion_z"] + s["supramenton_z"]) / 2.0 - s["neck_z"]]),
        "l_hand": _pt("l_lower_arm", [0, 0, hand_on_arm]),
        "r_hand": _pt("r_lower_arm", [0, 0, hand_on_arm]),
    }
    return {
        "format": "voodoo-body-model",
        "version": 1,
        "name": "default-human",
        "description": "10 limbs, 9 joints, sized from the H-Anim LOA 1 default joint centres "
        "(DiamondManLOA1, Web3D Consortium, (c) 1999 Matthew T. Beitler); derivation in docs/tracker.md.",
        "limbs": limbs,
        "joints": joints,
        "hanim_joints": hanim,
        "features": features,
    }


def human_with_box(s: dict[str, float]) -> dict:
    """The default human with the forearms forward, holding a box (an added limb) in both hands."""
    doc = default_human(s, forearms_forward=True)
    doc["name"] = "human-with-box"
    doc["description"] = (
        "default-human with forearms forward holding a 24 x 30 x 24 cm box: an added limb with two grip joints."
    )
    hand_x = doc["features"]["r_hand"]["position_m"][2]
    box_a, box_b, box_len = 0.12, 0.15, 0.24
    box2body = make_transform(None, [hand_x, 0.0, s["elbow_z"] - box_len / 2])
    doc["limbs"].append(_limb("box", "r_lower_arm", ([box_a, box_b], [box_a, box_b]), box_len, box2body))
    rest = {d["name"]: _pose(d["rest_pose"]) for d in doc["limbs"]}
    for side, sign in (("l", 1.0), ("r", -1.0)):
        grip = make_transform(None, [hand_x, sign * s["shoulder_y"], s["elbow_z"]])
        doc["joints"].append(_joint(f"{side}_grip", f"{side}_lower_arm", "box", [0.04, 0.04], grip, rest, weight=2.0))
    return doc


def arm_fig5() -> dict:
    """The paper's Fig. 5: two cylinders (upper and lower arm) and one hinge joint; horizontal rest pose."""
    along_x = rotation_about([0, 1, 0], np.pi / 2)  # limb +z along the body's +x
    upper2body = make_transform(along_x, [0.0, 0.0, 1.2])
    lower2body = make_transform(along_x, [0.30, 0.0, 1.2])
    rest = {"upper_arm": upper2body, "lower_arm": lower2body}
    hinge = make_transform(np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], dtype=float), [0.30, 0.0, 1.2])  # axis up
    return {
        "format": "voodoo-body-model",
        "version": 1,
        "name": "arm-fig5",
        "description": "The paper's Fig. 5: two cylinders connected by one hinge joint (axis vertical).",
        "limbs": [
            _limb("upper_arm", None, ([0.05, 0.05], [0.04, 0.04]), 0.30, upper2body),
            _limb("lower_arm", "upper_arm", ([0.04, 0.04], [0.03, 0.03]), 0.28, lower2body),
        ],
        "joints": [_joint("elbow", "upper_arm", "lower_arm", [0.04, 0.0], hinge, rest)],
        "hanim_joints": {
            "r_shoulder": _pt("upper_arm", [0, 0, 0]),
            "r_elbow": _pt("lower_arm", [0, 0, 0]),
            "r_radiocarpal": _pt("lower_arm", [0, 0, 0.28]),
        },
        "features": {"r_hand": _pt("lower_arm", [0, 0, 0.28])},
    }


def _pose(obj: dict) -> np.ndarray:
    from voodoo_cli.model.transforms import pose_from_json

    return pose_from_json(obj)


def all_bodies(hanim_doc: dict) -> dict[str, dict]:
    s = derive_sizes(hanim_doc)
    return {"default-human": default_human(s), "human-with-box": human_with_box(s), "arm-fig5": arm_fig5()}


# --- tests ----------------------------------------------------------------------------------------

needs_hanim = pytest.mark.skipif(not HANIM_FILE.exists(), reason=f"H-Anim reference data absent ({HANIM_FILE})")


@needs_hanim
@pytest.mark.parametrize("name", ["default-human", "human-with-box", "arm-fig5"])
def test_shipped_body_is_the_derivation(name):
    derived = all_bodies(json.loads(HANIM_FILE.read_text()))[name]
    shipped = json.loads(shipped_body_path(name).read_text())
    assert shipped == json.loads(json.dumps(derived))


@needs_hanim
def test_rest_pose_puts_hanim_joints_at_the_source_centres():
    body = load_body_model()
    c = hanim_centres(json.loads(HANIM_FILE.read_text()))
    xyz = body.joints_xyz(body.rest_limb2body())
    for name, p in xyz.items():
        # heights within 6 mm (left/right averaged); forward offsets are dropped (limbs stand straight)
        assert abs(p[2] - c[name][2]) < 0.006, name
        if name[:2] in ("l_", "r_"):
            assert abs(abs(p[1]) - abs(c[name][1])) < 0.02, name  # legs stand straight (ankles 1.5 cm wider)


def test_default_human_has_10_limbs_9_joints_and_hanim_names():
    body = load_body_model()
    assert len(body.limb_names) == 10 and len(body.joints) == 9
    assert body.root == "torso"
    assert set(body.joint_names) == {
        "humanoid_root", "sacroiliac", "l_hip", "l_knee", "l_talocrural", "r_hip", "r_knee", "r_talocrural",
        "vl5", "skullbase", "l_shoulder", "l_elbow", "l_radiocarpal", "r_shoulder", "r_elbow", "r_radiocarpal",
    }  # fmt: skip
    kinds = {j.name: j.kind for j in body.joints}
    assert kinds["l_shoulder"] == "universal" and kinds["r_elbow"] == "hinge" and kinds["l_knee"] == "hinge"
    assert kinds["neck"] == "elliptic" and kinds["l_hip"] == "elliptic"
    assert 1.70 < body.height_m() < 1.80


def test_joint_anchors_coincide_in_rest_pose():
    for name in ("default-human", "human-with-box", "arm-fig5"):
        body = load_body_model(shipped_body_path(name))
        rest = body.rest_limb2body()
        for j in body.joints:
            a = rest[j.parent_limb] @ j.anchor2parent
            b = rest[j.child_limb] @ j.anchor2child
            np.testing.assert_allclose(a, b, atol=2e-6, err_msg=f"{name}:{j.name}")


if __name__ == "__main__":
    if "--write" not in sys.argv:
        sys.exit(
            "usage: test_model_default_human.py --write   "
            "(rewrites voodoo_cli/data/{default-human,human-with-box,arm-fig5}.json)"
        )
    bodies = all_bodies(json.loads(HANIM_FILE.read_text()))
    for body_name, body_doc in bodies.items():
        out = shipped_body_path(body_name)
        text = json.dumps(body_doc, indent=1)
        text = re.sub(r"\[\s+([^\[\]{}]*?)\s+\]", lambda m: "[" + re.sub(r"\s+", " ", m.group(1)) + "]", text)
        out.write_text(text + "\n", encoding="utf-8")
        print("wrote", out)
