"""BVH (Biovision hierarchy) export of a pose sequence: the tracked skeleton and its motion.

The skeleton is `skeleton.skeleton_motion`'s: H-Anim joint names, the H-Anim frame (+Y up, +Z the way
the person faces, +X the person's left, which is what BVH tools expect), lengths in metres. The root has
`Xposition Yposition Zposition Zrotation Xrotation Yrotation`, every other joint `Zrotation Xrotation
Yrotation` (intrinsic Z, then X, then Y: R = Rz Rx Ry, the most common BVH order), angles in degrees,
unwrapped per channel so that consecutive frames never jump by 360. The root's OFFSET is zero and its
position channels are absolute. A joint that is not rigid on its parent's segment (the default body's
skullbase sits on the head, which pivots at the neck below it; sizes calibrated during the run) also
gets position channels, holding its whole local translation (they replace its OFFSET, which keeps the
median for the rest pose), so that forward kinematics reproduces the tracked positions exactly.
Leaf joints get an End Site: the far end of the limb they turn, else
the H-Anim default offset to their LOA 1 child (ankle to toes), else 30% of their own bone continued.
BVH has one frame time: the median interval of the stamps (the CSV and TUM exports keep exact stamps).
"""

from __future__ import annotations

import os
import warnings

import numpy as np

from voodoo_cli.outputs.atomic import atomic_output
from voodoo_cli.outputs.poses import PoseSequence
from voodoo_cli.outputs.skeleton import (
    HANIM_DEFAULT_CENTERS_M,
    HANIM_LOA1_PARENTS,
    SkeletonMotion,
    skeleton_motion,
)
from voodoo_cli.outputs.tables import fmt

__all__ = ["DEFAULT_FRAME_TIME_S", "bvh_text", "end_site_offsets", "euler_zxy_deg", "write_bvh"]

DEFAULT_FRAME_TIME_S = 1.0 / 30.0  # a single-frame export has no interval of its own


def euler_zxy_deg(R: np.ndarray) -> np.ndarray:
    """(F, 3, 3) rotations -> (F, 3) intrinsic Z, X, Y angles in degrees, unwrapped along F."""
    from scipy.spatial.transform import Rotation

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # gimbal lock: the angles still compose to R
        angles = Rotation.from_matrix(R).as_euler("ZXY", degrees=True)
    # Adding 360 to any one angle leaves the rotation unchanged, so each channel unwraps on its own.
    return np.unwrap(angles, axis=0, period=360.0)


def end_site_offsets(seq: PoseSequence, motion: SkeletonMotion, positions: list[int]) -> dict[int, np.ndarray]:
    """End Site offset (3,) per leaf joint index, in the leaf's rest-aligned frame (H-Anim axes)."""
    out = {}
    frames = [seq.frames[i] for i in positions]
    W = motion.fixed2hanim
    for j, name in enumerate(motion.joint_names):
        if motion.children(j):
            continue
        limb = motion.drives[j]
        if limb is not None:
            tips = []
            for f in frames:
                T = f.limb2fixed[limb]
                length = float(f.record["limbs"][limb]["length_m"])
                tips.append(W[:3, :3] @ (T[:3, :3] @ [0.0, 0.0, length] + T[:3, 3]) + W[:3, 3])
            rel = np.einsum("fba,fb->fa", motion.global_R[:, j], np.asarray(tips) - motion.joints_hanim_m[:, j])
            out[j] = np.median(rel, axis=0)
            continue
        kids = [k for k, p in HANIM_LOA1_PARENTS.items() if p == name]
        if kids:
            out[j] = np.subtract(HANIM_DEFAULT_CENTERS_M[kids[0]], HANIM_DEFAULT_CENTERS_M[name])
        elif np.linalg.norm(motion.offsets_m[j]) > 1e-6:
            out[j] = 0.3 * motion.offsets_m[j]
        else:
            out[j] = np.array([0.0, 0.1, 0.0])
    return out


def bvh_text(motion: SkeletonMotion, end_sites: dict[int, np.ndarray]) -> str:
    """The whole BVH file as text."""
    lines = ["HIERARCHY"]

    def vec(v) -> str:
        return " ".join(fmt(x) for x in v)

    def joint(j: int, depth: int) -> None:
        pad = "\t" * depth
        kind = "ROOT" if motion.parents[j] < 0 else "JOINT"
        lines.append(f"{pad}{kind} {motion.joint_names[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}\tOFFSET {vec(motion.offsets_m[j])}")
        if motion.parents[j] < 0 or motion.translated[j]:
            lines.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation")
        else:
            lines.append(f"{pad}\tCHANNELS 3 Zrotation Xrotation Yrotation")
        kids = motion.children(j)
        for k in kids:
            joint(k, depth + 1)
        if not kids:
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {vec(end_sites[j])}", f"{pad}\t}}"])
        lines.append(f"{pad}}}")

    joint(0, 0)
    order = _channel_order(motion)
    n_f = motion.local_R.shape[0]
    dt = np.diff(motion.times_ns) / 1e9
    frame_time = float(np.median(dt)) if dt.size and np.median(dt) > 0 else DEFAULT_FRAME_TIME_S
    lines += ["MOTION", f"Frames: {n_f}", f"Frame Time: {fmt(frame_time, 9)}"]
    angles = {j: euler_zxy_deg(motion.local_R[:, j]) for j in order}
    for i in range(n_f):
        values = []
        for j in order:
            if motion.parents[j] < 0:
                values += [fmt(v) for v in motion.root_positions_m[i]]
            elif motion.translated[j]:
                values += [fmt(v) for v in motion.local_translations_m[i, j]]
            values += [fmt(v) for v in angles[j][i]]
        lines.append(" ".join(values))
    return "\n".join(lines) + "\n"


def _channel_order(motion: SkeletonMotion) -> list[int]:
    """Joint indices in the depth-first order in which the hierarchy lists them (= channel order)."""
    order: list[int] = []

    def visit(j: int) -> None:
        order.append(j)
        for k in motion.children(j):
            visit(k)

    visit(0)
    return order


def write_bvh(seq: PoseSequence, path: str | os.PathLike[str], positions: list[int]) -> SkeletonMotion:
    """Write frames `positions` (indices into `seq.frames`) as BVH; returns the skeleton written."""
    motion = skeleton_motion(seq, positions)
    text = bvh_text(motion, end_site_offsets(seq, motion, positions))
    with atomic_output(path) as out:
        out.write(text)
    return motion
