"""The pose sequence smoothed in time as it is written (`outputs/smoothing.py`, settings group `smoothing`):
the smoother's runs, its order and its averages (seeded), and `voodoo track` with and without it on a
simulated log."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from voodoo_cli.outputs.poses import read_pose_sequence
from voodoo_cli.outputs.smoothing import PoseSmoother, local_fit_weights

PERIOD_NS = 66_666_667  # 15 Hz


def _record(k: int, xyz, quat_wxyz=(1.0, 0.0, 0.0, 0.0), status: str = "tracking", t_ns: int | None = None):
    """A frame record with one limb and one joint at `xyz` (3,) m (the record format of `frame_record`)."""
    limbs = {} if status == "lost" else {"torso": {"position_m": [float(v) for v in xyz],
                                                   "orientation_wxyz": [float(v) for v in quat_wxyz],
                                                   "bottom_radii_m": [0.1, 0.16], "top_radii_m": [0.11, 0.17],
                                                   "length_m": 0.65}}  # fmt: skip
    joints = {} if status == "lost" else {"vl5": [float(v) for v in xyz]}
    return {"t_ns": k * PERIOD_NS if t_ns is None else t_ns, "frame": k, "status": status, "icp_steps": 3,
            "residual_m": 0.01, "inlier_ratio": 0.9, "measurements": {"tof": 100}, "limbs": limbs, "joints": joints}


def _run(smoother: PoseSmoother, records):
    out = []
    for r in records:
        out += smoother.push(r)
    return out + smoother.flush()


def _xyz(record):
    return np.array(record["joints"]["vl5"])


@pytest.mark.parametrize("seed", range(4))
def test_every_record_comes_out_once_in_order_whatever_the_statuses(seed):
    """Seeded: a random sequence of tracking, lost and reinitialised frames, with a few gaps in time: every
    record is returned once, in the order pushed; lost frames as they were; sigma 0 returns them all
    unchanged."""
    rng = np.random.default_rng(seed)
    statuses = rng.choice(["tracking"] * 8 + ["lost", "reinitialised"], size=60)
    t = np.cumsum(np.where(rng.random(60) < 0.05, 5 * PERIOD_NS, PERIOD_NS))
    records = [_record(k, rng.normal(size=3), status=str(s), t_ns=int(t[k])) for k, s in enumerate(statuses)]
    out = _run(PoseSmoother(0.05), records)
    assert [r["frame"] for r in out] == list(range(60))
    for r_in, r_out in zip(records, out):
        assert r_out["status"] == r_in["status"]
        if r_in["status"] == "lost":
            assert r_out == r_in
    assert _run(PoseSmoother(0.0), records) == records


SHIPPED = {"sigma_s": 0.08, "reach_sigmas": 3.0, "degree": 2}


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("degree", range(4))
def test_local_fit_weights_keep_polynomials_of_their_degree(seed, degree):
    """Seeded: frames at uneven times (3-9 of them, within 3 sigma): the weights sum to 1 and give back
    any polynomial of the degree at dt 0 (its constant term); degree 0 is the normalised Gaussian."""
    rng = np.random.default_rng(seed)
    dt = np.sort(rng.uniform(-3.0, 3.0, int(rng.integers(degree + 1, 10))))
    w = local_fit_weights(dt, degree)
    assert w.sum() == pytest.approx(1.0, abs=1e-9)
    coef = rng.normal(size=degree + 1)
    assert w @ np.polyval(coef[::-1], dt) == pytest.approx(coef[0], abs=1e-8)
    if degree == 0:
        g = np.exp(-0.5 * dt**2)
        np.testing.assert_allclose(w, g / g.sum())
    assert local_fit_weights(np.array([0.0, 0.0]), 2) == pytest.approx([0.5, 0.5])  # too few distinct times


def _shipped():
    return PoseSmoother(SHIPPED["sigma_s"], SHIPPED["reach_sigmas"], SHIPPED["degree"])


def test_the_shipped_settings_are_these():
    from voodoo_cli.tracking import load_settings

    assert load_settings().to_json()["smoothing"] == SHIPPED


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("make", [lambda: PoseSmoother(0.05), _shipped])
def test_noise_on_a_smooth_motion_is_lowered(seed, make):
    """Seeded: a point moving on a slow curve (15 Hz, 4 s) with 2 cm of noise per axis: the smoothed
    positions lie nearer the curve (RMS at least 25 % lower), with a mean of 0.05 s and with the shipped
    quadratic of 0.08 s; the sizes are kept."""
    rng = np.random.default_rng(seed)
    t = np.arange(60) / 15.0
    curve = np.column_stack([2.5 + 0.3 * np.sin(t), 0.2 * np.cos(0.7 * t), 1.0 + 0.05 * t])
    noisy = curve + rng.normal(0.0, 0.02, curve.shape)
    out = _run(make(), [_record(k, p) for k, p in enumerate(noisy)])
    raw = np.sqrt(np.mean(np.sum((noisy - curve) ** 2, axis=1)))
    smooth = np.sqrt(np.mean(np.sum((np.stack([_xyz(r) for r in out]) - curve) ** 2, axis=1)))
    assert smooth < 0.75 * raw, (smooth, raw)
    assert all(r["limbs"]["torso"]["length_m"] == 0.65 for r in out)


@pytest.mark.parametrize("make", [lambda: PoseSmoother(0.05), _shipped])
def test_a_straight_steady_motion_is_kept_inside_a_run(make):
    """A steady straight motion is unchanged (1 um) where the window is whole (a Gaussian is symmetric),
    and by the quadratic everywhere, the run's ends included."""
    records = [_record(k, (2.0 + 0.05 * k, 0.01 * k, 1.0)) for k in range(20)]
    smoother = make()
    out = _run(smoother, records)
    inner = slice(None) if smoother.degree else slice(4, -4)
    for r_in, r_out in zip(records[inner], out[inner]):
        np.testing.assert_allclose(_xyz(r_out), _xyz(r_in), atol=1e-6)


