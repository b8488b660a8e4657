"""Rays from pixels: a 3D point projected by OpenCV lies on the ray returned for its pixel."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sensors_synth import camera, pose, project

from voodoo_cli.errors import InputError
from voodoo_cli.ingest.types import CameraIntrinsics
from voodoo_cli.sensors import pixels_to_rays

DISTORTIONS = {
    "none": (np.zeros(5), "plumb_bob"),
    "empty": (np.zeros(0), ""),
    "plumb_bob": (np.array([-0.28, 0.09, 0.001, -0.0015, -0.012]), "plumb_bob"),
    "rational_polynomial": (np.array([0.4, -0.1, 0.001, 0.0005, 0.01, 0.7, -0.05, 0.02]), "rational_polynomial"),
    "equidistant": (np.array([0.05, -0.01, 0.002, -0.0005]), "equidistant"),
}


def _point_ray_distance(points, origins, dirs):
    rel = points - origins
    along = np.einsum("ij,ij->i", rel, dirs)
    return np.linalg.norm(rel - along[:, None] * dirs, axis=1), along


@pytest.mark.parametrize("name", sorted(DISTORTIONS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_projected_points_lie_on_their_rays(name, seed):
    rng = np.random.default_rng(seed)
    D, model = DISTORTIONS[name]
    intr = camera(D=D, model=model)
    camera2fixed = pose(Rotation.random(random_state=seed).as_matrix(), rng.uniform(-2, 2, 3))
    # Points in front of the camera, spread over the whole image (corners included).
    n = 200
    xy = rng.uniform(-0.55, 0.55, (n, 2)) * [1.0, 0.75]
    depth = rng.uniform(0.5, 6.0, n)
    pts_cam = np.column_stack([xy * depth[:, None], depth])
    pts_fixed = pts_cam @ camera2fixed[:3, :3].T + camera2fixed[:3, 3]
    uv = project(pts_fixed, intr, camera2fixed)
    origins, dirs = pixels_to_rays(uv, intr, camera2fixed)
    assert origins.shape == dirs.shape == (n, 3)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(origins, np.broadcast_to(camera2fixed[:3, 3], (n, 3)), atol=1e-12)
    dist, along = _point_ray_distance(pts_fixed, origins, dirs)
    assert np.all(along > 0)  # the ray points away from the camera, towards the point
    assert dist.max() < 1e-5 * depth.max(), dist.max()


def test_centre_pixel_looks_along_optical_axis():
    intr = camera()
    R = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    _, d = pixels_to_rays(np.array([[intr.K[0, 2], intr.K[1, 2]]]), intr, pose(R, np.zeros(3)))
    np.testing.assert_allclose(d[0], R[:, 2], atol=1e-12)


def test_skewed_pinhole_without_distortion():
    K = np.array([[500.0, 3.0, 300.0], [0.0, 480.0, 200.0], [0.0, 0.0, 1.0]])
    intr = CameraIntrinsics(640, 480, K, np.zeros(5))
    p = np.array([[0.3, -0.2, 2.0]])
    uvw = p @ K.T
    _, d = pixels_to_rays(uvw[:, :2] / uvw[:, 2:], intr, np.eye(4))
    np.testing.assert_allclose(d[0], p[0] / np.linalg.norm(p[0]), atol=1e-12)


def test_empty_and_bad_distortion():
    o, d = pixels_to_rays(np.zeros((0, 2)), camera(), np.eye(4))
    assert o.shape == d.shape == (0, 3)
    bad = CameraIntrinsics(640, 480, camera().K, np.ones(20) * 0.01)
    with pytest.raises(InputError, match="20 coefficients"):
        pixels_to_rays(np.array([[10.0, 10.0]]), bad, np.eye(4))
