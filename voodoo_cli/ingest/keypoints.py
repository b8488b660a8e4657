"""2D keypoints recorded in a log by an external detector (DESIGN.md "Frames and measurements").

The decoders (`decoders.py`) turn `vision_msgs/Detection2DArray`, `foxglove.ImageAnnotations` and
`voodoo.Keypoints2D` messages into a `KeypointsMessage`: pixel positions with a normalised label and a
confidence, in the image of one camera. This module holds that shape, the label vocabulary, the
Foxglove text-to-point labelling, and the step to `Keypoint2D` (the camera's calibration and pose
attached), which the frame assembler does for the message nearest to each depth stamp.

Labels are normalised to what the tracker attaches rays to (`tracking/features.py`): "face", "l_hand",
"r_hand", "hand" (either hand, the nearer is taken) or an H-Anim joint name; see `normalise_label`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from voodoo_cli.ingest.types import CameraIntrinsics, Keypoint2D

__all__ = [
    "KEYPOINTS_SCHEMA",
    "TEXT_LABEL_RADIUS_PX",
    "UNLABELLED",
    "DetectedKeypoint",
    "KeypointsMessage",
    "keypoints_in_fixed",
    "labels_from_texts",
    "normalise_label",
]

KEYPOINTS_SCHEMA = "voodoo.Keypoints2D"

# A keypoint nobody named (a Foxglove POINTS annotation without a nearby text, a detection without a
# class): "hand", i.e. either hand, the nearer one. Point annotations come mostly from hand trackers
# (faces are usually drawn as boxes or circles), and the tracker pairs a "hand" ray with whichever
# hand it passes closest, so a wrong side costs nothing (tracking/features.py).
UNLABELLED = "hand"

# A Foxglove TextAnnotation labels the point nearest to its position within this many pixels (labels
# are drawn next to their point, a few pixels off so as not to hide it).
TEXT_LABEL_RADIUS_PX = 12.0

_FACE = {"face", "head", "nose", "face_center", "face_centre", "facecenter"}
_HAND = {"hand", "hands", "palm", "wrist"}
# Side words a detector may use, before or after the body part ("left_hand", "hand_l", "lhand").
_LEFT = {"left", "l"}
_RIGHT = {"right", "r"}
# Body parts of common detectors (COCO, OpenPose, MediaPipe) -> H-Anim LOA 1 joint, without the side.
_PART = {
    "hand": "hand", "wrist": "hand", "palm": "hand",
    "shoulder": "shoulder", "elbow": "elbow", "hip": "hip", "knee": "knee",
    "ankle": "talocrural", "foot": "talocrural",
}


@dataclass(frozen=True)
class DetectedKeypoint:
    """One keypoint of a message: normalised `label`, pixel column `u` and row `v`, `confidence` in [0, 1]."""

    label: str
    u: float
    v: float
    confidence: float = 1.0


@dataclass(frozen=True)
class KeypointsMessage:
    """All keypoints of one detector message (one image). `frame_id` is the camera's frame ("" when the
    message does not say, as foxglove.ImageAnnotations never does: the channel's calibration tells)."""

    stamp_ns: int
    frame_id: str
    keypoints: tuple[DetectedKeypoint, ...]


def normalise_label(text: object) -> str:
    """A detector's class name in the tracker's vocabulary.

    "face", "head", "nose" -> "face"; "left_hand", "l_hand", "LeftHand", "left wrist", "hand_l" ->
    "l_hand" (right likewise); "hand", "wrist" -> "hand"; "left_elbow" -> "l_elbow", "left_ankle" ->
    "l_talocrural" (H-Anim LOA 1); H-Anim joint names ("l_elbow", "skullbase") and anything else pass
    through lower-cased with spaces and hyphens as underscores. An empty label is `UNLABELLED`.
    """
    raw = str(text).strip()
    if not raw:
        return UNLABELLED
    # CamelCase to snake_case ("LeftHand" -> "left_hand"), then one separator style.
    snake = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", raw).lower()
    name = re.sub(r"[\s\-./]+", "_", snake).strip("_")
    if name in _FACE:
        return "face"
    if name in _HAND:
        return "hand"
    for side_words, prefix in ((_LEFT, "l_"), (_RIGHT, "r_")):
        for side in side_words:
            for part, joint in _PART.items():
                if name in (f"{side}_{part}", f"{part}_{side}") or (len(side) == 1 and name == f"{side}{part}"):
                    return prefix + joint
    return name


def labels_from_texts(points_uv: np.ndarray, texts_uv: np.ndarray, texts: list[str],
                      radius_px: float = TEXT_LABEL_RADIUS_PX) -> list[str]:
    """The label of each point (M, 2) from the texts at positions (T, 2): the nearest text within
    `radius_px`, normalised; `UNLABELLED` where no text is that close."""
    points_uv = np.asarray(points_uv, dtype=np.float64).reshape(-1, 2)
    texts_uv = np.asarray(texts_uv, dtype=np.float64).reshape(-1, 2)
    if points_uv.shape[0] == 0:
        return []
    if texts_uv.shape[0] == 0:
        return [UNLABELLED] * points_uv.shape[0]
    dist = np.linalg.norm(points_uv[:, None, :] - texts_uv[None, :, :], axis=2)  # (M, T)
    nearest = np.argmin(dist, axis=1)
    close = dist[np.arange(points_uv.shape[0]), nearest] <= radius_px
    return [normalise_label(texts[t]) if ok else UNLABELLED for t, ok in zip(nearest.tolist(), close.tolist())]


def keypoints_in_fixed(msg: KeypointsMessage, sensor_id: str, intrinsics: CameraIntrinsics,
                       camera2fixed: np.ndarray) -> tuple[Keypoint2D, ...]:
    """The message's keypoints as `Keypoint2D`s of the camera with `intrinsics` posed by `camera2fixed`
    (optical frame -> fixed frame, at the message's stamp). All share the two objects, so that the
    sensors undistort one message's pixels in one call."""
    return tuple(Keypoint2D(sensor_id, msg.stamp_ns, k.label, (k.u, k.v), k.confidence, intrinsics, camera2fixed)
                 for k in msg.keypoints)
