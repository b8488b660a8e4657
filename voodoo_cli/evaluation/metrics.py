"""Accuracy of a pose sequence against ground truth: per-joint position errors (`voodoo eval`).

Pose frames are matched to truth frames by timestamp: the nearest truth stamp within a tolerance
(default half the median frame period of the poses). Every matched frame counts, whatever its
status: a lost frame's joints are as wrong as they are. The error of a joint is the Euclidean distance
between its estimated and true positions, in millimetres, both in the poses' `frame_id`.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from voodoo_cli.errors import ConfigError, InputError
from voodoo_cli.evaluation.offsets import JointOffsets, body_rotations, constant_offsets, sequence_up
from voodoo_cli.evaluation.truth import read_truth
from voodoo_cli.ingest.types import TruthFrame
from voodoo_cli.json_strict import finite
from voodoo_cli.outputs.poses import PoseSequence, read_pose_sequence

__all__ = [
    "JOINT_GROUPS",
    "WITHIN_MM",
    "EvalReport",
    "JointStats",
    "WorstFrame",
    "evaluate",
    "evaluate_sequences",
    "joint_group",
    "match_by_time",
]

WITHIN_MM = 100.0  # "joints within 10 cm" (issue 4's target: at least 98 %)
N_WORST = 5
JOINT_GROUPS = ("torso/head", "arms", "legs")
_ARM_WORDS = ("shoulder", "elbow", "radiocarpal", "wrist", "hand", "clavicle")
_LEG_WORDS = ("hip", "knee", "talocrural", "ankle", "metatarsophalangeal", "foot", "toe")


def joint_group(name: str) -> str:
    """The plot group of an H-Anim joint name: "arms", "legs" or "torso/head"."""
    if any(word in name for word in _ARM_WORDS):
        return "arms"
    if any(word in name for word in _LEG_WORDS):
        return "legs"
    return "torso/head"


@dataclass(frozen=True)
class JointStats:
    """Error statistics of one joint (or group) over the matched frames, millimetres."""

    mean_mm: float
    median_mm: float
    max_mm: float
    within_10cm_pct: float
    n: int  # (frame, joint) pairs with both an estimate and a truth


@dataclass(frozen=True)
class WorstFrame:
    frame: int
    t_ns: int
    mean_error_mm: float
    worst_joint: str
    worst_error_mm: float


@dataclass(frozen=True, eq=False)
class EvalReport:
    """The result of `evaluate`. Scalars and dicts go to `to_json()`; the per-frame arrays are for the
    CSV and the plot: `errors_mm` (M, J) and `deltas_mm` (M, J, 3) (estimate minus truth, NaN where a
    joint is missing) over the M matched frames, joints in `joints` order."""

    poses_path: str
    truth_path: str
    frame_id: str
    truth_frame_id: str  # "" when the truth does not say (assumed to be `frame_id`)
    joints: tuple[str, ...]
    tolerance_ns: int
    n_pose_frames: int
    n_truth_frames: int
    n_matched: int
    unmatched_frames: tuple[int, ...]  # pose frame indices with no truth within the tolerance
    n_unmatched_truth: int  # truth frames no pose frame was matched to
    overall: JointStats
    tracked_pct: float  # of all pose frames, status != "lost"
    per_joint: dict[str, JointStats]
    per_group: dict[str, JointStats]
    worst_frames: tuple[WorstFrame, ...]
    frame_indices: np.ndarray
    frame_t_ns: np.ndarray
    truth_t_ns: np.ndarray
    frame_status: tuple[str, ...]
    errors_mm: np.ndarray
    deltas_mm: np.ndarray
    files: tuple[str, ...] = field(default=())
    offsets: JointOffsets | None = None  # the constant part of each joint's error (offsets.py)

    @property
    def mean_error_mm(self) -> float:
        return self.overall.mean_mm

    @property
    def within_10cm_pct(self) -> float:
        return self.overall.within_10cm_pct

    def to_dict(self) -> dict[str, Any]:
        def stats(s: JointStats) -> dict[str, Any]:
            return {
                "mean_mm": s.mean_mm,
                "median_mm": s.median_mm,
                "max_mm": s.max_mm,
                "within_10cm_pct": s.within_10cm_pct,
                "n": s.n,
            }

        offsets = self.offsets
        return finite(
            {
                "poses": self.poses_path,
                "truth": self.truth_path,
                "frame_id": self.frame_id,
                "truth_frame_id": self.truth_frame_id or None,
                "joints": list(self.joints),
                "tolerance_ns": self.tolerance_ns,
                "pose_frames": self.n_pose_frames,
                "truth_frames": self.n_truth_frames,
                "matched_frames": self.n_matched,
                "unmatched_frames": list(self.unmatched_frames),
                "unmatched_truth_frames": self.n_unmatched_truth,
                "mean_error_mm": self.overall.mean_mm,
                "median_error_mm": self.overall.median_mm,
                "max_error_mm": self.overall.max_mm,
                "within_10cm_pct": self.overall.within_10cm_pct,
                "tracked_pct": self.tracked_pct,
                "per_group": {k: stats(v) for k, v in self.per_group.items()},
                "per_joint": {k: stats(v) for k, v in self.per_joint.items()},
                "constant_offsets": None if offsets is None else {
                    "frame": offsets.frame,
                    "axes": list(offsets.axes),
                    "mean_error_without_offsets_mm": offsets.mean_without_offset_mm,
                    "per_joint": {
                        k: {"offset_mm": list(offsets.offset_mm[k]),
                            "mean_without_offset_mm": offsets.without_offset_mm[k]}
                        for k in self.joints
                    },
                },
                "worst_frames": [
                    {
                        "frame": w.frame,
                        "t_ns": w.t_ns,
                        "mean_error_mm": w.mean_error_mm,
                        "worst_joint": w.worst_joint,
                        "worst_error_mm": w.worst_error_mm,
                    }
                    for w in self.worst_frames
                ],
                "files": list(self.files),
            }
        )

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    def to_text(self) -> str:
        o = self.overall
        lines = [
            f"poses {self.poses_path}: {self.n_pose_frames} frames; truth {self.truth_path}: "
            f"{self.n_truth_frames} frames; frame_id {self.frame_id}"
            + ("" if self.truth_frame_id else " (truth gives none: assumed the same)"),
            f"matched {self.n_matched} of {self.n_pose_frames} pose frames within {self.tolerance_ns / 1e6:.3g} ms"
            + (f"; {len(self.unmatched_frames)} unmatched: {_short_list(self.unmatched_frames)}"
               if self.unmatched_frames else "")
            + (f"; {self.n_unmatched_truth} truth frames unused" if self.n_unmatched_truth else ""),
            f"mean joint error {o.mean_mm:.1f} mm (median {o.median_mm:.1f}, max {o.max_mm:.1f}); "
            f"joints within 10 cm {o.within_10cm_pct:.2f} %; frames tracked {self.tracked_pct:.2f} %",
            "per group: " + ", ".join(f"{g} {s.mean_mm:.1f} mm" for g, s in self.per_group.items()),
        ]  # fmt: skip
        off = self.offsets
        head = f"{'joint':<16} {'mean mm':>9} {'median':>9} {'max':>9} {'<10cm %':>8}"
        if off is not None:
            lines.append(f"without each joint's constant offset ({off.frame} frame: {', '.join(off.axes)}): "
                         f"{off.mean_without_offset_mm:.1f} mm")  # fmt: skip
            head += f"  {'offset mm (' + ', '.join(off.axes) + ')':>32} {'without':>8}"
        lines += ["", head]
        for name, s in self.per_joint.items():
            row = f"{name:<16} {s.mean_mm:9.1f} {s.median_mm:9.1f} {s.max_mm:9.1f} {s.within_10cm_pct:8.2f}"
            if off is not None:
                o = off.offset_mm[name]
                row += f"  {f'{o[0]:.0f}, {o[1]:.0f}, {o[2]:.0f}':>32} {off.without_offset_mm[name]:8.1f}"
            lines.append(row)
        if self.worst_frames:
            lines += ["", "worst frames: " + "; ".join(
                f"{w.frame} ({w.mean_error_mm:.1f} mm, {w.worst_joint} {w.worst_error_mm:.1f} mm)"
                for w in self.worst_frames
            )]  # fmt: skip
        if self.files:
            lines += ["", "wrote " + ", ".join(self.files)]
        return "\n".join(lines)


def _short_list(values: tuple[int, ...], n: int = 10) -> str:
    shown = ", ".join(str(v) for v in values[:n])
    return shown + (f", … ({len(values) - n} more)" if len(values) > n else "")


def _median_period_ns(stamps: np.ndarray) -> float | None:
    d = np.diff(np.unique(stamps))
    return float(np.median(d)) if d.size else None


def match_by_time(pose_t_ns: np.ndarray, truth_t_ns: np.ndarray, tolerance_ns: int) -> np.ndarray:
    """Index into sorted `truth_t_ns` (T,) of the nearest truth stamp for each pose stamp (P,), or -1
    when the nearest is farther than `tolerance_ns`."""
    truth = np.asarray(truth_t_ns, dtype=np.int64)
    poses = np.asarray(pose_t_ns, dtype=np.int64)
    if truth.size == 0:
        return np.full(poses.shape, -1, dtype=np.int64)
    right = np.clip(np.searchsorted(truth, poses), 0, truth.size - 1)
    left = np.clip(right - 1, 0, truth.size - 1)
    nearest = np.where(np.abs(truth[left] - poses) <= np.abs(truth[right] - poses), left, right)
    return np.where(np.abs(truth[nearest] - poses) <= tolerance_ns, nearest, -1)


def _stats(errors_mm: np.ndarray) -> JointStats:
    e = errors_mm[np.isfinite(errors_mm)]
    if e.size == 0:
        return JointStats(math.nan, math.nan, math.nan, math.nan, 0)
    return JointStats(
        mean_mm=float(e.mean()),
        median_mm=float(np.median(e)),
        max_mm=float(e.max()),
        within_10cm_pct=100.0 * float(np.count_nonzero(e <= WITHIN_MM)) / e.size,
        n=int(e.size),
    )


def _choose_joints(
    poses: PoseSequence, truth: list[TruthFrame], joints: list[str] | None, truth_path: str
) -> list[str]:
    in_truth = set().union(*(f.joints_xyz for f in truth))
    if joints is None:
        chosen = [n for n in poses.joint_names if n in in_truth]
        if not chosen:
            raise InputError(
                f"no joint in common between the poses ({', '.join(poses.joint_names)}) and the truth "
                f"({', '.join(sorted(in_truth))})",
                path=truth_path,
            )
        return chosen
    unknown = [n for n in joints if n not in poses.joint_names or n not in in_truth]
    if unknown:
        common = [n for n in poses.joint_names if n in in_truth]
        raise ConfigError(f"--joints: {', '.join(unknown)} not in both poses and truth; available: {', '.join(common)}")
    return list(dict.fromkeys(joints))


def _truth_xyz(truth: list[TruthFrame], rows: np.ndarray, names: list[str]) -> np.ndarray:
    """(M, J, 3) the true positions of `names` in the truth frames `rows` (M,), NaN where a frame lacks one."""
    out = np.full((len(rows), len(names), 3), np.nan)
    for row, t_index in enumerate(rows):
        joints_xyz = truth[t_index].joints_xyz
        for j, name in enumerate(names):
            if name in joints_xyz:
                out[row, j] = joints_xyz[name]
    return out


def check_truth_frame(truth: list[TruthFrame], poses: PoseSequence, truth_path: str | os.PathLike[str]) -> str:
    """The frame_id the truth names ("" when none does); `InputError` naming `truth_path` unless every truth
    frame that names one names the poses'."""
    frame_ids = sorted({f.frame_id for f in truth if f.frame_id})
    if any(fid != poses.frame_id for fid in frame_ids):
        raise InputError(
            f"truth frame_id {', '.join(repr(f) for f in frame_ids)} differs from the poses' frame_id "
            f"{poses.frame_id!r} ({poses.path}); both must be in the same frame",
            path=truth_path,
        )
    return frame_ids[0] if frame_ids else ""


