"""A tracked pose sequence as an animated joint skeleton in the H-Anim frame (shared by H-Anim and BVH).

The pose file gives, per frame, every limb's pose and every joint's position in the log's fixed frame.
Animation formats want a joint tree with constant offsets and one rotation per joint and frame. This
module derives both, for any body model:

* **Tree.** The H-Anim 2.0 LOA 1 joint tree restricted to the joints the file has: a joint's parent is
  its nearest ancestor (in the H-Anim tree) that the file has. A body with several top joints and no
  `humanoid_root` (e.g. legs and arms without the root joint) gets a synthetic `humanoid_root` at the
  origin of the body's root limb.
* **Which limb a joint turns.** A limb is turned by the joint at its proximal end (limb frame z = 0, see
  docs/contracts.md): in the rest pose, each limb's origin is matched to the nearest joint (within a
  tolerance; ties go to the joint higher in the tree, so `humanoid_root` turns the torso rather than
  `sacroiliac`). A joint that turns no limb (sacroiliac, vl5, the wrists and ankles of the default body)
  moves with the limb it is defined on, usually its parent's, so its local rotation is the identity.
* **Rotations.** A limb's motion relative to its rest pose is `R_limb(t) R_limb_rest^T`; the segment's
  global rotation is that motion expressed in the H-Anim frame, and a joint's local rotation is its
  segment's global rotation made relative to its parent's (the joint carries no rest rotation, as in
  H-Anim, where every joint's rest orientation is the humanoid's).
* **Offsets.** A child's offset from its parent is the child's position in the parent segment's rest-aligned
  frame, taken per frame and reduced with the median over frames. With constant limb sizes this is exact
  and forward kinematics reproduces the tracked joint positions; when shape calibration changes the sizes
  during the sequence, the median sizes are used (documented in docs/convert.md).
* **H-Anim frame.** +Y up, +Z the way the person faces, +X the person's left, built from the first
  exported frame's body: up is the root limb's body-up axis (snapped to the nearest axis of the fixed
  frame when within 15 degrees, so a REP-103 `base_link` gives exactly +z and an optical frame -y);
  the person's left from the hips and shoulders (l minus r) where the file has them, else the root
  limb's body-left axis. The origin is on the floor below the top joint of the first frame (its rest
  height above the body frame's floor).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from voodoo_cli.errors import InputError
from voodoo_cli.outputs.poses import PoseSequence

__all__ = [
    "BODY2HANIM",
    "HANIM_DEFAULT_CENTERS_M",
    "HANIM_LOA1_PARENTS",
    "HANIM_LOA1_SEGMENTS",
    "SkeletonMotion",
    "forward_kinematics",
    "hanim_frame",
    "select_frames",
    "skeleton_motion",
]

# H-Anim 2.0 (ISO/IEC 19774-1:2019) LOA 1 joint tree, parents first. The tree skips the LOA 2+ joints
# in between (vl5 -> ... -> vc1 -> skullbase, vl5 -> ... -> l_acromioclavicular -> l_shoulder).
HANIM_LOA1_PARENTS: dict[str, str | None] = {
    "humanoid_root": None,
    "sacroiliac": "humanoid_root",
    "l_hip": "sacroiliac",
    "l_knee": "l_hip",
    "l_talocrural": "l_knee",
    "l_metatarsophalangeal_2": "l_talocrural",
    "r_hip": "sacroiliac",
    "r_knee": "r_hip",
    "r_talocrural": "r_knee",
    "r_metatarsophalangeal_2": "r_talocrural",
    "vl5": "humanoid_root",
    "skullbase": "vl5",
    "l_shoulder": "vl5",
    "l_elbow": "l_shoulder",
    "l_radiocarpal": "l_elbow",
    "r_shoulder": "vl5",
    "r_elbow": "r_shoulder",
    "r_radiocarpal": "r_elbow",
}

# The LOA 1 segment each joint carries (H-Anim 2.0 names; the X3D 4.0 schema lists them).
HANIM_LOA1_SEGMENTS: dict[str, str] = {
    "humanoid_root": "sacrum",
    "sacroiliac": "pelvis",
    "l_hip": "l_thigh",
    "l_knee": "l_calf",
    "l_talocrural": "l_talus",
    "l_metatarsophalangeal_2": "l_tarsal_proximal_phalanx_2",
    "r_hip": "r_thigh",
    "r_knee": "r_calf",
    "r_talocrural": "r_talus",
    "r_metatarsophalangeal_2": "r_tarsal_proximal_phalanx_2",
    "vl5": "l5",
    "skullbase": "skull",
    "l_shoulder": "l_upperarm",
    "l_elbow": "l_forearm",
    "l_radiocarpal": "l_carpal",
    "r_shoulder": "r_upperarm",
    "r_elbow": "r_forearm",
    "r_radiocarpal": "r_carpal",
}

# H-Anim 2.0 default joint centres (metres, H-Anim frame), as given in the X3D 4.0 schema's joint-name
# annotations. Used only to place joints a body model does not define (e.g. the toes).
HANIM_DEFAULT_CENTERS_M: dict[str, tuple[float, float, float]] = {
    "humanoid_root": (0.0, 0.824, 0.0277),
    "sacroiliac": (0.0, 0.9149, 0.0016),
    "l_hip": (0.0961, 0.9124, -0.0001),
    "l_knee": (0.1040, 0.4867, 0.0308),
    "l_talocrural": (0.1101, 0.0656, -0.0736),
    "l_metatarsophalangeal_2": (0.1086, 0.0001, 0.0368),
    "r_hip": (-0.0950, 0.9171, 0.0029),
    "r_knee": (-0.0867, 0.4913, 0.0318),
    "r_talocrural": (-0.0801, 0.0712, -0.0766),
    "r_metatarsophalangeal_2": (-0.0801, 0.0000, 0.0368),
    "vl5": (0.0028, 1.0568, -0.0776),
    "skullbase": (0.0044, 1.6209, 0.0236),
    "l_shoulder": (0.2029, 1.4376, -0.0387),
    "l_elbow": (0.2014, 1.1357, -0.0682),
    "l_radiocarpal": (0.1984, 0.8663, -0.0583),
    "r_shoulder": (-0.1907, 1.4407, -0.0325),
    "r_elbow": (-0.1949, 1.1388, -0.0620),
    "r_radiocarpal": (-0.1959, 0.8694, -0.0521),
}

# Body frame (REP-103: x forward, y left, z up) to H-Anim frame (X left, Y up, Z forward):
# hanim = (y_body, z_body, x_body), docs/contracts.md.
BODY2HANIM = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])

_SNAP_UP_DEG = 15.0  # snap "up" to a fixed-frame axis within this angle (a level camera or base_link)
_RIGID_TOL_M = 2e-4  # a child offset varying more than this (the file rounds to 1 um) gets animated
_DRIVE_TOL_M = 0.05  # a limb's origin this close to a joint (or 20% of its length) is turned by it


@dataclass(frozen=True)
class SkeletonMotion:
    """An animated joint tree in the H-Anim frame, F frames and J joints (parents before children).

    `parents[j]` is the index of joint j's parent, -1 for the root (index 0). `offsets_m` (J, 3): each
    joint's rest offset from its parent in the H-Anim frame (the root's is (0, 0, 0)); `centers_m` (J, 3):
    rest joint centres (the root's rest centre plus the summed offsets). `local_R` (F, J, 3, 3): each
    joint's rotation relative to its parent (the root's is global); `global_R` (F, J, 3, 3) the segment
    rotations in the H-Anim frame. `root_positions_m` (F, 3): the root joint's position in the H-Anim
    frame per frame. `local_translations_m` (F, J, 3): each joint's position in its parent's rest-aligned
    frame per frame; `translated[j]` is True where it varies by more than 0.2 mm around `offsets_m[j]`
    (the joint is not rigid on its parent's segment), and such joints get translation channels.
    `segment_of_limb` maps each limb to the joint whose segment carries it (draws it).
    `joints_hanim_m` (F, J, 3): the tracked joint positions, in the H-Anim frame.
    `drives[j]` is the limb joint j turns, or None. `fixed2hanim` (4, 4) maps the file's fixed frame
    into the H-Anim frame. `synthetic_root` is True when `humanoid_root` was added (not in the file).
    """

    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    drives: tuple[str | None, ...]
    offsets_m: np.ndarray
    centers_m: np.ndarray
    local_R: np.ndarray
    global_R: np.ndarray
    root_positions_m: np.ndarray
    local_translations_m: np.ndarray
    translated: tuple[bool, ...]
    segment_of_limb: dict[str, int]
    joints_hanim_m: np.ndarray
    times_ns: np.ndarray
    frame_indices: tuple[int, ...]
    fixed2hanim: np.ndarray
    limb_rest_R_hanim: dict[str, np.ndarray]
    synthetic_root: bool

    def index(self, name: str) -> int:
        return self.joint_names.index(name)

    def children(self, j: int) -> list[int]:
        return [c for c, p in enumerate(self.parents) if p == j]


def select_frames(seq: PoseSequence, frame: int | None) -> list[int]:
    """Positions (into `seq.frames`) to export: all, or the one whose `frame` field is `frame`."""
    if not seq.frames:
        raise InputError("has no frames to export (only a header)", path=seq.path)
    if frame is None:
        return list(range(len(seq.frames)))
    for i, f in enumerate(seq.frames):
        if f.index == frame:
            return [i]
    raise InputError(
        f"has no frame {frame} (frames {seq.frames[0].index}..{seq.frames[-1].index})",
        path=seq.path,
    )


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = float(np.linalg.norm(v))
    return None if n < 1e-9 else v / n


def _limbs(seq: PoseSequence) -> dict[str, dict]:
    return {limb["name"]: limb for limb in seq.header["body_model"].get("limbs", [])}


def _rest_pose(limb: dict) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    rest = limb.get("rest_pose") or {}
    w, x, y, z = rest.get("orientation_wxyz", [1.0, 0.0, 0.0, 0.0])
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
    T[:3, 3] = rest.get("position_m", [0.0, 0.0, 0.0])
    return T


def _root_limb(seq: PoseSequence) -> str:
    limbs = seq.header["body_model"].get("limbs", [])
    names = [limb["name"] for limb in limbs if limb.get("parent") is None]
    name = names[0] if names else (limbs[0]["name"] if limbs else None)
    if name is None or name not in seq.frames[0].limb2fixed:
        name = next(iter(seq.frames[0].limb2fixed))
    return name


def _joint_limb(seq: PoseSequence, joint: str) -> tuple[str | None, np.ndarray | None]:
    """The limb a joint is defined on and its point on that limb (limb frame), from `hanim_joints`."""
    entry = (seq.header["body_model"].get("hanim_joints") or {}).get(joint)
    if not isinstance(entry, dict) or entry.get("limb") not in seq.frames[0].limb2fixed:
        return None, None
    return entry["limb"], np.asarray(entry.get("position_m", [0.0, 0.0, 0.0]), dtype=float)


def hanim_frame(seq: PoseSequence, first: int = 0) -> np.ndarray:
    """`fixed2hanim` (4, 4): the file's fixed frame to the H-Anim frame built from frame `first`'s body."""
    frame = seq.frames[first]
    limbs = _limbs(seq)
    root_limb = _root_limb(seq)
    # The root limb's motion from its rest pose maps body-frame directions into the fixed frame.
    motion_R = frame.limb2fixed[root_limb][:3, :3] @ _rest_pose(limbs.get(root_limb, {}))[:3, :3].T
    up = motion_R[:, 2]
    axes = np.vstack([np.eye(3), -np.eye(3)])
    best = axes[int(np.argmax(axes @ up))]
    if np.degrees(np.arccos(np.clip(best @ up, -1.0, 1.0))) < _SNAP_UP_DEG:
        up = best
    left_sum = np.zeros(3)
    for l_name, r_name in (("l_hip", "r_hip"), ("l_shoulder", "r_shoulder")):
        if l_name in frame.joints_xyz and r_name in frame.joints_xyz:
            d = _unit(frame.joints_xyz[l_name] - frame.joints_xyz[r_name])
            if d is not None:
                left_sum += d
    # Fallbacks: the root limb's body-left axis, then up x body-forward, then any horizontal axis.
    candidates = (left_sum, motion_R[:, 1], np.cross(up, motion_R[:, 0]), np.cross(up, np.eye(3)[np.argmin(abs(up))]))
    for cand in candidates:
        left = _unit(cand - (cand @ up) * up)
        if left is not None:
            break
    forward = np.cross(left, up)
    hanim2fixed_R = np.column_stack([left, up, forward])
    _, top_xyz, top_rest = _top_joint_rest(seq, first)
    origin = top_xyz - up * top_rest[2]
    fixed2hanim = np.eye(4)
    fixed2hanim[:3, :3] = hanim2fixed_R.T
    fixed2hanim[:3, 3] = -hanim2fixed_R.T @ origin
    return fixed2hanim


def _tree(seq: PoseSequence) -> tuple[list[str], list[int], bool]:
    """Joint names (parents first), parent indices, and whether humanoid_root is synthetic."""
    have = set(seq.joint_names) & set(HANIM_LOA1_PARENTS)
    have &= set(seq.frames[0].joints_xyz)
    if not have and not seq.frames[0].limb2fixed:
        raise InputError("has no H-Anim LOA 1 joints and no limbs to export as a skeleton", path=seq.path)

    def present_parent(name: str) -> str | None:
        p = HANIM_LOA1_PARENTS[name]
        while p is not None and p not in have:
            p = HANIM_LOA1_PARENTS[p]
        return p

    names = [n for n in HANIM_LOA1_PARENTS if n in have]
    tops = [n for n in names if present_parent(n) is None]
    synthetic = len(tops) != 1
    if synthetic:
        names = ["humanoid_root", *names]
    parents = []
    for n in names:
        p = None if (synthetic and n == "humanoid_root") else present_parent(n)
        if p is None and synthetic and n != "humanoid_root":
            p = "humanoid_root"
        parents.append(-1 if p is None else names.index(p))
    return names, parents, synthetic


def _top_joint_rest(seq: PoseSequence, first: int) -> tuple[str, np.ndarray, np.ndarray]:
    """The top joint's name, its position in the fixed frame at frame `first`, its rest position (body)."""
    names, _, synthetic = _tree(seq)
    limbs = _limbs(seq)
    frame = seq.frames[first]
    if synthetic:
        root_limb = _root_limb(seq)
        return "humanoid_root", frame.limb2fixed[root_limb][:3, 3], _rest_pose(limbs.get(root_limb, {}))[:3, 3]
    top = names[0]
    limb, point = _joint_limb(seq, top)
    if limb is None:
        rest = np.array([0.0, 0.0, HANIM_DEFAULT_CENTERS_M[top][1]])
    else:
        rest = (_rest_pose(limbs.get(limb, {})) @ np.append(point, 1.0))[:3]
    return top, frame.joints_xyz[top], rest


def _rest_joint_positions(seq: PoseSequence, names: list[str], synthetic: bool) -> dict[str, np.ndarray]:
    """Rest positions (body frame) of the joints whose limb and point the body model gives."""
    limbs = _limbs(seq)
    out = {}
    for n in names:
        if n == "humanoid_root" and synthetic:
            out[n] = _rest_pose(limbs.get(_root_limb(seq), {}))[:3, 3]
            continue
        limb, point = _joint_limb(seq, n)
        if limb is not None and limb in limbs:
            out[n] = (_rest_pose(limbs[limb]) @ np.append(point, 1.0))[:3]
    return out


def _drives(seq: PoseSequence, names: list[str], synthetic: bool) -> list[str | None]:
    """For each joint the limb it turns (the limb whose rest origin it sits at), or None."""
    limbs = _limbs(seq)
    rest_xyz = _rest_joint_positions(seq, names, synthetic)
    drives: list[str | None] = [None] * len(names)
    claim: dict[int, float] = {}
    for limb_name in seq.frames[0].limb2fixed:
        limb = limbs.get(limb_name)
        if limb is None:
            continue
        origin = _rest_pose(limb)[:3, 3]
        tol = max(_DRIVE_TOL_M, 0.2 * float(limb.get("length_m", 0.0)))
        best, best_d = None, np.inf
        for j, n in enumerate(names):
            if n not in rest_xyz:
                continue
            d = float(np.linalg.norm(rest_xyz[n] - origin))
            if d < best_d - 1e-3:  # strictly nearer by 1 mm: ties go to the joint higher in the tree
                best, best_d = j, d
        if best is None or best_d > tol:
            continue
        if drives[best] is None or best_d < claim[best]:
            drives[best] = limb_name
            claim[best] = best_d
    return drives


def _segment_holders(
    seq: PoseSequence, names: list[str], drives: list[str | None], synthetic: bool
) -> dict[str, int]:
    """limb -> joint index whose segment carries it: the joint turning it, else the first joint defined on
    it (a head whose skullbase sits above the neck pivot), else the holder of its parent limb (an extra
    limb such as a held box)."""
    limbs = _limbs(seq)
    direct: dict[str, int] = {limb: j for j, limb in enumerate(drives) if limb is not None}
    for j, n in enumerate(names):
        on = _root_limb(seq) if (synthetic and n == "humanoid_root") else _joint_limb(seq, n)[0]
        if on is not None and on not in direct:
            direct[on] = j
    out = {}
    for name in seq.frames[0].limb2fixed:
        up, seen = name, set()
        while up is not None and up not in direct and up not in seen:
            seen.add(up)
            up = limbs.get(up, {}).get("parent")
        out[name] = direct.get(up, 0) if up is not None else 0
    return out


def skeleton_motion(seq: PoseSequence, positions: list[int] | None = None) -> SkeletonMotion:
    """The animated skeleton of frames `positions` (indices into `seq.frames`; default all)."""
    positions = list(range(len(seq.frames))) if positions is None else positions
    if not positions:
        raise InputError("has no frames to export (only a header)", path=seq.path)
    names, parents, synthetic = _tree(seq)
    limbs = _limbs(seq)
    drives = _drives(seq, names, synthetic)
    fixed2hanim = hanim_frame(seq, positions[0])
    F2W = fixed2hanim[:3, :3]
    frames = [seq.frames[i] for i in positions]
    n_f, n_j = len(frames), len(names)
    root_limb = _root_limb(seq)

    # Tracked joint positions in the H-Anim frame (the synthetic root sits at the root limb's origin).
    joints_fixed = np.empty((n_f, n_j, 3))
    for i, f in enumerate(frames):
        for j, n in enumerate(names):
            joints_fixed[i, j] = f.limb2fixed[root_limb][:3, 3] if (n == "humanoid_root" and synthetic) else (
                f.joints_xyz[n]
            )
    joints_w = joints_fixed @ F2W.T + fixed2hanim[:3, 3]

    # Limb motions in the H-Anim frame: body-rest vectors -> fixed -> H-Anim, applied to H-Anim rest vectors.
    limb_rest_R_hanim = {}
    limb_motion = {}
    for name in frames[0].limb2fixed:
        R0 = _rest_pose(limbs.get(name, {}))[:3, :3]
        limb_rest_R_hanim[name] = BODY2HANIM @ R0
        R_t = np.stack([f.limb2fixed[name][:3, :3] for f in frames])
        limb_motion[name] = F2W @ R_t @ (R0.T @ BODY2HANIM.T)

    global_R = np.empty((n_f, n_j, 3, 3))
    for j, n in enumerate(names):
        on_limb = root_limb if (n == "humanoid_root" and synthetic) else _joint_limb(seq, n)[0]
        if drives[j] is not None:
            global_R[:, j] = limb_motion[drives[j]]
        elif on_limb is not None:
            global_R[:, j] = limb_motion[on_limb]
        elif parents[j] >= 0:
            global_R[:, j] = global_R[:, parents[j]]
        else:
            global_R[:, j] = np.eye(3)
    local_R = global_R.copy()
    offsets = np.zeros((n_j, 3))
    local_t = np.zeros((n_f, n_j, 3))
    translated = [False] * n_j
    for j, p in enumerate(parents):
        if p < 0:
            continue
        local_R[:, j] = np.swapaxes(global_R[:, p], 1, 2) @ global_R[:, j]
        # Child position in the parent's rest-aligned frame per frame; the median copes with size changes.
        local_t[:, j] = np.einsum("fba,fb->fa", global_R[:, p], joints_w[:, j] - joints_w[:, p])
        offsets[j] = np.median(local_t[:, j], axis=0)
        # Not rigid on the parent's segment (a joint on a limb that pivots elsewhere, such as a skullbase
        # above the neck joint, elastic joint gaps, or sizes calibrated during the run): animate it.
        translated[j] = bool(np.abs(local_t[:, j] - offsets[j]).max() > _RIGID_TOL_M)

    rest_xyz = _rest_joint_positions(seq, names, synthetic)
    centers = np.zeros((n_j, 3))
    centers[0] = BODY2HANIM @ rest_xyz[names[0]] if names[0] in rest_xyz else joints_w[0, 0]
    for j in range(1, n_j):
        centers[j] = centers[parents[j]] + offsets[j]
    return SkeletonMotion(
        joint_names=tuple(names),
        parents=tuple(parents),
        drives=tuple(drives),
        offsets_m=offsets,
        centers_m=centers,
        local_R=local_R,
        global_R=global_R,
        root_positions_m=joints_w[:, 0].copy(),
        local_translations_m=local_t,
        translated=tuple(translated),
        segment_of_limb=_segment_holders(seq, names, drives, synthetic),
        joints_hanim_m=joints_w,
        times_ns=np.array([f.t_ns for f in frames], dtype=np.int64),
        frame_indices=tuple(f.index for f in frames),
        fixed2hanim=fixed2hanim,
        limb_rest_R_hanim=limb_rest_R_hanim,
        synthetic_root=synthetic,
    )


def forward_kinematics(motion: SkeletonMotion) -> np.ndarray:
    """(F, J, 3) joint positions from the root positions, offsets and local rotations (H-Anim frame)."""
    n_f, n_j = motion.local_R.shape[:2]
    out = np.empty((n_f, n_j, 3))
    glob = np.empty_like(motion.local_R)
    for j, p in enumerate(motion.parents):
        if p < 0:
            glob[:, j] = motion.local_R[:, j]
            out[:, j] = motion.root_positions_m
        else:
            glob[:, j] = glob[:, p] @ motion.local_R[:, j]
            offset = motion.local_translations_m[:, j] if motion.translated[j] else motion.offsets_m[j][None]
            out[:, j] = out[:, p] + np.einsum("fab,fb->fa", glob[:, p], np.broadcast_to(offset, (n_f, 3)))
    return out
