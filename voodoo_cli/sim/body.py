"""The rendered person's surface, built around the H-Anim joints of one instant.

Deliberately not the tracker's model (elliptic degenerate cylinders, paper section 3): limbs are
tapered capsules (a truncated cone between spheres), the trunk is three ellipsoids (pelvis, belly,
chest) and a shoulder capsule, the head an ellipsoid with a hair cap, hands and feet small
ellipsoids. Sizes follow the subject's height (`height_m / 1.75`), widths also the girth scale.
Colours: skin-coloured face, neck and hands; a blue long-sleeved shirt, dark trousers, black shoes
and dark hair, all outside the skin-colour range.

`body_primitives` always returns the same list of parts in the same order (`BODY_PART_NAMES`), so
a material table built once serves every frame.
"""

from __future__ import annotations

import numpy as np

from voodoo_cli.sim.primitives import Ellipsoid, Material, Primitive, TaperedCapsule
from voodoo_cli.sim.skeleton import JOINT_INDEX as J

__all__ = ["BODY_PART_NAMES", "SKIN", "SOLE_BELOW_ANKLE_M", "body_primitives"]

SKIN = Material((224 / 255, 172 / 255, 140 / 255), 0.65)
SHIRT = Material((45 / 255, 75 / 255, 145 / 255), 0.55)
TROUSERS = Material((52 / 255, 54 / 255, 60 / 255), 0.45)
SHOES = Material((24 / 255, 24 / 255, 27 / 255), 0.25)
HAIR = Material((34 / 255, 30 / 255, 28 / 255), 0.3)

BODY_PART_NAMES = (
    "pelvis", "belly", "chest", "shoulders", "neck", "head", "hair",
    "l_upper_arm", "l_forearm", "l_hand", "r_upper_arm", "r_forearm", "r_hand",
    "l_thigh", "l_shin", "l_foot", "r_thigh", "r_shin", "r_foot",
)  # fmt: skip


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else v


