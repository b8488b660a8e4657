"""BVH import: the real CMU and PyMO files (different names, channel orders, units, rates) give
plausible H-Anim skeletons; forward kinematics agrees with bvhio; a hand-written file pins the
conventions (channel order, Y-up to z-up, unit scale, facing +x)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from sim_testlib import make_log, read_messages

from voodoo_cli.errors import ConfigError, InputError
from voodoo_cli.sim.body import SOLE_BELOW_ANKLE_M
from voodoo_cli.sim.bvh import (
    bvh_motion,
    bvh_rest_height,
    bvh_world_positions,
    guess_unit_scale,
    map_hanim_joints,
    read_bvh,
)
from voodoo_cli.sim.options import SimOptions
from voodoo_cli.sim.skeleton import HANIM_JOINTS, JOINT_INDEX, rest_skeleton

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "bvh"
REAL = {
    "cmu_131_01_walk.bvh": ("cmu", 120.0, {"l_hip": "LeftHip", "l_talocrural": "LeftAnkle",
                                           "l_shoulder": "LeftShoulder", "l_radiocarpal": "LeftWrist",
                                           "vl5": "lowerback"}),
    "cmu_131_03_hop.bvh": ("cmu", 120.0, {"r_knee": "RightKnee", "r_elbow": "RightElbow", "skullbase": "Head"}),
    "pymo_walk_meredith.bvh": ("inch", 1 / 0.008333, {"l_hip": "LeftUpLeg", "l_knee": "LeftLeg",
                                                      "l_talocrural": "LeftFoot", "l_shoulder": "LeftArm",
                                                      "l_elbow": "LeftForeArm", "l_radiocarpal": "LeftHand",
                                                      "vl5": "Spine"}),
}
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"real BVH files not present at {DATA}")


@needs_data
@pytest.mark.parametrize("name", sorted(REAL))
def test_real_bvh_files_give_plausible_hanim_skeletons(name):
    unit, fps, expected_names = REAL[name]
    data = read_bvh(DATA / name)
    mapping = map_hanim_joints(data.names)
    assert set(mapping) == set(HANIM_JOINTS)
    for hanim, bvh_name in expected_names.items():
        assert data.names[mapping[hanim]] == bvh_name
    motion = bvh_motion(DATA / name)
    assert guess_unit_scale(bvh_rest_height(data))[0] == unit
    assert motion.fps == pytest.approx(fps, rel=1e-3)
    assert 1.3 < motion.height_m < 2.0
    P = motion.samples
    # joints where a person's are: skull base well above the hips, ankles near the floor, left on the left
    standing = P[0]
    assert standing[JOINT_INDEX["skullbase"], 2] > standing[JOINT_INDEX["l_hip"], 2] + 0.35
    assert 0.0 < standing[JOINT_INDEX["l_talocrural"], 2] < 0.2
    thigh = np.linalg.norm(P[:, JOINT_INDEX["l_knee"]] - P[:, JOINT_INDEX["l_hip"]], axis=1)
    assert 0.3 < thigh.mean() < 0.55 and thigh.std() < 1e-6  # bone lengths are rigid
    # facing +x at the first frame: the left hip is on +y
    assert standing[JOINT_INDEX["l_hip"], 1] > standing[JOINT_INDEX["r_hip"], 1]
    assert abs(standing[JOINT_INDEX["l_hip"], 0] - standing[JOINT_INDEX["r_hip"], 0]) < 0.05


@needs_data
@pytest.mark.parametrize("name", sorted(REAL))
def test_forward_kinematics_agrees_with_bvhio(name):
    bvhio = pytest.importorskip("bvhio", reason="bvhio (test extra) is not installed")
    data = read_bvh(DATA / name)
    world = bvh_world_positions(data)
    root = bvhio.readAsHierarchy(str(DATA / name))
    for frame in (0, len(data.motion) // 2):
        root.loadPose(frame)
        for joint, *_ in root.layout():
            if joint.Name in data.names:
                expected = np.array(list(joint.PositionWorld))
                assert np.allclose(world[frame, data.names.index(joint.Name)], expected, atol=1e-3)


@needs_data
@pytest.mark.parametrize("name", sorted(REAL))
def test_real_bvh_subjects_stand_on_the_floor(name):
    """The lower shoe's sole (`SOLE_BELOW_ANKLE_M` x size under the lower ankle) is on the floor in a
    walk's stance: within 3 cm in half the frames, never more than 2.5 cm into it. (The file's lowest
    point as the floor left CMU's shoes 4-6 cm in the air: the toe end sites float over its floor.)"""
    motion = bvh_motion(DATA / name, height_m=1.75)
    ankles = motion.samples[:, [JOINT_INDEX["l_talocrural"], JOINT_INDEX["r_talocrural"]], 2]
    sole = ankles.min(axis=1) - SOLE_BELOW_ANKLE_M
    assert -0.025 < sole.min() and 0.0 <= np.median(sole) < 0.03, np.percentile(sole, [0, 50, 100])