@pytest.mark.parametrize(("hz", "quad_max_m", "mean_min_m"), [(1.5, 0.006, 0.018), (2.0, 0.015, 0.033)])
def test_the_quadratic_keeps_a_waves_turning_points_a_mean_shaves_off(hz, quad_max_m, mean_min_m):
    """A hand waving 20 cm either way (15 Hz frames): the shipped quadratic of 0.08 s stays within 5 mm of
    a 1.5 Hz wave and 14 mm of a 2 Hz one, everywhere; the Gaussian mean of 0.05 s cuts their turning
    points by 2.0 and 3.5 cm."""
    t = np.arange(45) / 15.0
    wave = np.column_stack([np.full_like(t, 2.5), 0.2 * np.sin(2 * np.pi * hz * t), np.full_like(t, 1.5)])
    records = [_record(k, p) for k, p in enumerate(wave)]
    quad = np.stack([_xyz(r) for r in _run(_shipped(), records)])
    mean = np.stack([_xyz(r) for r in _run(PoseSmoother(0.05), records)])
    assert np.abs(quad - wave).max() < quad_max_m, np.abs(quad - wave).max()
    assert np.abs(mean - wave)[5:-5].max() > mean_min_m, np.abs(mean - wave)[5:-5].max()


@pytest.mark.parametrize("breaker", ["lost", "reinitialised", "gap"])
def test_a_run_ends_at_a_lost_frame_a_reinitialisation_and_a_gap(breaker):
    """The person jumps 1 m between frames 9 and 10, where the track was lost, re-initialised, or the
    frames are 1 s apart: no frame on either side moves toward the other side (the jump is not smeared)."""
    records = [_record(k, (2.0, 0.0, 1.0)) for k in range(10)]
    after = [_record(k, (3.0, 0.0, 1.0)) for k in range(10, 20)]
    if breaker == "lost":
        records.append(_record(10, (0, 0, 0), status="lost"))
        after = [_record(k + 1, (3.0, 0.0, 1.0)) for k in range(10, 20)]
    elif breaker == "reinitialised":
        after[0]["status"] = "reinitialised"
    else:
        for r in after:
            r["t_ns"] += 1_000_000_000
    out = _run(_shipped(), records + after)
    for r in out:
        if r["status"] != "lost":
            x = _xyz(r)[0]
            assert x == pytest.approx(2.0, abs=1e-9) or x == pytest.approx(3.0, abs=1e-9), x
    # ... and without the break, the frames beside the jump move toward each other
    joined = _run(PoseSmoother(0.05), [_record(k, (2.0 if k < 10 else 3.0, 0.0, 1.0)) for k in range(20)])
    assert 2.0 < _xyz(joined[9])[0] < 2.5 < _xyz(joined[10])[0] < 3.0


