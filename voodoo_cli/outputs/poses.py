"""The pose-sequence file `NAME.poses.jsonl`: writer and reader (format in docs/contracts.md).

Line 1 is a header; every further line one frame. The writer streams frames to
`NAME.poses.jsonl.partial` and renames it when closed cleanly. The reader checks every line against
`schemas/pose-sequence.schema.json` and reports the first bad line by number.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from voodoo_cli import __version__
from voodoo_cli.errors import ExportError, InputError
from voodoo_cli.validation import schema_errors

__all__ = [
    "FORMAT",
    "HANIM_LOA1_JOINTS",
    "PoseFrame",
    "PoseSequence",
    "PoseSequenceWriter",
    "frame_record",
    "make_header",
    "read_pose_sequence",
    "rounded",
]

FORMAT = "voodoo-pose-sequence"
VERSION = 1

# H-Anim 2.0 LOA 1 joints, parents first (DESIGN.md names; vl5/sacroiliac where the body defines them).
HANIM_LOA1_JOINTS = (
    "humanoid_root",
    "sacroiliac",
    "l_hip",
    "l_knee",
    "l_talocrural",
    "r_hip",
    "r_knee",
    "r_talocrural",
    "vl5",
    "skullbase",
    "l_shoulder",
    "l_elbow",
    "l_radiocarpal",
    "r_shoulder",
    "r_elbow",
    "r_radiocarpal",
)


def rounded(values: Any, digits: int = 6) -> list[float]:
    """The values as a flat list of floats rounded to `digits` (metres: micrometres), as the file holds them."""
    return [round(float(v), digits) for v in np.asarray(values, dtype=float).ravel()]


def make_header(
    *,
    source_log: str,
    frame_id: str,
    body_model: dict[str, Any],
    tracker_settings: dict[str, Any],
    joint_names: list[str],
    sensors: dict[str, str | None] | None = None,
    calibration: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The header object (line 1) of a pose-sequence file."""
    return {
        "format": FORMAT,
        "version": VERSION,
        "voodoo_version": __version__,
        "source_log": source_log,
        "frame_id": frame_id,
        "units": {"length": "m", "time": "ns", "angle": "rad"},
        "body_model": body_model,
        "tracker_settings": tracker_settings,
        "sensors": sensors or {},
        "joint_names": list(joint_names),
        "calibration": calibration,
    }


def frame_record(
    *,
    t_ns: int,
    frame: int,
    status: str,
    icp_steps: int,
    residual_m: float | None,
    inlier_ratio: float | None,
    measurements: dict[str, int],
    limb2fixed: dict[str, np.ndarray],
    shapes: dict[str, tuple[np.ndarray, np.ndarray, float]],
    joints_xyz: dict[str, np.ndarray],
    skin_tone_crcb: tuple[float, float] | None = None,
) -> dict[str, Any]:
    """One frame object. `limb2fixed` (4, 4) per limb; `shapes` (bottom (2,), top (2,), length);
    `skin_tone_crcb` the person's skin tone the frame's skin blobs were checked against (omitted: None)."""
    from scipy.spatial.transform import Rotation

    limbs = {}
    for name, T in limb2fixed.items():
        q_xyzw = Rotation.from_matrix(np.asarray(T)[:3, :3]).as_quat()
        q_wxyz = np.roll(q_xyzw, 1)
        if q_wxyz[0] < 0:  # one hemisphere, so interpolating consumers see no sign flips
            q_wxyz = -q_wxyz
        bottom, top, length = shapes[name]
        limbs[name] = {
            "position_m": rounded(np.asarray(T)[:3, 3]),
            "orientation_wxyz": rounded(q_wxyz, 7),
            "bottom_radii_m": rounded(bottom),
            "top_radii_m": rounded(top),
            "length_m": round(float(length), 6),
        }
    record = {
        "t_ns": int(t_ns),
        "frame": int(frame),
        "status": status,
        "icp_steps": int(icp_steps),
        "residual_m": None if residual_m is None or not np.isfinite(residual_m) else round(float(residual_m), 6),
        "inlier_ratio": None
        if inlier_ratio is None or not np.isfinite(inlier_ratio)
        else round(float(inlier_ratio), 4),
        "measurements": {k: int(v) for k, v in measurements.items()},
        "limbs": limbs,
        "joints": {k: rounded(v) for k, v in joints_xyz.items()},
    }
    if skin_tone_crcb is not None:
        record["skin_tone_crcb"] = [round(float(v), 2) for v in skin_tone_crcb]
    return record


