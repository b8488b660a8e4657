"""Read BVH motion capture and turn it into an H-Anim LOA 1 motion in front of the robot.

BVH files differ in joint names (CMU `LeftHip`/`LeftKnee`/`LeftAnkle`, PyMO and Mixamo-style
`LeftUpLeg`/`LeftLeg`/`LeftFoot`), rotation channel order (per joint: `Zrotation Yrotation
Xrotation`, `Zrotation Xrotation Yrotation`, ...), units (CMU units of 0.056444 m, inches,
centimetres) and frame rate (the `Frame Time` line). Here:

- `read_bvh` parses the hierarchy and the motion table; `bvh_world_positions` runs forward
  kinematics for all frames at once (a loop over joints, vectorised over frames). A joint's local
  rotation is the product of its rotation channels in the order listed (intrinsic), the usual
  reading of BVH.
- `map_hanim_joints` finds the BVH joint for each H-Anim joint from a name table covering CMU,
  PyMO/Meredith and Mixamo names, then by common substrings with a side marker.
- `bvh_motion` converts Y-up to z-up (REP-103: x = Z_bvh forward, y = X_bvh left, z = Y_bvh up),
  scales to metres (unit guessed from the skeleton's size unless given) and to the requested
  height (the stature of the H-Anim figure whose skull base stands as high over its ankles), puts the
  floor where the lower shoe stands (`_stature_and_floor`), turns the subject to face +x at the first frame and centres
  its path on the origin. `in_place` takes the subject's travel over the floor away (a treadmill:
  the root's horizontal path smoothed over one second is subtracted from every joint), keeping the
  gait, its sway and any turning, so that a walk stays where the simulator puts the person.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.spatial.transform import Rotation

from voodoo_cli.errors import InputError
from voodoo_cli.sim.body import SOLE_BELOW_ANKLE_M
from voodoo_cli.sim.motions import SampledMotion
from voodoo_cli.sim.skeleton import HANIM_JOINTS, JOINT_INDEX, rest_skeleton

__all__ = [
    "BvhData",
    "BvhJoint",
    "bvh_motion",
    "bvh_rest_height",
    "bvh_world_positions",
    "guess_unit_scale",
    "map_hanim_joints",
    "read_bvh",
]

# Candidate unit scales (metres per file unit) and their names, tried by `guess_unit_scale`.
UNIT_SCALES: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.056444}
_TYPICAL_HEIGHT_M = 1.7
_IN_PLACE_WINDOW_S = 1.0  # the travel `in_place` removes: the root's path averaged over this window


@dataclass(frozen=True)
class BvhJoint:
    """One node of the hierarchy; end sites have no channels and are named `<parent>_end`."""

    name: str
    parent: int  # index into BvhData.joints, -1 for the root
    offset: np.ndarray  # (3,) in file units, in the parent's frame
    channels: tuple[str, ...]
    channel_start: int  # first column of this joint in the motion table
    is_end_site: bool = False


@dataclass(frozen=True)
class BvhData:
    path: Path
    joints: tuple[BvhJoint, ...]
    frame_time_s: float
    motion: np.ndarray  # (F, total channels) float

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]


def read_bvh(path: str | Path) -> BvhData:
    """Parse a BVH file; InputError naming the file and line on anything malformed."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise InputError(f"cannot read BVH file: {exc.strerror or exc}", path=path) from exc
    lines = text.splitlines()
    # The hierarchy as a token stream (statements may share a line: "{ OFFSET 0 1 0"), with line numbers.
    tokens: list[tuple[str, int]] = []
    motion_line = len(lines)
    for number, line in enumerate(lines):
        words = line.split()
        if words and words[0].upper() == "MOTION":
            motion_line = number + 1
            break
        tokens += [(word, number + 1) for word in words]
    joints: list[BvhJoint] = []
    stack: list[int] = []
    pending: tuple[str, bool] | None = None
    n_channels = 0
    k = 0

    def fail(message: str) -> InputError:
        return InputError(f"line {tokens[min(k, len(tokens) - 1)][1]}: {message}", path=path)

    def numbers(count: int) -> list[float]:
        try:
            return [float(tokens[k + 1 + j][0]) for j in range(count)]
        except (ValueError, IndexError) as exc:
            raise fail(f"{tokens[k][0]} needs {count} numbers") from exc

    while k < len(tokens):
        word = tokens[k][0]
        key = word.upper()
        if key == "HIERARCHY":
            k += 1
        elif key in ("ROOT", "JOINT"):
            if k + 1 >= len(tokens):
                raise fail(f"{word} without a name")
            pending = (tokens[k + 1][0], False)
            k += 2
        elif key == "END":
            pending = (f"{joints[stack[-1]].name}_end" if stack else "end", True)
            k += 2  # "End Site"
        elif key == "{":
            if pending is None:
                raise fail("'{' without a joint")
            joints.append(BvhJoint(pending[0], stack[-1] if stack else -1, np.zeros(3), (), n_channels, pending[1]))
            stack.append(len(joints) - 1)
            pending = None
            k += 1
        elif key == "}":
            if not stack:
                raise fail("unbalanced '}'")
            stack.pop()
            k += 1
        elif key == "OFFSET":
            if not stack:
                raise fail("OFFSET outside a joint")
            j = joints[stack[-1]]
            joints[stack[-1]] = BvhJoint(j.name, j.parent, np.array(numbers(3)), j.channels, j.channel_start,
                                         j.is_end_site)
            k += 4
        elif key == "CHANNELS":
            if not stack:
                raise fail("CHANNELS outside a joint")
            count = int(numbers(1)[0])
            names = tuple(t for t, _ in tokens[k + 2:k + 2 + count])
            if len(names) != count or not all(n.lower().endswith(("position", "rotation")) for n in names):
                raise fail(f"CHANNELS declares {count} channels, lists {' '.join(names)!r}")
            j = joints[stack[-1]]
            joints[stack[-1]] = BvhJoint(j.name, j.parent, j.offset, names, n_channels, j.is_end_site)
            n_channels += count
            k += 2 + count
        else:
            raise fail(f"unexpected {word!r} in the hierarchy")
    if not joints:
        raise InputError("no HIERARCHY with a ROOT joint: not a BVH file", path=path)
    i = motion_line
    frames = frame_time = None
    while i < len(lines) and (frames is None or frame_time is None):
        line = lines[i].strip()
        i += 1
        if line.lower().startswith("frames:"):
            frames = int(line.split(":", 1)[1])
        elif line.lower().startswith("frame time:"):
            frame_time = float(line.split(":", 1)[1])
    if frames is None or frame_time is None or frame_time <= 0.0:
        raise InputError("MOTION section lacks 'Frames:' or a positive 'Frame Time:'", path=path)
    try:
        values = np.array(" ".join(lines[i:]).split(), dtype=float)
    except ValueError as exc:
        raise InputError(f"motion data is not numeric: {exc}", path=path) from exc
    usable = values.size // n_channels if n_channels else 0
    if usable < 1:
        raise InputError(f"no motion frames (declared {frames}, {n_channels} channels each)", path=path)
    motion = values[: usable * n_channels].reshape(usable, n_channels)[:frames]
    return BvhData(path, tuple(joints), frame_time, motion)


