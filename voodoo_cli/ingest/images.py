"""Images: depth images to 3D points through the camera intrinsics, colour images to RGB arrays.

Depth: `32FC1` in metres (NaN, inf, <= 0 invalid), `16UC1` in millimetres (0 invalid); `mono16`
is not taken as depth (it is usually an infrared image). Each pixel's viewing ray is computed
once per calibration (undistorted with OpenCV when the calibration has distortion) and cached, so
a frame costs one multiply per pixel.

Colour: `rgb8`, `bgr8`, `rgba8`, `bgra8`, `mono8` raw; `jpeg`/`png` compressed (OpenCV decodes).
Images are in the optical frame of their camera: +x right, +y down, +z forward.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from voodoo_cli.ingest.messages import CompressedImageMessage, DecodeProblem, ImageMessage
from voodoo_cli.ingest.types import CameraIntrinsics

__all__ = [
    "COLOR_ENCODINGS",
    "DEPTH_ENCODINGS",
    "compressed_format",
    "decode_color",
    "decode_compressed",
    "depth_image_points",
    "is_depth_encoding",
]

# encoding -> (numpy dtype, channels, metres per unit)
DEPTH_ENCODINGS: dict[str, tuple[str, int, float]] = {"32FC1": ("f4", 1, 1.0), "16UC1": ("u2", 1, 1e-3)}
# encoding -> (dtype, channels, channel order giving RGB)
COLOR_ENCODINGS: dict[str, tuple[str, int, tuple[int, ...]]] = {
    "rgb8": ("u1", 3, (0, 1, 2)),
    "bgr8": ("u1", 3, (2, 1, 0)),
    "rgba8": ("u1", 4, (0, 1, 2)),
    "bgra8": ("u1", 4, (2, 1, 0)),
    "mono8": ("u1", 1, (0, 0, 0)),
    "8UC3": ("u1", 3, (2, 1, 0)),  # OpenCV's default order
    "8UC1": ("u1", 1, (0, 0, 0)),
}
_COMPRESSED_FORMATS = ("jpeg", "jpg", "png", "webp")


def is_depth_encoding(encoding: str) -> bool:
    return encoding.upper() in DEPTH_ENCODINGS


def _pixels(msg: ImageMessage, dtype: str, channels: int) -> np.ndarray:
    """(H, W, C) view of the image payload, honouring `step` (row padding) and byte order."""
    item = np.dtype((">" if msg.is_bigendian else "<") + dtype) if dtype != "u1" else np.dtype("u1")
    row_bytes = msg.width * channels * item.itemsize
    step = msg.step or row_bytes
    if step < row_bytes:
        raise DecodeProblem(f"step is {step} bytes, less than width*{channels * item.itemsize} = {row_bytes}")
    needed = (msg.height - 1) * step + row_bytes if msg.height else 0
    if len(msg.data) < needed:
        raise DecodeProblem(f"image data is {len(msg.data)} bytes, expected {msg.height * step} "
                            f"(height*step = {msg.height}*{step})")
    return np.ndarray(shape=(msg.height, msg.width, channels), dtype=item, buffer=msg.data,
                      strides=(step, channels * item.itemsize, item.itemsize))


@lru_cache(maxsize=8)
def _ray_grid(width: int, height: int, K_bytes: bytes, D_bytes: bytes, model: str) -> np.ndarray:
    """(H, W, 2) normalised image coordinates (x/z, y/z) of every pixel centre, undistorted."""
    K = np.frombuffer(K_bytes, dtype=np.float64).reshape(3, 3)
    D = np.frombuffer(D_bytes, dtype=np.float64)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    if D.size == 0 or not np.any(D):
        return np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]], axis=-1)
    import cv2

    pixels = np.stack([u, v], axis=-1).reshape(-1, 1, 2)
    if model == "equidistant":
        normalised = cv2.fisheye.undistortPoints(pixels, K, D[:4])
    else:
        normalised = cv2.undistortPoints(pixels, K, D[: min(D.size, 14)])
    return normalised.reshape(height, width, 2)


def depth_image_points(msg: ImageMessage, intrinsics: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Valid depth pixels as 3D points in the camera's optical frame.

    Returns (points_xyz (N, 3) float64 metres, pixel_uv (N, 2) int32 column/row).
    Raises DecodeProblem for an unknown encoding or a calibration of another size.
    """
    encoding = msg.encoding.upper()
    if encoding not in DEPTH_ENCODINGS:
        raise DecodeProblem(f"depth image encoding {msg.encoding!r} is not supported "
                            f"(expected {' or '.join(DEPTH_ENCODINGS)})")
    if (intrinsics.width, intrinsics.height) not in ((msg.width, msg.height), (0, 0)):
        raise DecodeProblem(f"image is {msg.width}x{msg.height} but its calibration is "
                            f"{intrinsics.width}x{intrinsics.height}")
    dtype, channels, scale = DEPTH_ENCODINGS[encoding]
    raw = _pixels(msg, dtype, channels)[:, :, 0]
    depth_m = raw.astype(np.float64) * scale
    valid = np.isfinite(depth_m) & (depth_m > 0.0)
    rows, cols = np.nonzero(valid)
    z = depth_m[rows, cols]
    grid = _ray_grid(msg.width, msg.height, np.ascontiguousarray(intrinsics.K, dtype=np.float64).tobytes(),
                     np.ascontiguousarray(intrinsics.D, dtype=np.float64).tobytes(), intrinsics.distortion_model)
    xy = grid[rows, cols] * z[:, None]
    points = np.column_stack([xy, z])
    return points, np.stack([cols, rows], axis=-1).astype(np.int32)


def decode_color(msg: ImageMessage) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a raw colour image. Raises DecodeProblem for an unknown encoding."""
    spec = COLOR_ENCODINGS.get(msg.encoding) or COLOR_ENCODINGS.get(msg.encoding.lower())
    if spec is None:
        raise DecodeProblem(f"image encoding {msg.encoding!r} is not supported "
                            f"(colour: {', '.join(COLOR_ENCODINGS)}; depth: {', '.join(DEPTH_ENCODINGS)})")
    dtype, channels, order = spec
    return np.ascontiguousarray(_pixels(msg, dtype, channels)[:, :, list(order)])


def compressed_format(fmt: str) -> str | None:
    """The codec of a CompressedImage `format` ("jpeg", "png", "rgb8; jpeg compressed bgr8" -> "jpeg")."""
    text = fmt.lower()
    if "compresseddepth" in text:
        return None
    for name in _COMPRESSED_FORMATS:
        if name in text:
            return "jpeg" if name == "jpg" else name
    return None


def decode_compressed(msg: CompressedImageMessage) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a jpeg/png/webp image. Raises DecodeProblem when it cannot be decoded."""
    if compressed_format(msg.format) is None:
        raise DecodeProblem(f"compressed image format {msg.format!r} is not supported (jpeg, png)")
    import cv2

    image = cv2.imdecode(np.frombuffer(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise DecodeProblem(f"{msg.format} data ({len(msg.data)} bytes) could not be decoded")
    return np.ascontiguousarray(image[:, :, ::-1])
