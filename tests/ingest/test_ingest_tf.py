"""The TF tree: static chains, dynamic interpolation, clamping, disconnected frames, time windows."""

from __future__ import annotations

import numpy as np
from ingest_builders import MS, T0, Ros2Log, depth_stamp, ros2_tf, write_ros2_scene

from voodoo_cli.ingest import open_log
from voodoo_cli.ingest.messages import TransformSample
from voodoo_cli.ingest.tf import TfTree, matrix_from_xyz_xyzw

S = 1_000_000_000


def _sample(t: int, parent: str, child: str, xyz=(0.0, 0.0, 0.0), q=(0.0, 0.0, 0.0, 1.0)) -> TransformSample:
    return TransformSample(t, parent, child, tuple(map(float, xyz)), tuple(map(float, q)))


def _yaw(angle: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, np.sin(angle / 2), np.cos(angle / 2))


def test_static_chain_composes_and_inverts() -> None:
    tree = TfTree()
    tree.add(_sample(0, "base_link", "head", (0, 0, 1.5)), static=True)
    tree.add(_sample(0, "head", "camera", (0.1, 0, 0), _yaw(np.pi / 2)), static=True)
    tree.add(_sample(0, "base_link", "laser", (0.2, 0, 0.3)), static=True)
    camera2base = tree.lookup("camera", "base_link", 123)
    np.testing.assert_allclose(camera2base @ [1, 0, 0, 1], [0.1, 1.0, 1.5, 1], atol=1e-12)
    camera2laser = tree.lookup("camera", "/laser", 5 * S)  # leading "/" (ROS 1 style) is ignored
    np.testing.assert_allclose(camera2laser @ [0, 0, 0, 1], [-0.1, 0, 1.2, 1], atol=1e-12)
    np.testing.assert_allclose(tree.lookup("base_link", "camera", 0) @ camera2base, np.eye(4), atol=1e-12)
    assert tree.root_of("camera") == "base_link"
    assert tree.frames == ("base_link", "camera", "head", "laser")


def test_dynamic_edges_interpolate_and_clamp() -> None:
    tree = TfTree()
    tree.add(_sample(0, "odom", "base_link", (0, 0, 0), _yaw(0.0)), static=False)
    tree.add(_sample(2 * S, "odom", "base_link", (2, 0, 0), _yaw(np.pi / 2)), static=False)
    mid, gap = tree.lookup_with_gap("base_link", "odom", S)
    assert gap == 0
    np.testing.assert_allclose(mid[:3, 3], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(mid[:3, :3], matrix_from_xyz_xyzw((0, 0, 0), _yaw(np.pi / 4))[:3, :3], atol=1e-12)
    late, gap = tree.lookup_with_gap("base_link", "odom", 5 * S)
    assert gap == 3 * S
    np.testing.assert_allclose(late[:3, 3], [2, 0, 0])


def test_disconnected_frames_give_none_and_pruning_keeps_interpolation() -> None:
    tree = TfTree()
    tree.add(_sample(0, "a", "b"), static=True)
    tree.add(_sample(0, "c", "d"), static=True)
    assert tree.lookup("b", "d", 0) is None
    for k in range(10):
        tree.add(_sample(k * S, "map", "robot", (k, 0, 0)), static=False)
    tree.prune_before(5 * S + S // 2)
    np.testing.assert_allclose(tree.lookup("robot", "map", 5 * S + S // 2)[:3, 3], [5.5, 0, 0])


def test_tf_static_is_read_from_the_start_when_a_time_window_is_read(tmp_path) -> None:
    path = tmp_path / "window.mcap"
    write_ros2_scene(path, frames=30)
    reader = open_log(path, start_ns=depth_stamp(20), end_ns=depth_stamp(24))
    frames = list(reader.frames())
    assert [f.stamp_ns for f in frames] == [depth_stamp(i) for i in range(20, 25)]
    assert all(f.fixed_frame == "base_link" for f in frames)
    np.testing.assert_allclose(frames[0].depth.sensor2fixed[:3, 3], [0.1, 0.0, 1.2])
    assert reader.expected_frames() in range(4, 7)
    assert not reader.problems


def test_dynamic_tf_moves_points_between_frames(tmp_path) -> None:
    """A robot driving along x (odom -> base_link on /tf at 20 Hz): depth points follow it in odom."""
    path = tmp_path / "moving.mcap"

    def odometry(log: Ros2Log, i: int, stamp: int) -> None:
        for half in (0, 1):
            t = stamp + half * 50 * MS
            log.write("/tf", "tf2_msgs/msg/TFMessage",
                      ros2_tf([(t, "odom", "base_link", ((t - T0) / S, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))]), t)

    write_ros2_scene(path, frames=6, extra=odometry)
    reader = open_log(path)
    assert reader.inventory.fixed_frame == "odom"
    frames = list(reader.frames())
    assert len(frames) == 6
    for frame in frames:
        expected = 0.1 + (frame.stamp_ns - T0) / S
        np.testing.assert_allclose(frame.depth.sensor2fixed[0, 3], expected, atol=1e-9)
        assert frame.up_fixed == (0.0, 0.0, 1.0)
