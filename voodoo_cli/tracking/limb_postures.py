"""Posture hypotheses for a limb chain (an arm, a leg): where a few ICP steps from the current pose do not reach.

A few ICP steps from arms hanging down do not reach an arm held out or a hand on the hip: the arm's points
lie outside its limb box and are taken by the torso, or the bands hold the arm by the side. So the
initialisation also starts each side's arm from a handful of typical postures, fits each and keeps the
best per side (`Tracker._initialise`). While tracking, a leg lifted or an arm swung faster than the ICP
follows (20 cm a frame at 15 Hz) is found again the same way (`limb_search.py`), from these postures and
the leg postures. A posture is two directions in the body frame (x forward, y left, z up): the upper
limb's (shoulder to elbow, hip to knee) and the lower limb's (elbow to hand, knee to ankle), given for the
left side; the right side is its mirror image (y negated).
"""

from __future__ import annotations

import numpy as np

from voodoo_cli.model.body import BodyModel

__all__ = [
    "ARM_POSTURES", "CHAIN_POSTURES", "LEG_POSTURES", "arm_sides", "chains", "pose_arm", "pose_chain",
    "pose_chain_along", "pose_chain_bend_kept", "reach_directions",
]  # fmt: skip


def _unit(*v: float) -> np.ndarray:
    a = np.array(v, dtype=float)
    return a / np.linalg.norm(a)


# name -> (upper arm direction, lower arm direction), left side, body frame
ARM_POSTURES: dict[str, tuple[np.ndarray, np.ndarray]] = {
    "down": (_unit(0, 0, -1), _unit(0, 0, -1)),
    "raised_sideways": (_unit(0, 0.94, -0.34), _unit(0, 0.94, -0.34)),  # abducted about 70 degrees
    "hand_on_hip": (_unit(-0.25, 0.65, -0.7), _unit(0.25, -0.75, -0.6)),  # elbow out and back, hand at the waist
    "forearm_forward": (_unit(0, 0.05, -1), _unit(1, 0, 0)),  # elbow bent 90 degrees
    "forearm_forward_out": (_unit(0, 0.15, -1), _unit(0.7, 0.7, 0)),  # the same, forearm turned outwards
    "arm_forward": (_unit(1, 0.1, -0.3), _unit(1, 0.1, -0.3)),  # pointing
    "waving": (_unit(0, 1, 0.2), _unit(0, 0.2, 1)),  # upper arm out sideways, forearm up (a wave, a greeting)
    "raised_up": (_unit(0, 0.5, 0.87), _unit(0, 0.3, 0.95)),  # the arm up over the shoulder
    "raised_diagonal": (_unit(0, 0.7, 0.7), _unit(0, 0.7, 0.7)),  # straight, up and out (hailing, pointing up)
}


# the same for a leg (hip to knee, knee to ankle): the swing phases of walking, hopping and marching
LEG_POSTURES: dict[str, tuple[np.ndarray, np.ndarray]] = {
    "down": (_unit(0, 0, -1), _unit(0, 0, -1)),
    "knee_up": (_unit(0.7, 0, -0.7), _unit(0, 0, -1)),  # thigh 45 degrees forward, shank down (a step)
    "knee_high": (_unit(1, 0, -0.25), _unit(0.15, 0, -1)),  # thigh about level (marching, a high step)
    "kick_forward": (_unit(0.55, 0, -0.83), _unit(0.55, 0, -0.83)),  # the straight leg forward (heel strike)
    "leg_back": (_unit(-0.35, 0, -0.94), _unit(-0.35, 0, -0.94)),  # the straight leg behind (push off)
    "heel_up": (_unit(-0.15, 0, -0.99), _unit(-0.85, 0, -0.53)),  # knee bent, the foot lifted behind
    "sideways": (_unit(0, 0.5, -0.87), _unit(0, 0.5, -0.87)),  # abducted 30 degrees
}
CHAIN_POSTURES: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {"arm": ARM_POSTURES, "leg": LEG_POSTURES}
_CHAIN_LIMBS = {"arm": ("upper_arm", "lower_arm"), "leg": ("upper_leg", "lower_leg")}


