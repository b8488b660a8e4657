"""Builders for the evaluation and render tests: pose sequences, truth files and tiny RGB-D logs.

Poses are written through the project's own writer (voodoo_cli.outputs.poses), so the tests read
what `voodoo track` would write. Limbs are sticks between joints (a cylinder from one joint to the
next), enough to draw and to check where the drawing lands.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from voodoo_cli.outputs.poses import PoseSequenceWriter, frame_record, make_header

# A standing person in a camera optical frame (+x right, +y down, +z ahead), 3 m in front.
STANDING = {
    "humanoid_root": (0.0, 0.0, 3.0),
    "vl5": (0.0, -0.35, 3.0),
    "skullbase": (0.0, -0.6, 3.0),
    "l_shoulder": (-0.2, -0.5, 3.0),
    "l_elbow": (-0.45, -0.5, 3.0),
    "l_radiocarpal": (-0.7, -0.5, 3.0),
    "r_shoulder": (0.2, -0.5, 3.0),
    "r_elbow": (0.45, -0.5, 3.0),
    "r_radiocarpal": (0.7, -0.5, 3.0),
    "l_hip": (-0.1, 0.05, 3.0),
    "l_knee": (-0.1, 0.5, 3.0),
    "l_talocrural": (-0.1, 0.9, 3.0),
    "r_hip": (0.1, 0.05, 3.0),
    "r_knee": (0.1, 0.5, 3.0),
    "r_talocrural": (0.1, 0.9, 3.0),
}
JOINT_NAMES = list(STANDING)
STICKS = {  # limb -> (proximal joint, distal joint, radius m)
    "torso": ("humanoid_root", "vl5", 0.14),
    "head": ("skullbase", None, 0.09),
    "l_upper_arm": ("l_shoulder", "l_elbow", 0.05),
    "l_lower_arm": ("l_elbow", "l_radiocarpal", 0.04),
    "r_upper_arm": ("r_shoulder", "r_elbow", 0.05),
    "r_lower_arm": ("r_elbow", "r_radiocarpal", 0.04),
    "l_upper_leg": ("l_hip", "l_knee", 0.07),
    "l_lower_leg": ("l_knee", "l_talocrural", 0.05),
    "r_upper_leg": ("r_hip", "r_knee", 0.07),
    "r_lower_leg": ("r_knee", "r_talocrural", 0.05),
}
BODY_MODEL = {
    "format": "voodoo-body-model",
    "version": 1,
    "name": "test-sticks",
    "limbs": [{"name": n} for n in STICKS],
    "joints": [],
    "features": {"face": {"limb": "head", "position_m": [0.0, 0.0, 0.1]}},
}


def _frame_toward(direction: np.ndarray) -> np.ndarray:
    """A rotation whose z axis is `direction` (unit)."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def stick_limbs(joints: dict[str, tuple[float, float, float]]):
    """(limb2fixed, shapes) of the stick body for a joints map."""
    limb2fixed, shapes = {}, {}
    for name, (a, b, radius) in STICKS.items():
        start = np.asarray(joints[a], dtype=float)
        end = start + np.array([0.0, -0.22, 0.0]) if b is None else np.asarray(joints[b], dtype=float)
        T = np.eye(4)
        T[:3, :3] = _frame_toward(end - start)
        T[:3, 3] = start
        limb2fixed[name] = T
        shapes[name] = (np.array([radius, radius]), np.array([radius, radius]), float(np.linalg.norm(end - start)))
    return limb2fixed, shapes


def write_poses(
    path: Path,
    stamps_ns: list[int],
    joints_per_frame: list[dict[str, tuple[float, float, float]]],
    *,
    frame_id: str = "base_link",
    statuses: list[str] | None = None,
    joint_names: list[str] | None = None,
) -> Path:
    names = joint_names or list(joints_per_frame[0])
    header = make_header(
        source_log="test.mcap", frame_id=frame_id, body_model=BODY_MODEL, tracker_settings={}, joint_names=names
    )
    with PoseSequenceWriter(path, header) as writer:
        for i, (t, joints) in enumerate(zip(stamps_ns, joints_per_frame)):
            limb2fixed, shapes = stick_limbs({**STANDING, **joints})
            writer.write(
                frame_record(
                    t_ns=t, frame=i, status=(statuses or ["tracking"] * len(stamps_ns))[i], icp_steps=2,
                    residual_m=0.01, inlier_ratio=0.9, measurements={"tof": 100}, limb2fixed=limb2fixed,
                    shapes=shapes, joints_xyz={k: np.asarray(v) for k, v in joints.items()},
                )
            )  # fmt: skip
    return path


