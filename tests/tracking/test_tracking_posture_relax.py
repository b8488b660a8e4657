"""A limb without data relaxes toward its rest posture (`joints.posture_relax`): a shin below the depth
camera's view, folded by the prediction, straightens over the frames instead of staying folded."""

from __future__ import annotations

import time

import numpy as np
import pytest
from tracking_synth import facing_camera, measurements, pose_body, render

from voodoo_cli.model import load_body_model
from voodoo_cli.tracking import Tracker, load_settings
from voodoo_cli.tracking.icp import run_icp


def _knee_deg(poses: np.ndarray, body, side: str) -> float:
    """The angle (degrees) between the thigh's and the shin's axes."""
    thigh, shin = (poses[body.limb_names.index(f"{side}_{n}")] for n in ("upper_leg", "lower_leg"))
    return float(np.degrees(np.arccos(np.clip(thigh[:3, 2] @ shin[:3, 2], -1.0, 1.0))))


@pytest.mark.parametrize("seed", [0, 1])
def test_a_hidden_folded_shin_straightens_only_with_relax(seed):
    body = load_body_model()
    body2fixed = facing_camera(2.5, yaw_rad=0.3 * seed)
    truth = pose_body(body, body2fixed)
    cloud = render(body, truth, noise_m=0.005, rng=np.random.default_rng(seed))
    cloud = cloud[cloud[:, 2] > 0.5]  # the shins below the view
    folded = pose_body(body, body2fixed, {"r_knee": np.array([1.7, 0.0, 0.0])})
    start = np.stack([folded[n] for n in body.limb_names])
    assert _knee_deg(start, body, "r") == pytest.approx(97.4, abs=1.0)
    angles = {}
    for relax in (0.0, 0.5):
        settings = load_settings(overrides={"joints.posture_relax": relax})
        tracker = Tracker(body, settings)
        poses = start
        for _ in range(4):  # four frames of the same view, each starting where the last ended
            frame, _, _ = tracker.prepare_frame(np.ascontiguousarray(cloud.T), np.ones(len(cloud)),
                                                measurements(cloud), poses)  # fmt: skip
            fit = run_icp(poses, frame, tracker.tables, settings, settings.icp.max_steps, time.perf_counter)
            poses = fit.limb2fixed
        angles[relax] = _knee_deg(poses, body, "r")
    # without: the posture rows keep the fold; with: half of it goes every frame (97 -> about 6 degrees)
    assert angles[0.0] > 80.0, angles
    assert angles[0.5] < 20.0, angles
    assert _knee_deg(poses, body, "l") < 5.0  # the other leg, straight to begin with, stays straight
