"""Starting pose of a frame from the previous frames: constant velocity (DESIGN.md: a person walking
sideways moves 5-10 cm a frame at 15 Hz, so the start must anticipate it or the limbs leave their boxes).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from voodoo_cli.model.transforms import invert

__all__ = ["PREDICTORS", "predict"]


def _scaled_motion(T_prev: np.ndarray, T_last: np.ndarray, s: float) -> np.ndarray:
    """(..., 4, 4) motion D_s with D_s @ T_last = the pose one step of `s` periods after T_last.

    The rotation is the last frame-to-frame rotation with its angle scaled by s; the translation keeps
    the limb origin moving at its last velocity.
    """
    D = T_last[..., :3, :3] @ np.swapaxes(T_prev[..., :3, :3], -1, -2)
    rotvec = Rotation.from_matrix(D.reshape(-1, 3, 3)).as_rotvec() * s
    R_s = Rotation.from_rotvec(rotvec).as_matrix().reshape(D.shape)
    p_last = T_last[..., :3, 3]
    p_goal = p_last + s * (p_last - T_prev[..., :3, 3])
    out = np.zeros(T_last.shape)
    out[..., :3, :3] = R_s
    out[..., :3, 3] = p_goal - np.einsum("...ij,...j->...i", R_s, p_last)
    out[..., 3, 3] = 1.0
    return out


def _none(prev: np.ndarray, last: np.ndarray, s: float, root: int, parent: np.ndarray | None = None) -> np.ndarray:
    return last.copy()


def _root(prev: np.ndarray, last: np.ndarray, s: float, root: int, parent: np.ndarray | None = None) -> np.ndarray:
    # the whole body moves with its root: robust (one limb's jitter is not extrapolated)
    D = _scaled_motion(prev[root], last[root], s)
    return D[None] @ last


def _limbs(prev: np.ndarray, last: np.ndarray, s: float, root: int, parent: np.ndarray | None = None) -> np.ndarray:
    return _scaled_motion(prev, last, s) @ last


def _joints(prev: np.ndarray, last: np.ndarray, s: float, root: int, parent: np.ndarray | None = None) -> np.ndarray:
    """The root at constant velocity, every other limb at constant velocity of its pose *relative to its
    parent* (joint-angle space): a swinging leg keeps swinging about its hip wherever the body goes, where
    per-limb prediction in the fixed frame (`limbs`) extrapolates each limb's own jitter and drifts."""
    out = _root(prev, last, s, root)
    if parent is None:
        return out
    has = np.flatnonzero(parent >= 0)
    rel_prev = invert(prev[parent[has]]) @ prev[has]
    rel_last = invert(last[parent[has]]) @ last[has]
    rel = np.zeros(last.shape)
    rel[has] = _scaled_motion(rel_prev, rel_last, s) @ rel_last
    for i in _top_down(parent):  # parents before children (10 limbs: a loop over limbs, not points)
        if parent[i] >= 0:
            out[i] = out[parent[i]] @ rel[i]
    return out


def _top_down(parent: np.ndarray) -> list[int]:
    depth = np.zeros(parent.size, np.intp)
    for i in range(parent.size):
        j = i
        while parent[j] >= 0 and depth[i] <= parent.size:
            j = int(parent[j])
            depth[i] += 1
    return [int(i) for i in np.argsort(depth, kind="stable")]


PREDICTORS = {"none": _none, "root": _root, "limbs": _limbs, "joints": _joints}


def predict(
    history: list[tuple[int, np.ndarray]],
    stamp_ns: int,
    mode: str,
    gain: float,
    max_gap_frames: float,
    root: int,
    max_speed_mps: float = 0.0,
    parent: np.ndarray | None = None,
    max_turn_rad_s: float = 0.0,
) -> np.ndarray | None:
    """Predicted (L, 4, 4) poses at `stamp_ns` from the last two (stamp_ns, poses) of `history`.

    None without history; the last pose when only one frame is known or the gap is too long. With
    `max_speed_mps` > 0 the root's predicted displacement is capped at that speed (damped: one wrong, fast
    frame-to-frame motion is not carried on at full speed). With `max_turn_rad_s` > 0 a root that turned
    faster than that between the last two frames is not carried on at all (the last pose): that turn was a
    fit flipping about its symmetric torso (180 degrees in a frame), and extrapolated it would flip back
    and forth every frame.
    """
    if not history:
        return None
    t_last, last = history[-1]
    if len(history) < 2:
        return last.copy()
    t_prev, prev = history[-2]
    period = t_last - t_prev
    if period <= 0 or stamp_ns - t_last > max_gap_frames * period:
        return last.copy()
    s = gain * (stamp_ns - t_last) / period
    if max_turn_rad_s > 0 and period >= 1_000_000:
        turn = last[root, :3, :3] @ prev[root, :3, :3].T
        angle = float(np.arccos(np.clip((np.trace(turn) - 1.0) / 2.0, -1.0, 1.0)))
        if angle > max_turn_rad_s * period * 1e-9:
            return last.copy()
    if max_speed_mps > 0 and period >= 1_000_000:  # stamps under a millisecond apart are frame numbers
        step_m = float(np.linalg.norm(last[root, :3, 3] - prev[root, :3, 3]))
        cap_m = max_speed_mps * (stamp_ns - t_last) * 1e-9
        if s * step_m > cap_m:
            s = cap_m / step_m
    return PREDICTORS[mode](prev, last, s, root, parent)
