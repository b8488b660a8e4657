"""The simulated robot's sensors: where they are mounted, what they see, how noisy they are.

Frames follow REP-103 (base_link: x forward, y left, z up, floor at z = 0) and REP-103's optical
convention for cameras (x right, y down, z forward). Static transforms published on /tf_static:

    base_link -> tof_link -> tof_optical_frame                 (ToF, 1.35 m high, tilted 4 deg down)
    base_link -> camera_link -> camera_color_optical_frame     (colour camera, 7 cm above the ToF)
    base_link -> laser_link                                    (SICK-type scanner at shin height)

Noise models (all scaled by `noise_scale`; 0 gives ideal sensors):
- ToF range noise: Gaussian along the ray with sigma(r) = 3 mm + 0.8 % of the range r (SwissRanger
  data sheets quote about 1 % of range); flying pixels at depth edges; random dropouts, more at
  grazing incidence and low returned amplitude; invalid outside 0.5..7.5 m.
- Colour camera: slight optical blur, Gaussian pixel noise of 3 grey levels.
- Laser: Gaussian range noise sigma 1 cm, mixed returns at edges, rare dropouts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "CameraModel",
    "LaserModel",
    "Rig",
    "StaticTransform",
    "laser_sigma_m",
    "make_rig",
    "tof_sigma_m",
]

TOF_HFOV_DEG = 43.6  # SwissRanger SR3000/SR4000: 43.6 x 34.6 degrees
TOF_RANGE_M = (0.5, 7.5)
CAMERA_HFOV_DEG = 60.0
LASER_MAX_RANGE_M = 30.0
LASER_MIN_RANGE_M = 0.05

# optical frame (x right, y down, z forward) expressed in its link frame (x forward, y left, z up)
_OPTICAL2LINK_R = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def tof_sigma_m(range_m: np.ndarray | float, noise_scale: float = 1.0) -> np.ndarray:
    """Standard deviation of the ToF range noise (metres) at range `range_m`."""
    return noise_scale * (0.003 + 0.008 * np.asarray(range_m, float))


def laser_sigma_m(noise_scale: float = 1.0) -> float:
    """Standard deviation of the laser range noise (metres)."""
    return 0.01 * noise_scale


def _transform(R: np.ndarray, t_xyz) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t_xyz
    return T


@dataclass(frozen=True)
class StaticTransform:
    """One /tf_static entry: `child2parent` maps child-frame coordinates into the parent frame."""

    parent_frame: str
    child_frame: str
    child2parent: np.ndarray

    @property
    def translation_xyz(self) -> tuple[float, float, float]:
        return tuple(float(v) for v in self.child2parent[:3, 3])

    @property
    def q_xyzw(self) -> tuple[float, float, float, float]:
        return tuple(float(v) for v in Rotation.from_matrix(self.child2parent[:3, :3]).as_quat())


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera without distortion: `K` (3x3, pixels), image `width` x `height`, pose `optical2base`."""

    name: str
    frame_id: str
    width: int
    height: int
    K: np.ndarray
    optical2base: np.ndarray

    @property
    def origin_base(self) -> np.ndarray:
        return self.optical2base[:3, 3]

    def rays_optical(self) -> np.ndarray:
        """Unit ray directions (H, W, 3) through the pixel centres, in the optical frame."""
        u = np.arange(self.width) + 0.0
        v = np.arange(self.height) + 0.0
        uu, vv = np.meshgrid(u, v)
        x = (uu - self.K[0, 2]) / self.K[0, 0]
        y = (vv - self.K[1, 2]) / self.K[1, 1]
        d = np.stack([x, y, np.ones_like(x)], axis=-1)
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def rays_base(self) -> np.ndarray:
        """Unit ray directions (H, W, 3) in base_link."""
        return self.rays_optical() @ self.optical2base[:3, :3].T

    def project(self, points_base_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N, 2) [u, v] and optical depth z (N,) of points (N, 3) in base_link."""
        base2optical = np.linalg.inv(self.optical2base)
        p = points_base_xyz @ base2optical[:3, :3].T + base2optical[:3, 3]
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([self.K[0, 0] * p[:, 0] / z + self.K[0, 2], self.K[1, 1] * p[:, 1] / z + self.K[1, 2]], 1)
        return uv, z

    @property
    def P(self) -> np.ndarray:
        """3x4 projection matrix (no rectification, no baseline)."""
        return np.hstack([self.K, np.zeros((3, 1))])


@dataclass(frozen=True)
class LaserModel:
    """A planar scanner in `frame_id` (laser_link, parallel to the floor); beams at `angles_rad` about +z."""

    frame_id: str
    angles_rad: np.ndarray
    laser2base: np.ndarray
    range_min_m: float
    range_max_m: float
    scan_period_s: float

    @property
    def origin_base(self) -> np.ndarray:
        return self.laser2base[:3, 3]

    def rays_base(self) -> np.ndarray:
        d = np.stack([np.cos(self.angles_rad), np.sin(self.angles_rad), np.zeros_like(self.angles_rad)], 1)
        return d @ self.laser2base[:3, :3].T


@dataclass(frozen=True)
class Rig:
    tof: CameraModel
    camera: CameraModel
    laser: LaserModel
    transforms: tuple[StaticTransform, ...]


def _camera(name: str, frame: str, link: str, link2base: np.ndarray, width: int, height: int, hfov_deg: float,
            transforms: list[StaticTransform]) -> CameraModel:
    f = (width / 2.0) / np.tan(np.radians(hfov_deg) / 2.0)
    K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
    optical2link = _transform(_OPTICAL2LINK_R, (0.0, 0.0, 0.0))
    transforms += [StaticTransform("base_link", link, link2base), StaticTransform(link, frame, optical2link)]
    return CameraModel(name, frame, width, height, K, link2base @ optical2link)


def make_rig(tof_resolution: tuple[int, int] = (176, 144)) -> Rig:
    """The sensor rig of the simulated robot (see the module docstring)."""
    transforms: list[StaticTransform] = []
    tilt = Rotation.from_euler("y", 4.0, degrees=True).as_matrix()  # positive pitch about y looks down
    tof = _camera("tof", "tof_optical_frame", "tof_link", _transform(tilt, (0.10, 0.0, 1.35)),
                  tof_resolution[0], tof_resolution[1], TOF_HFOV_DEG, transforms)
    camera = _camera("camera", "camera_color_optical_frame", "camera_link", _transform(tilt, (0.11, -0.04, 1.42)),
                     640, 480, CAMERA_HFOV_DEG, transforms)
    laser2base = _transform(np.eye(3), (0.22, 0.0, 0.30))
    transforms.append(StaticTransform("base_link", "laser_link", laser2base))
    angles = np.radians(np.arange(-180, 181) * 0.5)  # 180 degrees in 0.5 degree steps, 361 beams
    laser = LaserModel("laser_link", angles, laser2base, LASER_MIN_RANGE_M, LASER_MAX_RANGE_M, 1.0 / 75.0)
    return Rig(tof, camera, laser, tuple(transforms))