def _frame(forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Rotation whose columns are (forward, left, up), `up` kept, `forward` made orthogonal to it."""
    up = _unit(up)
    forward = _unit(forward - (forward @ up) * up)
    return np.stack([forward, np.cross(up, forward), up], axis=1)


def _cap(p0, p1, r0, r1, material, name) -> TaperedCapsule:
    return TaperedCapsule(np.asarray(p0, float), np.asarray(p1, float), float(r0), float(r1), material, name)


def _hand(wrist: np.ndarray, elbow: np.ndarray, forward: np.ndarray, s: float, g: float, name: str) -> Ellipsoid:
    along = _unit(wrist - elbow)
    width = forward - (forward @ along) * along
    if np.linalg.norm(width) < 1e-6:
        width = np.cross(along, [0.0, 0.0, 1.0])
    width = _unit(width)
    R = np.stack([along, width, np.cross(along, width)], axis=1)
    return Ellipsoid(wrist + 0.085 * s * along, R, np.array([0.092 * s, 0.046 * s * g, 0.022 * s * g]), SKIN, name)


_FOOT_DROP_M, _FOOT_HALF_HEIGHT_M = 0.033, 0.038  # the shoe's centre below the ankle, its half height (1.75 m)
# How far the sole lies below the ankle joint for a 1.75 m subject (scales with height): where a motion's
# floor must be for the shoes to stand on it (`bvh.bvh_motion`).
SOLE_BELOW_ANKLE_M = _FOOT_DROP_M + _FOOT_HALF_HEIGHT_M


def _foot(ankle: np.ndarray, forward: np.ndarray, s: float, g: float, name: str) -> Ellipsoid:
    fwd = np.array([forward[0], forward[1], 0.0])
    R = _frame(fwd if np.linalg.norm(fwd) > 1e-6 else np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    centre = ankle + 0.05 * s * R[:, 0] - np.array([0.0, 0.0, _FOOT_DROP_M * s])
    return Ellipsoid(centre, R, np.array([0.125 * s, 0.047 * s * g, _FOOT_HALF_HEIGHT_M * s]), SHOES, name)


def body_primitives(joints_xyz: np.ndarray, height_m: float, girth_scale: float) -> list[Primitive]:
    """The person's surface parts (in `BODY_PART_NAMES` order) around joints (16, 3) in base_link."""
    P = np.asarray(joints_xyz, float)
    s, g = height_m / 1.75, girth_scale
    hips_mid = 0.5 * (P[J["l_hip"]] + P[J["r_hip"]])
    shoulders_mid = 0.5 * (P[J["l_shoulder"]] + P[J["r_shoulder"]])
    up = _unit(shoulders_mid - hips_mid)
    trunk_len = float(np.linalg.norm(shoulders_mid - hips_mid))
    forward = np.cross(P[J["l_shoulder"]] - P[J["r_shoulder"]], up)
    trunk_R = _frame(forward, up)
    pelvis_R = _frame(np.cross(P[J["l_hip"]] - P[J["r_hip"]], up), up)
    neck_base = shoulders_mid + 0.035 * s * up
    head_up = _unit(P[J["skullbase"]] - neck_base)
    head_R = _frame(trunk_R[:, 0], head_up)
    head_centre = P[J["skullbase"]] + 0.03 * s * head_up + 0.02 * s * head_R[:, 0]

    parts: list[Primitive] = [
        Ellipsoid(hips_mid + 0.03 * s * up, pelvis_R, np.array([0.11 * g, 0.165 * g, 0.13]) * s, TROUSERS, "pelvis"),
        Ellipsoid(hips_mid + 0.42 * trunk_len * up, trunk_R, np.array([0.105 * g * s, 0.15 * g * s, 0.2 * trunk_len]),
                  SHIRT, "belly"),
        Ellipsoid(hips_mid + 0.70 * trunk_len * up - 0.01 * s * trunk_R[:, 0], trunk_R,
                  np.array([0.12 * g * s, 0.165 * g * s, 0.27 * trunk_len]), SHIRT, "chest"),
        _cap(P[J["l_shoulder"]] - 0.02 * s * up, P[J["r_shoulder"]] - 0.02 * s * up, 0.055 * g * s, 0.055 * g * s,
             SHIRT, "shoulders"),
        _cap(neck_base - 0.03 * s * up, P[J["skullbase"]], 0.052 * s * g, 0.048 * s * g, SKIN, "neck"),
        Ellipsoid(head_centre, head_R, np.array([0.095, 0.075, 0.105]) * s, SKIN, "head"),
        Ellipsoid(head_centre - 0.015 * s * head_R[:, 0] + 0.012 * s * head_up, head_R,
                  np.array([0.097, 0.080, 0.103]) * s, HAIR, "hair"),
    ]
    for side in ("l", "r"):
        shoulder, elbow, wrist = P[J[f"{side}_shoulder"]], P[J[f"{side}_elbow"]], P[J[f"{side}_radiocarpal"]]
        parts += [
            _cap(shoulder, elbow, 0.050 * g * s, 0.040 * g * s, SHIRT, f"{side}_upper_arm"),
            _cap(elbow, wrist, 0.040 * g * s, 0.029 * g * s, SHIRT, f"{side}_forearm"),
            _hand(wrist, elbow, trunk_R[:, 0], s, g, f"{side}_hand"),
        ]
    for side in ("l", "r"):
        hip, knee, ankle = P[J[f"{side}_hip"]], P[J[f"{side}_knee"]], P[J[f"{side}_talocrural"]]
        parts += [
            _cap(hip, knee, 0.085 * g * s, 0.055 * g * s, TROUSERS, f"{side}_thigh"),
            _cap(knee, ankle, 0.053 * g * s, 0.036 * g * s, TROUSERS, f"{side}_shin"),
            _foot(ankle, pelvis_R[:, 0], s, g, f"{side}_foot"),
        ]
    return parts
