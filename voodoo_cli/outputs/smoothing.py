"""Smoothing the pose sequence in time, as it is written (`smoothing` settings; docs/tracker.md "Smoothing").

Each frame's fit carries noise of its own: which points the downsampling kept, the depth noise on them,
where the ICP stopped. A recorded log is tracked after the fact, so a frame's pose may also look at the
frames after it. Every tracked frame is written as the value at its time of a polynomial of `degree` in
time, fitted by weighted least squares to the tracked frames within `reach_sigmas` sigma of it, with
Gaussian weights (`sigma_s`, in seconds, so that 15 and 30 Hz logs are smoothed alike): a Savitzky-Golay
filter for frames that need not be evenly spaced. Degree 0 is the weighted mean; degree 2 (shipped) keeps
a wave's turning points, which a mean shaves off (a 2 Hz wave loses a fifth of its amplitude to a
Gaussian mean of 0.05 s). Positions (limb origins and joints) and the unit quaternions of the
orientations (each first turned into the frame's own hemisphere, the result normalised) are smoothed
alike; limb sizes are kept.

Only frames of one run are mixed: a run is a stretch of frames with status "tracking" after a
"reinitialised" (or the first tracked) frame, with no gap longer than the reach. A lost frame or a
re-initialisation ends it, so a pose is never averaged with the model a jump left behind or with the
person found again. The writer emits a frame once the frames up to `reach` after it have arrived (a lag
of `reach_sigmas * sigma_s`), and the rest of the run when it ends.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from voodoo_cli.outputs.poses import rounded

__all__ = ["PoseSmoother", "local_fit_weights"]

_TRACKED = ("tracking", "reinitialised")


def local_fit_weights(dt_sigmas: np.ndarray, degree: int) -> np.ndarray:
    """(K,) weights h such that h @ x is the value at dt 0 of the polynomial of `degree` fitted to samples
    x (K,) at the times `dt_sigmas` (K,; in sigmas from the frame) by least squares with Gaussian weights.
    They sum to 1 (a constant is kept) and, with degree d, keep any polynomial of degree d; some are
    negative for d >= 2. The degree is lowered where the samples cannot fix it (d + 1 distinct times)."""
    dt = np.asarray(dt_sigmas, dtype=float)
    g = np.exp(-0.5 * dt**2)
    degree = min(int(degree), len(np.unique(np.round(dt, 9))) - 1)
    if degree <= 0:
        return g / g.sum()
    A = np.vander(dt, degree + 1, increasing=True)  # (K, d + 1): 1, dt, dt^2, ...
    # the first row of (A' G A)^-1 A' G: the fitted polynomial's value at dt 0
    return np.linalg.solve(A.T @ (g[:, None] * A), A.T * g)[0]


def _seconds(record: dict[str, Any]) -> float:
    return int(record["t_ns"]) * 1e-9


class PoseSmoother:
    """Fixed-lag smoothing of frame records (`outputs.poses.frame_record` dicts), in order: the local fit of
    a polynomial of `degree` with Gaussian weights of `sigma_s` seconds, over `reach_sigmas` sigma.

    `push(record)` returns the records that are ready to be written (smoothed where they were tracked),
    `flush()` the rest; together they return every record pushed, once, in the order pushed. With
    `sigma_s` 0 every record is returned as it comes."""

    def __init__(self, sigma_s: float, reach_sigmas: float = 3.0, degree: int = 0) -> None:
        self.sigma_s = float(sigma_s)
        self.reach_s = float(reach_sigmas) * self.sigma_s
        self.degree = int(degree)
        self._run: list[dict[str, Any]] = []  # the current run's records, oldest first (some already written)
        self._next = 0  # index in `_run` of the first record not yet returned
        self._out: deque[dict[str, Any]] = deque()

    def push(self, record: dict[str, Any]) -> list[dict[str, Any]]:
        if self.sigma_s <= 0:
            return [record]
        status = record.get("status")
        tracked = status in _TRACKED and bool(record.get("limbs"))
        if self._run and (not tracked or status == "reinitialised" or self._gap_s(record) > self.reach_s):
            self._end_run()
        if tracked:
            self._run.append(record)
            self._emit_ready()
        else:
            self._out.append(record)
        return self._take()

    def flush(self) -> list[dict[str, Any]]:
        if self._run:
            self._end_run()
        return self._take()

    def _gap_s(self, record: dict[str, Any]) -> float:
        return _seconds(record) - _seconds(self._run[-1])

    def _take(self) -> list[dict[str, Any]]:
        out = list(self._out)
        self._out.clear()
        return out

    def _emit_ready(self) -> None:
        """Smooth and queue every record whose later neighbours within the reach have all arrived."""
        newest_s = _seconds(self._run[-1])
        while self._next < len(self._run) and _seconds(self._run[self._next]) + self.reach_s <= newest_s:
            self._out.append(self._smoothed(self._next))
            self._next += 1
        self._drop_old()

    def _end_run(self) -> None:
        while self._next < len(self._run):
            self._out.append(self._smoothed(self._next))
            self._next += 1
        self._run, self._next = [], 0

    def _drop_old(self) -> None:
        """Forget the written records no pending one can reach any more."""
        # the oldest record still to be written (or the newest, when all are)
        oldest_needed_s = _seconds(self._run[min(self._next, len(self._run) - 1)]) - self.reach_s
        k = 0
        while k < self._next and _seconds(self._run[k]) < oldest_needed_s:
            k += 1
        if k:
            del self._run[:k]
            self._next -= k

    def _smoothed(self, i: int) -> dict[str, Any]:
        """Record `i` of the run as the local fit (`local_fit_weights`) of the run's records within the reach
        (a new dict)."""
        centre = self._run[i]
        t_i = _seconds(centre)
        near = [r for r in self._run if abs(_seconds(r) - t_i) <= self.reach_s]
        if len(near) < 2:
            return centre
        dt = np.array([_seconds(r) - t_i for r in near])
        w = local_fit_weights(dt / self.sigma_s, self.degree)
        out = dict(centre)
        limbs = {}
        for name, limb in centre["limbs"].items():
            if not all(name in r["limbs"] for r in near):
                limbs[name] = limb
                continue
            p = np.array([r["limbs"][name]["position_m"] for r in near])  # (K, 3)
            q = np.array([r["limbs"][name]["orientation_wxyz"] for r in near])  # (K, 4)
            q0 = np.asarray(limb["orientation_wxyz"], dtype=float)
            q *= np.where(q @ q0 < 0.0, -1.0, 1.0)[:, None]  # the same hemisphere as the frame's own
            qm = w @ q
            if np.linalg.norm(qm) < 0.5:  # the turn is too fast for the fit (not seen on real tracks)
                qm = q0
            qm /= np.linalg.norm(qm)
            if qm[0] < 0:  # the writer's hemisphere (w >= 0)
                qm = -qm
            limbs[name] = {**limb, "position_m": rounded(w @ p), "orientation_wxyz": rounded(qm, 7)}
        out["limbs"] = limbs
        joints = {}
        for name, xyz in centre["joints"].items():
            if all(name in r["joints"] for r in near):
                joints[name] = rounded(w @ np.array([r["joints"][name] for r in near]))
            else:
                joints[name] = xyz
        out["joints"] = joints
        return out
