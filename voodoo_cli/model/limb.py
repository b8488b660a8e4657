"""A limb: a degenerate cylinder in its own limb frame (paper section 4, docs/contracts.md "Limbs").

The axis is the limb frame's +z, from the bottom ellipse at z = 0 to the top ellipse at z = length_m.
The half-axes run along the limb frame's x and y and vary linearly with z: five parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Limb"]


@dataclass(frozen=True)
class Limb:
    """One rigid body part.

    `bottom_radii_m` (2,) and `top_radii_m` (2,) are the half-axes (x, y) of the ellipses at z = 0 and
    z = `length_m`; `rest_limb2body` (4, 4) is the limb frame in the body frame for the standing rest
    pose; `parent` is the parent limb's name (None for the root, the torso of a human).
    """

    name: str
    parent: str | None
    bottom_radii_m: np.ndarray
    top_radii_m: np.ndarray
    length_m: float
    rest_limb2body: np.ndarray

    @property
    def shape(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(bottom_radii_m (2,), top_radii_m (2,), length_m), as reported per frame."""
        return (self.bottom_radii_m.copy(), self.top_radii_m.copy(), float(self.length_m))

    @property
    def params(self) -> np.ndarray:
        """(5,) [a0, b0, a1, b1, length] — the row of the tracker's limb parameter table."""
        return np.array([*self.bottom_radii_m, *self.top_radii_m, self.length_m], dtype=float)

    def radii_at(self, z_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Half-axes (a, b) of the cross-section at heights `z_m` (clamped to the limb)."""
        s = np.clip(np.asarray(z_m, dtype=float) / self.length_m, 0.0, 1.0)
        a = self.bottom_radii_m[0] + (self.top_radii_m[0] - self.bottom_radii_m[0]) * s
        b = self.bottom_radii_m[1] + (self.top_radii_m[1] - self.bottom_radii_m[1]) * s
        return a, b

    def box_limb(self) -> tuple[np.ndarray, np.ndarray]:
        """Tight oriented bounding box in the limb frame: (lower (3,), upper (3,)) corners in metres."""
        ax = max(self.bottom_radii_m[0], self.top_radii_m[0])
        by = max(self.bottom_radii_m[1], self.top_radii_m[1])
        return np.array([-ax, -by, 0.0]), np.array([ax, by, self.length_m])

    def surface_samples(self, n_around: int = 48, n_along: int = 24, n_cap_rings: int = 6) -> np.ndarray:
        """Points evenly spread over the side and both caps, (K, 3) in the limb frame (for tests and init)."""
        theta = np.linspace(0.0, 2.0 * np.pi, n_around, endpoint=False)
        z = np.linspace(0.0, self.length_m, n_along)
        a, b = self.radii_at(z)
        side = np.stack(
            [np.outer(a, np.cos(theta)), np.outer(b, np.sin(theta)), np.repeat(z[:, None], n_around, 1)], axis=-1
        ).reshape(-1, 3)
        rings = np.linspace(0.0, 1.0, n_cap_rings + 1)[:-1]
        caps = []
        for zc, (ac, bc) in ((0.0, self.bottom_radii_m), (self.length_m, self.top_radii_m)):
            s = np.repeat(rings, n_around)
            t = np.tile(theta, n_cap_rings)
            caps.append(np.stack([ac * s * np.cos(t), bc * s * np.sin(t), np.full_like(s, zc)], axis=-1))
        return np.concatenate([side, *caps])
