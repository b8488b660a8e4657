"""Loss detection and recovery on short generated logs (issue 4): the person leaves the view and comes
back, or jumps sideways; the tracker must say "lost", re-initialise, and be back under 10 cm joint error
within one second of the person being visible again (leave) or of the jump.

Logs are small (10 Hz sensors, 3.5-5 s, ~3 s each to make) and made once per module. The figures come
from `voodoo_cli.evaluation.recovery` (definitions there and in docs/accuracy.md).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from voodoo_cli.evaluation import evaluate
from voodoo_cli.evaluation.recovery import analyse_recovery, frame_mean_errors, read_truth_timeline
from voodoo_cli.pipeline import track_log
from voodoo_cli.pipeline_config import TrackOptions
from voodoo_cli.sim import simulate_log
from voodoo_cli.sim.options import SimOptions, parse_event

RATES = {"tof_rate_hz": 10.0, "camera_rate_hz": 10.0, "laser_rate_hz": 10.0}
LOGS = {  # name -> (motion, duration s, event)
    "leave": ("wave", 5.0, "leave:1.5-2.5"),
    "jump": ("wave", 3.5, "jump:1.5:0.4"),
    # a diagonal jump while walking across the view: the prediction and the ICP carry the model half-way
    # along into a wrong configuration that still touches the person (docs/tracker.md, support collapse)
    "jump-walk": ("walk", 3.5, "jump:1.8:0.3,0.3"),
}
JUMPS = [name for name, (_m, _d, event) in LOGS.items() if event.startswith("jump")]


@pytest.fixture(scope="module")
def tracked(tmp_path_factory) -> dict[str, tuple]:
    """name -> (eval report, recovery reports) for each generated log, tracked with every sensor."""
    root = tmp_path_factory.mktemp("recovery")
    out = {}
    for seed, (name, (motion, duration, event)) in enumerate(LOGS.items(), start=11):
        log = root / f"{name}.mcap"
        simulate_log(log, SimOptions(motion=motion, duration_s=duration, seed=seed, events=(parse_event(event),),
                                     **RATES))
        report = track_log(log, root, TrackOptions(force=True))
        assert report.status != "failed", report.summary()
        poses = Path(root) / f"{name}.poses.jsonl"
        ev = evaluate(poses, log)
        out[name] = (ev, analyse_recovery(ev, read_truth_timeline(log)))
    return out


def _only(reports, kind):
    mine = [r for r in reports if r.event == kind]
    assert len(mine) == 1, reports
    return mine[0]


@pytest.mark.parametrize("name", [name for name, (motion, _d, _e) in LOGS.items() if motion == "wave"])
def test_tracked_well_before_the_event(tracked, name):
    """The reference for the rest: before anything happens, the frames are tracked and under 10 cm (not
    asked of walking, whose first frames may face the wrong way until the heading check turns them)."""
    ev, reports = tracked[name]
    start = reports[0].event_start_s
    t_s = (ev.truth_t_ns - ev.truth_t_ns[0]) / 1e9
    before = t_s < start - 0.2
    errors = frame_mean_errors(ev)[before]
    assert before.sum() >= 5
    assert all(s != "lost" for s, b in zip(ev.frame_status, before) if b)
    assert float(errors[2:].max()) < 100.0, errors  # after the first frames of the initialisation


def test_leave_is_detected_as_lost(tracked):
    rep = _only(tracked["leave"][1], "leave")
    assert rep.lost_detected, rep
    assert rep.frames_lost >= 1
    assert rep.first_lost_s is not None and rep.first_lost_s <= rep.reference_s


def test_leave_is_reinitialised(tracked):
    rep = _only(tracked["leave"][1], "leave")
    assert rep.reinitialised_s is not None, rep
    assert rep.reinitialised_s <= rep.reference_s + 1.0, rep


def test_leave_recovered_within_one_second(tracked):
    rep = _only(tracked["leave"][1], "leave")
    assert rep.recovery_s is not None, rep
    assert rep.recovery_s <= 1.0, rep
    assert rep.error_after_mm < 100.0


@pytest.mark.parametrize("name", JUMPS)
def test_jump_is_detected_at_once(tracked, name):
    """The model cannot follow a jump of 0.4 m in one frame: in the jump's frame or the next the track is
    given up (the support collapses, or the root moves too fast) and the person looked for in that same
    frame: that frame is "reinitialised" (or "lost" when the person is not found there)."""
    rep = _only(tracked[name][1], "jump")
    assert rep.lost_detected, rep
    given_up = rep.first_lost_s if rep.first_lost_s is not None else rep.reinitialised_s
    assert given_up is not None and given_up <= rep.reference_s + 0.15, rep


@pytest.mark.parametrize("name", JUMPS)
def test_jump_recovered_within_one_second(tracked, name):
    rep = _only(tracked[name][1], "jump")
    assert rep.recovery_s is not None, rep
    assert rep.recovery_s <= 1.0, rep
    assert rep.error_after_mm < 100.0
