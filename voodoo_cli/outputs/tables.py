"""Text tables of a pose sequence for analysis tools: the root trajectory (TUM) and every joint (CSV).

Both stay in the file's fixed frame (`frame_id` of the poses header) and keep the exact stamps.

* TUM RGB-D trajectory format: one line per frame, `timestamp tx ty tz qx qy qz qw`, the timestamp in
  seconds written from the integer nanoseconds digit by digit (a float would lose the nanoseconds), the
  position of `humanoid_root` (the root limb's origin when the body has no such joint) and the root
  limb's orientation, quaternion scalar last as the format wants. Lines starting with '#' are comments.
* CSV: one row per frame and joint, `frame,t_ns,status,joint,x_m,y_m,z_m`, joints in the header's order.
"""

from __future__ import annotations

import csv
import os

import numpy as np

from voodoo_cli.outputs.atomic import atomic_output
from voodoo_cli.outputs.poses import PoseSequence

__all__ = ["CSV_COLUMNS", "fmt", "seconds_text", "write_joints_csv", "write_tum"]

CSV_COLUMNS = ("frame", "t_ns", "status", "joint", "x_m", "y_m", "z_m")


def fmt(value: float, digits: int = 6) -> str:
    """Fixed-point text with no negative zero (so golden files do not flip on -0.000000)."""
    return f"{round(float(value), digits) + 0.0:.{digits}f}"


def seconds_text(t_ns: int) -> str:
    """Integer nanoseconds as exact decimal seconds, '1700000000.066666667'."""
    sign = "-" if t_ns < 0 else ""
    s, ns = divmod(abs(int(t_ns)), 1_000_000_000)
    return f"{sign}{s}.{ns:09d}"


def _root_limb(seq: PoseSequence) -> str:
    for limb in seq.header["body_model"].get("limbs", []):
        if limb.get("parent") is None and limb["name"] in seq.frames[0].limb2fixed:
            return limb["name"]
    return next(iter(seq.frames[0].limb2fixed))


def write_tum(seq: PoseSequence, path: str | os.PathLike[str], positions: list[int]) -> int:
    """Write the root trajectory of frames `positions` (indices into `seq.frames`); returns lines written."""
    from scipy.spatial.transform import Rotation

    root_limb = _root_limb(seq)
    with atomic_output(path) as out:
        out.write(f"# voodoo root trajectory of {os.path.basename(seq.path)} in frame {seq.frame_id}: "
                  f"humanoid_root position, {root_limb} orientation\n")
        out.write("# timestamp tx ty tz qx qy qz qw\n")
        for i in positions:
            f = seq.frames[i]
            T = f.limb2fixed[root_limb]
            xyz = f.joints_xyz.get("humanoid_root", T[:3, 3])
            q_xyzw = Rotation.from_matrix(T[:3, :3]).as_quat()
            if q_xyzw[3] < 0:  # one hemisphere, as in the poses file
                q_xyzw = -q_xyzw
            values = [fmt(v) for v in xyz] + [fmt(v, 7) for v in q_xyzw]
            out.write(seconds_text(f.t_ns) + " " + " ".join(values) + "\n")
    return len(positions)


def write_joints_csv(seq: PoseSequence, path: str | os.PathLike[str], positions: list[int]) -> int:
    """Write one row per frame and joint of frames `positions`; returns the number of data rows."""
    rows = 0
    with atomic_output(path) as out:
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(CSV_COLUMNS)
        for i in positions:
            f = seq.frames[i]
            for name in seq.joint_names:
                if name not in f.joints_xyz:
                    continue
                xyz = np.asarray(f.joints_xyz[name], dtype=float)
                writer.writerow([f.index, f.t_ns, f.status, name, *(fmt(v) for v in xyz)])
                rows += 1
    return rows
