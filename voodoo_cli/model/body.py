"""The body model: a tree of limbs rooted at the torso, joints between them, named points on limbs.

No I/O here (see `voodoo_cli/model/io.py`). Forward kinematics is trivial because every limb carries its
own pose: the tracker moves each limb separately and the joints' elastic bands hold them together
(paper section 4.3), so a pose is simply `limb2fixed` per limb.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from voodoo_cli.model.joint import Joint
from voodoo_cli.model.limb import Limb
from voodoo_cli.model.transforms import pose_to_json
from voodoo_cli.outputs.poses import HANIM_LOA1_JOINTS

__all__ = ["FORMAT", "BodyModel", "PointOnLimb"]

FORMAT = "voodoo-body-model"
VERSION = 1


@dataclass(frozen=True)
class PointOnLimb:
    """A named point fixed on a limb: `position_m` (3,) in the limb frame."""

    limb: str
    position_m: np.ndarray

    def at(self, limb2fixed: np.ndarray) -> np.ndarray:
        """(3,) the point in the frame of its limb's pose `limb2fixed` (4, 4)."""
        return limb2fixed[:3, :3] @ self.position_m + limb2fixed[:3, 3]


def _r(values: Any, digits: int = 6) -> list[float]:
    return [round(float(v), digits) + 0.0 for v in np.asarray(values, dtype=float).ravel()]


