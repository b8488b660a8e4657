"""`voodoo render`: the model is drawn where it projects, nothing else changes; videos are readable."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from voodoo_eval_testlib import (
    K_TEST,
    SIZE,
    STANDING,
    background_rgb,
    project,
    truth_objects,
    write_poses,
    write_rgbd_log,
    write_truth_jsonl,
)

from voodoo_cli.errors import ConfigError, InputError
from voodoo_cli.evaluation.overlay import Camera, assign_points_to_limbs, draw_features, project_points
from voodoo_cli.evaluation.render import RenderOptions, render
from voodoo_cli.ingest.types import CameraIntrinsics

cv2 = pytest.importorskip("cv2")

PERIOD = 66_666_667
T0 = 1_700_000_000_000_000_000
STAMPS = [T0 + i * PERIOD for i in range(3)]
REAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "real" / "tue_hero_rgbd_person.mcap"


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    folder = tmp_path_factory.mktemp("render")
    log = write_rgbd_log(folder / "person.mcap", STAMPS)
    # The log has no TF: its fixed frame is the camera's optical frame, where the poses are given.
    poses = write_poses(folder / "person.poses.jsonl", STAMPS, [STANDING] * 3, frame_id="camera_optical")
    return folder, log, poses


def test_project_points_pinhole_and_behind():
    camera = Camera(CameraIntrinsics(320, 240, K_TEST, np.zeros(5)), np.eye(4))
    uv, ahead = project_points(np.array([[0.3, -0.2, 2.0], [0.0, 0.0, -1.0]]), camera)
    assert ahead.tolist() == [True, False]
    assert uv[0] == pytest.approx([160 + 200 * 0.15, 120 - 200 * 0.1])
    assert np.isnan(uv[1]).all()
    # A camera moved 1 m along fixed +x sees the point 1 m further left.
    moved = np.eye(4)
    moved[0, 3] = 1.0
    uv2, _ = project_points(np.array([[0.3, -0.2, 2.0]]), Camera(camera.intrinsics, moved))
    assert uv2[0] == pytest.approx([160 + 200 * (0.3 - 1.0) / 2.0, 120 - 200 * 0.1])


def test_feature_lines_join_only_the_rays_the_tracker_associated():
    """A line runs from a feature's centre to the model point it pulled on (`links`); a centre the
    tracker gated out gets its cross and no line (before, every blob was joined to the nearest point)."""
    camera = Camera(CameraIntrinsics(320, 240, K_TEST, np.zeros(5)), np.eye(4))
    image = np.zeros((240, 320, 3), np.uint8)
    hand = np.array([0.0, 0.0, 2.0])  # projects to the image centre (160, 120)
    centres = np.array([[60.0, 120.0], [260.0, 120.0]])  # both 100 px from it, left and right
    draw_features(image, centres, [], {"l_hand": hand}, camera, [(0, "l_hand")])
    lit = image.any(axis=2)
    assert lit[120, 80:140].all()  # the linked centre's line
    assert not lit[120, 180:240].any()  # none to the gated one
    assert lit[118:123, 255:266].any()  # whose cross is drawn


@pytest.mark.skipif(not REAL.is_file(), reason="../shared/data/real/tue_hero_rgbd_person.mcap is absent")
def test_rays_are_the_trackers_blobs_on_the_real_log(tmp_path):
    """The real log's hall has skin-coloured wooden walls and beams several metres behind the man: the
    colour alone finds blobs on them, the tracker's depth gate does not, and `--rays` draws what the
    tracker got: nothing above the man's head."""
    from voodoo_cli.ingest import open_log
    from voodoo_cli.sensors import detect_skin_blobs, frame_skin_blobs, load_sensor_settings

    with open_log(REAL) as reader:
        frame = list(reader.frames())[1]  # hands on hips; his face is at v = 81
    settings = load_sensor_settings()
    colour_only = detect_skin_blobs(frame.color.image_rgb, settings)
    gated = frame_skin_blobs(frame, settings, frozenset({"tof", "camera"}))
    assert sum(b.centroid_uv[1] < 70 for b in colour_only) >= 2  # the ceiling's beams
    assert gated and all(b.centroid_uv[1] > 70 for b in gated)
    assert len(gated) < len(colour_only)