def chains(body: BodyModel, kind: str) -> dict[str, tuple[int, int]]:
    """Side ("l", "r") -> (upper, lower) limb indices of the `kind` ("arm", "leg") chains this body has:
    an upper limb hanging from the root limb, a lower limb hanging from it."""
    idx = body.limb_index()
    upper, lower = _CHAIN_LIMBS[kind]
    out = {}
    for side in ("l", "r"):
        up, low = f"{side}_{upper}", f"{side}_{lower}"
        if up in idx and low in idx and body.limb(up).parent == body.root and body.limb(low).parent == up:
            out[side] = (idx[up], idx[low])
    return out


def arm_sides(body: BodyModel) -> dict[str, tuple[int, int]]:
    """`chains(body, "arm")`."""
    return chains(body, "arm")


def _frame_along(z: np.ndarray, hinge: np.ndarray | None, rest_R: np.ndarray) -> np.ndarray:
    """(3, 3) rotation whose z is `z`; its y is the `hinge` axis when given (the elbow bends about the
    limb's y, as in the rest pose), else the rest frame turned by the least rotation taking its z to `z`."""
    if hinge is not None:
        y = hinge - (hinge @ z) * z
        y /= np.linalg.norm(y)
        return np.column_stack([np.cross(y, z), y, z])
    z0 = rest_R[:, 2]
    axis = np.cross(z0, z)
    s, c = np.linalg.norm(axis), float(z0 @ z)
    if s < 1e-9:
        return rest_R.copy() if c > 0 else rest_R @ np.diag([1.0, -1.0, -1.0])
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    Q = np.eye(3) + s * K + (1 - c) * (K @ K)
    return Q @ rest_R


def pose_arm(body: BodyModel, limb2fixed: np.ndarray, side: str, posture: str) -> np.ndarray:
    """`pose_chain` of one side's arm (`ARM_POSTURES`)."""
    return pose_chain(body, limb2fixed, "arm", side, posture)


def _posture_directions(body: BodyModel, limb2fixed: np.ndarray, kind: str, side: str,
                        posture: str) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The upper and lower limb's unit directions (3,) fixed frame of `posture` (`CHAIN_POSTURES[kind]`) on
    `side`, in the frame of the root limb's body at `limb2fixed` (L, 4, 4; its rest pose undone)."""
    rest = body.rest_limb2body()
    Rb = (limb2fixed[body.limb_names.index(body.root)] @ np.linalg.inv(rest[body.root]))[:3, :3]
    u, f = (d.copy() for d in CHAIN_POSTURES[kind][posture])
    if side == "r":
        u[1], f[1] = -u[1], -f[1]
    return Rb @ u, Rb @ f


def pose_chain(body: BodyModel, limb2fixed: np.ndarray, kind: str, side: str, posture: str) -> np.ndarray:
    """(L, 4, 4) `limb2fixed` with one side's `kind` chain ("arm", "leg"; and anything hanging from it)
    moved to `posture` (`CHAIN_POSTURES[kind]`) about its shoulder or hip, in the frame of the root limb's
    body (its rest pose undone)."""
    u, f = _posture_directions(body, limb2fixed, kind, side, posture)
    return pose_chain_along(body, limb2fixed, kind, side, u, f)


def pose_chain_bend_kept(body: BodyModel, limb2fixed: np.ndarray, kind: str, side: str, posture: str,
                         min_bend_rad: float) -> np.ndarray | None:
    """`pose_chain` with the posture's upper limb, but the lower limb bent off it as the tracked one is off
    the tracked upper limb (the least rotation taking the tracked upper limb's direction onto the
    posture's, applied to the tracked lower limb's); None when the tracked chain is bent less than
    `min_bend_rad` (the posture itself then).

    The postures bend the knee one way each; a thigh raised faster than the ICP follows (a march's knee
    rises 20 cm a frame) keeps the shank the ICP did follow, folded back behind it."""
    up_i, low_i = chains(body, kind)[side]
    u0, f0 = limb2fixed[up_i, :3, 2], limb2fixed[low_i, :3, 2]
    if float(np.arccos(np.clip(u0 @ f0, -1.0, 1.0))) < min_bend_rad:
        return None
    u, _ = _posture_directions(body, limb2fixed, kind, side, posture)
    R0 = limb2fixed[up_i, :3, :3]  # its z is u0
    turn = _frame_along(u, None, R0) @ R0.T  # the least rotation taking u0 to u
    return pose_chain_along(body, limb2fixed, kind, side, u, turn @ f0)