@pytest.mark.parametrize("seed", range(3))
def test_orientations_are_averaged_as_unit_quaternions_in_one_hemisphere(seed):
    """Seeded: a limb turning steadily about a random axis, its quaternions written with random signs: the
    smoothed orientation is unit, in the writer's hemisphere (w >= 0), and inside the run within 0.01 deg
    of the unsmoothed one (a steady turn is symmetric about each frame)."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    base = Rotation.from_rotvec(rng.normal(size=3))
    rots = [Rotation.from_rotvec(axis * 0.08 * k) * base for k in range(20)]
    records = []
    for k, R in enumerate(rots):
        x, y, z, w = R.as_quat()
        q = np.array([w, x, y, z]) * rng.choice([-1.0, 1.0])
        records.append(_record(k, (2.0, 0.0, 1.0), q))
    out = _run(_shipped(), records)
    for k in range(4, 16):
        q = np.array(out[k]["limbs"]["torso"]["orientation_wxyz"])
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-6)
        assert q[0] >= 0.0
        back = Rotation.from_quat([q[1], q[2], q[3], q[0]])
        assert np.degrees((back * rots[k].inv()).magnitude()) < 0.01


def _voodoo(*args):
    return subprocess.run([sys.executable, "-m", "voodoo_cli.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=300)  # fmt: skip


@pytest.fixture(scope="module")
def wave(tmp_path_factory) -> Path:
    log = tmp_path_factory.mktemp("smooth") / "wave.mcap"
    done = _voodoo("simulate", "--motion", "wave", "--duration", "1.5", "-o", log)
    assert done.returncode == 0, done.stderr
    return log


def test_voodoo_track_writes_the_smoothed_poses_and_the_same_frames(wave, tmp_path):
    """`voodoo track` as shipped (a quadratic of 0.08 s) and with `--set tracker.smoothing.sigma_s=0`: the same frames
    and statuses, the header records the setting, the timing report and the frames' residuals are the
    fits' own, and the tracked joints differ (by 1 cm on average, under 5 cm at most: the waving wrist; a
    smoothing, not another track)."""
    runs = {}
    for name, extra in (("smooth", []), ("raw", ["--set", "tracker.smoothing.sigma_s=0"])):
        done = _voodoo("track", wave, "-o", tmp_path / name, "-q", "--sensors", "tof", *extra)
        assert done.returncode == 0, done.stderr
        runs[name] = read_pose_sequence(tmp_path / name / "wave.poses.jsonl")
    smooth, raw = runs["smooth"], runs["raw"]
    assert smooth.header["tracker_settings"]["smoothing"] == SHIPPED
    assert raw.header["tracker_settings"]["smoothing"]["sigma_s"] == 0
    assert [f.index for f in smooth.frames] == [f.index for f in raw.frames]
    assert [f.status for f in smooth.frames] == [f.status for f in raw.frames]
    assert [f.record["residual_m"] for f in smooth.frames] == [f.record["residual_m"] for f in raw.frames]
    assert (tmp_path / "smooth" / "wave.timing.csv").read_text().count("\n") == len(smooth.frames) + 1
    moved = [np.linalg.norm(np.asarray(a.joints_xyz[j]) - np.asarray(b.joints_xyz[j]))
             for a, b in zip(smooth.frames, raw.frames) if a.status == "tracking" for j in a.joints_xyz]  # fmt: skip
    assert 0.0 < np.mean(moved) < 0.01 and max(moved) < 0.05, (np.mean(moved), max(moved))