@needs_data
@pytest.mark.parametrize("name", sorted(REAL))
def test_vl5_is_lumbar_in_every_file(name):
    """vl5 lies a quarter of the way from the hips to the shoulders, as in the H-Anim default figure
    (27 %), whether the file has a lumbar joint (CMU "lowerback") or only a mid-back one (Meredith's
    "Spine", 44 % up: moved down along the line from the hips to it, which keeps the back's lean)."""
    motion = bvh_motion(DATA / name, height_m=1.75)
    P = motion.samples
    hips = 0.5 * (P[:, JOINT_INDEX["l_hip"]] + P[:, JOINT_INDEX["r_hip"]])
    trunk = 0.5 * (P[:, JOINT_INDEX["l_shoulder"]] + P[:, JOINT_INDEX["r_shoulder"]]) - hips
    lumbar = P[:, JOINT_INDEX["vl5"]] - hips
    along = np.einsum("fi,fi->f", lumbar, trunk) / np.einsum("fi,fi->f", trunk, trunk)
    assert 0.2 < np.median(along) < 0.3, np.median(along)
    # the file's spine joint, in the same frame as the samples: the motion's frame differs from the
    # file's by a rotation about z and a shift, so compare directions' elevations
    data = read_bvh(DATA / name)
    world = bvh_world_positions(data)[..., [2, 0, 1]]
    names = {hanim: world[:, index] for hanim, index in map_hanim_joints(data.names).items()}
    spine = names["vl5"] - 0.5 * (names["l_hip"] + names["r_hip"])
    elevation = lambda v: v[:, 2] / np.linalg.norm(v, axis=1)  # noqa: E731
    np.testing.assert_allclose(elevation(lumbar), elevation(spine), atol=1e-9)


@needs_data
def test_height_option_scales_the_subject():
    motion = bvh_motion(DATA / "pymo_walk_meredith.bvh", height_m=1.9)
    natural = bvh_motion(DATA / "pymo_walk_meredith.bvh")
    assert motion.height_m == 1.9
    ratio = 1.9 / natural.height_m
    thigh = lambda m: np.linalg.norm(m.samples[0, JOINT_INDEX["l_knee"]] - m.samples[0, JOINT_INDEX["l_hip"]])  # noqa: E731
    assert thigh(motion) == pytest.approx(ratio * thigh(natural), rel=1e-6)


@needs_data
@pytest.mark.parametrize("name", sorted(REAL))
def test_in_place_takes_the_travel_away_and_keeps_the_gait(name):
    """`--in-place`: the root stays within a small area (the sway of the steps) however far the walk went,
    the body's shape in every frame is unchanged (a horizontal shift per frame), heights too."""
    walked = bvh_motion(DATA / name, height_m=1.75)
    tread = bvh_motion(DATA / name, height_m=1.75, in_place=True)
    root = JOINT_INDEX["humanoid_root"]
    travel = np.ptp(walked.samples[:, root, :2], axis=0).max()
    sway = np.ptp(tread.samples[:, root, :2], axis=0).max()
    assert travel > 1.5 and sway < 0.5, (travel, sway)
    shift = tread.samples - walked.samples  # (F, J, 3): the same for every joint of a frame
    np.testing.assert_allclose(shift, np.broadcast_to(shift[:, :1], shift.shape), atol=1e-9)
    np.testing.assert_allclose(shift[..., 2], 0.0, atol=1e-12)


def test_in_place_needs_a_bvh_file():
    with pytest.raises(ConfigError, match="--in-place"):
        SimOptions(motion="walk", in_place=True).check()


@needs_data
def test_log_from_a_bvh_file_carries_its_motion_resampled_to_the_tof_rate():
    path = make_log(bvh_path=DATA / "cmu_131_03_hop.bvh", duration_s=1.0, yaw_deg=90.0, height_m=1.8)
    messages = read_messages(path)
    truth = [m.decoded for m in messages["/voodoo/ground_truth"]]
    assert len(truth) == 8  # 1 s at 8 Hz, from a 120 fps file
    assert truth[0]["subject"]["motion"] == "bvh:cmu_131_03_hop.bvh"
    assert truth[0]["subject"]["height_m"] == 1.8
    root = np.array([t["joints"]["humanoid_root"] for t in truth])
    assert np.all(np.abs(root[:, 0] - 2.8) < 2.0)  # in front of the robot, around --distance


