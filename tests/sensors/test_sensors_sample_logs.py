"""On the simulated sample logs: the skin detector finds the face and hands near the ground-truth
skullbase and radiocarpal joints projected into the colour image (docs/contracts.md: ground truth)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from voodoo_cli.sensors import detect_skin_blobs, load_sensor_settings

SAMPLE_LOGS = sorted((Path(__file__).resolve().parents[2] / "sample_logs").glob("*.mcap"))
FRAMES_PER_LOG = 3
# The face blob is head + neck (its centre ~0.1 m from skullbase), a hand blob is centred ~0.09 m
# beyond the wrist: accept a blob within this distance, measured at the joint's range.
TOLERANCE_M = 0.16


def _project(xyz, color):
    fixed2camera = np.linalg.inv(color.camera2fixed)
    p = fixed2camera[:3, :3] @ np.asarray(xyz, float) + fixed2camera[:3, 3]
    if p[2] <= 0.1:
        return None, None
    import cv2

    uv, _ = cv2.projectPoints(p.reshape(1, 1, 3), np.zeros(3), np.zeros(3), color.intrinsics.K, color.intrinsics.D)
    return uv.reshape(2), float(p[2])


def _open_log():
    try:
        from voodoo_cli.ingest import open_log
    except ImportError as error:  # pragma: no cover - ingest not built yet
        pytest.skip(f"voodoo_cli.ingest.open_log is not available: {error}")
    return open_log


@pytest.mark.skipif(not SAMPLE_LOGS, reason="no sample_logs/*.mcap yet (written by `voodoo simulate`)")
@pytest.mark.parametrize("path", SAMPLE_LOGS, ids=[p.stem for p in SAMPLE_LOGS])
def test_skin_blobs_near_projected_truth(path):
    open_log = _open_log()
    settings = load_sensor_settings()
    with open_log(path) as log:
        truth = {t.stamp_ns: t for t in log.truth()}
        if not truth:
            pytest.skip(f"{path.name} has no ground-truth channel")
        checked = {"skullbase": [], "l_radiocarpal": [], "r_radiocarpal": []}
        n = 0
        for frame in log.frames():
            if frame.color is None or frame.stamp_ns not in truth:
                continue
            blobs = detect_skin_blobs(frame.color.image_rgb, settings)
            centres = np.array([b.centroid_uv for b in blobs]).reshape(-1, 2)
            h, w = frame.color.image_rgb.shape[:2]
            for joint, hits in checked.items():
                uv, z = _project(truth[frame.stamp_ns].joints_xyz[joint], frame.color)
                if uv is None or not (0 <= uv[0] < w and 0 <= uv[1] < h):
                    continue
                tol_px = TOLERANCE_M * frame.color.intrinsics.K[0, 0] / z
                hits.append(bool(len(centres)) and float(np.min(np.linalg.norm(centres - uv, axis=1))) < tol_px)
            n += 1
            if n == FRAMES_PER_LOG:
                break
    if n == 0:
        pytest.skip(f"{path.name} has no frame with a colour image and ground truth")
    assert checked["skullbase"] and all(checked["skullbase"]), checked
    hands = checked["l_radiocarpal"] + checked["r_radiocarpal"]
    assert hands and np.mean(hands) >= 0.5, checked  # a hand may be hidden behind the body