def _local_rotations(joint: BvhJoint, motion: np.ndarray) -> np.ndarray:
    """(F, 3, 3) rotation of `joint` per frame from its rotation channels, in the order listed."""
    axes, columns = "", []
    for k, channel in enumerate(joint.channels):
        if channel.lower().endswith("rotation"):
            axes += channel[0].upper()
            columns.append(joint.channel_start + k)
    if not axes:
        return np.broadcast_to(np.eye(3), (len(motion), 3, 3))
    return Rotation.from_euler(axes, motion[:, columns], degrees=True).as_matrix()


def bvh_world_positions(data: BvhData, rest: bool = False) -> np.ndarray:
    """World positions (F, N_joints, 3) of every joint and end site in file units and axes (Y up).

    `rest=True` ignores the motion: offsets only, the skeleton's rest pose (F = 1).
    """
    motion = data.motion[:1] * 0.0 if rest else data.motion
    F = len(motion)
    pos = np.zeros((F, len(data.joints), 3))
    rot = np.zeros((F, len(data.joints), 3, 3))
    for index, joint in enumerate(data.joints):
        local_t = np.broadcast_to(joint.offset, (F, 3)).copy()
        for k, channel in enumerate(joint.channels):
            if channel.lower().endswith("position"):
                # position channels replace the offset (the root's are absolute, as in CMU and PyMO files)
                local_t[:, "xyz".index(channel[0].lower())] = motion[:, joint.channel_start + k]
        local_R = _local_rotations(joint, motion)
        if joint.parent < 0:
            if rest:
                local_t = np.broadcast_to(joint.offset, (F, 3)).copy()
            pos[:, index] = local_t
            rot[:, index] = local_R
        else:
            parent_R = rot[:, joint.parent]
            pos[:, index] = pos[:, joint.parent] + np.einsum("fij,fj->fi", parent_R, local_t)
            rot[:, index] = parent_R @ local_R
    return pos


