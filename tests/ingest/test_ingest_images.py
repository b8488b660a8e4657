"""Depth images to points through the intrinsics; colour encodings to RGB; compressed images."""

from __future__ import annotations

import numpy as np
import pytest
from ingest_builders import CX, CY, FX, FY, H, W, color_image, depth_m, encode_image, optical_points

from voodoo_cli.ingest.images import decode_color, decode_compressed, depth_image_points
from voodoo_cli.ingest.messages import CompressedImageMessage, DecodeProblem, ImageMessage
from voodoo_cli.ingest.types import CameraIntrinsics

INTRINSICS = CameraIntrinsics(W, H, np.array([[FX, 0, CX], [0, FY, CY], [0, 0, 1.0]]), np.zeros(5))


def _image(array: np.ndarray, encoding: str, *, big: bool = False, pad: int = 0) -> ImageMessage:
    height, width = array.shape[:2]
    rows = array.reshape(height, -1).view(np.uint8).reshape(height, -1)
    if pad:
        rows = np.concatenate([rows, np.zeros((height, pad), np.uint8)], axis=1)
    return ImageMessage(0, "cam", width, height, encoding, rows.shape[1], big, rows.tobytes())


@pytest.mark.parametrize("encoding", ["32FC1", "16UC1"])
def test_depth_image_points_match_the_pinhole_model(encoding: str) -> None:
    depth = depth_m(0)
    if encoding == "16UC1":
        array = np.nan_to_num(depth * 1000, nan=0).round().astype("<u2")
    else:
        array = depth.astype("<f4")
    points, uv = depth_image_points(_image(array, encoding, pad=3), INTRINSICS)
    expected, expected_uv = optical_points(depth)
    np.testing.assert_allclose(points, expected, atol=1e-6)
    np.testing.assert_array_equal(uv, expected_uv)


def test_big_endian_depth_and_distortion() -> None:
    array = np.full((H, W), 1.5, dtype=">f4")
    points, _ = depth_image_points(_image(array, "32FC1", big=True), INTRINSICS)
    np.testing.assert_allclose(points[:, 2], 1.5)
    distorted = CameraIntrinsics(W, H, INTRINSICS.K, np.array([0.1, 0.0, 0.0, 0.0, 0.0]))
    undistorted, _ = depth_image_points(_image(array, "32FC1", big=True), distorted)
    np.testing.assert_allclose(undistorted[:, 2], 1.5)
    # radial distortion k1 > 0 pushes pixels outward: the undistorted rays are closer to the axis
    assert np.abs(undistorted[:, 0]).max() < np.abs(points[:, 0]).max()


def test_depth_errors_name_the_problem() -> None:
    with pytest.raises(DecodeProblem, match="'mono16' is not supported"):
        depth_image_points(_image(np.zeros((H, W), "<u2"), "mono16"), INTRINSICS)
    small = CameraIntrinsics(4, 3, INTRINSICS.K, np.zeros(0))
    with pytest.raises(DecodeProblem, match="image is 8x6 but its calibration is 4x3"):
        depth_image_points(_image(np.zeros((H, W), "<u2"), "16UC1"), small)
    short = _image(np.zeros((H, W), "<u2"), "16UC1")
    with pytest.raises(DecodeProblem, match="image data is 50 bytes, expected 96"):
        depth_image_points(ImageMessage(0, "cam", W, H, "16UC1", 16, False, short.data[:50]), INTRINSICS)


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "mono8"])
def test_colour_encodings_give_rgb(encoding: str) -> None:
    rgb = decode_color(_image(color_image(encoding), encoding, pad=5))
    expected = color_image("rgb8")
    if encoding == "mono8":
        expected = np.repeat(color_image("mono8"), 3, axis=2)
    np.testing.assert_array_equal(rgb, expected)
    assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8


def test_unknown_colour_encoding() -> None:
    with pytest.raises(DecodeProblem, match="image encoding 'yuv422' is not supported"):
        decode_color(_image(np.zeros((H, W, 2), np.uint8), "yuv422"))


@pytest.mark.parametrize("fmt", ["png", "jpeg", "rgb8; jpeg compressed bgr8"])
def test_compressed_images(fmt: str) -> None:
    codec = "png" if fmt == "png" else "jpeg"
    rgb = decode_compressed(CompressedImageMessage(0, "cam", fmt, encode_image(color_image("rgb8"), codec)))
    assert rgb.shape == (H, W, 3)
    tolerance = 0 if codec == "png" else 12
    assert np.abs(rgb[3:, :].astype(int) - color_image("rgb8")[3:, :]).max() <= tolerance


def test_broken_compressed_image() -> None:
    with pytest.raises(DecodeProblem, match="could not be decoded"):
        decode_compressed(CompressedImageMessage(0, "cam", "jpeg", b"not a jpeg"))
    with pytest.raises(DecodeProblem, match="not supported"):
        decode_compressed(CompressedImageMessage(0, "cam", "16UC1; compressedDepth png", b""))
