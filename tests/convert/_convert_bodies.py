"""Body models and pose files for the convert tests, built with the project's own pose writer.

Bodies follow docs/contracts.md: limb frames with +z along the limb from its proximal end, rest poses in
the body frame (x forward, y left, z up, floor between the feet), joints with anchors on both limbs.
Poses come from forward kinematics over the limb tree, so joint positions are exactly consistent.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from voodoo_cli.outputs.poses import PoseSequenceWriter, frame_record, make_header

DOWN = [0.0, 1.0, 0.0, 0.0]  # wxyz: pi about x, the limb's +z points down (arms and legs at rest)
IDENTITY = [1.0, 0.0, 0.0, 0.0]


def _limb(name, parent, origin, q_wxyz, length, bottom, top):
    return {
        "name": name,
        "parent": parent,
        "bottom_radii_m": list(bottom),
        "top_radii_m": list(top),
        "length_m": length,
        "rest_pose": {"position_m": list(origin), "orientation_wxyz": list(q_wxyz)},
    }


def _pose(limb) -> np.ndarray:
    w, x, y, z = limb["rest_pose"]["orientation_wxyz"]
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
    T[:3, 3] = limb["rest_pose"]["position_m"]
    return T


def _finish(name, limbs, hanim_joints, joint_names=None) -> dict:
    """Add the joints (anchor = the child's rest frame in the parent, identity on the child)."""
    by_name = {limb["name"]: limb for limb in limbs}
    joints = []
    for limb in limbs:
        if limb["parent"] is None:
            continue
        rel = np.linalg.inv(_pose(by_name[limb["parent"]])) @ _pose(limb)
        q = Rotation.from_matrix(rel[:3, :3]).as_quat()
        joints.append(
            {
                "name": (joint_names or {}).get(limb["name"], f"{limb['parent']}-{limb['name']}"),
                "parent_limb": limb["parent"],
                "child_limb": limb["name"],
                "half_axes_m": [0.0, 0.0],
                "weight": 1.0,
                "parent_anchor": {
                    "position_m": [round(float(v), 9) for v in rel[:3, 3]],
                    "orientation_wxyz": [float(q[3]), float(q[0]), float(q[1]), float(q[2])],
                },
                "child_anchor": {"position_m": [0.0, 0.0, 0.0], "orientation_wxyz": list(IDENTITY)},
            }
        )
    return {
        "format": "voodoo-body-model",
        "version": 1,
        "name": name,
        "limbs": limbs,
        "joints": joints,
        "hanim_joints": {k: {"limb": v[0], "position_m": list(v[1])} for k, v in hanim_joints.items()},
        "features": {},
    }


def human_body(*, hips_on_torso: bool = False) -> dict:
    """The 10-limb human of docs/contracts.md, sized like the H-Anim LOA 1 default figure."""
    limbs = [
        _limb("torso", None, (0, 0, 0.95), IDENTITY, 0.52, (0.11, 0.16), (0.11, 0.19)),
        _limb("head", "torso", (0, 0, 1.50), IDENTITY, 0.24, (0.09, 0.075), (0.09, 0.08)),
    ]
    for side, s in (("l", 1.0), ("r", -1.0)):
        arm, leg = f"{side}_upper_arm", f"{side}_upper_leg"
        limbs += [
            _limb(arm, "torso", (0, s * 0.20, 1.43), DOWN, 0.30, (0.05, 0.05), (0.04, 0.04)),
            _limb(f"{side}_lower_arm", arm, (0, s * 0.20, 1.13), DOWN, 0.27, (0.04, 0.04), (0.03, 0.03)),
            _limb(leg, "torso", (0, s * 0.095, 0.91), DOWN, 0.43, (0.08, 0.08), (0.06, 0.06)),
            _limb(f"{side}_lower_leg", leg, (0, s * 0.095, 0.48), DOWN, 0.42, (0.055, 0.055), (0.04, 0.04)),
        ]
    hj = {
        "humanoid_root": ("torso", (0, 0, 0)),
        "sacroiliac": ("torso", (0, 0, -0.03)),
        "vl5": ("torso", (0, 0, 0.10)),
        "skullbase": ("head", (0, 0, 0)),
    }
    for side, s in (("l", 1.0), ("r", -1.0)):
        hj[f"{side}_shoulder"] = (f"{side}_upper_arm", (0, 0, 0))
        hj[f"{side}_elbow"] = (f"{side}_lower_arm", (0, 0, 0))
        hj[f"{side}_radiocarpal"] = (f"{side}_lower_arm", (0, 0, 0.27))
        # The hip is on the torso here or at the thigh's proximal end: the exporters must not care.
        hj[f"{side}_hip"] = ("torso", (0, s * 0.095, -0.04)) if hips_on_torso else (f"{side}_upper_leg", (0, 0, 0))
        hj[f"{side}_knee"] = (f"{side}_lower_leg", (0, 0, 0))
        hj[f"{side}_talocrural"] = (f"{side}_lower_leg", (0, 0, 0.42))
    names = {
        f"{side}_{part}": f"{side}_{j}"
        for side in "lr"
        for part, j in (("upper_arm", "shoulder"), ("lower_arm", "elbow"), ("upper_leg", "hip"), ("lower_leg", "knee"))
    }
    names["head"] = "neck"
    return _finish("test-human", limbs, hj, names)


def arm_body() -> dict:
    """A 2-limb robot-like arm: l_shoulder, l_elbow, l_radiocarpal only."""
    limbs = [
        _limb("l_upper_arm", None, (0, 0.2, 1.43), DOWN, 0.30, (0.05, 0.05), (0.04, 0.04)),
        _limb("l_lower_arm", "l_upper_arm", (0, 0.2, 1.13), DOWN, 0.27, (0.04, 0.04), (0.03, 0.03)),
    ]
    hj = {
        "l_shoulder": ("l_upper_arm", (0, 0, 0)),
        "l_elbow": ("l_lower_arm", (0, 0, 0)),
        "l_radiocarpal": ("l_lower_arm", (0, 0, 0.27)),
    }
    return _finish("test-arm", limbs, hj)


def box_body() -> dict:
    """The human holding a box: an 11th limb on the left lower arm that no H-Anim joint names."""
    body = human_body()
    box = _limb("box", "l_lower_arm", (0.10, 0.20, 0.90), IDENTITY, 0.25, (0.15, 0.10), (0.15, 0.10))
    return _finish("test-human-box", [*body["limbs"], box], {k: (v["limb"], v["position_m"]) for k, v in
                                                          body["hanim_joints"].items()})


def _anchor(a: dict) -> np.ndarray:
    A = np.eye(4)
    w, x, y, z = a["orientation_wxyz"]
    A[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
    A[:3, 3] = a["position_m"]
    return A


def shipped_body(name: str = "default-human") -> dict:
    """A body model shipped in voodoo_cli/data/, as the JSON document a poses header embeds."""
    import json

    from voodoo_cli.model.io import load_body_model, shipped_body_path

    load_body_model(shipped_body_path(name))  # it must be a valid body for the tracker too
    return json.loads(shipped_body_path(name).read_text(encoding="utf-8"))


def pose_limbs(body: dict, local_R: dict[str, np.ndarray], root2fixed: np.ndarray) -> dict[str, np.ndarray]:
    """limb2fixed per limb: the root limb's rest pose moved by `root2fixed`, children turned at their joints.

    `local_R[limb]` (3, 3) turns a child limb about its joint, in its rest (anchor) frame; the root limb's
    entry turns it about its own origin.
    """
    limbs = {limb["name"]: limb for limb in body["limbs"]}
    anchors = {j["child_limb"]: j for j in body["joints"]}
    out: dict[str, np.ndarray] = {}

    def turn(R):
        T = np.eye(4)
        T[:3, :3] = R
        return T

    def place(name):
        limb = limbs[name]
        R = local_R.get(name, np.eye(3))
        if limb["parent"] is None:
            out[name] = root2fixed @ _pose(limb) @ turn(R)
        else:
            if limb["parent"] not in out:
                place(limb["parent"])
            A_parent = _anchor(anchors[name]["parent_anchor"])
            A_child = _anchor(anchors[name]["child_anchor"])
            out[name] = out[limb["parent"]] @ A_parent @ turn(R) @ np.linalg.inv(A_child)

    for name in limbs:
        if name not in out:
            place(name)
    return out


def joints_of(body: dict, limb2fixed: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {
        k: (limb2fixed[v["limb"]] @ np.append(v["position_m"], 1.0))[:3] for k, v in body["hanim_joints"].items()
    }


def random_motion(body: dict, n_frames: int, seed: int, *, amplitude_rad: float = 0.6) -> list[dict]:
    """Seeded smooth local rotations per limb for `n_frames` (a dict limb -> (3, 3) per frame)."""
    rng = np.random.default_rng(seed)
    limbs = [limb["name"] for limb in body["limbs"]]
    phases = rng.uniform(0, 2 * np.pi, (len(limbs), 3))
    amps = rng.uniform(0.2, 1.0, (len(limbs), 3)) * amplitude_rad
    out = []
    for i in range(n_frames):
        t = i / max(n_frames - 1, 1) * 2 * np.pi
        rv = amps * np.sin(t + phases)
        # The root limb only sways a little: the person stays upright and faces one way on average.
        root = [k for k, limb in enumerate(body["limbs"]) if limb["parent"] is None]
        rv[root] *= 0.25
        out.append({name: Rotation.from_rotvec(rv[k]).as_matrix() for k, name in enumerate(limbs)})
    return out


def person2fixed(yaw_rad: float = np.pi, position=(2.0, 0.5, 0.0)) -> np.ndarray:
    """Where the person's body frame stands in base_link: 2 m ahead, facing the robot (yaw pi)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", yaw_rad).as_matrix()
    T[:3, 3] = position
    return T


def _shapes(body: dict) -> dict:
    return {
        limb["name"]: (np.array(limb["bottom_radii_m"]), np.array(limb["top_radii_m"]), limb["length_m"])
        for limb in body["limbs"]
    }


def scaled_limb(body: dict, limb: str, scale: float) -> dict:
    """A copy of `body` with `limb` `scale` times as long (its children and joints on it move with it)."""
    import copy

    out = copy.deepcopy(body)
    for entry in out["limbs"]:
        if entry["name"] == limb:
            entry["length_m"] *= scale
    for joint in out["joints"]:
        if joint["parent_limb"] == limb:
            joint["parent_anchor"]["position_m"] = [v * scale for v in joint["parent_anchor"]["position_m"]]
    for point in out["hanim_joints"].values():
        if point["limb"] == limb:
            point["position_m"] = [v * scale for v in point["position_m"]]
    return out


def write_poses(
    path: Path,
    body: dict,
    limb_frames: list[dict[str, np.ndarray]],
    *,
    frame_id: str = "base_link",
    t0_ns: int = 1_700_000_000_000_000_000,
    dt_ns: int = 66_666_667,
    statuses: list[str] | None = None,
    shapes: list[dict] | None = None,
    frame_bodies: list[dict] | None = None,
) -> Path:
    """A poses file with one frame per entry of `limb_frames` (limb -> limb2fixed).

    `frame_bodies` (one per frame) give each frame's sizes and joint points (shape calibration); the header
    keeps `body`.
    """
    header = make_header(
        source_log="sample_logs/test.mcap",
        frame_id=frame_id,
        body_model=body,
        tracker_settings={},
        joint_names=list(body["hanim_joints"]),
        sensors={"tof": "/tof/points"},
    )
    base_shapes = _shapes(body)
    with PoseSequenceWriter(path, header) as w:
        for i, l2f in enumerate(limb_frames):
            w.write(
                frame_record(
                    t_ns=t0_ns + i * dt_ns,
                    frame=i,
                    status=(statuses or ["tracking"] * len(limb_frames))[i],
                    icp_steps=3,
                    residual_m=0.01,
                    inlier_ratio=0.9,
                    measurements={"tof": 1000},
                    limb2fixed=l2f,
                    shapes=(shapes[i] if shapes else base_shapes) if not frame_bodies else _shapes(frame_bodies[i]),
                    joints_xyz=joints_of(frame_bodies[i] if frame_bodies else body, l2f),
                )
            )
    return path


def motion_file(path: Path, body: dict | None = None, *, n_frames: int = 12, seed: int = 7,
                fixed2other: np.ndarray | None = None, frame_id: str = "base_link",
                upright_start: bool = False) -> Path:
    """A seeded moving-body poses file (optionally re-expressed in another fixed frame).

    `upright_start`: the root limb is exactly in its rest orientation in frame 0 (the person stands upright).
    """
    body = body or human_body()
    root2fixed = person2fixed()
    frames = []
    for k, local in enumerate(random_motion(body, n_frames, seed)):
        if upright_start and k == 0:
            for limb in body["limbs"]:
                if limb["parent"] is None:
                    local[limb["name"]] = np.eye(3)
        walk = root2fixed.copy()
        walk[:3, 3] += [-0.03 * k, 0.01 * k, 0.0]  # walks slowly towards the robot
        l2f = pose_limbs(body, local, walk)
        if fixed2other is not None:
            l2f = {n: fixed2other @ T for n, T in l2f.items()}
        frames.append(l2f)
    return write_poses(path, body, frames, frame_id=frame_id)
