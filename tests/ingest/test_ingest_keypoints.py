"""Recorded 2D keypoints: vision_msgs Detection2DArray (ROS 2), foxglove.ImageAnnotations (protobuf, json),
voodoo.Keypoints2D (json) -> Frame.keypoints with the camera's calibration and pose -> rays through the point.

Every expected pixel is the projection of a known 3D point (computed here, independently of ingest), so
the rays that `build_measurements` makes must pass through that point.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pytest
from ingest_builders import (
    CAMERA_XYZ,
    CX,
    CY,
    FX,
    FY,
    MS,
    T0,
    XYZ,
    Ros2Log,
    depth_stamp,
    pack_points,
    ros2_header,
    write_ros2_scene,
)

from voodoo_cli.info import info_logs
from voodoo_cli.ingest import open_log
from voodoo_cli.ingest.decoders import MessageDecoder
from voodoo_cli.ingest.keypoints import KeypointsMessage, labels_from_texts, normalise_label
from voodoo_cli.sensors import build_measurements, load_sensor_settings
from voodoo_cli.validation import schema_errors

SCHEMA_FILE = Path(__file__).resolve().parents[2] / "schemas" / "keypoints-2d.schema.json"

# camera_link -> camera_optical_frame is the standard optical rotation: optical z = link x, x = -y, y = -z.
OPTICAL_IN_LINK = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def camera2fixed(camera_xyz: tuple[float, float, float]) -> np.ndarray:
    matrix = np.eye(4)
    matrix[:3, :3] = OPTICAL_IN_LINK
    matrix[:3, 3] = camera_xyz
    return matrix


def project(point_fixed: tuple[float, float, float], cam2fixed: np.ndarray, K: np.ndarray,
            D: tuple[float, ...] = ()) -> tuple[float, float]:
    """Pixel (pixel-centre convention) of a fixed-frame point, through OpenCV's projection when distorted."""
    fixed2cam = np.linalg.inv(cam2fixed)
    p = fixed2cam[:3, :3] @ np.asarray(point_fixed) + fixed2cam[:3, 3]
    if not any(D):
        return float(K[0, 0] * p[0] / p[2] + K[0, 2]), float(K[1, 1] * p[1] / p[2] + K[1, 2])
    import cv2

    uv, _ = cv2.projectPoints(p.reshape(1, 1, 3), np.zeros(3), np.zeros(3), K, np.asarray(D, dtype=np.float64))
    return float(uv[0, 0, 0]), float(uv[0, 0, 1])


def assert_rays_through(frame, points: dict[str, tuple[float, float, float]], tol: float = 1e-6) -> None:
    """Every keypoint ray whose label is in `points` passes through its 3D point."""
    m = build_measurements(frame, load_sensor_settings(), frozenset({"keypoints"}))
    assert set(points) <= set(m.ray_features)
    for label, point in points.items():
        i = m.ray_features.index(label)
        o, d = m.ray_origins_xyz[i], m.ray_directions_xyz[i]
        v = np.asarray(point) - o
        assert np.linalg.norm(v - (v @ d) * d) < tol, label
        assert v @ d > 0  # in front of the camera


K_SCENE = np.array([[FX, 0, CX], [0, FY, CY], [0, 0, 1.0]])
FACE_XYZ = (2.0, -0.1, 1.5)
LEFT_HAND_XYZ = (1.8, 0.4, 1.0)
OTHER_XYZ = (2.2, -0.5, 0.9)


# ----------------------------------------------------------------------------------------- labels

@pytest.mark.parametrize(("raw", "label"), [
    ("face", "face"), ("Head", "face"), ("nose", "face"), ("left_hand", "l_hand"), ("l_hand", "l_hand"),
    ("LeftHand", "l_hand"), ("left wrist", "l_hand"), ("hand_l", "l_hand"), ("RIGHT_HAND", "r_hand"),
    ("right-wrist", "r_hand"), ("rhand", "r_hand"), ("hand", "hand"), ("left_elbow", "l_elbow"),
    ("right_knee", "r_knee"), ("left_ankle", "l_talocrural"), ("l_elbow", "l_elbow"), ("skullbase", "skullbase"),
    ("l_radiocarpal", "l_radiocarpal"), ("", "hand"), ("left_eye", "left_eye"),
])
def test_labels_are_normalised(raw: str, label: str) -> None:
    assert normalise_label(raw) == label