# H-Anim joint -> BVH names, first match wins (compared case-insensitively, ignoring '_', '-', ':'
# and a namespace prefix such as 'mixamorig:').
_NAME_TABLE: dict[str, tuple[str, ...]] = {
    "humanoid_root": ("Hips", "Pelvis", "Root", "hip"),
    "sacroiliac": ("Hips", "Pelvis", "hip"),
    "l_hip": ("LeftUpLeg", "LeftHip", "LeftThigh", "LeftUpperLeg", "LThigh", "lThigh", "L_Hip"),
    "l_knee": ("LeftLeg", "LeftKnee", "LeftShin", "LeftLowerLeg", "LShin", "lShin", "L_Knee"),
    "l_talocrural": ("LeftFoot", "LeftAnkle", "LFoot", "lFoot", "L_Ankle"),
    "r_hip": ("RightUpLeg", "RightHip", "RightThigh", "RightUpperLeg", "RThigh", "rThigh", "R_Hip"),
    "r_knee": ("RightLeg", "RightKnee", "RightShin", "RightLowerLeg", "RShin", "rShin", "R_Knee"),
    "r_talocrural": ("RightFoot", "RightAnkle", "RFoot", "rFoot", "R_Ankle"),
    "vl5": ("Spine", "lowerback", "Spine1", "LowerBack", "Abdomen", "Chest"),
    "skullbase": ("Head", "Neck1", "Neck"),
    "l_shoulder": ("LeftArm", "LeftUpperArm", "LeftShoulder", "LShldr", "lShldr", "L_Shoulder"),
    "l_elbow": ("LeftForeArm", "LeftElbow", "LeftLowerArm", "LForeArm", "lForeArm", "L_Elbow"),
    "l_radiocarpal": ("LeftWrist", "LeftHand", "LHand", "lHand", "L_Wrist"),
    "r_shoulder": ("RightArm", "RightUpperArm", "RightShoulder", "RShldr", "rShldr", "R_Shoulder"),
    "r_elbow": ("RightForeArm", "RightElbow", "RightLowerArm", "RForeArm", "rForeArm", "R_Elbow"),
    "r_radiocarpal": ("RightWrist", "RightHand", "RHand", "rHand", "R_Wrist"),
}
# Fallback: (keywords in priority order) for joints the table misses; sided joints also need a side marker.
_SUBSTRINGS: dict[str, tuple[str, ...]] = {
    "hip": ("upleg", "thigh", "hip"),
    "knee": ("knee", "shin", "calf", "lowleg", "leg"),
    "talocrural": ("ankle", "foot"),
    "shoulder": ("upperarm", "shoulder", "arm"),
    "elbow": ("forearm", "elbow", "lowerarm"),
    "radiocarpal": ("wrist", "hand"),
    "vl5": ("spine", "back", "abdomen", "chest"),
    "skullbase": ("head", "neck"),
    "humanoid_root": ("hips", "pelvis", "root"),
    "sacroiliac": ("hips", "pelvis", "root"),
}


def _normalise(name: str) -> str:
    return re.sub(r"[_\-: ]", "", name.split(":")[-1]).lower()


def _side(name: str) -> str | None:
    n = name.split(":")[-1]
    low = n.lower()
    if low.startswith("left") or low.startswith("l_") or re.match(r"^l[A-Z]", n) or low.endswith("_l"):
        return "l"
    if low.startswith("right") or low.startswith("r_") or re.match(r"^r[A-Z]", n) or low.endswith("_r"):
        return "r"
    return None


