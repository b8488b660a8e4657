"""Analytic ray intersection with the shapes the simulated world is made of.

Every primitive answers `intersect(origin_xyz (3,), dirs_xyz (N, 3) unit) -> (t (N,), normals (N, 3))`:
the distance along each ray to the first surface point in front of the origin (`inf` where the ray
misses) and the outward unit surface normal there. All in one frame (base_link), metres. The
renderer loops over primitives (a few dozen) and composes with a depth test; the rays are always
vectorised.

Shapes: ellipsoids (head, torso parts, hands, feet, foliage), tapered capsules (limbs: a truncated
cone between two spheres of different radii), axis-aligned boxes (furniture), and inward-facing
axis-aligned planes (the room's floor, walls and ceiling, seen from inside).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Box", "Ellipsoid", "InsidePlane", "Material", "Primitive", "TaperedCapsule"]

_EPS_M = 1e-6


@dataclass(frozen=True)
class Material:
    """Surface appearance: `albedo_rgb` in 0..1 for the colour camera, `nir_reflectivity` 0..1 for the ToF."""

    albedo_rgb: tuple[float, float, float]
    nir_reflectivity: float = 0.6


def _nearest_positive_root(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both roots of a t^2 + 2 b t + c = 0 (NaN where none), as (smaller, larger)."""
    disc = b * b - a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        sq = np.sqrt(disc)
        t0 = (-b - sq) / a
        t1 = (-b + sq) / a
    return np.minimum(t0, t1), np.maximum(t0, t1)


class Primitive:
    """Base: a shape with a material and a bounding sphere (for screen-space culling)."""

    material: Material
    name: str

    def intersect(self, origin_xyz: np.ndarray, dirs_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """(centre (3,), radius): every surface point lies within; `inf` radius for unbounded shapes."""
        raise NotImplementedError


@dataclass(frozen=True, eq=False)
class Ellipsoid(Primitive):
    """Ellipsoid with centre `centre_xyz`, half-axes `radii_m` along the columns of `axes_R` (3x3 rotation)."""

    centre_xyz: np.ndarray
    axes_R: np.ndarray
    radii_m: np.ndarray
    material: Material
    name: str = "ellipsoid"

    def intersect(self, origin_xyz, dirs_xyz):
        # In the ellipsoid's scaled frame it is the unit sphere; t is unchanged by the affine map.
        o = ((origin_xyz - self.centre_xyz) @ self.axes_R) / self.radii_m
        d = (dirs_xyz @ self.axes_R) / self.radii_m
        a = np.einsum("ij,ij->i", d, d)
        b = d @ o
        c = float(o @ o) - 1.0
        t0, t1 = _nearest_positive_root(a, b, np.full_like(a, c))
        t = np.where(t0 > _EPS_M, t0, np.where(t1 > _EPS_M, t1, np.inf))
        t = np.where(np.isnan(t), np.inf, t)
        hit = np.isfinite(t)
        normals = np.zeros_like(dirs_xyz)
        if hit.any():
            local = o + t[hit, None] * d[hit]
            n = (local / self.radii_m) @ self.axes_R.T
            normals[hit] = n / np.linalg.norm(n, axis=1, keepdims=True)
        return t, normals

    def bounding_sphere(self):
        return self.centre_xyz, float(np.max(self.radii_m))


@dataclass(frozen=True, eq=False)
class TaperedCapsule(Primitive):
    """A limb: spheres of radius `r0_m` at `p0_xyz` and `r1_m` at `p1_xyz` joined by a truncated cone.

    The union of the three is not exactly the tangent hull when the radii differ, which leaves a
    faint crease at the ends; the depth camera's noise hides it and it is still not a cylinder.
    """

    p0_xyz: np.ndarray
    p1_xyz: np.ndarray
    r0_m: float
    r1_m: float
    material: Material
    name: str = "capsule"
    _axis: np.ndarray = field(init=False, repr=False)
    _length: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        axis = np.asarray(self.p1_xyz, float) - np.asarray(self.p0_xyz, float)
        length = float(np.linalg.norm(axis))
        object.__setattr__(self, "_length", length)
        object.__setattr__(self, "_axis", axis / length if length > _EPS_M else np.array([0.0, 0.0, 1.0]))

    @staticmethod
    def _sphere(origin, dirs, centre, radius):
        oc = origin - centre
        b = dirs @ oc
        c = float(oc @ oc) - radius * radius
        disc = b * b - c
        with np.errstate(invalid="ignore"):
            sq = np.sqrt(disc)
        t0, t1 = -b - sq, -b + sq
        t = np.where(t0 > _EPS_M, t0, np.where(t1 > _EPS_M, t1, np.inf))
        return np.where(np.isnan(t), np.inf, t)

    def intersect(self, origin_xyz, dirs_xyz):
        p0, a, L = np.asarray(self.p0_xyz, float), self._axis, self._length
        t_s0 = self._sphere(origin_xyz, dirs_xyz, p0, self.r0_m)
        t_s1 = self._sphere(origin_xyz, dirs_xyz, np.asarray(self.p1_xyz, float), self.r1_m)
        t_cone = np.full(len(dirs_xyz), np.inf)
        if L > _EPS_M:
            # Points X = o + t d with |X_perp| = r0 + k s, s = (X - p0) . a (radius linear along the axis).
            k = (self.r1_m - self.r0_m) / L
            w = origin_xyz - p0
            wa = float(w @ a)
            da = dirs_xyz @ a
            dp = dirs_xyz - da[:, None] * a
            wp = w - wa * a
            A = self.r0_m + k * wa
            B = k * da
            qa = np.einsum("ij,ij->i", dp, dp) - B * B
            qb = dp @ wp - A * B
            qc = np.full_like(qa, float(wp @ wp) - A * A)
            t0, t1 = _nearest_positive_root(qa, qb, qc)
            for root in (t1, t0):  # t0 last so that it wins where both are valid
                s = wa + root * da
                ok = (root > _EPS_M) & (s >= 0.0) & (s <= L) & (A + B * root > 0.0)
                t_cone = np.where(ok, root, t_cone)
        t = np.minimum(np.minimum(t_s0, t_s1), t_cone)
        hit = np.isfinite(t)
        normals = np.zeros_like(dirs_xyz)
        if hit.any():
            X = origin_xyz + t[hit, None] * dirs_xyz[hit]
            which = np.stack([t_s0[hit], t_s1[hit], t_cone[hit]], axis=1).argmin(axis=1)
            n = np.empty_like(X)
            n[which == 0] = X[which == 0] - p0
            n[which == 1] = X[which == 1] - np.asarray(self.p1_xyz, float)
            cone = which == 2
            if cone.any():
                rel = X[cone] - p0
                perp = rel - (rel @ a)[:, None] * a
                perp /= np.maximum(np.linalg.norm(perp, axis=1, keepdims=True), _EPS_M)
                k = (self.r1_m - self.r0_m) / L
                n[cone] = perp - k * a
            normals[hit] = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), _EPS_M)
        return t, normals

    def bounding_sphere(self):
        centre = 0.5 * (np.asarray(self.p0_xyz, float) + np.asarray(self.p1_xyz, float))
        return centre, 0.5 * self._length + max(self.r0_m, self.r1_m)