def test_text_labels_go_to_the_nearest_point_within_the_radius() -> None:
    points = np.array([[10.0, 10.0], [50.0, 50.0], [90.0, 10.0]])
    texts = np.array([[13.0, 6.0], [95.0, 14.0], [200.0, 200.0]])
    assert labels_from_texts(points, texts, ["head", "Right Hand", "far away"]) == ["face", "hand", "r_hand"]
    assert labels_from_texts(points[:1], np.zeros((0, 2)), []) == ["hand"]


def test_schema_accepts_the_documented_message() -> None:
    doc = {"timestamp_ns": T0, "frame_id": "cam", "keypoints": [{"label": "face", "u": 1.5, "v": 2, "confidence": 1}]}
    assert schema_errors(doc, "keypoints-2d") == []
    assert schema_errors({"timestamp_ns": T0, "keypoints": [{"u": 1, "v": 2}]}, "keypoints-2d")
    assert json.loads(SCHEMA_FILE.read_text())["title"] == "voodoo.Keypoints2D"


# ----------------------------------------------------------------------------------------- ROS 2 vision_msgs

def _detection(uv: tuple[float, float], results: list[tuple[str, float]]) -> dict:
    pose = {"pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                     "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}, "covariance": [0.0] * 36}
    return {"header": ros2_header(0, ""),
            "results": [{"hypothesis": {"class_id": c, "score": s}, "pose": pose} for c, s in results],
            "bbox": {"center": {"position": {"x": uv[0], "y": uv[1]}, "theta": 0.0}, "size_x": 2.0, "size_y": 2.0},
            "id": ""}


def _write_detections(log: Ros2Log, i: int, stamp: int) -> None:
    cam = camera2fixed(CAMERA_XYZ)
    detections = [_detection(project(LEFT_HAND_XYZ, cam, K_SCENE), [("person", 0.3), ("left_wrist", 0.9)]),
                  _detection(project(FACE_XYZ, cam, K_SCENE), [("face", 0.8)]),
                  _detection(project(OTHER_XYZ, cam, K_SCENE), [])]
    kstamp = stamp + 5 * MS  # the detector's image: 5 ms after the depth frame, logged 40 ms later (latency)
    message = {"header": ros2_header(kstamp, "camera_optical_frame"), "detections": detections if i != 2 else []}
    log.write("/camera/color/detections", "vision_msgs/msg/Detection2DArray", message, kstamp + 40 * MS)


def test_ros2_detections_become_keypoints_of_the_calibrated_camera(tmp_path) -> None:
    scene = write_ros2_scene(tmp_path / "det.mcap", extra=_write_detections)
    reader = open_log(scene.path)
    (source,) = [s for s in reader.inventory.sensors if s.role == "keypoints"]
    assert (source.topic, source.calibration_topic, source.frame_id) == (
        "/camera/color/detections", "/camera/color/camera_info", "camera_optical_frame")
    frames = list(reader.frames())
    assert len(frames) == scene.frames and not reader.problems
    assert frames[2].keypoints == ()  # an empty detection message: nothing, and not the neighbours' detections
    frame = frames[1]
    assert [k.label for k in frame.keypoints] == ["l_hand", "face", "hand"]
    assert [k.confidence for k in frame.keypoints] == [0.9, 0.8, 1.0]
    cam = camera2fixed(CAMERA_XYZ)
    np.testing.assert_allclose(frame.keypoints[1].uv, project(FACE_XYZ, cam, K_SCENE))
    for k in frame.keypoints:
        assert (k.sensor_id, k.stamp_ns) == ("keypoints", depth_stamp(1) + 5 * MS)
        np.testing.assert_allclose(k.intrinsics.K, K_SCENE)
        np.testing.assert_allclose(k.camera2fixed, cam, atol=1e-12)
    assert_rays_through(frame, {"l_hand": LEFT_HAND_XYZ, "face": FACE_XYZ, "hand": OTHER_XYZ})


def test_info_shows_the_keypoint_channel(tmp_path) -> None:
    scene = write_ros2_scene(tmp_path / "det.mcap", extra=_write_detections)
    result = info_logs([str(scene.path)])
    assert result.exit_code == 0, result.messages
    assert ("keypoints /camera/color/detections: 2D keypoints (Detection2DArray), calibration "
            "/camera/color/camera_info [frame camera_optical_frame]") in result.text
    assert "frames     5 read: 5 with colour, 5 with laser, 4 with keypoints" in result.text
    data = json.loads(info_logs([str(scene.path)], fmt="json").text)["logs"][0]
    assert data["frames"]["with_keypoints"] == 4
    assert any(s["role"] == "keypoints" for s in data["sensors"])