def evaluate_sequences(
    poses: PoseSequence,
    truth: list[TruthFrame],
    *,
    truth_path: str,
    joints: list[str] | None = None,
    tolerance_ns: int | None = None,
) -> EvalReport:
    """Evaluate a read pose sequence against truth frames (sorted by stamp); see `evaluate`."""
    truth_frame_id = check_truth_frame(truth, poses, truth_path)
    names = _choose_joints(poses, truth, joints, truth_path)
    pose_t = poses.times_ns()
    truth_t = np.array([f.stamp_ns for f in truth], dtype=np.int64)
    if tolerance_ns is None:
        period = _median_period_ns(pose_t) or _median_period_ns(truth_t)
        tolerance_ns = int(period // 2) if period else 0
    if tolerance_ns < 0:
        raise ConfigError(f"the matching tolerance must be >= 0 ns, got {tolerance_ns}")
    match = match_by_time(pose_t, truth_t, tolerance_ns)
    matched = np.flatnonzero(match >= 0)
    if matched.size == 0:
        span = (
            f"poses t_ns {pose_t.min()}..{pose_t.max()}, truth t_ns {truth_t.min()}..{truth_t.max()}"
            if pose_t.size
            else "the poses file has no frames"
        )
        raise InputError(
            f"no pose frame of {poses.path} has a truth frame within {tolerance_ns / 1e6:.3g} ms ({span})",
            path=truth_path,
        )
    estimate = poses.joint_array(names)[matched]  # (M, J, 3)
    deltas_mm = (estimate - _truth_xyz(truth, match[matched], names)) * 1e3
    errors_mm = np.linalg.norm(deltas_mm, axis=2)
    # the person's own frame for the constant offsets, from joints the evaluation may not include
    body = _truth_xyz(truth, match[matched], ["l_hip", "r_hip", "skullbase", "l_shoulder", "r_shoulder"])
    l_hip, r_hip, skull = body[:, 0], body[:, 1], body[:, 2]
    up = sequence_up(l_hip, r_hip, skull, 0.5 * (body[:, 3] + body[:, 4]))
    rotations = body_rotations(l_hip, r_hip, up)

    groups = np.array([joint_group(n) for n in names])
    per_group = {g: _stats(errors_mm[:, groups == g]) for g in JOINT_GROUPS if np.any(groups == g)}
    frame_indices = np.array([poses.frames[i].index for i in matched], dtype=np.int64)
    finite = np.isfinite(errors_mm)
    counts = finite.sum(axis=1)
    frame_mean = np.where(counts > 0, np.where(finite, errors_mm, 0.0).sum(axis=1) / np.maximum(counts, 1), np.nan)
    order = np.argsort(-np.nan_to_num(frame_mean, nan=-1.0), kind="stable")[:N_WORST]
    worst = []
    for row in order:
        if not np.isfinite(frame_mean[row]):
            continue
        j = int(np.nanargmax(errors_mm[row]))
        worst.append(
            WorstFrame(
                frame=int(frame_indices[row]),
                t_ns=int(pose_t[matched[row]]),
                mean_error_mm=float(frame_mean[row]),
                worst_joint=names[j],
                worst_error_mm=float(errors_mm[row, j]),
            )
        )
    statuses = [f.status for f in poses.frames]
    return EvalReport(
        poses_path=poses.path,
        truth_path=str(truth_path),
        frame_id=poses.frame_id,
        truth_frame_id=truth_frame_id,
        joints=tuple(names),
        tolerance_ns=int(tolerance_ns),
        n_pose_frames=len(poses.frames),
        n_truth_frames=len(truth),
        n_matched=int(matched.size),
        unmatched_frames=tuple(int(poses.frames[i].index) for i in np.flatnonzero(match < 0)),
        n_unmatched_truth=int(truth_t.size - np.unique(match[matched]).size),
        overall=_stats(errors_mm),
        tracked_pct=100.0 * sum(s != "lost" for s in statuses) / len(statuses),
        per_joint={n: _stats(errors_mm[:, j]) for j, n in enumerate(names)},
        per_group=per_group,
        worst_frames=tuple(worst),
        frame_indices=frame_indices,
        frame_t_ns=pose_t[matched],
        truth_t_ns=truth_t[match[matched]],
        frame_status=tuple(statuses[i] for i in matched),
        errors_mm=errors_mm,
        deltas_mm=deltas_mm,
        offsets=constant_offsets(deltas_mm, tuple(names), rotations, poses.frame_id),
    )


def evaluate(
    poses_path: str | os.PathLike[str],
    truth_path: str | os.PathLike[str],
    *,
    joints: list[str] | None = None,
    tolerance_ns: int | None = None,
) -> EvalReport:
    """Per-joint position errors of the pose sequence at `poses_path` against the ground truth at
    `truth_path` (a simulated MCAP log with a truth channel, or a JSON Lines / JSON / CSV truth file).

    `joints` restricts the evaluation to those H-Anim names (default: every joint in both);
    `tolerance_ns` is the largest stamp difference of a match (default half the median frame period).
    `InputError` for unreadable inputs, a frame_id mismatch or no matched frame; `ConfigError` for
    unknown `joints`.
    """
    poses = read_pose_sequence(poses_path)
    truth = read_truth(truth_path)
    return evaluate_sequences(poses, truth, truth_path=str(Path(truth_path)), joints=joints, tolerance_ns=tolerance_ns)
