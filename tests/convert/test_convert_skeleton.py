"""The shared skeleton of the H-Anim and BVH exports: tree, H-Anim frame, rotations, forward kinematics."""

from __future__ import annotations

import numpy as np
import pytest
from _convert_bodies import (
    arm_body,
    box_body,
    human_body,
    motion_file,
    pose_limbs,
    shipped_body,
    write_poses,
)
from scipy.spatial.transform import Rotation

from voodoo_cli.errors import InputError
from voodoo_cli.outputs.poses import read_pose_sequence
from voodoo_cli.outputs.skeleton import (
    HANIM_LOA1_PARENTS,
    forward_kinematics,
    select_frames,
    skeleton_motion,
)

BODIES = {
    "test-human": human_body,
    "hips-on-torso": lambda: human_body(hips_on_torso=True),
    "arm": arm_body,
    "box": box_body,
    "default-human": shipped_body,
    "arm-fig5": lambda: shipped_body("arm-fig5"),
    "human-with-box": lambda: shipped_body("human-with-box"),
}


@pytest.mark.parametrize("body", sorted(BODIES))
@pytest.mark.parametrize("seed", [1, 2])
def test_forward_kinematics_reproduces_the_tracked_joints(tmp_path, body, seed):
    seq = read_pose_sequence(motion_file(tmp_path / "m.poses.jsonl", BODIES[body](), n_frames=15, seed=seed))
    motion = skeleton_motion(seq)
    fk = forward_kinematics(motion)
    # The poses file rounds to 1 um; FK through 2-5 joints stays within a few um.
    assert np.abs(fk - motion.joints_hanim_m).max() < 2e-5
    # Joint positions in the H-Anim frame are the file's positions moved rigidly.
    W = motion.fixed2hanim
    for i, f in enumerate(seq.frames):
        for j, name in enumerate(motion.joint_names):
            if name in f.joints_xyz:
                np.testing.assert_allclose(motion.joints_hanim_m[i, j], W[:3, :3] @ f.joints_xyz[name] + W[:3, 3],
                                           atol=1e-12)
    np.testing.assert_allclose(W[:3, :3] @ W[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(W[:3, :3]) == pytest.approx(1.0)


def test_the_default_body_turns_limbs_at_their_proximal_joints(tmp_path):
    seq = read_pose_sequence(motion_file(tmp_path / "m.poses.jsonl", shipped_body(), n_frames=4))
    motion = skeleton_motion(seq)
    drives = dict(zip(motion.joint_names, motion.drives))
    assert drives["humanoid_root"] == "torso"
    assert drives["l_shoulder"] == "l_upper_arm" and drives["r_elbow"] == "r_lower_arm"
    assert drives["l_hip"] == "l_upper_leg" and drives["r_knee"] == "r_lower_leg"
    # End joints and the spine joints on the torso turn nothing: identity relative to their parent.
    for name in ("sacroiliac", "vl5", "l_radiocarpal", "r_talocrural"):
        assert drives[name] is None
        np.testing.assert_allclose(motion.local_R[:, motion.index(name)], np.broadcast_to(np.eye(3), (4, 3, 3)),
                                   atol=1e-6)
    # The skullbase sits on the head above the neck pivot: it carries the head and is animated in position.
    assert motion.segment_of_limb["head"] == motion.index("skullbase")
    assert motion.translated[motion.index("skullbase")]
    assert motion.parents[motion.index("skullbase")] == motion.index("vl5")


def test_the_tree_follows_hanim_and_skips_missing_joints(tmp_path):
    seq = read_pose_sequence(motion_file(tmp_path / "m.poses.jsonl", arm_body(), n_frames=3))
    motion = skeleton_motion(seq)
    assert motion.joint_names == ("l_shoulder", "l_elbow", "l_radiocarpal")
    assert motion.parents == (-1, 0, 1)
    assert not motion.synthetic_root


def test_several_top_joints_get_a_synthetic_root(tmp_path):
    body = human_body()
    for name in ("humanoid_root", "sacroiliac", "vl5"):
        del body["hanim_joints"][name]
    seq = read_pose_sequence(motion_file(tmp_path / "m.poses.jsonl", body, n_frames=6))
    motion = skeleton_motion(seq)
    assert motion.synthetic_root and motion.joint_names[0] == "humanoid_root"
    assert {motion.joint_names[c] for c in motion.children(0)} == {"l_hip", "r_hip", "skullbase", "l_shoulder",
                                                                   "r_shoulder"}
    assert np.abs(forward_kinematics(motion) - motion.joints_hanim_m).max() < 2e-5


def _hanim_axes(motion, frame=0):
    j = {n: motion.joints_hanim_m[frame, i] for i, n in enumerate(motion.joint_names)}
    return j


@pytest.mark.parametrize("yaw", [0.0, np.pi, 2.0])
def test_hanim_frame_is_y_up_z_facing_x_left(tmp_path, yaw):
    """A person standing in base_link (z up), facing anywhere: +Y up, +Z the facing, +X their left."""
    body = human_body()
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", yaw).as_matrix()
    T[:3, 3] = [2.0, -1.0, 0.0]
    limbs = pose_limbs(body, {}, T)
    seq = read_pose_sequence(write_poses(tmp_path / "s.poses.jsonl", body, [limbs]))
    motion = skeleton_motion(seq)
    j = _hanim_axes(motion)
    assert j["skullbase"][1] > j["humanoid_root"][1] > j["l_knee"][1] > 0.3  # up
    assert j["l_shoulder"][0] > 0.15 and j["r_shoulder"][0] < -0.15  # left is +X
    np.testing.assert_allclose(j["humanoid_root"], [0.0, 0.95, 0.0], atol=1e-6)  # on the floor below the root
    # Facing +Z: the body's forward (rest +x) maps to +Z.
    torso_R = motion.global_R[0, motion.index("humanoid_root")]
    np.testing.assert_allclose(torso_R, np.eye(3), atol=1e-6)  # the rest pose is H-Anim's zero pose


def test_hanim_frame_from_a_camera_optical_frame(tmp_path):
    """The same motion logged in a tilted camera's optical frame gives the same H-Anim skeleton."""
    body = human_body()
    optical2base = np.eye(4)
    # Optical axes (x right, y down, z ahead) in base_link, camera 1.2 m up, looking ahead and 20 deg down.
    look = Rotation.from_euler("y", np.radians(20)).as_matrix()
    optical2base[:3, :3] = look @ np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=float)
    optical2base[:3, 3] = [0.0, 0.0, 1.2]
    base2optical = np.linalg.inv(optical2base)
    a = read_pose_sequence(motion_file(tmp_path / "a.poses.jsonl", body, n_frames=8, seed=3, upright_start=True))
    b = read_pose_sequence(motion_file(tmp_path / "b.poses.jsonl", body, n_frames=8, seed=3, upright_start=True,
                                       fixed2other=base2optical, frame_id="head_rgbd_sensor_rgb_frame"))
    ma, mb = skeleton_motion(a), skeleton_motion(b)
    # base_link snaps "up" to +z; the tilted camera uses the torso's axis, which is the same when upright.
    assert np.abs(ma.joints_hanim_m - mb.joints_hanim_m).max() < 1e-5
    assert np.abs(ma.offsets_m - mb.offsets_m).max() < 1e-5
    np.testing.assert_allclose(ma.local_R, mb.local_R, atol=1e-5)


def test_select_frames(tmp_path):
    seq = read_pose_sequence(motion_file(tmp_path / "m.poses.jsonl", arm_body(), n_frames=5))
    assert select_frames(seq, None) == [0, 1, 2, 3, 4]
    assert select_frames(seq, 3) == [3]
    with pytest.raises(InputError, match=r"has no frame 9 \(frames 0\.\.4\)"):
        select_frames(seq, 9)


def test_loa1_tree_is_the_hanim_2_tree():
    assert len(HANIM_LOA1_PARENTS) == 18
    assert HANIM_LOA1_PARENTS["skullbase"] == "vl5" and HANIM_LOA1_PARENTS["l_shoulder"] == "vl5"
    assert HANIM_LOA1_PARENTS["l_metatarsophalangeal_2"] == "l_talocrural"
    order = list(HANIM_LOA1_PARENTS)
    assert all(p is None or order.index(p) < order.index(n) for n, p in HANIM_LOA1_PARENTS.items())