# vision_msgs 2.x (ROS 2 Foxy): geometry_msgs/Pose2D box centre, `id` and `score` on the result itself.
OLD_DETECTION2D_ARRAY = "\n".join([
    "std_msgs/Header header", "vision_msgs/Detection2D[] detections",
    "=" * 80, "MSG: std_msgs/Header", "builtin_interfaces/Time stamp", "string frame_id",
    "=" * 80, "MSG: builtin_interfaces/Time", "int32 sec", "uint32 nanosec",
    "=" * 80, "MSG: vision_msgs/Detection2D", "std_msgs/Header header",
    "vision_msgs/ObjectHypothesisWithPose[] results", "vision_msgs/BoundingBox2D bbox", "string id",
    "=" * 80, "MSG: vision_msgs/ObjectHypothesisWithPose", "string id", "float64 score",
    "=" * 80, "MSG: vision_msgs/BoundingBox2D", "geometry_msgs/Pose2D center", "float64 size_x", "float64 size_y",
    "=" * 80, "MSG: geometry_msgs/Pose2D", "float64 x", "float64 y", "float64 theta",
]) + "\n"


def test_older_vision_msgs_spelling(tmp_path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.writer import Writer

    path = tmp_path / "old.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        schema = writer.register_msgdef("vision_msgs/msg/Detection2DArray", OLD_DETECTION2D_ARRAY)
        detection = {"header": ros2_header(T0, "cam_optical"), "id": "7",
                     "results": [{"id": "Right_Hand", "score": 0.7}, {"id": "face", "score": 0.2}],
                     "bbox": {"center": {"x": 12.5, "y": 7.25, "theta": 0.0}, "size_x": 1.0, "size_y": 1.0}}
        writer.write_message("/det", schema, {"header": ros2_header(T0, ""), "detections": [detection]},
                             log_time=T0, publish_time=T0)
        writer.finish()
    with open(path, "rb") as stream:
        ((schema, channel, message),) = list(make_reader(stream).iter_messages())
        msg = MessageDecoder().decode(schema, channel, message)
    assert isinstance(msg, KeypointsMessage)
    assert msg.frame_id == "cam_optical"  # the array's header is empty: the detection's names the camera
    ((k),) = msg.keypoints
    assert (k.label, k.u, k.v, k.confidence) == ("r_hand", 12.5, 7.25, 0.7)


# ----------------------------------------------------------------------------------------- Foxglove protobuf

PB_W, PB_H = 64, 48
PB_K = np.array([[50.0, 0, 31.5], [0, 52.0, 23.5], [0, 0, 1.0]])
PB_D = (0.08, -0.02, 0.001, -0.002, 0.0)
PB_CAMERA_XYZ = (0.0, 0.05, 1.4)


def _pb_time(message: object, stamp_ns: int) -> None:
    message.timestamp.seconds = stamp_ns // 1_000_000_000
    message.timestamp.nanos = stamp_ns % 1_000_000_000


def test_foxglove_protobuf_annotations_with_distortion(tmp_path) -> None:
    from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
    from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
    from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
    from mcap_protobuf.writer import Writer

    cam = camera2fixed(PB_CAMERA_XYZ)
    face_uv = project(FACE_XYZ, cam, PB_K, PB_D)
    hand_uv = project(LEFT_HAND_XYZ, cam, PB_K, PB_D)
    other_uv = project(OTHER_XYZ, cam, PB_K, PB_D)
    path = tmp_path / "fox.mcap"
    with open(path, "wb") as stream, Writer(stream) as writer:
        tf = FrameTransforms()
        for parent, child, xyz, q in [("base_link", "cam_link", PB_CAMERA_XYZ, (0, 0, 0, 1)),
                                      ("cam_link", "cam_optical", (0, 0, 0), (-0.5, 0.5, -0.5, 0.5))]:
            t = tf.transforms.add()
            _pb_time(t, T0 - 10**9)
            t.parent_frame_id, t.child_frame_id = parent, child
            t.translation.x, t.translation.y, t.translation.z = xyz
            t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w = q
        writer.write_message("/tf", tf, log_time=T0 - 10**9, publish_time=T0 - 10**9)
        for i in range(3):
            stamp = depth_stamp(i)
            calib = CameraCalibration(frame_id="cam_optical", width=PB_W, height=PB_H, distortion_model="plumb_bob",
                                      K=PB_K.ravel().tolist(), D=list(PB_D))
            _pb_time(calib, stamp)
            writer.write_message("/cam/calibration", calib, log_time=stamp, publish_time=stamp)
            mm = np.full((PB_H, PB_W), 2500, dtype="<u2")
            image = RawImage(frame_id="cam_optical", width=PB_W, height=PB_H, encoding="16UC1", step=2 * PB_W,
                             data=mm.tobytes())
            _pb_time(image, stamp)
            writer.write_message("/cam/depth", image, log_time=stamp + MS, publish_time=stamp)
            annotations = ImageAnnotations()
            _pb_time(annotations, stamp - 10 * MS)
            # Foxglove's origin is the top-left corner of the top-left pixel: +0.5 from the pixel centre.
            points = annotations.points.add(type=PointsAnnotation.POINTS)
            for u, v in (face_uv, other_uv):
                points.points.add(x=u + 0.5, y=v + 0.5)
            annotations.texts.add(text="Head", position={"x": face_uv[0] + 4.0, "y": face_uv[1] - 3.0})
            labelled = annotations.points.add(type=PointsAnnotation.POINTS)
            labelled.points.add(x=hand_uv[0] + 0.5, y=hand_uv[1] + 0.5)
            labelled.metadata.add(key="label", value="left_hand")
            labelled.metadata.add(key="confidence", value="0.6")
            box = annotations.points.add(type=PointsAnnotation.LINE_LOOP)  # a box outline: not keypoints
            for u, v in ((1, 1), (5, 1), (5, 5)):
                box.points.add(x=u, y=v)
            writer.write_message("/cam/annotations", annotations, log_time=stamp + 5 * MS, publish_time=stamp)
    reader = open_log(path)
    (source,) = [s for s in reader.inventory.sensors if s.role == "keypoints"]
    assert (source.calibration_topic, source.frame_id) == ("/cam/calibration", "cam_optical")
    frames = list(reader.frames())
    assert len(frames) == 3 and not reader.problems
    frame = frames[1]
    assert [k.label for k in frame.keypoints] == ["face", "hand", "l_hand"]
    assert [k.confidence for k in frame.keypoints] == [1.0, 1.0, 0.6]
    np.testing.assert_allclose([k.uv for k in frame.keypoints], [face_uv, other_uv, hand_uv], atol=1e-9)
    k = frame.keypoints[0]
    assert k.stamp_ns == depth_stamp(1) - 10 * MS
    np.testing.assert_allclose(k.intrinsics.D, PB_D)
    np.testing.assert_allclose(k.camera2fixed, cam, atol=1e-12)
    assert_rays_through(frame, {"face": FACE_XYZ, "hand": OTHER_XYZ, "l_hand": LEFT_HAND_XYZ}, tol=1e-5)


# ----------------------------------------------------------------------------------------- JSON (both schemas)

def _json_time(stamp_ns: int) -> dict:
    return {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000}


def _camera_x(stamp_ns: int) -> float:
    """The camera moves along base_link x at 1 m/s (a dynamic transform)."""
    return 0.1 + (stamp_ns - T0) / 1e9


def _write_json_log(path: Path, frames: int = 4) -> None:
    from mcap.writer import Writer

    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="voodoo tests")
        schemas = {name: writer.register_schema(name, "jsonschema", json.dumps({"type": "object"}).encode())
                   for name in ("foxglove.FrameTransform", "foxglove.PointCloud", "foxglove.CameraCalibration",
                                "foxglove.ImageAnnotations")}
        schemas["voodoo.Keypoints2D"] = writer.register_schema("voodoo.Keypoints2D", "jsonschema",
                                                               SCHEMA_FILE.read_bytes())
        channels = {topic: writer.register_channel(topic, "json", schemas[name]) for topic, name in [
            ("/tf", "foxglove.FrameTransform"), ("/points", "foxglove.PointCloud"),
            ("/cam/calibration", "foxglove.CameraCalibration"), ("/cam/keypoints", "voodoo.Keypoints2D"),
            ("/cam/annotations", "foxglove.ImageAnnotations"), ("/other/keypoints", "voodoo.Keypoints2D")]}

        def put(topic: str, obj: dict, log_time: int) -> None:
            writer.add_message(channels[topic], log_time, json.dumps(obj).encode(), log_time)

        put("/tf", {"timestamp": _json_time(T0 - 10**9), "parent_frame_id": "cam_link", "child_frame_id": "cam_optical",
                    "translation": {"x": 0, "y": 0, "z": 0},
                    "rotation": dict(zip("xyzw", (-0.5, 0.5, -0.5, 0.5)))}, T0 - 10**9)
        for k in range(-2, 4 * frames + 2):  # the moving camera at 40 Hz
            t = T0 + k * 25 * MS
            put("/tf", {"timestamp": _json_time(t), "parent_frame_id": "base_link", "child_frame_id": "cam_link",
                        "translation": {"x": _camera_x(t), "y": 0.0, "z": 1.2},
                        "rotation": {"x": 0, "y": 0, "z": 0, "w": 1}}, t)
        for i in range(frames):
            stamp = depth_stamp(i)
            put("/cam/calibration", {"timestamp": _json_time(stamp), "frame_id": "cam_optical", "width": 8,
                                     "height": 6, "distortion_model": "", "D": [], "K": K_SCENE.ravel().tolist()},
                stamp)
            data, _ = pack_points(np.array([[[0.0, 0.0, 2.0], [0.1, 0.0, 2.0]]]), XYZ)
            put("/points", {"timestamp": _json_time(stamp), "frame_id": "cam_optical", "point_stride": 12,
                            "fields": [{"name": n, "offset": o, "type": 7} for n, _, o in XYZ.fields],
                            "data": base64.b64encode(data).decode()}, stamp + MS)
            # Keypoints at 20 Hz (two messages per depth frame, 20 and 70 ms after it): the nearer one is used.
            for offset in (20 * MS, 70 * MS):
                kstamp = stamp + offset
                cam = camera2fixed((_camera_x(kstamp), 0.0, 1.2))
                u, v = project(FACE_XYZ, cam, K_SCENE)
                put("/cam/keypoints", {"timestamp_ns": kstamp, "frame_id": "cam_optical", "keypoints": [
                    {"label": "nose", "u": u, "v": v, "confidence": 0.75},
                    {"label": "right_elbow", "u": float("nan"), "v": 1.0}]}, kstamp + 2 * MS)
            astamp = stamp - 30 * MS
            cam = camera2fixed((_camera_x(astamp), 0.0, 1.2))
            u, v = project(LEFT_HAND_XYZ, cam, K_SCENE)
            put("/cam/annotations", {"timestamp": _json_time(astamp), "points": [
                {"type": 1, "points": [{"x": u + 0.5, "y": v + 0.5}]}],
                "texts": [{"position": {"x": u + 2.0, "y": v - 2.0}, "text": "l_hand"}]}, astamp + MS)
            put("/other/keypoints", {"timestamp_ns": stamp, "frame_id": "elsewhere",
                                     "keypoints": [{"label": "face", "u": 1.0, "v": 1.0}]}, stamp + MS)
        writer.finish()


