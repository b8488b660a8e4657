"""Synthetic frames for the sensors tests: a camera looking along +x of base_link at a "person"
whose face and hands are drawn as skin-coloured ellipses, plus a skin-coloured distractor."""

from __future__ import annotations

import cv2
import numpy as np

from voodoo_cli.ingest.types import (
    CameraIntrinsics,
    ColorObservation,
    DepthObservation,
    Frame,
    Keypoint2D,
    LaserObservation,
)

SKIN_RGB = (224, 172, 140)  # YCrCb ~ (184, 157, 103): inside the standard skin box
BACKGROUND_RGB = (40, 90, 160)  # blue-grey: Cb far above the skin range
SHIRT_RGB = (30, 120, 60)  # green
# Optical frame (+x right, +y down, +z forward) -> base_link (+x forward, +y left, +z up).
OPTICAL2BODY_R = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
FACE_XYZ = np.array([2.5, 0.0, 1.6])
L_HAND_XYZ = np.array([2.3, 0.40, 1.0])
R_HAND_XYZ = np.array([2.3, -0.40, 1.0])


def pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def camera(width: int = 640, height: int = 480, D: np.ndarray | None = None, model: str = "plumb_bob"):
    f = 525.0 * width / 640
    K = np.array([[f, 0.0, width / 2 - 0.5], [0.0, f, height / 2 - 0.5], [0.0, 0.0, 1.0]])
    return CameraIntrinsics(width, height, K, np.zeros(5) if D is None else np.asarray(D, float), model)


CAMERA2FIXED = pose(OPTICAL2BODY_R, np.array([0.0, 0.0, 1.2]))


def project(points_fixed: np.ndarray, intrinsics: CameraIntrinsics, camera2fixed: np.ndarray) -> np.ndarray:
    """(N, 3) fixed-frame points -> (N, 2) pixels, with OpenCV's own projection (and distortion)."""
    fixed2camera = np.linalg.inv(camera2fixed)
    rvec, _ = cv2.Rodrigues(fixed2camera[:3, :3])
    tvec = fixed2camera[:3, 3]
    if intrinsics.distortion_model == "equidistant":
        uv, _ = cv2.fisheye.projectPoints(points_fixed.reshape(-1, 1, 3), rvec, tvec, intrinsics.K, intrinsics.D)
    else:
        uv, _ = cv2.projectPoints(points_fixed.reshape(-1, 1, 3), rvec, tvec, intrinsics.K, intrinsics.D)
    return uv.reshape(-1, 2)


def person_image(intrinsics: CameraIntrinsics | None = None, distractor: bool = True):
    """Image (480, 640, 3) RGB and the true pixel centres {"face", "l_hand", "r_hand", "distractor"}."""
    intrinsics = intrinsics or camera()
    img = np.full((intrinsics.height, intrinsics.width, 3), BACKGROUND_RGB, np.uint8)
    uv = project(np.stack([FACE_XYZ, L_HAND_XYZ, R_HAND_XYZ]), intrinsics, CAMERA2FIXED)
    face, l_hand, r_hand = (tuple(round(float(c)) for c in p) for p in uv)
    cv2.rectangle(img, (face[0] - 70, face[1] + 50), (face[0] + 70, face[1] + 260), SHIRT_RGB, -1)  # torso
    cv2.ellipse(img, face, (32, 42), 0, 0, 360, SKIN_RGB, -1)
    cv2.ellipse(img, l_hand, (18, 24), 20, 0, 360, SKIN_RGB, -1)
    cv2.ellipse(img, r_hand, (18, 24), -20, 0, 360, SKIN_RGB, -1)
    centres = {"face": face, "l_hand": l_hand, "r_hand": r_hand}
    if distractor:  # a wooden door-like panel: skin coloured but not a person
        cv2.rectangle(img, (560, 60), (619, 199), (200, 150, 110), -1)
        centres["distractor"] = (589.5, 129.5)
    return img, centres


def organized_depth(height: int = 144, width: int = 176, sensor_id: str = "/tof/points", noise_m: float = 0.0,
                    seed: int = 0, fg_depth: float = 2.0, bg_depth: float = 4.0):
    """A ToF depth observation of a frontal box (columns 60..109) in front of a wall, in base_link."""
    rng = np.random.default_rng(seed)
    f = 150.0
    vv, uu = np.mgrid[0:height, 0:width]
    z = np.where((uu >= 60) & (uu < 110), fg_depth, bg_depth) + rng.normal(0.0, noise_m, (height, width))
    xyz_opt = np.stack([(uu - width / 2) / f * z, (vv - height / 2) / f * z, z], -1).reshape(-1, 3)
    sensor2fixed = pose(OPTICAL2BODY_R, np.array([0.1, 0.0, 1.1]))
    pts = xyz_opt @ sensor2fixed[:3, :3].T + sensor2fixed[:3, 3]
    uv = np.stack([uu, vv], -1).reshape(-1, 2).astype(np.int32)
    return DepthObservation(sensor_id, "tof_optical", 0, pts, sensor2fixed, uv, (height, width), None)


def laser(n: int = 41) -> LaserObservation:
    angles = np.linspace(-0.3, 0.3, n)
    pts = np.stack([2.4 * np.cos(angles), 2.4 * np.sin(angles), np.full(n, 0.3)], 1)
    return LaserObservation("/scan", "laser", 0, pts, pose(np.eye(3), np.array([0.2, 0.0, 0.3])))


def keypoints(intrinsics: CameraIntrinsics | None = None) -> tuple[Keypoint2D, ...]:
    intrinsics = intrinsics or camera()
    uv = project(np.stack([FACE_XYZ, L_HAND_XYZ, R_HAND_XYZ]), intrinsics, CAMERA2FIXED)
    labels, conf = ("face", "l_hand", "r_hand"), (0.9, 0.5, 0.05)
    return tuple(
        Keypoint2D("/camera/keypoints", 0, lab, (float(p[0]), float(p[1])), c, intrinsics, CAMERA2FIXED)
        for lab, p, c in zip(labels, uv, conf)
    )


def frame(with_color: bool = True, with_laser: bool = True, with_keypoints: bool = False, depth=None) -> Frame:
    intrinsics = camera()
    img, _ = person_image(intrinsics)
    color = ColorObservation("/camera/image", "camera_optical", 0, img, intrinsics, CAMERA2FIXED)
    color = color if with_color else None
    return Frame(
        index=0, stamp_ns=0, fixed_frame="base_link", depth=depth or organized_depth(), color=color,
        lasers=(laser(),) if with_laser else (), keypoints=keypoints(intrinsics) if with_keypoints else (),
    )
