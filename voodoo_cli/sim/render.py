"""Ray-cast the room and the person into each sensor, then apply each sensor's imperfections.

The room is static and the robot does not move, so each sensor's view of the room (distance along
each ray, surface normal, material) is cast once (`StaticView`). Per frame only the person's ~20
parts are cast, each against the rays inside its projected bounding circle, and composed with the
room by a depth test (`cast_view`). The sensor models then turn the ideal view into measurements:
`tof_measure` (range noise, flying pixels, dropouts, 16UC1 depth), `color_measure` (shading, blur,
pixel noise) and `laser_measure` (range noise, mixed edge returns, dropouts). Every random number
comes from the generator passed in, so a seed reproduces a log exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from voodoo_cli.sim.primitives import Material, Primitive
from voodoo_cli.sim.rig import TOF_RANGE_M, CameraModel, LaserModel, laser_sigma_m, tof_sigma_m

__all__ = [
    "LIGHT_DIR",
    "CastView",
    "StaticView",
    "ToFMeasurement",
    "cast_view",
    "color_measure",
    "laser_measure",
    "material_table",
    "shade_rgb",
    "static_view",
    "tof_measure",
]

# Unit vector towards the main light (ceiling light above and behind the robot), plus ambient light.
LIGHT_DIR = np.array([-0.45, 0.25, 1.0]) / np.linalg.norm([-0.45, 0.25, 1.0])
_AMBIENT = 0.5
_DIFFUSE = 0.55


@dataclass(frozen=True)
class StaticView:
    """One sensor's rays and its cast of the static room; arrays keep the sensor's image shape."""

    origin_xyz: np.ndarray  # (3,) base_link
    rays_xyz: np.ndarray  # (..., 3) unit, base_link
    t_m: np.ndarray  # (...,) distance along the ray to the room
    normals_xyz: np.ndarray  # (..., 3)
    material_id: np.ndarray  # (...,) int, index into the material table
    camera: CameraModel | None  # for screen-space culling; None for the laser


@dataclass(frozen=True)
class CastView:
    """The room plus the person as one sensor sees them (same shapes as StaticView)."""

    t_m: np.ndarray
    normals_xyz: np.ndarray
    material_id: np.ndarray


def _compose(prims: list[Primitive], first_id: int, origin: np.ndarray, rays: np.ndarray,
             camera: CameraModel | None, t: np.ndarray, normals: np.ndarray, material_id: np.ndarray) -> None:
    """Depth-test `prims` into the buffers t (...), normals (..., 3), material_id (...) in place.

    With a camera each primitive is cast only against the rays inside its projected bounding
    circle; for the laser (camera None) a primitive is skipped unless it reaches the scan plane.
    """
    for k, prim in enumerate(prims):
        centre, radius = prim.bounding_sphere()
        if camera is None:
            if np.isfinite(radius) and abs(centre[2] - origin[2]) > radius:
                continue
            sub_rays, sub_t, sub_n, sub_id = rays, t, normals, material_id
        else:
            rect = (0, camera.width, 0, camera.height) if not np.isfinite(radius) else _screen_rect(
                camera, centre, radius)
            if rect is None:
                continue
            u0, u1, v0, v1 = rect
            sub_rays = rays[v0:v1, u0:u1]
            sub_t, sub_n, sub_id = t[v0:v1, u0:u1], normals[v0:v1, u0:u1], material_id[v0:v1, u0:u1]
        t_k, n_k = prim.intersect(origin, sub_rays.reshape(-1, 3))
        t_k = t_k.reshape(sub_t.shape)
        n_k = n_k.reshape(sub_n.shape)
        nearer = t_k < sub_t
        sub_t[nearer] = t_k[nearer]
        sub_n[nearer] = n_k[nearer]
        sub_id[nearer] = first_id + k


def static_view(room: list[Primitive], origin_xyz: np.ndarray, rays_xyz: np.ndarray,
                camera: CameraModel | None) -> StaticView:
    """Cast the room once for a sensor with rays (..., 3) from `origin_xyz`."""
    shape = rays_xyz.shape[:-1]
    t = np.full(shape, np.inf)
    normals = np.zeros(rays_xyz.shape)
    material_id = np.full(shape, -1, dtype=np.int32)
    _compose(room, 0, origin_xyz, rays_xyz, camera, t, normals, material_id)
    return StaticView(origin_xyz, rays_xyz, t, normals, material_id, camera)


def _screen_rect(camera: CameraModel, centre_xyz: np.ndarray, radius_m: float) -> tuple[int, int, int, int] | None:
    """Pixel rectangle (u0, u1, v0, v1), end exclusive, holding the projection of a sphere; None if off-screen."""
    base2optical = np.linalg.inv(camera.optical2base)
    x, y, z = base2optical[:3, :3] @ centre_xyz + base2optical[:3, 3]
    if z + radius_m <= 0.05:
        return None
    if z - radius_m <= 0.05:
        return 0, camera.width, 0, camera.height
    K = camera.K
    us = [K[0, 0] * (x + sx * radius_m) / (z + sz * radius_m) + K[0, 2] for sx in (-1, 1) for sz in (-1, 1)]
    vs = [K[1, 1] * (y + sy * radius_m) / (z + sz * radius_m) + K[1, 2] for sy in (-1, 1) for sz in (-1, 1)]
    u0, u1 = max(int(np.floor(min(us))) - 1, 0), min(int(np.ceil(max(us))) + 2, camera.width)
    v0, v1 = max(int(np.floor(min(vs))) - 1, 0), min(int(np.ceil(max(vs))) + 2, camera.height)
    if u0 >= u1 or v0 >= v1:
        return None
    return u0, u1, v0, v1


def cast_view(view: StaticView, body: list[Primitive], first_id: int) -> CastView:
    """Compose the person's parts into the static view; part k gets material id `first_id + k`."""
    t = view.t_m.copy()
    normals = view.normals_xyz.copy()
    material_id = view.material_id.copy()
    _compose(body, first_id, view.origin_xyz, view.rays_xyz, view.camera, t, normals, material_id)
    return CastView(t, normals, material_id)


