"""TUM trajectory and joint CSV exports, read back with numpy and pandas."""

from __future__ import annotations

import numpy as np
import pandas as pd
from _convert_bodies import arm_body, motion_file, shipped_body, write_poses
from scipy.spatial.transform import Rotation

from voodoo_cli.outputs.poses import read_pose_sequence
from voodoo_cli.outputs.tables import CSV_COLUMNS, seconds_text, write_joints_csv, write_tum


def test_seconds_text_is_exact():
    assert seconds_text(1_700_000_000_066_666_667) == "1700000000.066666667"
    assert seconds_text(5) == "0.000000005"
    assert seconds_text(-1_500_000_000) == "-1.500000000"


def test_tum_is_the_root_trajectory(tmp_path):
    seq = read_pose_sequence(motion_file(tmp_path / "m.poses.jsonl", shipped_body(), n_frames=6))
    assert write_tum(seq, tmp_path / "m.tum", list(range(6))) == 6
    text = (tmp_path / "m.tum").read_text()
    rows = [line.split() for line in text.splitlines() if not line.startswith("#")]
    assert [r[0] for r in rows] == [seconds_text(f.t_ns) for f in seq.frames]
    data = np.loadtxt(tmp_path / "m.tum", comments="#")
    assert data.shape == (6, 8)
    for row, f in zip(data, seq.frames):
        np.testing.assert_allclose(row[1:4], f.joints_xyz["humanoid_root"], atol=1e-6)
        R = Rotation.from_quat(row[4:8]).as_matrix()  # TUM: qx qy qz qw
        np.testing.assert_allclose(R, f.limb2fixed["torso"][:3, :3], atol=1e-5)
        assert abs(np.linalg.norm(row[4:8]) - 1) < 1e-6


def test_tum_without_a_root_joint_uses_the_root_limb(tmp_path):
    seq = read_pose_sequence(motion_file(tmp_path / "a.poses.jsonl", arm_body(), n_frames=3))
    write_tum(seq, tmp_path / "a.tum", [0, 1, 2])
    data = np.loadtxt(tmp_path / "a.tum")
    np.testing.assert_allclose(data[:, 1:4], [f.limb2fixed["l_upper_arm"][:3, 3] for f in seq.frames], atol=1e-6)


def test_joint_csv(tmp_path):
    body = shipped_body()
    seq = read_pose_sequence(motion_file(tmp_path / "m.poses.jsonl", body, n_frames=4))
    assert write_joints_csv(seq, tmp_path / "m.csv", [1, 3]) == 2 * 16
    table = pd.read_csv(tmp_path / "m.csv")
    assert tuple(table.columns) == CSV_COLUMNS
    assert list(table["frame"].unique()) == [1, 3]
    assert list(table["joint"][:16]) == seq.joint_names
    assert (table["t_ns"] == seq.frames[3].t_ns).sum() == 16 and table["t_ns"].dtype == np.int64
    row = table[(table.frame == 3) & (table.joint == "l_elbow")].iloc[0]
    np.testing.assert_allclose(row[["x_m", "y_m", "z_m"]].astype(float), seq.frames[3].joints_xyz["l_elbow"],
                               atol=1e-6)


def test_csv_keeps_the_status(tmp_path):
    from _convert_bodies import human_body, pose_limbs

    body = human_body()
    limbs = [pose_limbs(body, {}, np.eye(4))] * 3
    seq = read_pose_sequence(write_poses(tmp_path / "s.poses.jsonl", body, limbs,
                                         statuses=["tracking", "lost", "reinitialised"]))
    write_joints_csv(seq, tmp_path / "s.csv", [0, 1, 2])
    table = pd.read_csv(tmp_path / "s.csv")
    assert list(table.groupby("frame")["status"].first()) == ["tracking", "lost", "reinitialised"]