def map_hanim_joints(names: list[str], path: object = None) -> dict[str, int]:
    """Index of the BVH joint standing for each H-Anim LOA 1 joint; InputError if one cannot be found."""
    normalised = [_normalise(n) for n in names]
    out: dict[str, int] = {}
    for hanim in HANIM_JOINTS:
        for candidate in _NAME_TABLE[hanim]:
            if _normalise(candidate) in normalised:
                out[hanim] = normalised.index(_normalise(candidate))
                break
        else:
            side, _, part = hanim.partition("_") if hanim[:2] in ("l_", "r_") else (None, "", hanim)
            for keyword in _SUBSTRINGS[part]:
                hits = [i for i, n in enumerate(normalised)
                        if keyword in n and not n.endswith("end") and (side is None or _side(names[i]) == side)]
                if hits:
                    out[hanim] = hits[0]
                    break
            else:
                raise InputError(f"no BVH joint for H-Anim joint {hanim!r} among {', '.join(names)}", path=path)
    return out


def bvh_rest_height(data: BvhData) -> float:
    """Height of the rest skeleton (highest minus lowest joint or end site, file units, Y up)."""
    rest = bvh_world_positions(data, rest=True)[0]
    return float(rest[:, 1].max() - rest[:, 1].min())


_REST = rest_skeleton(1.75)  # the H-Anim default figure's joints (16, 3), 1.75 m


def _stature_and_floor(P: np.ndarray) -> tuple[float, float]:
    """(stature m, floor height m) of H-Anim joints P (F, 16, 3), z up, at the file's size.

    A file's lowest point is no floor (CMU toe end sites float 5 cm over its floor, and a 5th percentile
    of them put the simulated shoes 4-6 cm up in the air), and its rest pose no stature (CMU's stands
    with the legs 20 degrees apart, 5 cm short). Here the floor is where the shoes (`SOLE_BELOW_ANKLE_M`
    under the ankle) of the lower foot stand in the 10 % lowest frames (one foot is on the ground in
    every step; a hop's flights are the higher frames), and the stature that of the H-Anim figure
    whose skull base stands as high over its ankles as the subject's in its 10 % most upright frames.
    """
    ankles = P[:, [JOINT_INDEX["l_talocrural"], JOINT_INDEX["r_talocrural"]], 2].min(axis=1)  # (F,)
    stance = float(np.percentile(ankles, 10.0))
    over = float(np.percentile(P[:, JOINT_INDEX["skullbase"], 2] - stance, 90.0))
    rest_over = float(_REST[JOINT_INDEX["skullbase"], 2] - _REST[JOINT_INDEX["l_talocrural"], 2])
    s = over / rest_over  # the subject's size against the 1.75 m figure
    return 1.75 * s, stance - SOLE_BELOW_ANKLE_M * s


def guess_unit_scale(rest_height_units: float) -> tuple[str, float]:
    """The unit (name, metres per unit) that makes the rest skeleton closest to a typical adult's height."""
    best = min(UNIT_SCALES.items(), key=lambda kv: abs(np.log(rest_height_units * kv[1] / _TYPICAL_HEIGHT_M)))
    return best


# vl5 (the lowest lumbar vertebra) lies this fraction of the way from the hips to the shoulders in the
# H-Anim default figure (DiamondMan: 0.143 m of 0.525 m).
_VL5_TRUNK_FRACTION = float(
    (_REST[JOINT_INDEX["vl5"], 2] - _REST[JOINT_INDEX["l_hip"], 2])
    / (_REST[JOINT_INDEX["l_shoulder"], 2] - _REST[JOINT_INDEX["l_hip"], 2])
)
# A file's lowest spine joint higher than this fraction is a mid-back joint, not vl5.
_VL5_MAX_TRUNK_FRACTION = 0.35