@dataclass(frozen=True)
class BodyModel:
    """Limbs (parents before children), joints, H-Anim joint points and feature reference points.

    `hanim_joints` maps an H-Anim LOA 1 joint name to a point on a limb; `features` maps a 2D-feature
    name ("face", "l_hand", "r_hand", ...) to the reference point that rays attach to (paper 5.2).
    """

    name: str
    limbs: tuple[Limb, ...]
    joints: tuple[Joint, ...]
    hanim_joints: dict[str, PointOnLimb] = field(default_factory=dict)
    features: dict[str, PointOnLimb] = field(default_factory=dict)

    # --- names and indices -------------------------------------------------------------------
    @property
    def limb_names(self) -> tuple[str, ...]:
        return tuple(limb.name for limb in self.limbs)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The H-Anim joints this body defines, in `HANIM_LOA1_JOINTS` order."""
        return tuple(n for n in HANIM_LOA1_JOINTS if n in self.hanim_joints)

    @property
    def root(self) -> str:
        return next(limb.name for limb in self.limbs if limb.parent is None)

    def limb(self, name: str) -> Limb:
        return self.limbs[self.limb_names.index(name)]

    def limb_index(self) -> dict[str, int]:
        return {name: i for i, name in enumerate(self.limb_names)}

    def subtree(self, limb: int) -> np.ndarray:
        """(K,) sorted indices of limb `limb` (an index into `limb_names`) and every limb that hangs on it."""
        names = self.limb_names
        keep = [limb]
        for i, n in enumerate(names):
            p = self.limb(n).parent
            while p is not None:
                if names.index(p) == limb:
                    keep.append(i)
                    break
                p = self.limb(p).parent
        return np.array(sorted(set(keep)), dtype=np.intp)

    def params(self) -> np.ndarray:
        """(L, 5) [a0, b0, a1, b1, length] per limb, in `limb_names` order."""
        return np.stack([limb.params for limb in self.limbs])

    def adjacency(self) -> np.ndarray:
        """(L, L) bool: limbs that share a joint or a parent link (a limb is adjacent to itself)."""
        idx = self.limb_index()
        A = np.eye(len(self.limbs), dtype=bool)
        pairs = [(j.parent_limb, j.child_limb) for j in self.joints]
        pairs += [(limb.parent, limb.name) for limb in self.limbs if limb.parent is not None]
        for p, c in pairs:
            A[idx[p], idx[c]] = A[idx[c], idx[p]] = True
        return A

    # --- poses ---------------------------------------------------------------------------------
    def rest_limb2body(self) -> dict[str, np.ndarray]:
        """Limb name -> (4, 4) limb frame in the body frame, standing rest pose."""
        return {limb.name: limb.rest_limb2body.copy() for limb in self.limbs}

    def _points_xyz(self, points: dict[str, PointOnLimb], limb2fixed: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {name: p.at(limb2fixed[p.limb]) for name, p in points.items()}

    def joints_xyz(self, limb2fixed: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """H-Anim joint name -> (3,) position in the frame of `limb2fixed`, in `joint_names` order."""
        pts = self._points_xyz(self.hanim_joints, limb2fixed)
        return {name: pts[name] for name in self.joint_names}

    def features_xyz(self, limb2fixed: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Feature name -> (3,) reference point in the frame of `limb2fixed`."""
        return self._points_xyz(self.features, limb2fixed)

    def shapes(self) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
        return {limb.name: limb.shape for limb in self.limbs}

    def height_m(self) -> float:
        """Height of the standing rest pose: highest point of any limb's surface above z = 0."""
        top = -np.inf
        for limb in self.limbs:
            pts = limb.surface_samples(16, 4, 1)
            top = max(top, float((pts @ limb.rest_limb2body[:3, :3].T + limb.rest_limb2body[:3, 3])[:, 2].max()))
        return top

    def scaled(self, factor: float) -> BodyModel:
        """The same body scaled uniformly about the body-frame origin (shape calibration to a person)."""

        def sT(T: np.ndarray) -> np.ndarray:
            T = T.copy()
            T[:3, 3] *= factor
            return T

        limbs = tuple(
            replace(
                limb,
                bottom_radii_m=limb.bottom_radii_m * factor,
                top_radii_m=limb.top_radii_m * factor,
                length_m=limb.length_m * factor,
                rest_limb2body=sT(limb.rest_limb2body),
            )
            for limb in self.limbs
        )
        joints = tuple(
            replace(
                j,
                half_axes_m=j.half_axes_m * factor,
                anchor2parent=sT(j.anchor2parent),
                anchor2child=sT(j.anchor2child),
            )
            for j in self.joints
        )
        hj = {n: PointOnLimb(p.limb, p.position_m * factor) for n, p in self.hanim_joints.items()}
        ft = {n: PointOnLimb(p.limb, p.position_m * factor) for n, p in self.features.items()}
        return replace(self, limbs=limbs, joints=joints, hanim_joints=hj, features=ft)

    # --- the file format -----------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        """The body-model file format of docs/contracts.md, with the current sizes."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "name": self.name,
            "limbs": [
                {
                    "name": limb.name,
                    "parent": limb.parent,
                    "bottom_radii_m": _r(limb.bottom_radii_m),
                    "top_radii_m": _r(limb.top_radii_m),
                    "length_m": round(float(limb.length_m), 6),
                    "rest_pose": pose_to_json(limb.rest_limb2body),
                }
                for limb in self.limbs
            ],
            "joints": [
                {
                    "name": j.name,
                    "parent_limb": j.parent_limb,
                    "child_limb": j.child_limb,
                    "half_axes_m": _r(j.half_axes_m),
                    "weight": float(j.weight),
                    "parent_anchor": pose_to_json(j.anchor2parent),
                    "child_anchor": pose_to_json(j.anchor2child),
                    **({} if j.flexion_range_rad is None else {"flexion_range_rad": _r(j.flexion_range_rad)}),
                    **({} if j.swing_range_rad is None else {"swing_range_rad": {
                        "forward": _r(j.swing_range_rad[0]), "outward": _r(j.swing_range_rad[1])}}),
                    **({} if j.bend_back_max_rad is None else {
                        "bend_back_max_rad": round(float(j.bend_back_max_rad), 6)}),
                }
                for j in self.joints
            ],
            "hanim_joints": {n: {"limb": p.limb, "position_m": _r(p.position_m)} for n, p in self.hanim_joints.items()},
            "features": {n: {"limb": p.limb, "position_m": _r(p.position_m)} for n, p in self.features.items()},
        }