@dataclass(frozen=True, eq=False)
class Box(Primitive):
    """Axis-aligned box from `lo_xyz` to `hi_xyz` (furniture), seen from outside."""

    lo_xyz: np.ndarray
    hi_xyz: np.ndarray
    material: Material
    name: str = "box"

    def intersect(self, origin_xyz, dirs_xyz):
        lo, hi = np.asarray(self.lo_xyz, float), np.asarray(self.hi_xyz, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / dirs_xyz
            ta = (lo - origin_xyz) * inv
            tb = (hi - origin_xyz) * inv
        tmin = np.minimum(ta, tb)
        tmax = np.maximum(ta, tb)
        tmin = np.where(np.isnan(tmin), -np.inf, tmin)
        tmax = np.where(np.isnan(tmax), np.inf, tmax)
        t_near = tmin.max(axis=1)
        t_far = tmax.min(axis=1)
        ok = (t_far >= t_near) & (t_near > _EPS_M)
        t = np.where(ok, t_near, np.inf)
        normals = np.zeros_like(dirs_xyz)
        if ok.any():
            axis = tmin[ok].argmax(axis=1)
            rows = np.nonzero(ok)[0]
            normals[rows, axis] = -np.sign(dirs_xyz[rows, axis])
        return t, normals

    def bounding_sphere(self):
        lo, hi = np.asarray(self.lo_xyz, float), np.asarray(self.hi_xyz, float)
        return 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))


@dataclass(frozen=True, eq=False)
class InsidePlane(Primitive):
    """The plane `x[axis] = offset_m` seen from the side its `normal_sign` points to (a wall of the room).

    Inside a convex room the nearest of its walls along a ray is the one the ray leaves through, so
    the walls compose with the same depth test as everything else.
    """

    axis: int
    offset_m: float
    normal_sign: float
    material: Material
    name: str = "wall"

    def intersect(self, origin_xyz, dirs_xyz):
        d = dirs_xyz[:, self.axis]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (self.offset_m - origin_xyz[self.axis]) / d
        # Only rays travelling against the normal (towards the wall from inside) hit it.
        ok = (d * self.normal_sign < 0.0) & (t > _EPS_M)
        t = np.where(ok, t, np.inf)
        normals = np.zeros_like(dirs_xyz)
        normals[:, self.axis] = self.normal_sign
        return t, normals

    def bounding_sphere(self):
        return np.zeros(3), float("inf")
