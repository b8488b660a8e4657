"""Refining the start (pipeline_refine.py): the frames before the body settled, re-tracked with the settled body.

Unit tests of the holding and the re-tracking with stand-ins, then the real `voodoo track` pipeline on a
simulated long-legged subject (CMU motion capture), with and without `tracker.refine`.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from voodoo_cli.evaluation import evaluate
from voodoo_cli.outputs.poses import read_pose_sequence
from voodoo_cli.pipeline import TrackOptions, track_log
from voodoo_cli.pipeline_refine import StartRefiner, retrack, shapes_differ
from voodoo_cli.sim import SimOptions, simulate_log

CMU_WALK = Path(__file__).resolve().parents[3] / "shared" / "data" / "bvh" / "cmu_131_01_walk.bvh"


def _shapes(length_m: float) -> dict:
    return {"torso": (np.array([0.1, 0.16]), np.array([0.11, 0.17]), 0.65),
            "l_upper_leg": (np.array([0.08, 0.08]), np.array([0.055, 0.055]), length_m)}  # fmt: skip


def _result(length_m: float, status: str = "tracking", tag: str = "first") -> SimpleNamespace:
    return SimpleNamespace(status=status, shapes=_shapes(length_m), tag=tag)


class _Body:
    def __init__(self, length_m: float) -> None:
        self.length_m = length_m

    def shapes(self) -> dict:
        return _shapes(self.length_m)


def _measurements(n_rays: int = 2) -> SimpleNamespace:
    return SimpleNamespace(counts={"tof": 100}, n_rays=n_rays, points_xyz=np.zeros((100, 3)))


def test_the_sizes_differ_only_on_a_tracked_frame_of_other_sizes():
    refiner = StartRefiner(True, 10)
    refiner.hold(0, 10, _result(0.43, status="lost"), _measurements(), 0.01)
    assert not shapes_differ(refiner.held, _shapes(0.48))  # a lost frame's sizes do not count
    refiner.hold(1, 20, _result(0.48), _measurements(), 0.01)
    assert not shapes_differ(refiner.held, _shapes(0.48))
    refiner.hold(2, 30, _result(0.43), _measurements(), 0.01)
    assert shapes_differ(refiner.held, _shapes(0.48))
    # radii count as much as lengths (a girth decision)
    other = _shapes(0.48)
    other["torso"] = (np.array([0.12, 0.19]), other["torso"][1], other["torso"][2])
    assert shapes_differ([refiner.held[1]], other)


def test_held_frames_keep_only_what_the_writers_read_of_the_measurements():
    refiner = StartRefiner(True, 10)
    refiner.hold(3, 30, _result(0.43), _measurements(n_rays=5), 0.02)
    held = refiner.held[0]
    assert (held.index, held.stamp_ns, held.s_measurements) == (3, 30, 0.02)
    assert held.counts.counts == {"tof": 100} and held.counts.n_rays == 5
    assert not hasattr(held.counts, "points_xyz")  # the points are read again, not kept


@pytest.mark.parametrize("settled, held, due", [(False, 2, False), (True, 2, True), (False, 3, True)])
def test_the_frames_are_released_once_the_body_settles_or_the_hold_is_full(settled, held, due):
    refiner = StartRefiner(True, 3)
    for i in range(held):
        refiner.hold(i, i, _result(0.43), _measurements(), 0.0)
    assert refiner.due(SimpleNamespace(shape_settled=settled)) is due
    assert not StartRefiner(False, 3).due(SimpleNamespace(shape_settled=True))  # off: nothing is held


def test_release_writes_the_held_fits_when_the_sizes_did_not_change():
    refiner = StartRefiner(True, 10)
    for i in range(3):
        refiner.hold(i, i, _result(0.48), _measurements(), 0.0)
    calls = []
    out = refiner.release(_Body(0.48), lambda held, body: calls.append(held) or held)
    assert [h.index for h in out] == [0, 1, 2] and not calls and refiner.refined == 0
    assert not refiner.holding and refiner.held == []


def test_release_re_tracks_the_frames_fitted_with_other_sizes():
    refiner = StartRefiner(True, 10)
    for i in range(3):
        refiner.hold(i, i, _result(0.43), _measurements(), 0.0)

    def again(held, body):
        assert body.length_m == 0.48
        return [SimpleNamespace(**{**vars(h), "result": _result(0.48, tag="second")}) for h in held[:2]] + held[2:]

    out = refiner.release(_Body(0.48), again)
    assert [h.result.tag for h in out] == ["second", "second", "first"] and refiner.refined == 2


class _Settings:
    def __init__(self) -> None:
        self.overrides = None

    def replace(self, overrides):
        self.overrides = overrides
        return ("second settings", overrides)


class _Tracker:
    def __init__(self, body, settings, up_fixed) -> None:
        self.body, self.settings, self.up_fixed, self.calls = body, settings, up_fixed, []

    def track(self, stamp_ns, measurements, init=None):
        self.calls.append((stamp_ns, init))
        return SimpleNamespace(status="tracking", shapes=self.body.shapes(), stamp_ns=stamp_ns)


def test_retrack_tracks_the_held_frames_again_with_the_settled_body_and_no_searches():
    refiner = StartRefiner(True, 10)
    for i in (2, 3, 4):
        refiner.hold(i, 100 * i, _result(0.43), _measurements(), 0.0)
    frames = [SimpleNamespace(index=i, stamp_ns=100 * i, up_fixed=(0.0, 0.0, 1.0)) for i in range(1, 9)]
    made: list[_Tracker] = []
    built: list[int] = []
    settings = _Settings()

    def make(body, s, up):
        made.append(_Tracker(body, s, up))
        return made[-1]

    def build(frame):
        built.append(frame.index)
        return _measurements()

    start = {"torso": np.eye(4)}
    out = retrack(refiner.held, _Body(0.48), settings, iter(frames), build, make, start, lambda: 0.0)
    assert [h.index for h in out] == [2, 3, 4]
    assert all(h.result.shapes["l_upper_leg"][2] == 0.48 for h in out)
    assert built == [2, 3, 4]  # frame 1 is not one of them; the reading stops after the last held frame
    assert len(made) == 1 and made[0].body.length_m == 0.48
    assert settings.overrides == {"proportions.trials": 0, "girth.frames": 0, "init.scale_to_height": False,
                                  "refine.enabled": False}  # fmt: skip
    assert [init is start for _, init in made[0].calls] == [True, False, False]  # --init starts the first only


def test_retrack_keeps_the_first_fit_of_a_frame_the_second_reading_does_not_reach():
    refiner = StartRefiner(True, 10)
    for i in range(3):
        refiner.hold(i, i, _result(0.43), _measurements(), 0.0)
    frames = [SimpleNamespace(index=i, stamp_ns=i, up_fixed=(0.0, 0.0, 1.0)) for i in range(2)]  # log ends sooner
    out = retrack(refiner.held, _Body(0.48), _Settings(), iter(frames), lambda f: _measurements(),
                  lambda b, s, up: _Tracker(b, s, up), None, lambda: 0.0)  # fmt: skip
    assert [h.result.shapes["l_upper_leg"][2] for h in out] == [0.48, 0.48, 0.43]
    assert out[2] is refiner.held[2]


# --- the real pipeline ------------------------------------------------------------------------------


def _thighs(poses: Path) -> np.ndarray:
    """Per frame, the thigh's length against the trunk's."""
    limbs = [f.record["limbs"] for f in read_pose_sequence(poses).frames]
    return np.array([x["l_upper_leg"]["length_m"] / x["torso"]["length_m"] for x in limbs])


def _frame_errors_mm(poses: Path, log: Path) -> np.ndarray:
    """Mean joint error per pose frame (matched frames in order)."""
    report = evaluate(poses, log)
    return np.nanmean(np.asarray(report.errors_mm, dtype=float), axis=1)


@pytest.fixture(scope="module")
def cmu_runs(tmp_path_factory):
    if not CMU_WALK.is_file():
        pytest.skip(f"the CMU walk (real motion capture) is not present at {CMU_WALK}")
    tmp = tmp_path_factory.mktemp("refine")
    log = tmp / "cmu.mcap"
    simulate_log(log, SimOptions(bvh_path=CMU_WALK, in_place=True, duration_s=4.0, seed=11, height_m=1.75,
                                 laser_rate_hz=15.0))  # fmt: skip
    first = track_log(log, tmp / "first", TrackOptions(overrides=(("tracker.refine.enabled", "false"),)))
    refined = track_log(log, tmp / "refined", TrackOptions())
    return log, first, refined


def test_every_frame_is_written_with_the_settled_legs(cmu_runs):
    _, first, refined = cmu_runs
    before, after = _thighs(first.poses_path), _thighs(refined.poses_path)
    assert before[-1] > 1.05 * before[0], "the trials lengthen the legs after their first frames"
    assert np.allclose(after, after[-1]) and after[-1] == pytest.approx(before[-1])
    assert refined.frames == first.frames and refined.tracked_frames == first.tracked_frames


def test_the_frames_after_the_settling_are_the_first_tracking(cmu_runs):
    _, first, refined = cmu_runs
    a = read_pose_sequence(first.poses_path).frames
    b = read_pose_sequence(refined.poses_path).frames
    settled = int(np.nonzero(_thighs(first.poses_path) != _thighs(first.poses_path)[-1])[0].max()) + 1
    reach = 12  # the smoothing mixes frames within 3 sigma (0.24 s): a few frames past the settling may differ
    assert [f.record["limbs"] for f in a[settled + reach:]] == [f.record["limbs"] for f in b[settled + reach:]]
    assert any(x.record["limbs"] != y.record["limbs"] for x, y in zip(a[:settled], b[:settled], strict=True))


def test_the_refined_start_is_closer_to_the_truth(cmu_runs):
    log, first, refined = cmu_runs
    settled = int(np.nonzero(_thighs(first.poses_path) != _thighs(first.poses_path)[-1])[0].max()) + 1
    before = _frame_errors_mm(first.poses_path, log)[:settled]
    after = _frame_errors_mm(refined.poses_path, log)[:settled]
    assert np.nanmean(after) < np.nanmean(before), (np.nanmean(before), np.nanmean(after))


def test_the_timing_report_has_one_row_per_frame_in_order(cmu_runs):
    _, _, refined = cmu_runs
    import pandas as pd

    timing = pd.read_csv(Path(refined.poses_path).with_name("cmu.timing.csv"))
    assert list(timing["frame"]) == list(range(refined.frames))