class PoseSequenceWriter:
    """Stream a pose sequence to `path` atomically: use as a context manager.

    >>> with PoseSequenceWriter(path, header) as w:   # doctest: +SKIP
    ...     w.write(frame_record(...))
    """

    def __init__(self, path: str | os.PathLike[str], header: dict[str, Any]) -> None:
        self.path = Path(path)
        self.header = header
        self._tmp = self.path.with_name(self.path.name + ".partial")
        self._handle = None
        self.frames_written = 0

    def __enter__(self) -> PoseSequenceWriter:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._handle = open(self._tmp, "w", encoding="utf-8")
        except OSError as exc:
            raise ExportError(f"cannot write: {exc.strerror or exc}", path=self.path) from exc
        self._line(self.header)
        return self

    def _line(self, obj: dict[str, Any]) -> None:
        assert self._handle is not None
        self._handle.write(json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n")

    def write(self, record: dict[str, Any]) -> None:
        self._line(record)
        self.frames_written += 1

    def __exit__(self, exc_type, exc, tb) -> None:
        assert self._handle is not None
        self._handle.close()
        if exc_type is None:
            os.replace(self._tmp, self.path)
        else:
            try:
                self._tmp.unlink()
            except OSError:
                pass


@dataclass(frozen=True)
class PoseFrame:
    """One frame of a read pose sequence, with arrays.

    `limb2fixed` limb name -> (4, 4); `joints_xyz` joint name -> (3,) metres in the header's frame_id.
    `record` is the frame's JSON object as read.
    """

    t_ns: int
    index: int
    status: str
    limb2fixed: dict[str, np.ndarray]
    joints_xyz: dict[str, np.ndarray]
    record: dict[str, Any]


@dataclass(frozen=True)
class PoseSequence:
    """A whole pose-sequence file: the header dict and the frames in file order."""

    path: str
    header: dict[str, Any]
    frames: tuple[PoseFrame, ...]

    @property
    def frame_id(self) -> str:
        return self.header["frame_id"]

    @property
    def joint_names(self) -> list[str]:
        return list(self.header["joint_names"])

    def joint_array(self, names: list[str] | None = None) -> np.ndarray:
        """(F, J, 3) joint positions for `names` (default: the header's joint names); NaN where absent."""
        names = self.joint_names if names is None else names
        out = np.full((len(self.frames), len(names), 3), np.nan)
        for i, f in enumerate(self.frames):
            for j, n in enumerate(names):
                if n in f.joints_xyz:
                    out[i, j] = f.joints_xyz[n]
        return out

    def times_ns(self) -> np.ndarray:
        return np.array([f.t_ns for f in self.frames], dtype=np.int64)


def _pose_matrix(limb: dict[str, Any]) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    w, x, y, z = limb["orientation_wxyz"]
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
    T[:3, 3] = limb["position_m"]
    return T


def _iter_lines(path: Path) -> Iterator[tuple[int, dict[str, Any]]]:
    try:
        handle = open(path, encoding="utf-8")
    except FileNotFoundError:
        raise InputError("no such file", path=path) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", path=path) from exc
    with handle:
        for number, line in enumerate(handle, start=1):
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise InputError(f"line {number} is not JSON ({exc}); not a voodoo poses file", path=path) from None
            if not isinstance(obj, dict):
                raise InputError(f"line {number} is not a JSON object; not a voodoo poses file", path=path)
            yield number, obj


def read_pose_sequence(path: str | os.PathLike[str]) -> PoseSequence:
    """Read and validate a pose-sequence file; raise `InputError` naming the file and line if invalid."""
    path = Path(path)
    lines = _iter_lines(path)
    try:
        number, header = next(lines)
    except StopIteration:
        raise InputError("is empty; not a voodoo poses file", path=path) from None
    if header.get("format") != FORMAT:
        raise InputError(f"line {number} has format {header.get('format')!r}, expected {FORMAT!r}", path=path)
    errors = schema_errors(header, "pose-sequence", "header")
    if errors:
        raise InputError(f"header (line {number}) does not match pose-sequence.schema.json {errors[0]}", path=path)
    frames = []
    for number, obj in lines:
        errors = schema_errors(obj, "pose-sequence", "frame")
        if errors:
            raise InputError(f"line {number} does not match pose-sequence.schema.json {errors[0]}", path=path)
        frames.append(
            PoseFrame(
                t_ns=int(obj["t_ns"]),
                index=int(obj["frame"]),
                status=obj["status"],
                limb2fixed={name: _pose_matrix(limb) for name, limb in obj["limbs"].items()},
                joints_xyz={name: np.asarray(v, dtype=float) for name, v in obj["joints"].items()},
                record=obj,
            )
        )
    return PoseSequence(path=str(path), header=header, frames=tuple(frames))