def _lower_vl5(P: np.ndarray, hips: np.ndarray) -> None:
    """Move vl5 in `P` (F, 16, 3) down to the lumbar height when the file's spine joint sits mid-back.

    CMU files have a "lowerback" joint at 25 % of the trunk; a file with a single spine joint (Meredith's
    "Spine", 44 %) would otherwise put the truth's vl5 12 cm above the vertebra it names. The joint is
    moved along the hips -> spine-joint line, so the lower back keeps its direction; `hips` (F, 3).
    """
    vl5 = JOINT_INDEX["vl5"]
    shoulders = 0.5 * (P[:, JOINT_INDEX["l_shoulder"]] + P[:, JOINT_INDEX["r_shoulder"]])
    trunk = shoulders - hips
    along = np.einsum("fi,fi->f", P[:, vl5] - hips, trunk) / np.maximum(np.einsum("fi,fi->f", trunk, trunk), 1e-12)
    fraction = float(np.median(along))
    if fraction > _VL5_MAX_TRUNK_FRACTION:
        P[:, vl5] = hips + (P[:, vl5] - hips) * (_VL5_TRUNK_FRACTION / fraction)


def bvh_motion(path: str | Path, height_m: float | None = None, scale: float | None = None,
               fps: float | None = None, in_place: bool = False) -> SampledMotion:
    """An H-Anim motion from a BVH file (see the module docstring); `height_m` None keeps the subject's size.

    `in_place`: subtract the root's horizontal travel (smoothed over `_IN_PLACE_WINDOW_S`).
    """
    data = read_bvh(path)
    mapping = map_hanim_joints(data.names, path=data.path)
    rest_height = bvh_rest_height(data)
    if rest_height <= 0.0:
        raise InputError("the rest skeleton has no height (all offsets zero?)", path=data.path)
    metres_per_unit = guess_unit_scale(rest_height)[1] if scale is None else scale
    world = bvh_world_positions(data) * metres_per_unit  # (F, N, 3) metres at the file's size, Y up
    world = world[..., [2, 0, 1]]  # Y up (X left, Z forward) -> z up (x forward, y left)
    P = world[:, [mapping[name] for name in HANIM_JOINTS]]
    natural_height, floor = _stature_and_floor(P)
    factor = 1.0 if height_m is None else height_m / natural_height
    P[..., 2] -= floor
    P *= factor  # about the floor: the subject stays standing on it
    # sacroiliac: the middle of the hips when the file's pelvis joint is also the root.
    hips = 0.5 * (P[:, HANIM_JOINTS.index("l_hip")] + P[:, HANIM_JOINTS.index("r_hip")])
    if mapping["sacroiliac"] == mapping["humanoid_root"]:
        P[:, HANIM_JOINTS.index("sacroiliac")] = hips
    _lower_vl5(P, hips)
    # humanoid_root: a BVH root ("Hips") sits wherever the file's author put it (CMU: 9 cm ABOVE the
    # hip joints), while H-Anim puts humanoid_root on the spine 0.091 m below the hips of its 1.75 m
    # default figure (0.824 vs 0.915 m). Place it the H-Anim way, so the truth means the same joint
    # for every motion source.
    spine = P[:, HANIM_JOINTS.index("vl5")] - hips
    spine /= np.maximum(np.linalg.norm(spine, axis=1, keepdims=True), 1e-9)
    subject_height = natural_height if height_m is None else height_m
    P[:, HANIM_JOINTS.index("humanoid_root")] = hips - spine * (0.091 * subject_height / 1.75)
    # Face +x at the first frame: forward = left x up, left = from the right hip to the left hip.
    left = P[0, HANIM_JOINTS.index("l_hip")] - P[0, HANIM_JOINTS.index("r_hip")]
    forward = np.array([left[1], -left[0]])
    heading = float(np.arctan2(forward[1], forward[0]))
    R = Rotation.from_euler("z", -heading).as_matrix()
    P = P @ R.T
    rate = 1.0 / data.frame_time_s if fps is None else fps
    root_xy = P[:, HANIM_JOINTS.index("humanoid_root"), :2]
    if in_place:
        # One second spans about one gait cycle, so the smoothed path is the travel and what is left
        # of the root's motion is the step-by-step sway a treadmill walker still has.
        window = max(1, round(_IN_PLACE_WINDOW_S * rate))
        travel = uniform_filter1d(root_xy, size=window, axis=0, mode="nearest")
        P[:, :, :2] -= travel[:, None, :]
        root_xy = P[:, HANIM_JOINTS.index("humanoid_root"), :2]
    centre = 0.5 * (root_xy.min(axis=0) + root_xy.max(axis=0))
    P[:, :, :2] -= centre
    return SampledMotion(samples=P, fps=rate, name=f"bvh:{data.path.name}", height_m=float(subject_height))