def test_points_are_assigned_to_the_limb_they_lie_on(tmp_path):
    from voodoo_cli.outputs.poses import read_pose_sequence

    poses = write_poses(tmp_path / "p.poses.jsonl", STAMPS[:1], [STANDING], frame_id="camera_optical")
    limbs = read_pose_sequence(poses).frames[0].record["limbs"]
    names = list(limbs)
    on_l_forearm = np.array([-0.575, -0.5, 3.0 - 0.04])  # surface, facing the camera
    far_away = np.array([2.0, 2.0, 5.0])
    owner = assign_points_to_limbs(np.array([on_l_forearm, far_away]), limbs)
    assert names[owner[0]] == "l_lower_arm" and owner[1] == -1


def test_model_drawn_where_it_projects_and_nowhere_else(scene, tmp_path):
    _, log, poses = scene
    report = render(poses, log, tmp_path / "pics", frames=[1])
    assert report.frames_rendered == 1 and report.missing_frames == ()
    (png,) = report.pictures
    assert Path(png).name == "person.frame00001.png"
    picture = cv2.cvtColor(cv2.imread(png), cv2.COLOR_BGR2RGB)
    source = background_rgb(1)  # what frame 1 of the log shows
    assert picture.shape == source.shape
    changed = np.any(picture != source, axis=2)
    for name in ("l_elbow", "r_radiocarpal", "skullbase", "l_knee", "humanoid_root"):
        u, v = project(STANDING[name])
        assert changed[v, u], name
    # Outside the projected model (plus a margin for outlines) and the label in the corner: untouched.
    uv = np.array([project(p) for p in STANDING.values()])
    allowed = np.zeros_like(changed)
    allowed[max(0, uv[:, 1].min() - 45):uv[:, 1].max() + 25, max(0, uv[:, 0].min() - 25):uv[:, 0].max() + 25] = True
    allowed[:30, :200] = True  # the label
    assert not (changed & ~allowed).any()
    assert not changed[-20:, :].any() and not changed[:, -60:].any()
    assert changed.mean() > 0.05


def test_the_truth_is_drawn_in_white_where_it_projects(scene, tmp_path):
    """`--truth`: the true skeleton in white over the picture; a truth 30 cm to the side of the model shows
    white where its joints project and the model's own picture is otherwise the same."""
    _, log, poses = scene
    shifted = {name: (x + 0.3, y, z) for name, (x, y, z) in STANDING.items()}
    truth = write_truth_jsonl(tmp_path / "truth.jsonl", truth_objects(STAMPS, [shifted] * 3, frame_id="camera_optical"))
    plain = cv2.imread(render(poses, log, tmp_path / "plain", frames=[1]).pictures[0])
    drawn = cv2.imread(render(poses, log, tmp_path / "truth", frames=[1], truth=truth).pictures[0])
    white = np.all(drawn >= 250, axis=2) & ~np.all(plain >= 250, axis=2)
    for name in ("l_knee", "r_radiocarpal", "skullbase"):
        u, v = project(shifted[name])
        assert white[v - 7 : v + 8, u - 7 : u + 8].any(), name  # the ring around the joint
    far = np.array([project(p) for p in shifted.values()])
    beyond = np.ones_like(white)
    beyond[far[:, 1].min() - 10 : far[:, 1].max() + 10, far[:, 0].min() - 10 : far[:, 0].max() + 10] = False
    assert not (white & beyond).any()
    other = write_truth_jsonl(tmp_path / "other.jsonl", truth_objects(STAMPS, [shifted] * 3, frame_id="map"))
    with pytest.raises(InputError, match="frame_id"):
        render(poses, log, tmp_path / "x", frames=[1], truth=other)
    run = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "render", str(poses), str(log), "-o", str(tmp_path / "cli"),
         "--frames", "1", "--truth", str(truth)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert np.array_equal(cv2.imread(str(tmp_path / "cli" / "person.frame00001.png")), drawn)


