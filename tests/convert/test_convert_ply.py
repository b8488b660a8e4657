"""`voodoo convert --to ply`: the fitted body as a mesh, written with open3d and read back with it."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from _convert_bodies import motion_file, shipped_body

from voodoo_cli.outputs.mesh import limb_mesh
from voodoo_cli.outputs.poses import read_pose_sequence


def _open3d_or_skip():
    try:
        import open3d
    except ImportError as exc:  # e.g. libusb-1.0-0 missing on this machine
        pytest.skip(f"open3d cannot be imported here: {exc}")
    return open3d


def test_limb_mesh_vertices_lie_on_the_degenerate_cylinder():
    rng = np.random.default_rng(7)
    T = np.eye(4)
    T[:3, :3] = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    if np.linalg.det(T[:3, :3]) < 0:
        T[:3, 0] *= -1
    T[:3, 3] = [1.0, -0.5, 0.8]
    bottom, top, length = np.array([0.12, 0.07]), np.array([0.05, 0.04]), 0.4
    v, t = limb_mesh(bottom, top, length, T, segments=16, rings=5)
    assert v.shape == (5 * 16 + 2, 3) and t.shape == (2 * 16 * 4 + 2 * 16, 3)
    local = (v - T[:3, 3]) @ T[:3, :3]
    side = local[:-2]
    s = side[:, 2] / length
    a = (1 - s) * bottom[0] + s * top[0]
    b = (1 - s) * bottom[1] + s * top[1]
    np.testing.assert_allclose((side[:, 0] / a) ** 2 + (side[:, 1] / b) ** 2, 1.0, atol=1e-9)
    np.testing.assert_allclose(local[-2:], [[0, 0, 0], [0, 0, length]], atol=1e-12)
    assert t.min() == 0 and t.max() == len(v) - 1
    # closed surface: every edge is shared by exactly two triangles
    edges = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert set(counts) == {2}


def test_convert_to_ply_round_trips_through_open3d(tmp_path):
    o3d = _open3d_or_skip()
    poses = motion_file(tmp_path / "m.poses.jsonl", shipped_body(), n_frames=3)
    out = tmp_path / "m2.ply"
    run = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "convert", str(poses), "--to", "ply", "--frame", "2", "-o", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "frame 2" in run.stdout and not list(tmp_path.glob("*partial*"))
    mesh = o3d.io.read_triangle_mesh(str(out))
    seq = read_pose_sequence(poses)
    n_limbs = len(seq.frames[2].limb2fixed)
    assert len(mesh.vertices) == n_limbs * (24 * 6 + 2)
    assert mesh.has_vertex_colors()
    # the mesh spans the body: every joint lies within the mesh's bounding box (plus a limb radius)
    lo, hi = np.asarray(mesh.vertices).min(axis=0), np.asarray(mesh.vertices).max(axis=0)
    joints = np.array(list(seq.frames[2].joints_xyz.values()))
    assert np.all(joints >= lo - 0.1) and np.all(joints <= hi + 0.1)
