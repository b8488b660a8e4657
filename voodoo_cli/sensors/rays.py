"""2D image features to 3D rays in the fixed frame (paper section 5.1, "Addition of 2d measurements").

A pixel of a calibrated camera defines the line of sight through the camera centre that contains
the feature. The pixel is undistorted with the calibration's model (OpenCV), becomes a direction
in the camera's optical frame (+x right, +y down, +z forward), and is rotated into the fixed frame
with `camera2fixed`; the origin is the camera centre in the fixed frame.
"""

from __future__ import annotations

import numpy as np

from voodoo_cli.errors import InputError
from voodoo_cli.ingest.types import CameraIntrinsics

__all__ = ["normalized_from_pixels", "pixels_to_rays"]

# cv2.undistortPoints runs a fixed 5 iterations by default, which leaves a visible error towards
# the corners with strong distortion; iterate to convergence instead (COUNT | EPS, 40, 1e-9 px).
_UNDISTORT_ITERATIONS = 40
_UNDISTORT_EPS_PX = 1e-9
_PINHOLE_COEFF_COUNTS = (4, 5, 8, 12, 14)


def normalized_from_pixels(uv: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """(M, 2) pixels -> (M, 2) undistorted normalized image coordinates (x/z, y/z)."""
    import cv2

    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    K = np.asarray(intrinsics.K, dtype=np.float64).reshape(3, 3)
    D = np.asarray(intrinsics.D, dtype=np.float64).ravel()
    if uv.shape[0] == 0:
        return np.zeros((0, 2))
    model = (intrinsics.distortion_model or "").lower()
    if not np.any(D):
        # No distortion: the inverse of K is exact and needs no iteration.
        homogeneous = np.column_stack([uv, np.ones(uv.shape[0])]) @ np.linalg.inv(K).T
        return homogeneous[:, :2] / homogeneous[:, 2:]
    if model in ("equidistant", "fisheye", "kannala_brandt"):
        if D.size < 4:
            raise InputError(f"camera model {model!r} needs 4 distortion coefficients, got {D.size}")
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, _UNDISTORT_ITERATIONS, 1e-12)
        out = cv2.fisheye.undistortPoints(uv.reshape(-1, 1, 2), K, D[:4], criteria=criteria)
        return out.reshape(-1, 2)
    if D.size not in _PINHOLE_COEFF_COUNTS:
        # ROS plumb_bob has 5, rational_polynomial 8; pad shorter vectors with zeros.
        if D.size > 14:
            raise InputError(f"camera distortion has {D.size} coefficients; OpenCV accepts at most 14")
        size = next(c for c in _PINHOLE_COEFF_COUNTS if c >= D.size)
        D = np.concatenate([D, np.zeros(size - D.size)])
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, _UNDISTORT_ITERATIONS, _UNDISTORT_EPS_PX)
    out = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, D, criteria=criteria)
    return out.reshape(-1, 2)


def pixels_to_rays(
    uv: np.ndarray, intrinsics: CameraIntrinsics, camera2fixed: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Rays through pixels `uv` (M, 2) (column, row) of a camera with `intrinsics`, posed by
    `camera2fixed` (4, 4) (optical frame -> fixed frame).

    Returns (origins (M, 3), directions (M, 3)): every origin is the camera centre in the fixed
    frame, every direction a unit vector in the fixed frame pointing away from the camera.
    """
    xy = normalized_from_pixels(uv, intrinsics)
    camera2fixed = np.asarray(camera2fixed, dtype=np.float64)
    dirs_cam = np.column_stack([xy, np.ones(xy.shape[0])])
    dirs = dirs_cam @ camera2fixed[:3, :3].T
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    origins = np.broadcast_to(camera2fixed[:3, 3], dirs.shape).copy()
    return origins, dirs