def test_videos_are_written_and_readable(scene, tmp_path):
    _, log, poses = scene
    report = render(poses, log, tmp_path / "person.mp4", options=RenderOptions(depth=True))
    assert report.video == str(tmp_path / "person.mp4") and report.pictures == ()
    capture = cv2.VideoCapture(report.video)
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 3
    ok, first = capture.read()
    capture.release()
    assert ok and first.shape[1] == 2 * SIZE[0]  # colour and depth side by side
    from PIL import Image

    report = render(poses, log, tmp_path / "pngs", every=2, video=tmp_path / "person.gif",
                    options=RenderOptions(points=True, rays=True))  # fmt: skip
    assert report.frames_rendered == 2 and len(report.pictures) == 2
    with Image.open(tmp_path / "person.gif") as gif:
        assert gif.n_frames == 2
    assert not list(tmp_path.glob("*.partial*"))


def test_choices_that_are_wrong(scene, tmp_path):
    _, log, poses = scene
    with pytest.raises(ConfigError, match="--frames: 7"):
        render(poses, log, tmp_path, frames=[7])
    with pytest.raises(ConfigError, match="--video"):
        render(poses, log, tmp_path, video=tmp_path / "x.avi")
    run = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "render", str(poses), str(log), "-o", str(tmp_path), "--frames", "a"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert run.returncode == 2
    other = write_poses(tmp_path / "o.poses.jsonl", STAMPS, [STANDING] * 3, frame_id="base_link")
    run = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "render", str(other), str(log), "-o", str(tmp_path / "o")],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert run.returncode == 3 and "base_link" in run.stderr and "Traceback" not in run.stderr


def test_command_line_renders_pictures(scene, tmp_path):
    _, log, poses = scene
    run = subprocess.run(
        [sys.executable, "-m", "voodoo_cli.cli", "render", str(poses), str(log), "-o", str(tmp_path),
         "--frames", "0,2", "--depth", "--points"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["person.frame00000.png", "person.frame00002.png"]


@pytest.mark.skipif(not REAL.is_file(), reason="../shared/data/real/tue_hero_rgbd_person.mcap is absent")
def test_real_rgbd_log(tmp_path):
    from voodoo_cli.ingest import open_log

    with open_log(REAL) as reader:
        frames = list(reader.frames())
    frame = frames[0]
    # A stick person 2 m ahead of the head camera, in the log's fixed frame (the camera's optical frame).
    offset = np.array([0.0, -0.3, -1.0])
    joints = {k: tuple(np.add(v, offset)) for k, v in STANDING.items()}
    poses = write_poses(tmp_path / "hero.poses.jsonl", [frame.stamp_ns], [joints], frame_id=frame.fixed_frame)
    report = render(poses, REAL, tmp_path, options=RenderOptions(points=True, rays=True, depth=True))
    assert report.frames_rendered == 1
    picture = cv2.imread(report.pictures[0])
    h, w = frame.color.image_rgb.shape[:2]
    assert picture.shape[0] == h and picture.shape[1] > w
    fixed2camera = np.linalg.inv(frame.color.camera2fixed)
    elbow = fixed2camera[:3, :3] @ np.array(joints["l_elbow"]) + fixed2camera[:3, 3]
    K = frame.color.intrinsics.K
    u, v = (round(K[0, 0] * elbow[0] / elbow[2] + K[0, 2]), round(K[1, 1] * elbow[1] / elbow[2] + K[1, 2]))
    source = cv2.cvtColor(frame.color.image_rgb, cv2.COLOR_RGB2BGR)
    assert np.any(picture[v, u] != source[v, u])
