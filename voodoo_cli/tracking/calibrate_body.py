"""A body model with new limb sizes: the five parameters of every limb, and what hangs on them.

Shape calibration (paper section 5: "the whole body model is provided each frame ... scaling of the model
for different persons") changes each limb's radii and length. Everything defined on a limb in its limb
frame moves with it: joint anchors, H-Anim joint points and feature points keep their place *along* the
limb in proportion to its length (z scales with the limb's length ratio), and their *lateral* offsets
(shoulder and hip spacing, the joints' band ellipses) scale with the skeleton's overall scale, not with
the girth: a broader person does not have wider-apart shoulder joints. The rest poses are rebuilt down
the tree from the new anchors and the whole rest body stood back on the floor (z = 0).

The body goes through its own file format (`BodyModel.to_json()` -> edit -> `body_from_json`), so the
result is checked by `schemas/body-model.schema.json` like any body file.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import numpy as np

from voodoo_cli.model import BodyModel, body_from_json
from voodoo_cli.model.transforms import invert, pose_from_json, pose_to_json

__all__ = ["limb_groups", "resized_body", "side_free_name", "with_length_ratio"]

_SIDES = ("l_", "r_", "left_", "right_")


def side_free_name(name: str) -> str:
    """`l_upper_arm` -> `upper_arm`: the name shared by a left/right pair (unchanged for other limbs)."""
    for prefix in _SIDES:
        if name.startswith(prefix):
            return name[len(prefix) :]
    return name


def limb_groups(body: BodyModel) -> dict[str, tuple[str, ...]]:
    """Group name -> limb names fitted together: left/right pairs share one set of sizes (symmetry)."""
    groups: dict[str, list[str]] = {}
    for name in body.limb_names:
        groups.setdefault(side_free_name(name), []).append(name)
    return {g: tuple(names) for g, names in groups.items()}


def _scaled_point(position: list[float], lateral: float, along: float) -> list[float]:
    x, y, z = (float(v) for v in position)
    return [x * lateral, y * lateral, z * along]


def resized_body(base: BodyModel, params: np.ndarray, lateral_scale: float, name: str | None = None) -> BodyModel:
    """`base` with limb sizes `params` (L, 5) [a0, b0, a1, b1, length] in `base.limb_names` order.

    Points on limb i (joint anchors, H-Anim joints, features) get z scaled by params[i, 4] / base length
    and x, y by `lateral_scale` (the skeleton's scale); the joints' band half-axes by `lateral_scale`.
    Rest poses are rebuilt from the root down through each limb's joint to its parent (a limb without
    one keeps its rest pose relative to its parent), then the body is stood on z = 0.
    """
    params = np.asarray(params, dtype=float)
    names = base.limb_names
    along = {n: float(params[i, 4] / base.limbs[i].length_m) for i, n in enumerate(names)}
    doc: dict[str, Any] = copy.deepcopy(base.to_json())
    if name is not None:
        doc["name"] = name
    by_name = {d["name"]: d for d in doc["limbs"]}
    for i, n in enumerate(names):
        d = by_name[n]
        d["bottom_radii_m"] = [float(params[i, 0]), float(params[i, 1])]
        d["top_radii_m"] = [float(params[i, 2]), float(params[i, 3])]
        d["length_m"] = float(params[i, 4])
    for j in doc["joints"]:
        j["half_axes_m"] = [float(v) * lateral_scale for v in j["half_axes_m"]]
        j["parent_anchor"]["position_m"] = _scaled_point(
            j["parent_anchor"]["position_m"], lateral_scale, along[j["parent_limb"]]
        )
        j["child_anchor"]["position_m"] = _scaled_point(
            j["child_anchor"]["position_m"], lateral_scale, along[j["child_limb"]]
        )
    for section in ("hanim_joints", "features"):
        for p in doc.get(section, {}).values():
            p["position_m"] = _scaled_point(p["position_m"], lateral_scale, along[p["limb"]])

    # rest poses down the tree: child = parent @ anchor2parent @ inv(anchor2child) of the joint between them
    old_rest = base.rest_limb2body()
    rest: dict[str, np.ndarray] = {base.root: old_rest[base.root].copy()}
    joint_to = {(j["parent_limb"], j["child_limb"]): j for j in doc["joints"]}
    for limb in base.limbs:  # parents before children
        if limb.parent is None:
            continue
        j = joint_to.get((limb.parent, limb.name))
        if j is None:
            rest[limb.name] = rest[limb.parent] @ invert(old_rest[limb.parent]) @ old_rest[limb.name]
        else:
            rest[limb.name] = (
                rest[limb.parent] @ pose_from_json(j["parent_anchor"]) @ invert(pose_from_json(j["child_anchor"]))
            )
    resized = body_from_json(_with_rest(doc, rest), f"<calibrated body model {doc['name']!r}>")
    lowest = _lowest_z(resized)
    for n in rest:
        rest[n][2, 3] -= lowest
    return body_from_json(_with_rest(doc, rest), f"<calibrated body model {doc['name']!r}>")


def with_length_ratio(body: BodyModel, names: Sequence[str], ratio: float) -> BodyModel:
    """`body` with the lengths of limbs `names` times `ratio` against the others, its stature and girth kept.

    All lengths are then scaled by one factor that gives the body its old height back, so the tracker's
    height scaling treats every such body alike, and the radii are left alone (longer legs on a person of
    the same height are not thinner legs). Used by the proportion searches (`calibrate`, `proportions`)."""
    params = body.params().copy()
    rows = [body.limb_names.index(n) for n in names]
    params[rows, 4] *= ratio
    height = body.height_m()
    for _ in range(3):  # the stature is nearly linear in the lengths; three passes settle it to < 0.1 mm
        params[:, 4] *= height / resized_body(body, params, 1.0, name=body.name).height_m()
    return resized_body(body, params, 1.0, name=body.name)


def _with_rest(doc: dict[str, Any], rest: dict[str, np.ndarray]) -> dict[str, Any]:
    for d in doc["limbs"]:
        d["rest_pose"] = pose_to_json(rest[d["name"]])
    return doc


def _lowest_z(body: BodyModel) -> float:
    """Lowest point of the rest body's surface (body frame z)."""
    low = np.inf
    for limb in body.limbs:
        pts = limb.surface_samples(16, 4, 1)
        low = min(low, float((pts @ limb.rest_limb2body[:3, :3].T + limb.rest_limb2body[:3, 3])[:, 2].min()))
    return low
