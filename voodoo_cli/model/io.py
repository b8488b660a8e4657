"""Load a body-model JSON file (`schemas/body-model.schema.json`) into a `BodyModel`.

Checked at the boundary: the schema first, then what a schema cannot say (names unique and known,
exactly one root, no parent cycles). Every error is a `ConfigError` naming the file.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from voodoo_cli.errors import ConfigError
from voodoo_cli.model.body import BodyModel, PointOnLimb
from voodoo_cli.model.joint import Joint
from voodoo_cli.model.limb import Limb
from voodoo_cli.model.transforms import pose_from_json
from voodoo_cli.validation import validate

__all__ = ["DEFAULT_BODY", "body_from_json", "load_body_model", "shipped_body_path"]

DEFAULT_BODY = "default-human"


def shipped_body_path(name: str = DEFAULT_BODY) -> Path:
    """Path of a body model shipped in `voodoo_cli/data/` (`default-human`, `arm-fig5`, `human-with-box`)."""
    return Path(str(resources.files("voodoo_cli.data").joinpath(f"{name}.json")))


def _ordered_limbs(limbs: list[Limb], where: str) -> tuple[Limb, ...]:
    """Parents before children; raise on unknown parents, several roots or cycles."""
    by_name = {limb.name: limb for limb in limbs}
    roots = [limb.name for limb in limbs if limb.parent is None]
    if len(roots) != 1:
        raise ConfigError(f"needs exactly one root limb (parent null), found {len(roots)}: {roots}", path=where)
    for limb in limbs:
        if limb.parent is not None and limb.parent not in by_name:
            raise ConfigError(f"limb {limb.name!r} has unknown parent {limb.parent!r}", path=where)
    ordered: list[Limb] = []
    placed: set[str] = set()
    frontier = roots
    while frontier:
        ordered += [by_name[n] for n in frontier]
        placed.update(frontier)
        frontier = [limb.name for limb in limbs if limb.parent in frontier]
    if len(ordered) != len(limbs):
        missing = sorted(set(by_name) - placed)
        raise ConfigError(f"limbs {missing} are not connected to the root {roots[0]!r} (parent cycle)", path=where)
    return tuple(ordered)


def body_from_json(doc: dict[str, Any], where: str = "<body model>") -> BodyModel:
    """A `BodyModel` from a parsed body-model document; `where` names it in error messages."""
    validate(doc, "body-model", error=ConfigError, path=where)
    names = [limb["name"] for limb in doc["limbs"]]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ConfigError(f"limb names must be unique, repeated: {dupes}", path=where)
    limbs = [
        Limb(
            name=d["name"],
            parent=d["parent"],
            bottom_radii_m=np.asarray(d["bottom_radii_m"], dtype=float),
            top_radii_m=np.asarray(d["top_radii_m"], dtype=float),
            length_m=float(d["length_m"]),
            rest_limb2body=pose_from_json(d["rest_pose"]),
        )
        for d in doc["limbs"]
    ]
    ordered = _ordered_limbs(limbs, where)
    known = set(names)
    parent_of = {limb.name: limb.parent for limb in limbs}

    def need_limb(name: str, what: str) -> str:
        if name not in known:
            raise ConfigError(f"{what} refers to unknown limb {name!r} (limbs: {names})", path=where)
        return name

    joints = []
    for d in doc["joints"]:
        parent = need_limb(d["parent_limb"], f"joint {d['name']!r}")
        child = need_limb(d["child_limb"], f"joint {d['name']!r}")
        if parent == child:
            raise ConfigError(f"joint {d['name']!r} connects limb {parent!r} to itself", path=where)
        if d.get("bend_back_max_rad") is not None and parent_of[parent] is None:
            # backwards is the grandparent's: a joint on the root limb has none
            raise ConfigError(f"joint {d['name']!r} has bend_back_max_rad, but its parent limb {parent!r} is the "
                              "root (the bend is measured in the grandparent's forward)", path=where)  # fmt: skip
        joints.append(
            Joint(
                name=d["name"],
                parent_limb=parent,
                child_limb=child,
                half_axes_m=np.asarray(d["half_axes_m"], dtype=float),
                weight=float(d["weight"]),
                anchor2parent=pose_from_json(d["parent_anchor"]),
                anchor2child=pose_from_json(d["child_anchor"]),
                flexion_range_rad=None if d.get("flexion_range_rad") is None else
                (float(d["flexion_range_rad"][0]), float(d["flexion_range_rad"][1])),
                swing_range_rad=None if d.get("swing_range_rad") is None else
                tuple((float(d["swing_range_rad"][k][0]), float(d["swing_range_rad"][k][1]))
                      for k in ("forward", "outward")),
                bend_back_max_rad=None if d.get("bend_back_max_rad") is None else float(d["bend_back_max_rad"]),
            )
        )

    def points(section: str) -> dict[str, PointOnLimb]:
        out = {}
        for n, p in doc.get(section, {}).items():
            out[n] = PointOnLimb(need_limb(p["limb"], f"{section} {n!r}"), np.asarray(p["position_m"], dtype=float))
        return out

    return BodyModel(
        name=doc["name"],
        limbs=ordered,
        joints=tuple(joints),
        hanim_joints=points("hanim_joints"),
        features=points("features"),
    )


def load_body_model(path: str | Path | None = None) -> BodyModel:
    """Load and check a body-model file; None = the shipped default human (`data/default-human.json`)."""
    path = shipped_body_path() if path is None else Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("body model file not found", path=path) from None
    except OSError as exc:
        raise ConfigError(f"cannot read body model: {exc.strerror or exc}", path=path) from exc
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(
            f"is not JSON (line {exc.lineno}: {exc.msg}); expected a voodoo body model", path=path
        ) from None
    if not isinstance(doc, dict):
        raise ConfigError("is not a JSON object; expected a voodoo body model", path=path)
    return body_from_json(doc, str(path))