def truth_objects(stamps_ns, joints_per_frame, frame_id="base_link"):
    return [
        {"timestamp_ns": int(t), "frame_id": frame_id, "joints": {k: list(map(float, v)) for k, v in j.items()},
         "subject": {"height_m": 1.75, "girth_scale": 1.0, "motion": "test"}}
        for t, j in zip(stamps_ns, joints_per_frame)
    ]  # fmt: skip


def write_truth_jsonl(path: Path, objects) -> Path:
    path.write_text("".join(json.dumps(o) + "\n" for o in objects))
    return path


def write_truth_log(path: Path, objects, *, topic: str = "/voodoo/ground_truth") -> Path:
    """An MCAP with only the truth channel (json), as `voodoo simulate` writes it."""
    from mcap.writer import Writer

    with open(path, "wb") as handle:
        writer = Writer(handle)
        writer.start(profile="", library="voodoo-tests")
        schema = writer.register_schema(name="voodoo.GroundTruth", encoding="jsonschema", data=b"{}")
        channel = writer.register_channel(topic=topic, message_encoding="json", schema_id=schema)
        for obj in objects:
            t = int(obj["timestamp_ns"])
            writer.add_message(channel, log_time=t, publish_time=t, data=json.dumps(obj).encode())
        writer.finish()
    return path


K_TEST = np.array([[200.0, 0.0, 160.0], [0.0, 200.0, 120.0], [0.0, 0.0, 1.0]])
SIZE = (320, 240)  # width, height


def background_rgb(seed: int = 0) -> np.ndarray:
    """A textured image (a gradient and noise): drawing anywhere changes pixels."""
    rng = np.random.default_rng(seed)
    w, h = SIZE
    base = np.zeros((h, w, 3), np.uint8)
    base[..., 0] = np.linspace(20, 120, w, dtype=np.uint8)[None, :]
    base[..., 1] = np.linspace(30, 90, h, dtype=np.uint8)[:, None]
    base[..., 2] = rng.integers(40, 60, (h, w), dtype=np.uint8)
    return base


def write_rgbd_log(path: Path, stamps_ns: list[int], *, frame_id: str = "camera_optical", depth_m: float = 3.0) -> Path:
    """A ROS 2 log: CameraInfo + rgb8 Image + 32FC1 depth Image (registered, same frame_id), no TF."""
    from mcap_ros2.writer import Writer

    from voodoo_cli.ingest.msgdefs import ros2_msgdef

    w, h = SIZE
    depth = np.full((h, w), np.float32(depth_m + 1.0))  # a wall behind the person
    depth[60:220, 120:200] = np.float32(depth_m)
    with open(path, "wb") as handle:
        writer = Writer(handle)
        info_schema = writer.register_msgdef("sensor_msgs/msg/CameraInfo", ros2_msgdef("sensor_msgs/msg/CameraInfo"))
        image_schema = writer.register_msgdef("sensor_msgs/msg/Image", ros2_msgdef("sensor_msgs/msg/Image"))
        for i, t in enumerate(stamps_ns):
            header = {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": frame_id}
            info = {
                "header": header, "height": h, "width": w, "distortion_model": "plumb_bob", "d": [0.0] * 5,
                "k": K_TEST.ravel().tolist(), "r": np.eye(3).ravel().tolist(),
                "p": np.hstack([K_TEST, np.zeros((3, 1))]).ravel().tolist(), "binning_x": 0, "binning_y": 0,
                "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
            }  # fmt: skip
            writer.write_message("/camera/rgb/camera_info", info_schema, info, log_time=t, publish_time=t)
            rgb = background_rgb(i)
            writer.write_message(
                "/camera/rgb/image_raw", image_schema,
                {"header": header, "height": h, "width": w, "encoding": "rgb8", "is_bigendian": 0, "step": 3 * w,
                 "data": rgb.tobytes()},
                log_time=t, publish_time=t,
            )  # fmt: skip
            writer.write_message(
                "/camera/depth_registered/image", image_schema,
                {"header": header, "height": h, "width": w, "encoding": "32FC1", "is_bigendian": 0, "step": 4 * w,
                 "data": depth.astype("<f4").tobytes()},
                log_time=t, publish_time=t,
            )  # fmt: skip
        writer.finish()
    return path


def project(xyz, K=K_TEST) -> tuple[int, int]:
    """Pixel (u, v) of an optical-frame point (no distortion)."""
    x, y, z = xyz
    return round(K[0, 0] * x / z + K[0, 2]), round(K[1, 1] * y / z + K[1, 2])