def reach_directions(shoulder_xyz: np.ndarray, target_xyz: np.ndarray, upper_m: float, lower_m: float,
                     down: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (3,) of an upper and a lower limb, `upper_m` and `lower_m` long from the shoulder (to
    the point on the lower limb that should reach), that bring that point to `target_xyz` (3,), or as near
    as the lengths allow; the elbow bends toward `down` (3,; gravity: a hand raised to a blob hangs its
    elbow). Both fixed frame."""
    d = np.asarray(target_xyz, dtype=float) - np.asarray(shoulder_xyz, dtype=float)
    dist = float(np.linalg.norm(d))
    axis = d / dist if dist > 1e-9 else np.asarray(down, dtype=float)
    dist = float(np.clip(dist, abs(upper_m - lower_m) + 1e-3, upper_m + lower_m - 1e-3))
    # the elbow's offset from the shoulder-target line, toward `down` made orthogonal to the line
    side = np.asarray(down, dtype=float) - (np.asarray(down, dtype=float) @ axis) * axis
    if np.linalg.norm(side) < 1e-6:
        side = np.cross(axis, [1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.cross(axis, [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    along = (upper_m**2 - lower_m**2 + dist**2) / (2.0 * dist)  # the elbow's distance along the line
    off = float(np.sqrt(max(upper_m**2 - along**2, 0.0)))
    elbow = along * axis + off * side
    u = elbow / np.linalg.norm(elbow)
    f = dist * axis - elbow
    return u, f / np.linalg.norm(f)


def pose_chain_along(body: BodyModel, limb2fixed: np.ndarray, kind: str, side: str, u: np.ndarray,
                     f: np.ndarray) -> np.ndarray:
    """(L, 4, 4) `limb2fixed` with one side's `kind` chain along the unit directions `u` (the upper limb) and
    `f` (the lower limb), fixed frame, about its shoulder or hip (`pose_chain`)."""
    up_i, low_i = chains(body, kind)[side]
    rest = body.rest_limb2body()
    body2fixed = limb2fixed[body.limb_names.index(body.root)] @ np.linalg.inv(rest[body.root])
    Rb = body2fixed[:3, :3]
    u, f = np.asarray(u, dtype=float), np.asarray(f, dtype=float)
    hinge = np.cross(u, f)
    if np.linalg.norm(hinge) < 0.1:
        hinge = None
    else:
        hinge /= np.linalg.norm(hinge)
        rest_y = Rb @ rest[body.limb_names[up_i]][:3, 1]
        hinge = hinge if hinge @ rest_y >= 0 else -hinge
    out = limb2fixed.copy()
    shoulder = limb2fixed[up_i, :3, 3]
    T_up = np.eye(4)
    T_up[:3, :3] = _frame_along(u, hinge, Rb @ rest[body.limb_names[up_i]][:3, :3])
    T_up[:3, 3] = shoulder
    T_low = np.eye(4)
    T_low[:3, :3] = _frame_along(f, hinge, Rb @ rest[body.limb_names[low_i]][:3, :3])
    T_low[:3, 3] = shoulder + body.limb(body.limb_names[up_i]).length_m * u
    below = body.subtree(low_i)
    # the upper limb alone, then the lower limb with whatever it carries (a held box), rigidly
    out[up_i] = T_up
    move = T_low @ np.linalg.inv(limb2fixed[low_i])
    out[below] = move[None] @ limb2fixed[below]
    return out