def test_json_keypoints_use_the_camera_pose_at_their_own_stamp(tmp_path) -> None:
    path = tmp_path / "json.mcap"
    _write_json_log(path)
    reader = open_log(path)
    sources = {s.topic: s for s in reader.inventory.sensors if s.role == "keypoints"}
    assert set(sources) == {"/cam/annotations", "/cam/keypoints"}
    assert any("/other/keypoints have no calibration channel" in n for n in reader.inventory.notes)
    frames = list(reader.frames())
    assert len(frames) == 4 and not reader.problems, reader.problems
    for i, frame in enumerate(frames):
        by_label = {k.label: k for k in frame.keypoints}
        assert set(by_label) == {"face", "l_hand"}  # the NaN elbow is dropped
        face, hand = by_label["face"], by_label["l_hand"]
        assert face.stamp_ns == depth_stamp(i) + 20 * MS  # nearer than +70 ms
        assert hand.stamp_ns == depth_stamp(i) - 30 * MS
        assert face.confidence == 0.75 and face.sensor_id != hand.sensor_id
        np.testing.assert_allclose(face.camera2fixed, camera2fixed((_camera_x(face.stamp_ns), 0.0, 1.2)),
                                   atol=1e-9)
        np.testing.assert_allclose(hand.camera2fixed, camera2fixed((_camera_x(hand.stamp_ns), 0.0, 1.2)),
                                   atol=1e-9)
        assert_rays_through(frame, {"face": FACE_XYZ, "l_hand": LEFT_HAND_XYZ})
