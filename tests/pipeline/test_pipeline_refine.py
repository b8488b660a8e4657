"""Refining the start (pipeline_refine.py): the frames before the body settled, re-tracked with the settled body.

Unit tests of the holding and the re-tracking with stand-ins, then the real `voodoo track` pipeline on a
simulated long-legged subject (CMU motion capture), with and without `tracker.refine`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from voodoo_cli.evaluation import evaluate
from voodoo_cli.outputs.poses import read_pose_sequence
from voodoo_cli.pipeline import TrackOptions, track_log
from voodoo_cli.pipeline_refine import (
    HeldFrame,
    StartRefiner,
    measurements_nbytes,
    pick_facing_the_walk,
    retrack,
    retrack_backward,
    shapes_differ,
)
from voodoo_cli.sensors.types import Measurements
from voodoo_cli.sim import SimOptions, simulate_log
from voodoo_cli.tracking.settings import load_settings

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


def _recording(tracker_class):
    """(trackers made, frame indices built, make_tracker, build) for `retrack` and `retrack_backward`."""
    made: list = []
    built: list[int] = []

    def make(body, settings, up_fixed):
        made.append(tracker_class(body, settings, up_fixed))
        return made[-1]

    def build(frame):
        built.append(frame.index)
        return _measurements()

    return made, built, make, build


def test_retrack_tracks_the_held_frames_again_with_the_settled_body_and_no_searches():
    refiner = StartRefiner(True, 10)
    for i in (2, 3, 4):
        refiner.hold(i, 100 * i, _result(0.43), _measurements(), 0.0)
    frames = [SimpleNamespace(index=i, stamp_ns=100 * i, up_fixed=(0.0, 0.0, 1.0)) for i in range(1, 9)]
    made, built, make, build = _recording(_Tracker)
    settings = _Settings()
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


@dataclass(frozen=True)
class _Fit:
    status: str
    shapes: dict
    stamp_ns: int


class _ReversedTracker(_Tracker):
    time_reversed = False

    def track(self, stamp_ns, measurements, init=None):
        self.calls.append((stamp_ns, init, self.time_reversed))
        return _Fit("tracking", self.body.shapes(), stamp_ns)


def _held_for_backward(indices, last_status="tracking"):
    refiner = StartRefiner(True, 10)
    for i in indices:
        status = last_status if i == indices[-1] else "tracking"
        fit = SimpleNamespace(**vars(_result(0.43, status=status)), limb2fixed={"torso": np.eye(4) * (i + 1)})
        refiner.hold(i, 100 * i, fit, _measurements(), 0.0)
    return refiner.held


def _frames(indices):
    return [SimpleNamespace(index=i, stamp_ns=100 * i, up_fixed=(0.0, 0.0, 1.0)) for i in indices]


def test_retrack_backward_starts_from_the_last_fit_and_goes_back_in_mirrored_time():
    held = _held_for_backward([2, 3, 4])
    made, built, make, build = _recording(_ReversedTracker)
    settings = _Settings()
    out = retrack_backward(held, _Body(0.48), settings, iter(_frames(range(1, 9))), build, make, lambda: 0.0,
                           1e9)  # fmt: skip
    assert built == [2, 3, 4] and len(made) == 1 and made[0].body.length_m == 0.48
    assert settings.overrides == {"proportions.trials": 0, "girth.frames": 0, "init.scale_to_height": False,
                                  "refine.enabled": False}  # fmt: skip
    calls = made[0].calls
    # frames 4, 3, 2 at 2 t_last - t: time runs forwards for the tracker, which is told it is reversed
    assert [stamp for stamp, _, _ in calls] == [400, 500, 600] and all(rev for _, _, rev in calls)
    assert calls[0][1] == held[-1].result.limb2fixed and [init is None for _, init, _ in calls] == [False, True, True]
    assert [h.index for h in out] == [2, 3, 4] and [h.result.stamp_ns for h in out] == [200, 300, 400]
    assert [h.stamp_ns for h in out] == [200, 300, 400]
    assert all(h.result.shapes["l_upper_leg"][2] == 0.48 for h in out)


def test_retrack_backward_declines_where_it_cannot_start_or_hold_the_frames():
    def make(body, settings, up_fixed):
        return _ReversedTracker(body, settings, up_fixed)

    def build(frame):
        return _measurements()

    args = (_Body(0.48), _Settings())
    one_frame = measurements_nbytes(_measurements())
    assert one_frame == 100 * 3 * 8  # the points: the counts and ray count are no arrays
    lost_last = _held_for_backward([2, 3, 4], last_status="lost")
    assert retrack_backward(lost_last, *args, iter(_frames(range(9))), build, make, lambda: 0.0, 1e9) is None
    held = _held_for_backward([2, 3, 4])
    short = iter(_frames(range(4)))  # the second reading ends before the last held frame
    assert retrack_backward(held, *args, short, build, make, lambda: 0.0, 1e9) is None
    over = iter(_frames(range(9)))
    assert retrack_backward(held, *args, over, build, make, lambda: 0.0, 2.5 * one_frame) is None
    fits = iter(_frames(range(9)))
    assert retrack_backward(held, *args, fits, build, make, lambda: 0.0, 3 * one_frame) is not None


def test_the_forward_pass_takes_the_frames_the_backward_pass_read():
    """With `keep` the backward pass hands on what it read and built; `retrack` with `read` tracks those
    frames without reading or building any (the log is read again once, not twice, refined both ways)."""
    held = _held_for_backward([2, 3, 4])
    made, built, make, build = _recording(_ReversedTracker)
    kept: list = []
    retrack_backward(held, _Body(0.48), _Settings(), iter(_frames(range(1, 9))), build, make, lambda: 0.0, 1e9,
                     keep=kept)  # fmt: skip
    assert [frame.index for frame, _, _ in kept] == [2, 3, 4] and built == [2, 3, 4]

    def no_build(frame):
        raise AssertionError("built again")

    out = retrack(held, _Body(0.48), _Settings(), iter(()), no_build, make, None, lambda: 0.0, read=kept)
    assert built == [2, 3, 4] and [h.index for h in out] == [2, 3, 4]
    forward = made[-1].calls
    assert [stamp for stamp, _, _ in forward] == [200, 300, 400]  # in order, at their own stamps
    # over the memory budget nothing is kept, and the forward pass reads the log itself
    over: list = []
    one_frame = measurements_nbytes(_measurements())
    assert retrack_backward(held, _Body(0.48), _Settings(), iter(_frames(range(9))), build, make, lambda: 0.0,
                            2.5 * one_frame, keep=over) is None  # fmt: skip
    assert over == []


def _walker(xs_m, facing_x, tag):
    """Held frames at 15 Hz whose torso stands at x = xs_m (F,) facing +x (1) or -x (-1) per frame."""
    out = []
    for i, (x, f) in enumerate(zip(xs_m, facing_x, strict=True)):
        T = np.diag([f, f, 1.0, 1.0])  # facing -x: turned half round about z
        T[0, 3] = x
        fit = _Fit("tracking", {}, int(i * 1e9 / 15))
        fit = SimpleNamespace(**vars(fit), limb2fixed={"torso": T}, tag=tag)
        out.append(HeldFrame(i, fit.stamp_ns, fit, None, 0.0))
    return out


def test_the_walk_picks_the_pass_that_faces_it_over_the_whole_turned_stretch():
    heading = load_settings().heading
    t = np.arange(20) / 15.0
    walk = 0.8 * t  # along +x at 0.8 m/s, from standing: the first frames are too slow to tell
    walk[:3] = walk[3] * np.array([0.0, 0.3, 0.7])
    turned_first = [-1.0] * 8 + [1.0] * 12  # the forward pass faced the start the wrong way round
    forward, backward = _walker(walk, turned_first, "f"), _walker(walk, [1.0] * 20, "b")
    picked = pick_facing_the_walk(forward, backward, "torso", (0.0, 0.0, 1.0), heading)
    assert [h.result.tag for h in picked] == ["b"] * 8 + ["f"] * 12
    # the backward pass turned round instead: the forward fits stay
    forward, backward = _walker(walk, [1.0] * 20, "f"), _walker(walk, turned_first, "b")
    picked = pick_facing_the_walk(forward, backward, "torso", (0.0, 0.0, 1.0), heading)
    assert all(p is f for p, f in zip(picked, forward, strict=True))
    # no walk (swaying in place), nothing to tell: the forward fits stay
    sway = 0.2 * np.sin(2 * np.pi * t)
    forward, backward = _walker(sway, turned_first, "f"), _walker(sway, [1.0] * 20, "b")
    picked = pick_facing_the_walk(forward, backward, "torso", (0.0, 0.0, 1.0), heading)
    assert all(p is f for p, f in zip(picked, forward, strict=True))


def test_measurements_nbytes_counts_every_array_of_a_frame():
    m = Measurements(points_xyz=np.zeros((10, 3)), point_weights=np.ones(10),
                     point_sensor=np.zeros(10, dtype=np.int16), sensor_names=("tof",))  # fmt: skip
    assert measurements_nbytes(m) == sum(getattr(m, f.name).nbytes for f in dataclasses.fields(m)
                                         if isinstance(getattr(m, f.name), np.ndarray))  # fmt: skip
    assert measurements_nbytes(m) >= 10 * 3 * 8 + 10 * 8 + 10 * 2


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


def test_the_summary_counts_the_frames_tracked_again(cmu_runs):
    _, first, refined = cmu_runs
    settled = int(np.nonzero(_thighs(first.poses_path) != _thighs(first.poses_path)[-1])[0].max()) + 1
    assert first.refined_frames == 0 and "tracked again" not in first.summary()
    assert settled <= refined.refined_frames < refined.frames
    assert f"(first {refined.refined_frames} frames tracked again with the settled body)" in refined.summary()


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



def test_the_backward_pass_gives_a_profile_start_the_established_track(tmp_path):
    """The near built-in walk of the accuracy matrix (walk-B: 1.575 m, girth 1.2, 2 m away, walking across
    the view), its first 2.5 s: the person is first seen in profile, where front and back look alike. The
    backward pass tracks the start from the settled track's pose, and the walk picks it over the forward
    pass's fresh start facing the other way (22 cm off until the walk turns it, docs/tracker.md "Refining
    the start"): each of the first eight frames is within 10 cm on average over its joints."""
    log = tmp_path / "walk.mcap"
    simulate_log(log, SimOptions(motion="walk", duration_s=2.5, height_m=1.575, girth_scale=1.2, distance_m=2.0,
                                 yaw_deg=120.0, seed=109))  # fmt: skip
    report = track_log(log, tmp_path / "out", TrackOptions())
    assert report.refined_frames > 8
    errors = _frame_errors_mm(Path(report.poses_path), log)
    assert np.all(errors[:8] < 100.0), errors[:8]