TINY = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LeftUpLeg
  { OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftLeg
    { OFFSET 0 -40 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT LeftFoot
      { OFFSET 0 -40 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        { OFFSET 0 -8 10 }
      }
    }
  }
  JOINT RightUpLeg
  { OFFSET -10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT RightLeg
    { OFFSET 0 -40 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT RightFoot
      { OFFSET 0 -40 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        { OFFSET 0 -8 10 }
      }
    }
  }
  JOINT Spine
  { OFFSET 0 20 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Head
    { OFFSET 0 50 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      { OFFSET 0 20 0 }
    }
    JOINT LeftArm
    { OFFSET 18 45 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT LeftForeArm
      { OFFSET 0 -30 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT LeftHand
        { OFFSET 0 -27 0
          CHANNELS 3 Zrotation Xrotation Yrotation
          End Site
          { OFFSET 0 -10 0 }
        }
      }
    }
    JOINT RightArm
    { OFFSET -18 45 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT RightForeArm
      { OFFSET 0 -30 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT RightHand
        { OFFSET 0 -27 0
          CHANNELS 3 Zrotation Xrotation Yrotation
          End Site
          { OFFSET 0 -10 0 }
        }
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
"""


def _tiny(tmp_path: Path, frames: list[list[float]], text: str = TINY) -> Path:
    path = tmp_path / "tiny.bvh"
    path.write_text(text + "\n".join(" ".join(f"{v:g}" for v in row) for row in frames) + "\n")
    return path


def _frame(root_xyz=(0, 88, 0), **rotations) -> list[float]:
    """One motion row: root position, then (Z, X, Y) degrees per joint in file order."""
    order = ["Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg", "RightLeg", "RightFoot", "Spine", "Head",
             "LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm", "RightHand"]
    row = list(root_xyz)
    for name in order:
        row += list(rotations.get(name, (0.0, 0.0, 0.0)))
    return row


def test_tiny_bvh_conventions(tmp_path):
    # frame 1: the left forearm bent 90 deg forward about X (channel order Z X Y), in centimetres
    path = _tiny(tmp_path, [_frame(), _frame(LeftForeArm=(0.0, -90.0, 0.0))])
    data = read_bvh(path)
    world = bvh_world_positions(data)
    hand = world[1, data.names.index("LeftHand")]
    elbow = world[1, data.names.index("LeftForeArm")]
    # rotating (0, -27, 0) by -90 deg about X gives (0, 0, 27): the forearm points along +Z, forward
    assert np.allclose(hand - elbow, [0.0, 0.0, 27.0], atol=1e-9)
    motion = bvh_motion(path)
    assert motion.fps == pytest.approx(25.0)
    assert guess_unit_scale(180.0)[0] == "cm"
    # stature: the head joint 88+70 = 158 cm stands 150 cm over the ankles (88-80 = 8 cm), against the
    # H-Anim figure's 1.621-0.068 m at 1.75 m
    rest = rest_skeleton(1.75)
    s = 1.50 / (rest[JOINT_INDEX["skullbase"], 2] - rest[JOINT_INDEX["l_talocrural"], 2])
    assert motion.height_m == pytest.approx(1.75 * s)
    P = motion.samples
    # Y up -> z up, scaled to metres; the floor where the shoes stand, SOLE_BELOW_ANKLE_M x s under the ankle
    floor = 0.08 - SOLE_BELOW_ANKLE_M * s
    assert P[0, JOINT_INDEX["skullbase"], 2] == pytest.approx(1.58 - floor)
    assert P[0, JOINT_INDEX["l_talocrural"], 2] == pytest.approx(SOLE_BELOW_ANKLE_M * s)
    # facing +x; the left side is +y; file +Z (forward) becomes +x
    assert P[0, JOINT_INDEX["l_hip"], 1] == pytest.approx(0.10)
    forearm = P[1, JOINT_INDEX["l_radiocarpal"]] - P[1, JOINT_INDEX["l_elbow"]]
    assert np.allclose(forearm, [0.27, 0.0, 0.0], atol=1e-9)  # file +Z = forward


def test_name_fallback_by_substrings():
    # Unreal-style names are in no table entry: found by keyword and side marker
    names = ["pelvis", "thigh_l", "calf_l", "foot_l", "thigh_r", "calf_r", "foot_r", "spine_01", "head",
             "upperarm_l", "lowerarm_l", "hand_l", "upperarm_r", "lowerarm_r", "hand_r"]
    mapping = map_hanim_joints(names)
    assert names[mapping["l_hip"]] == "thigh_l" and names[mapping["r_knee"]] == "calf_r"
    assert names[mapping["l_elbow"]] == "lowerarm_l" and names[mapping["r_radiocarpal"]] == "hand_r"
    assert names[mapping["vl5"]] == "spine_01" and names[mapping["humanoid_root"]] == "pelvis"
    # a skeleton without right knees: a clear error naming the joint
    with pytest.raises(InputError, match="no BVH joint for H-Anim joint 'r_knee'"):
        map_hanim_joints([n for n in names if n != "calf_r"])


@pytest.mark.parametrize(("text", "match"), [
    ("HIERARCHY\nMOTION\nFrames: 1\nFrame Time: 0.01\n", "no HIERARCHY with a ROOT joint"),
    ("not a bvh at all\n", "unexpected 'not'"),
    (TINY.replace("Frame Time: 0.04", "Frame Time: 0"), "positive 'Frame Time:'"),
])
def test_malformed_bvh_files_raise_input_errors(tmp_path, text, match):
    path = tmp_path / "bad.bvh"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as info:
        read_bvh(path)
    assert "bad.bvh" in str(info.value)
