"""BVH export, re-read by an independent reader (bvhio from PyPI): joint positions within 1 mm."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from _convert_bodies import (
    arm_body,
    box_body,
    human_body,
    motion_file,
    pose_limbs,
    random_motion,
    scaled_limb,
    shipped_body,
    write_poses,
)

from voodoo_cli.outputs.bvh import euler_zxy_deg, write_bvh
from voodoo_cli.outputs.poses import read_pose_sequence

with warnings.catch_warnings():
    warnings.simplefilter("ignore", PendingDeprecationWarning)  # bvhio's `import glm`
    import bvhio

SHARED_BVH = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "bvh"


def _bvhio_positions(path: Path, n_frames: int) -> dict[str, np.ndarray]:
    """World positions of every joint per frame, as bvhio computes them: name -> (F, 3)."""
    root = bvhio.readAsHierarchy(str(path))
    out: dict[str, list] = {}
    for i in range(n_frames):
        root.loadPose(i)
        for joint, _, _ in root.layout():
            out.setdefault(joint.Name, []).append(np.array(joint.PositionWorld, dtype=float))
    return {k: np.array(v) for k, v in out.items()}


@pytest.mark.parametrize(
    "make_body",
    [shipped_body, human_body, arm_body, box_body, lambda: shipped_body("arm-fig5"),
     lambda: shipped_body("human-with-box")],
    ids=["default-human", "test-human", "arm", "box", "arm-fig5", "human-with-box"],
)
def test_bvhio_reads_back_the_tracked_joints_within_1mm(tmp_path, make_body):
    seq = read_pose_sequence(motion_file(tmp_path / "m.poses.jsonl", make_body(), n_frames=20, seed=5))
    motion = write_bvh(seq, tmp_path / "m.bvh", list(range(20)))
    got = _bvhio_positions(tmp_path / "m.bvh", 20)
    W = motion.fixed2hanim
    compared = 0
    for name in seq.joint_names:
        if name not in motion.joint_names:
            continue
        expected = np.array([W[:3, :3] @ f.joints_xyz[name] + W[:3, 3] for f in seq.frames])
        err = np.linalg.norm(got[name] - expected, axis=1).max()
        assert err < 1e-3, f"{name}: {err * 1000:.3f} mm"
        compared += 1
    assert compared == len(motion.joint_names)


def test_sizes_calibrated_during_the_run_still_reproduce_the_joints(tmp_path):
    """The upper arm grows 6% from frame 5 on (shape calibration): the elbow and wrist get position channels."""
    body = shipped_body()
    grown = scaled_limb(body, "l_upper_arm", 1.06)
    person = np.eye(4)
    frame_bodies = [body if i < 5 else grown for i in range(12)]
    limbs = [pose_limbs(b, local, person) for b, local in zip(frame_bodies, random_motion(body, 12, seed=9))]
    seq = read_pose_sequence(write_poses(tmp_path / "c.poses.jsonl", body, limbs, frame_bodies=frame_bodies))
    motion = write_bvh(seq, tmp_path / "c.bvh", list(range(12)))
    assert motion.translated[motion.index("l_elbow")] and not motion.translated[motion.index("r_elbow")]
    got = _bvhio_positions(tmp_path / "c.bvh", 12)
    W = motion.fixed2hanim
    for name in motion.joint_names:
        expected = np.array([W[:3, :3] @ f.joints_xyz[name] + W[:3, 3] for f in seq.frames])
        assert np.linalg.norm(got[name] - expected, axis=1).max() < 1e-3, name


def test_bvh_layout(tmp_path):
    seq = read_pose_sequence(motion_file(tmp_path / "m.poses.jsonl", shipped_body(), n_frames=4))
    write_bvh(seq, tmp_path / "m.bvh", [0, 1, 2, 3])
    text = (tmp_path / "m.bvh").read_text()
    lines = text.splitlines()
    assert lines[0] == "HIERARCHY" and lines[1] == "ROOT humanoid_root"
    assert "MOTION" in lines and "Frames: 4" in lines
    assert "Frame Time: 0.066666667" in lines  # the stamps' 15 Hz
    channels = sum(int(line.split()[1]) for line in lines if line.strip().startswith("CHANNELS"))
    motion_rows = lines[lines.index("MOTION") + 3:]
    assert len(motion_rows) == 4 and all(len(r.split()) == channels for r in motion_rows)
    # Leaves end in End Sites; the root carries position and rotation channels.
    assert text.count("End Site") == 5  # two ankles, two wrists, the skull
    assert not (tmp_path / "m.bvh.partial").exists()


def test_single_frame_bvh(tmp_path):
    seq = read_pose_sequence(motion_file(tmp_path / "m.poses.jsonl", arm_body(), n_frames=3))
    write_bvh(seq, tmp_path / "one.bvh", [2])
    got = _bvhio_positions(tmp_path / "one.bvh", 1)
    assert set(got) >= {"l_shoulder", "l_elbow", "l_radiocarpal"}
    assert "Frame Time: 0.033333333" in (tmp_path / "one.bvh").read_text()


def test_euler_channels_compose_back_and_never_jump():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(0)
    # A joint spinning steadily about a tilted axis: angles pass +-180 and must unwrap.
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    R = Rotation.from_rotvec(np.outer(np.linspace(0, 4 * np.pi, 200), axis)).as_matrix()
    zxy = euler_zxy_deg(R)
    back = Rotation.from_euler("ZXY", zxy, degrees=True).as_matrix()
    np.testing.assert_allclose(back, R, atol=1e-9)
    assert np.abs(np.diff(zxy, axis=0)).max() < 30


@pytest.mark.skipif(not SHARED_BVH.is_dir(), reason="../shared/data/bvh (third-party BVH files) is absent")
def test_the_reader_used_here_agrees_with_a_real_mocap_file():
    """bvhio on the CMU walk: the thigh offset (7.3 units, 0.41 m) comes back as the hip-knee distance."""
    got = _bvhio_positions(SHARED_BVH / "cmu_131_01_walk.bvh", 1)
    thigh_units = np.linalg.norm(got["LeftKnee"][0] - got["LeftHip"][0])
    assert thigh_units * 0.056444 == pytest.approx(0.41, abs=0.005)
