"""H-Anim 2.0 (ISO/IEC 19774) export in X3D 4.0 XML: a LOA 1 humanoid animated by the tracked motion.

Every LOA 1 joint and its segment is written (`skeleton.HANIM_LOA1_PARENTS`), named as in H-Anim 2.0, with
the DEF names `hanim_<name>` the standard recommends. Joints the tracked body has take their centres and
rotations from `skeleton.skeleton_motion` (H-Anim frame: +Y up, +Z the way the person faces, +X the
person's left); joints it lacks (the toes, or most of a robot arm) sit at the H-Anim default offsets from
their parent with the identity rotation. Each limb is drawn in the segment of the joint that turns it as
its degenerate cylinder (an Extrusion with the two elliptic ends, docs/contracts.md), each joint as a small
sphere. The motion is a TimeSensor (the sequence's duration, looping) driving one OrientationInterpolator
per moving joint and a PositionInterpolator for the top joint's translation (and for any joint that is not
rigid on its parent's segment, see skeleton.py), wired with ROUTEs; keys are
the frames' stamps scaled to [0, 1]. A single frame is written as a static pose (no TimeSensor).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import numpy as np

from voodoo_cli import __version__
from voodoo_cli.outputs.atomic import atomic_output
from voodoo_cli.outputs.poses import PoseSequence
from voodoo_cli.outputs.skeleton import (
    HANIM_DEFAULT_CENTERS_M,
    HANIM_LOA1_PARENTS,
    HANIM_LOA1_SEGMENTS,
    SkeletonMotion,
    skeleton_motion,
)

__all__ = ["XSD_INSTANCE_NS", "hanim_document", "write_hanim"]

# The X3D 4.0 schema wants the http:// spelling of the instance namespace (not https://).
XSD_INSTANCE_NS = "http://www.w3.org/2001/XMLSchema-instance"
_CIRCLE_POINTS = 16
_JOINT_RADIUS_M = 0.025
_LIMB_COLOR = "0.86 0.62 0.48"
_EXTRA_LIMB_COLOR = "0.35 0.55 0.85"
_JOINT_COLOR = "0.25 0.25 0.3"


def _num(v: float, digits: int = 6) -> str:
    text = f"{round(float(v), digits) + 0.0:.{digits}f}".rstrip("0").rstrip(".")
    return "0" if text in ("", "-0") else text


def _vec(v) -> str:
    return " ".join(_num(x) for x in v)


def _axis_angle(R: np.ndarray) -> str:
    """SFRotation text 'x y z angle' of a (3, 3) rotation; the identity is '0 0 1 0'."""
    from scipy.spatial.transform import Rotation

    rv = Rotation.from_matrix(R).as_rotvec()
    angle = float(np.linalg.norm(rv))
    if angle < 5e-7:  # below the file's precision: the identity
        return "0 0 1 0"
    axis = rv / angle
    if angle > np.pi - 5e-7:
        # a half turn about an axis is the same as about its opposite, and which one scipy returns depends on
        # its version: the first component that is not zero is made positive, so the text is reproducible
        first = axis[np.flatnonzero(np.abs(axis) > 1e-6)[0]]
        axis = axis * np.sign(first)
    return f"{_vec(axis)} {_num(angle)}"


def _sub(parent: ET.Element, tag: str, **attrs: str) -> ET.Element:
    return ET.SubElement(parent, tag, {k.rstrip("_"): v for k, v in attrs.items()})


def _shape(parent: ET.Element, color: str) -> ET.Element:
    shape = _sub(parent, "Shape")
    _sub(_sub(shape, "Appearance"), "Material", diffuseColor=color)
    return shape


def _limb_geometry(
    segment: ET.Element,
    name: str,
    R_segment: np.ndarray,
    origin_segment: np.ndarray,
    bottom: np.ndarray,
    top: np.ndarray,
    length: float,
    color: str,
) -> None:
    """The limb's degenerate cylinder in segment coordinates (rest pose, H-Anim frame).

    An Extrusion runs along its local +Y with its cross-section in local X/Z, so local (X, Y, Z) maps to
    the limb frame's (x, z, -y): x carries the half-axes a, z (= -y) the half-axes b.
    """
    limb2local = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]).T
    xf = _sub(
        segment,
        "Transform",
        DEF=f"limb_{name}",
        translation=_vec(origin_segment),
        rotation=_axis_angle(R_segment @ limb2local),
    )
    angles = np.linspace(0.0, 2 * np.pi, _CIRCLE_POINTS + 1)
    angles[-1] = 0.0  # closed exactly, so the caps are drawn
    section = ", ".join(f"{_num(np.cos(a), 5)} {_num(np.sin(a), 5)}" for a in angles)
    _sub(
        _shape(xf, color),
        "Extrusion",
        crossSection=section,
        spine=f"0 0 0, 0 {_num(length)} 0",
        scale=f"{_num(bottom[0])} {_num(bottom[1])}, {_num(top[0])} {_num(top[1])}",
        creaseAngle="1.6",
        solid="true",
    )


def _limb_placements(seq: PoseSequence, motion: SkeletonMotion, positions: list[int]) -> dict[str, tuple]:
    """Per limb: (joint index whose segment draws it, rotation and origin in segment coordinates, shape)."""
    frames = [seq.frames[i] for i in positions]
    W = motion.fixed2hanim
    hanim_joints = seq.header["body_model"].get("hanim_joints") or {}
    out = {}
    for name in frames[0].limb2fixed:
        j = motion.segment_of_limb[name]
        o_w = np.stack([W[:3, :3] @ f.limb2fixed[name][:3, 3] + W[:3, 3] for f in frames])
        rel = np.einsum("fba,fb->fa", motion.global_R[:, j], o_w - motion.joints_hanim_m[:, j])
        origin = motion.centers_m[j] + np.median(rel, axis=0)
        R = motion.global_R[0, j].T @ W[:3, :3] @ frames[0].limb2fixed[name][:3, :3]
        shape = [f.record["limbs"][name] for f in frames]
        bottom = np.median([s["bottom_radii_m"] for s in shape], axis=0)
        top = np.median([s["top_radii_m"] for s in shape], axis=0)
        length = float(np.median([s["length_m"] for s in shape]))
        # Its own segment's limb, or one riding on another segment (an extra limb: drawn in another colour).
        own = motion.drives[j] == name or (hanim_joints.get(motion.joint_names[j]) or {}).get("limb") == name
        out[name] = (j, R, origin, bottom, top, length, own or motion.synthetic_root)
    return out


def _all_centers(motion: SkeletonMotion) -> dict[str, np.ndarray]:
    """Rest centres of all LOA 1 joints: tracked ones from the motion, the others at default offsets."""
    centers: dict[str, np.ndarray] = {}
    for name, parent in HANIM_LOA1_PARENTS.items():
        if name in motion.joint_names:
            centers[name] = motion.centers_m[motion.index(name)]
        elif parent is None:
            centers[name] = np.asarray(HANIM_DEFAULT_CENTERS_M[name])
        else:
            default_offset = np.subtract(HANIM_DEFAULT_CENTERS_M[name], HANIM_DEFAULT_CENTERS_M[parent])
            centers[name] = centers[parent] + default_offset
    return centers


def hanim_document(seq: PoseSequence, positions: list[int]) -> ET.ElementTree:
    """The X3D document of frames `positions` (indices into `seq.frames`)."""
    motion = skeleton_motion(seq, positions)
    centers = _all_centers(motion)
    placements = _limb_placements(seq, motion, positions)
    static = len(positions) == 1
    n_f = len(positions)

    ET.register_namespace("xsd", XSD_INSTANCE_NS)
    root = ET.Element(
        "X3D",
        {
            "profile": "Immersive",
            "version": "4.0",
            f"{{{XSD_INSTANCE_NS}}}noNamespaceSchemaLocation": "https://www.web3d.org/specifications/x3d-4.0.xsd",
        },
    )
    head = _sub(root, "head")
    _sub(head, "component", name="HAnim", level="1")
    title = os.path.basename(seq.path)
    for key, value in (
        ("title", title),
        ("description", f"H-Anim 2.0 LOA 1 humanoid of the voodoo pose sequence {title}: "
                        f"{n_f} frame(s) tracked in frame {seq.frame_id}, shown in the H-Anim frame "
                        "(+Y up, +Z the way the person faces, +X the person's left), metres"),
        ("generator", f"voodoo {__version__}"),
        ("source", seq.header.get("source_log", "")),
    ):
        _sub(head, "meta", name=key, content=str(value))

    scene = _sub(root, "Scene")
    _sub(scene, "WorldInfo", title=title)
    _sub(scene, "Background", skyColor="0.92 0.92 0.95")
    _sub(scene, "NavigationInfo", type_='"EXAMINE" "ANY"')
    pts = motion.joints_hanim_m.reshape(-1, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid = (lo + hi) / 2
    distance = 0.65 * float(max(hi - lo)) / np.tan(np.pi / 8) + 0.3  # fills the 45-degree view
    _sub(
        scene,
        "Viewpoint",
        description="front",
        position=_vec([mid[0], mid[1], hi[2] + distance]),
        centerOfRotation=_vec(mid),
    )
    humanoid = _sub(scene, "HAnimHumanoid", DEF="hanim", name="hanim", version="2.0", loa="1",
                    info=f'"generator=voodoo {__version__}" "source={title}"')

    # Frame-0 (or the static frame's) pose as field values, so a viewer that does not animate shows it.
    top = motion.joint_names[0]
    elements: dict[str, ET.Element] = {}
    segments: list[str] = []
    for name, parent in HANIM_LOA1_PARENTS.items():
        attrs = {"DEF": f"hanim_{name}", "name": name, "center": _vec(centers[name])}
        if parent is None:
            attrs["containerField"] = "skeleton"
        if name in motion.joint_names:
            j = motion.index(name)
            if name == top:
                attrs["translation"] = _vec(motion.root_positions_m[0] - motion.centers_m[0])
            elif motion.translated[j]:
                attrs["translation"] = _vec(motion.local_translations_m[0, j] - motion.offsets_m[j])
            attrs["rotation"] = _axis_angle(motion.local_R[0, j])
        joint = ET.SubElement(humanoid if parent is None else elements[parent], "HAnimJoint", attrs)
        elements[name] = joint
        seg_name = HANIM_LOA1_SEGMENTS[name]
        segment = _sub(joint, "HAnimSegment", DEF=f"hanim_{seg_name}", name=seg_name)
        segments.append(seg_name)
        if name in motion.joint_names:
            j = motion.index(name)
            for limb, (holder, R, origin, bottom, top_r, length, driven) in placements.items():
                if holder == j:
                    color = _LIMB_COLOR if driven else _EXTRA_LIMB_COLOR
                    _limb_geometry(segment, limb, R, origin, bottom, top_r, length, color)
            ball = _sub(segment, "Transform", translation=_vec(centers[name]))
            _sub(_shape(ball, _JOINT_COLOR), "Sphere", radius=_num(_JOINT_RADIUS_M))
    for name in HANIM_LOA1_PARENTS:
        _sub(humanoid, "HAnimJoint", USE=f"hanim_{name}", containerField="joints")
    for seg_name in segments:
        _sub(humanoid, "HAnimSegment", USE=f"hanim_{seg_name}", containerField="segments")

    if not static:
        _animate(scene, motion)
    tree = ET.ElementTree(root)
    ET.indent(tree, space="  ")
    return tree


def _animate(scene: ET.Element, motion: SkeletonMotion) -> None:
    """TimeSensor + one OrientationInterpolator per moving joint + the top joint's PositionInterpolator."""
    t = (motion.times_ns - motion.times_ns[0]).astype(float)
    duration_s = t[-1] / 1e9
    if duration_s <= 0:  # all stamps equal: play the frames at 30 per second
        t = np.arange(len(t), dtype=float)
        duration_s = max(len(t) - 1, 1) / 30.0
    keys = " ".join(_num(k) for k in t / t[-1])
    _sub(scene, "TimeSensor", DEF="hanim_clock", cycleInterval=_num(duration_s, 9), loop="true")
    routes = []
    for j, name in enumerate(motion.joint_names):
        R = motion.local_R[:, j]
        if j != 0 and motion.drives[j] is None and float(np.abs(R - np.eye(3)).max()) < 1e-7:
            continue  # a joint the model does not move keeps the identity rotation
        _sub(scene, "OrientationInterpolator", DEF=f"rot_{name}", key=keys,
             keyValue=", ".join(_axis_angle(r) for r in R))
        routes.append((f"rot_{name}", f"hanim_{name}", "rotation"))
    for j, name in enumerate(motion.joint_names):
        if j == 0:
            translation = motion.root_positions_m - motion.centers_m[0]
        elif motion.translated[j]:  # not rigid on its parent's segment (see skeleton.py)
            translation = motion.local_translations_m[:, j] - motion.offsets_m[j]
        else:
            continue
        _sub(scene, "PositionInterpolator", DEF=f"pos_{name}", key=keys,
             keyValue=", ".join(_vec(v) for v in translation))
        routes.append((f"pos_{name}", f"hanim_{name}", "translation"))
    for interpolator, joint, field in routes:
        _sub(scene, "ROUTE", fromNode="hanim_clock", fromField="fraction_changed", toNode=interpolator,
             toField="set_fraction")
        _sub(scene, "ROUTE", fromNode=interpolator, fromField="value_changed", toNode=joint, toField=f"set_{field}")


def write_hanim(seq: PoseSequence, path: str | os.PathLike[str], positions: list[int]) -> int:
    """Write frames `positions` (indices into `seq.frames`) as X3D; returns the number of frames written."""
    tree = hanim_document(seq, positions)
    with atomic_output(path, "wb") as out:
        tree.write(out, encoding="UTF-8", xml_declaration=True)
        out.write(b"\n")
    return len(positions)