def material_table(materials: list[Material]) -> tuple[np.ndarray, np.ndarray]:
    """(albedo_rgb (M, 3), nir_reflectivity (M,)) arrays for indexing by material id."""
    albedo = np.array([m.albedo_rgb for m in materials], float)
    nir = np.array([m.nir_reflectivity for m in materials], float)
    return albedo, nir


def shade_rgb(cast: CastView | StaticView, albedo_rgb: np.ndarray) -> np.ndarray:
    """Lambertian shading (H, W, 3) float32 in 0..255 of the cast under the room light."""
    lambert = np.clip(cast.normals_xyz @ LIGHT_DIR, 0.0, None)
    return (255.0 * albedo_rgb[cast.material_id] * (_AMBIENT + _DIFFUSE * lambert)[..., None]).astype(np.float32)


@dataclass(frozen=True)
class ToFMeasurement:
    """One simulated ToF frame. `depth_m` (H, W) optical z in metres, 0 where invalid;
    `range_m` (H, W) measured distance along the ray (0 invalid); `amplitude` (H, W) the returned
    signal (for point-cloud intensity); `flying` and `dropout` (H, W) bool masks of the defects."""

    depth_m: np.ndarray
    range_m: np.ndarray
    amplitude: np.ndarray
    flying: np.ndarray
    dropout: np.ndarray

    @property
    def depth_mm_u16(self) -> np.ndarray:
        return np.round(self.depth_m * 1000.0).astype(np.uint16)


