"""Free space (`free_space.py`): the line-of-sight grid, the rows that pull a sample the sensor saw through
back toward the person, and the tracker with the rows on."""

from __future__ import annotations

import numpy as np
import pytest

from voodoo_cli.tracking.free_space import LineOfSight, axis_samples, free_space_rows

UP = np.array([0.0, 0.0, 1.0])
CELL = np.deg2rad(0.5)


def _patch(range_m: float, y: tuple[float, float], z: tuple[float, float], step: float = 0.01) -> np.ndarray:
    """A flat patch of points (3, N) facing a sensor at the origin looking along +x."""
    ys, zs = np.meshgrid(np.arange(*y, step), np.arange(*z, step))
    return np.stack([np.full(ys.size, range_m), ys.ravel(), zs.ravel()])


@pytest.fixture(scope="module")
def scene():
    wall = _patch(5.0, (-1.5, 1.5), (-1.0, 1.0), 0.02)
    person = _patch(2.0, (-0.2, 0.2), (-0.6, 0.6))
    view = np.concatenate([wall, person], axis=1)
    return LineOfSight.build(np.zeros(3), UP, view, person, CELL)


def _one_limb(point_fixed: np.ndarray):
    """A limb at the identity whose single axis sample is `point_fixed`."""
    R = np.eye(3)[None]
    t = np.zeros((1, 3))
    return R, t, point_fixed.reshape(1, 1, 3)


def test_sample_seen_through_is_pulled_to_the_silhouette_at_its_range(scene):
    R, t, samples = _one_limb(np.array([2.0, 0.5, 0.0]))  # beside the person, the wall seen behind it
    model, target, w, limb = free_space_rows(R, t, samples, scene, margin_m=0.1, weight=3.0)
    assert model.shape == (3, 1) and w.tolist() == [3.0] and limb.tolist() == [0]
    assert np.linalg.norm(target[:, 0]) == pytest.approx(np.linalg.norm(samples[0, 0]), abs=1e-9)
    # onto the person's edge (y = 0.2 m at 2 m), within a cell
    y_at = target[1, 0] * 2.0 / target[0, 0]
    assert y_at == pytest.approx(0.2, abs=2.0 * CELL * 2.0)


def test_sample_in_front_of_the_seen_person_goes_behind_its_surface(scene):
    R, t, samples = _one_limb(np.array([1.5, 0.0, 0.0]))  # 0.5 m in front of the person, in their cell
    _, target, _, _ = free_space_rows(R, t, samples, scene, margin_m=0.1, weight=1.0)
    assert np.linalg.norm(target[:, 0]) > 2.0
    assert abs(target[1, 0]) < 0.05 and abs(target[2, 0]) < 0.05


@pytest.mark.parametrize("point", [
    [2.05, 0.0, 0.0],  # on the person: seen just in front of it
    [3.0, 0.0, 0.0],  # behind the person: hidden
    [2.0, 0.0, 3.0],  # above the view: nothing seen there
])  # fmt: skip
def test_no_row_where_the_view_allows_the_sample(scene, point):
    R, t, samples = _one_limb(np.array(point))
    _, _, w, _ = free_space_rows(R, t, samples, scene, margin_m=0.1, weight=1.0)
    assert w.size == 0


def test_rows_are_in_the_limb_frame():
    """The same scene seen by a limb turned and moved: the target, mapped back by the limb's pose, is the
    same point in the fixed frame as for a limb at the identity (seeded random poses)."""
    rng = np.random.default_rng(7)
    wall = _patch(5.0, (-1.5, 1.5), (-1.0, 1.0), 0.02)
    person = _patch(2.0, (-0.2, 0.2), (-0.6, 0.6))
    view = LineOfSight.build(np.zeros(3), UP, np.concatenate([wall, person], axis=1), person, CELL)
    point = np.array([2.0, -0.45, 0.1])
    _, ref, _, _ = free_space_rows(*_one_limb(point), view, 0.1, 1.0)
    from scipy.spatial.transform import Rotation

    for _ in range(5):
        R = Rotation.random(random_state=rng).as_matrix()
        local = rng.normal(size=3) * 0.2
        t = point - R @ local
        model, target, _, _ = free_space_rows(R[None], t[None], local.reshape(1, 1, 3), view, 0.1, 1.0)
        np.testing.assert_allclose(model[:, 0], local)
        np.testing.assert_allclose(R @ target[:, 0] + t, ref[:, 0], atol=1e-9)


def test_axis_samples_lie_on_each_axis():
    params = np.array([[0.1, 0.1, 0.1, 0.1, 0.5], [0.05, 0.05, 0.04, 0.04, 0.3]])
    pts = axis_samples(params, (0.0, 0.5, 1.0))
    assert pts.shape == (2, 3, 3)
    np.testing.assert_allclose(pts[:, :, :2], 0.0)
    np.testing.assert_allclose(pts[1, :, 2], [0.0, 0.15, 0.3])


def test_no_view_without_points():
    assert LineOfSight.build(np.zeros(3), UP, np.zeros((3, 0)), np.zeros((3, 0)), CELL) is None


def test_voodoo_track_with_free_space_records_it_and_its_rows_move_the_fit(tmp_path):
    """The real command on a short generated walk at 2 m (the shins below the ToF's view): the setting is
    in the header, every frame is tracked, and the rows act (some limb is placed differently)."""
    import subprocess
    import sys

    from voodoo_cli.outputs.poses import read_pose_sequence
    from voodoo_cli.sim import SimOptions, simulate_log

    log = tmp_path / "walk.mcap"
    simulate_log(log, SimOptions(motion="walk", duration_s=1.0, distance_m=2.0, yaw_deg=30.0, seed=3,
                                 laser_rate_hz=15.0))  # fmt: skip
    runs = {}
    for name, extra in (("off", []), ("on", ["--set", "tracker.free_space.weight=5",
                                             "--set", "tracker.free_space.data_poor_only=false"])):
        done = subprocess.run([sys.executable, "-m", "voodoo_cli.cli", "track", str(log), "-o", str(tmp_path / name),
                               *extra], capture_output=True, text=True, timeout=300)  # fmt: skip
        assert done.returncode == 0, done.stderr
        runs[name] = read_pose_sequence(tmp_path / name / "walk.poses.jsonl")
    on, off = runs["on"], runs["off"]
    assert on.header["tracker_settings"]["free_space"]["weight"] == 5
    assert off.header["tracker_settings"]["free_space"]["weight"] == 0
    assert len(on.frames) == len(off.frames) > 0 and all(f.status != "lost" for f in on.frames)
    moved = max(
        float(np.max(np.abs(np.asarray(a.record["joints"][j]) - np.asarray(b.record["joints"][j]))))
        for a, b in zip(on.frames, off.frames)
        for j in a.record["joints"]
    )
    assert moved > 1e-3
