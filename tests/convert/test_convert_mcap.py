"""Foxglove MCAP export, decoded back with mcap's protobuf decoder."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from _convert_bodies import human_body, motion_file, pose_limbs, shipped_body, write_poses
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from voodoo_cli.errors import InputError
from voodoo_cli.outputs.foxglove_mcap import (
    BODY_TOPIC,
    POINTS_TOPIC,
    TF_TOPIC,
    cylinder_fields,
    limb_frame_id,
    write_mcap,
)
from voodoo_cli.outputs.poses import read_pose_sequence

REAL_LOG = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real" / "tue_hero_rgbd_person.mcap"


def _decoded(path: Path) -> list[tuple[str, str, int, object]]:
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        return [(ch.topic, sc.name, msg.log_time, dec) for sc, ch, msg, dec in reader.iter_decoded_messages()]


def _quat_wxyz_matrix(q) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()


def test_scene_update_and_transforms_match_the_poses(tmp_path):
    body = shipped_body()
    seq = read_pose_sequence(motion_file(tmp_path / "m.poses.jsonl", body, n_frames=5))
    summary = write_mcap(seq, tmp_path / "m.mcap", list(range(5)))
    assert summary.frames == 5 and summary.point_clouds == 0
    messages = _decoded(tmp_path / "m.mcap")
    topics = {(t, s) for t, s, _, _ in messages}
    assert topics == {(BODY_TOPIC, "foxglove.SceneUpdate"), (TF_TOPIC, "foxglove.FrameTransforms")}
    scenes = [(t_ns, m) for t, _, t_ns, m in messages if t == BODY_TOPIC]
    assert [t for t, _ in scenes] == [f.t_ns for f in seq.frames]
    for (t_ns, scene), frame in zip(scenes, seq.frames):
        (entity,) = scene.entities
        assert entity.frame_id == "base_link" and entity.id == "voodoo_body"
        assert entity.timestamp.seconds * 10**9 + entity.timestamp.nanos == t_ns
        assert len(entity.cylinders) == len(body["limbs"]) and len(entity.spheres) == len(seq.joint_names)
        for cyl, (name, T) in zip(entity.cylinders, frame.limb2fixed.items()):
            shape = frame.record["limbs"][name]
            length = shape["length_m"]
            # Centred half-way up the limb axis, axis along the limb's +z.
            centre = T[:3, 3] + T[:3, 2] * length / 2
            np.testing.assert_allclose([cyl.pose.position.x, cyl.pose.position.y, cyl.pose.position.z], centre,
                                       atol=1e-9)
            np.testing.assert_allclose(_quat_wxyz_matrix(cyl.pose.orientation), T[:3, :3], atol=1e-9)
            a0, b0 = shape["bottom_radii_m"]
            a1, b1 = shape["top_radii_m"]
            assert cyl.size.z == pytest.approx(length)
            assert cyl.size.x == pytest.approx(2 * max(a0, a1)) and cyl.size.y == pytest.approx(2 * max(b0, b1))
            # One scale per end for both half-axes: the mean of the two ratios (exact for similar ellipses).
            assert cyl.bottom_scale == pytest.approx((a0 / max(a0, a1) + b0 / max(b0, b1)) / 2)
            assert cyl.top_scale == pytest.approx((a1 / max(a0, a1) + b1 / max(b0, b1)) / 2)
        centres = [[s.pose.position.x, s.pose.position.y, s.pose.position.z] for s in entity.spheres]
        np.testing.assert_allclose(centres, [frame.joints_xyz[n] for n in seq.joint_names], atol=1e-9)
        assert len(entity.lines[0].points) == 2 * (len(seq.joint_names) - 1)  # one bone per non-root joint
    tfs = [m for t, _, _, m in messages if t == TF_TOPIC]
    for tf, frame in zip(tfs, seq.frames):
        assert [x.child_frame_id for x in tf.transforms] == [limb_frame_id(n) for n in frame.limb2fixed]
        assert {x.parent_frame_id for x in tf.transforms} == {"base_link"}
        for x, T in zip(tf.transforms, frame.limb2fixed.values()):
            np.testing.assert_allclose([x.translation.x, x.translation.y, x.translation.z], T[:3, 3], atol=1e-9)
            np.testing.assert_allclose(_quat_wxyz_matrix(x.rotation), T[:3, :3], atol=1e-9)


def test_cylinder_fields_for_the_degenerate_cylinder():
    size, bottom, top = cylinder_fields(np.array([0.10, 0.05]), np.array([0.05, 0.025]), 0.4)
    assert size == (0.2, 0.1, 0.4) and bottom == 1.0 and top == 0.5
    size, bottom, top = cylinder_fields(np.array([0.04, 0.04]), np.array([0.08, 0.08]), 0.3)
    assert size == (0.16, 0.16, 0.3) and bottom == 0.5 and top == 1.0


def test_lost_frames_are_drawn_in_another_colour(tmp_path):
    body = human_body()
    limbs = [pose_limbs(body, {}, np.eye(4))] * 2
    seq = read_pose_sequence(write_poses(tmp_path / "s.poses.jsonl", body, limbs, statuses=["tracking", "lost"]))
    write_mcap(seq, tmp_path / "s.mcap", [0, 1])
    scenes = [m for t, _, _, m in _decoded(tmp_path / "s.mcap") if t == BODY_TOPIC]
    colours = [s.entities[0].cylinders[0].color for s in scenes]
    assert (colours[0].r, colours[0].g) != (colours[1].r, colours[1].g)
    assert [kv.value for kv in scenes[1].entities[0].metadata if kv.key == "status"] == ["lost"]


@pytest.mark.skipif(not REAL_LOG.is_file(), reason="../shared/data/real/tue_hero_rgbd_person.mcap is absent")
def test_with_points_from_the_real_rgbd_log(tmp_path):
    """Poses at the real log's depth stamps, in its fixed frame: each gets the log's depth points."""
    from voodoo_cli.ingest import open_log

    reader = open_log(REAL_LOG)
    frames = list(reader.frames())
    fixed = frames[0].fixed_frame
    body = shipped_body()
    # A person 2 m ahead of the optical frame (x right, y down, z ahead), upright (up = -y), facing the camera.
    person2optical = np.eye(4)
    person2optical[:3, :3] = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    person2optical[:3, 3] = [0.0, 1.0, 2.0]
    limbs = [pose_limbs(body, {}, person2optical)] * len(frames)
    path = write_poses(tmp_path / "real.poses.jsonl", body, limbs, frame_id=fixed, t0_ns=frames[0].stamp_ns, dt_ns=0)
    # Give each pose frame the stamp of one depth frame.
    lines = path.read_text().splitlines()
    records = [json.loads(line) for line in lines[1:]]
    for rec, f in zip(records, frames):
        rec["t_ns"] = f.stamp_ns
    path.write_text("\n".join([lines[0], *(json.dumps(r) for r in records)]) + "\n")
    seq = read_pose_sequence(path)
    summary = write_mcap(seq, tmp_path / "real.mcap", list(range(len(frames))), with_points=REAL_LOG, max_points=20_000)
    assert summary.point_clouds == len(frames) == 5
    clouds = [(t_ns, m) for t, _, t_ns, m in _decoded(tmp_path / "real.mcap") if t == POINTS_TOPIC]
    assert [t for t, _ in clouds] == [f.stamp_ns for f in frames]
    for (_, cloud), f in zip(clouds, frames):
        assert cloud.frame_id == fixed and cloud.point_stride == 12
        xyz = np.frombuffer(cloud.data, dtype="<f4").reshape(-1, 3)
        assert 10_000 < len(xyz) <= 20_000
        np.testing.assert_allclose(xyz[0], f.depth.points_fixed_xyz[0], atol=1e-6)
        assert 0.3 < np.median(xyz[:, 2]) < 8.0  # depth ahead of the camera, metres


@pytest.mark.skipif(not REAL_LOG.is_file(), reason="../shared/data/real/tue_hero_rgbd_person.mcap is absent")
def test_with_points_from_a_log_that_does_not_match(tmp_path):
    seq = read_pose_sequence(motion_file(tmp_path / "m.poses.jsonl", human_body(), n_frames=3,
                                         frame_id="head_rgbd_sensor_rgb_frame"))
    with pytest.raises(InputError, match="has no depth frame at the stamps"):
        write_mcap(seq, tmp_path / "m.mcap", [0, 1, 2], with_points=REAL_LOG)
    assert not (tmp_path / "m.mcap").exists() and not (tmp_path / "m.mcap.partial").exists()