def _window_minmax(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """3x3 neighbourhood minimum and maximum (H, W) of a finite float image."""
    import cv2

    kernel = np.ones((3, 3), np.uint8)
    a32 = a.astype(np.float32)
    return (cv2.erode(a32, kernel, borderType=cv2.BORDER_REPLICATE).astype(float),
            cv2.dilate(a32, kernel, borderType=cv2.BORDER_REPLICATE).astype(float))


def tof_measure(view: StaticView, cast: CastView, nir: np.ndarray, rng: np.random.Generator,
                noise_scale: float) -> ToFMeasurement:
    """Turn the ideal ranges of `cast` into a ToF frame (see the module docstring of rig.py)."""
    r_true = cast.t_m
    cos_inc = np.clip(-np.einsum("hwk,hwk->hw", cast.normals_xyz, view.rays_xyz), 0.0, 1.0)
    reflectivity = nir[cast.material_id]
    amplitude = reflectivity * cos_inc / np.maximum(r_true, 0.3) ** 2
    # Flying pixels: a pixel whose footprint straddles a depth edge integrates both surfaces and
    # reports a distance in between (SwissRanger "mixed pixels").
    lo, hi = _window_minmax(r_true)
    edge = (hi - lo) > 0.12
    flying = edge & (rng.random(r_true.shape) < 0.6 * min(noise_scale, 1.0))
    mix = rng.uniform(0.1, 0.9, r_true.shape)
    r = np.where(flying, lo + mix * (hi - lo), r_true)
    r = r + rng.standard_normal(r.shape) * tof_sigma_m(r, noise_scale)
    # Dropouts: rare everywhere, frequent at grazing incidence and for weak returns.
    weak = np.clip((0.02 - amplitude) / 0.02, 0.0, 1.0)
    p_drop = noise_scale * (0.003 + 0.5 * (1.0 - cos_inc) ** 6 + 0.2 * weak)
    dropout = rng.random(r.shape) < np.clip(p_drop, 0.0, 1.0)
    valid = (~dropout) & (r >= TOF_RANGE_M[0]) & (r <= TOF_RANGE_M[1]) & np.isfinite(r)
    range_m = np.where(valid, r, 0.0)
    # 16UC1 holds the optical-axis depth z, i.e. the range times the ray's z component in the optical frame.
    dz = view.rays_xyz @ view.camera.optical2base[:3, 2]
    depth_m = range_m * dz
    return ToFMeasurement(depth_m, range_m, np.where(valid, amplitude, 0.0), flying, dropout)


def color_measure(cast: CastView, albedo_rgb: np.ndarray, background_rgb: np.ndarray, first_body_id: int,
                  rng: np.random.Generator, noise_scale: float) -> np.ndarray:
    """A colour frame (H, W, 3) uint8 RGB: shading, slight lens blur, pixel noise.

    `background_rgb` is `shade_rgb` of the static room (cast once); only the person's pixels
    (material id >= `first_body_id`) are shaded per frame.
    """
    import cv2

    rgb = background_rgb.copy()
    person = cast.material_id >= first_body_id
    lambert = np.clip(cast.normals_xyz[person] @ LIGHT_DIR, 0.0, None)
    rgb[person] = 255.0 * albedo_rgb[cast.material_id[person]] * (_AMBIENT + _DIFFUSE * lambert)[:, None]
    rgb = cv2.GaussianBlur(rgb, (0, 0), 0.7)
    if noise_scale > 0.0:
        rgb += rng.standard_normal(rgb.shape, dtype=np.float32) * np.float32(3.0 * noise_scale)
    return np.clip(np.rint(rgb), 0, 255).astype(np.uint8)


def laser_measure(laser: LaserModel, cast: CastView, nir: np.ndarray, rng: np.random.Generator,
                  noise_scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(ranges (N,) float32 metres, inf where no return; intensities (N,) float32) of one scan."""
    r_true = cast.t_m
    # Mixed returns: a beam grazing an edge sees both the near and the far surface.
    left, right = np.roll(r_true, 1), np.roll(r_true, -1)
    left[0], right[-1] = r_true[0], r_true[-1]
    jump_next = np.abs(right - r_true) > 0.3
    mixed = jump_next & (rng.random(r_true.shape) < 0.25 * min(noise_scale, 1.0))
    r = np.where(mixed, r_true + rng.uniform(0.2, 0.8, r_true.shape) * (right - r_true), r_true)
    r = r + rng.standard_normal(r.shape) * laser_sigma_m(noise_scale)
    dropout = rng.random(r.shape) < 0.002 * noise_scale
    bad = dropout | ~np.isfinite(r) | (r > laser.range_max_m) | (r < laser.range_min_m)
    ranges = np.where(bad, np.inf, r).astype(np.float32)
    intensities = np.where(bad, 0.0, 1000.0 * nir[cast.material_id]).astype(np.float32)
    return ranges, intensities
