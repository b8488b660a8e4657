"""Sensor settings: weights, depth filter, skin segmentation and keypoint use (paper section 6).

One source of defaults: `voodoo_cli/data/sensor-settings.json`, checked by
`schemas/sensor-config.schema.json`. A user file (JSON, or TOML) may give any subset; it is merged
over the defaults, then `overrides` (nested dicts, or dotted keys such as ``"weights.laser"``) over
that, and the result is validated as a whole.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

from voodoo_cli.errors import ConfigError
from voodoo_cli.settings_io import deep_merge, read_settings_file
from voodoo_cli.validation import validate

__all__ = [
    "DepthGate",
    "DepthSettings",
    "FlyingPixelSettings",
    "KeypointSettings",
    "RangeMedian",
    "RangeWeighting",
    "SensorSettings",
    "SensorWeights",
    "SkinSettings",
    "default_settings_document",
    "load_sensor_settings",
]

SCHEMA_NAME = "sensor-config"


@dataclass(frozen=True)
class SensorWeights:
    """Weight of one measurement of each kind (paper section 7: point 1.0, face 30, hand 20)."""

    tof: float
    stereo: float
    laser: float
    face: float
    hand: float
    keypoint: float


@dataclass(frozen=True)
class FlyingPixelSettings:
    """Depth-jump filter on organized depth sources (see `depth.flying_pixel_mask`)."""

    enabled: bool
    min_angle_deg: float
    min_support: int


@dataclass(frozen=True)
class RangeMedian:
    """Median of each depth pixel's range over its image window (see `depth.median_range_points`)."""

    enabled: bool
    kernel_px: int


@dataclass(frozen=True)
class RangeWeighting:
    """Optional per-point weight factor clip((reference_range_m / range) ** exponent, min, max)."""

    enabled: bool
    reference_range_m: float
    exponent: float
    min_factor: float
    max_factor: float


@dataclass(frozen=True)
class DepthSettings:
    kind: str  # "auto", "tof" or "stereo"
    flying_pixels: FlyingPixelSettings
    range_weighting: RangeWeighting
    range_median: RangeMedian


@dataclass(frozen=True)
class DepthGate:
    """Skin pixels need a plausible depth when a registered depth image exists (see skin.skin_mask)."""

    enabled: bool
    max_range_m: float
    max_jump_m: float
    drop_unknown: bool
    project_unregistered: bool
    # A blob's depth (docs/sensors.md "Blob depth"): the median of its pixels' depths when at least this
    # fraction of them has one; the tracker rejects a face / hand candidate whose depth differs from the
    # feature's by more than range_tolerance_m along the ray.
    min_known_fraction: float = 0.3
    range_tolerance_m: float = 0.4
    # top speed of a hand (m/s) for the motion allowance of a depth camera not triggered with the colour
    # camera (projected depth only; registered RGB-D depth is taken at the same instant)
    max_speed_m_s: float = 3.0


@dataclass(frozen=True)
class SkinSettings:
    """Skin-colour segmentation (see `skin.detect_skin_blobs`). Kernel sizes in working-image pixels,
    `min_area_px` in full-resolution pixels, `min_area_cm2` the area a smaller blob must cover at its depth
    (0: off); `ycrcb_*` are [Y, Cr, Cb], inclusive."""

    enabled: bool
    max_width_px: int
    ycrcb_min: tuple[int, int, int]
    ycrcb_max: tuple[int, int, int]
    open_kernel_px: int
    close_kernel_px: int
    min_area_px: float
    max_area_fraction: float
    max_blobs: int
    depth_gate: DepthGate
    min_area_cm2: float = 0.0


@dataclass(frozen=True)
class KeypointSettings:
    enabled: bool
    min_confidence: float
    weight_by_confidence: bool
    face_labels: tuple[str, ...]
    hand_labels: tuple[str, ...]


@dataclass(frozen=True)
class SensorSettings:
    """Everything `build_measurements` needs besides the frame; `to_json()` gives the full document."""

    weights: SensorWeights
    depth: DepthSettings
    skin: SkinSettings
    keypoints: KeypointSettings
    # point sensor ("tof", "stereo", "laser") -> the only limbs its points may be matched to (a laser
    # at shin height sees the lower legs); a sensor not named, or naming no limb of the body, is free
    sensor_limbs: dict[str, tuple[str, ...]] = field(default_factory=dict)
    # "nearest": of the laser scans attached to a frame, only the one nearest in time to the depth capture;
    # "all": every attached scan
    laser_scans: str = "nearest"

    def to_json(self) -> dict[str, Any]:
        """The complete settings document (validates against sensor-config.schema.json)."""
        w, d, s, k = self.weights, self.depth, self.skin, self.keypoints
        fp, rw, rm = d.flying_pixels, d.range_weighting, d.range_median
        return {
            "format": "voodoo-sensor-settings",
            "version": 1,
            "weights": {
                "tof": w.tof, "stereo": w.stereo, "laser": w.laser,
                "face": w.face, "hand": w.hand, "keypoint": w.keypoint,
            },
            "depth": {
                "kind": d.kind,
                "flying_pixels": {
                    "enabled": fp.enabled, "min_angle_deg": fp.min_angle_deg, "min_support": fp.min_support,
                },
                "range_median": {"enabled": rm.enabled, "kernel_px": rm.kernel_px},
                "range_weighting": {
                    "enabled": rw.enabled, "reference_range_m": rw.reference_range_m, "exponent": rw.exponent,
                    "min_factor": rw.min_factor, "max_factor": rw.max_factor,
                },
            },
            "skin": {
                "enabled": s.enabled, "max_width_px": s.max_width_px,
                "ycrcb_min": list(s.ycrcb_min), "ycrcb_max": list(s.ycrcb_max),
                "open_kernel_px": s.open_kernel_px, "close_kernel_px": s.close_kernel_px,
                "min_area_px": s.min_area_px, "min_area_cm2": s.min_area_cm2,
                "max_area_fraction": s.max_area_fraction, "max_blobs": s.max_blobs,
                "depth_gate": {
                    "enabled": s.depth_gate.enabled, "max_range_m": s.depth_gate.max_range_m,
                    "max_jump_m": s.depth_gate.max_jump_m, "drop_unknown": s.depth_gate.drop_unknown,
                    "project_unregistered": s.depth_gate.project_unregistered,
                    "min_known_fraction": s.depth_gate.min_known_fraction,
                    "range_tolerance_m": s.depth_gate.range_tolerance_m,
                    "max_speed_m_s": s.depth_gate.max_speed_m_s,
                },
            },
            "keypoints": {
                "enabled": k.enabled, "min_confidence": k.min_confidence,
                "weight_by_confidence": k.weight_by_confidence,
                "face_labels": list(k.face_labels), "hand_labels": list(k.hand_labels),
            },
            "sensor_limbs": {name: list(limbs) for name, limbs in self.sensor_limbs.items()},
            "laser": {"scans": self.laser_scans},
        }


@cache
def _default_text() -> str:
    return resources.files("voodoo_cli.data").joinpath("sensor-settings.json").read_text("utf-8")


def default_settings_document() -> dict[str, Any]:
    """A fresh copy of the shipped defaults (`voodoo_cli/data/sensor-settings.json`)."""
    return json.loads(_default_text())


def _check_consistency(doc: dict[str, Any], where: str) -> None:
    skin = doc["skin"]
    lo, hi = skin["ycrcb_min"], skin["ycrcb_max"]
    for name, a, b in zip(("Y", "Cr", "Cb"), lo, hi):
        if a > b:
            raise ConfigError(f"at /skin: ycrcb_min {name} = {a} is above ycrcb_max {name} = {b}", path=where)
    rw = doc["depth"]["range_weighting"]
    if rw["min_factor"] > rw["max_factor"]:
        raise ConfigError(
            f"at /depth/range_weighting: min_factor {rw['min_factor']} is above max_factor {rw['max_factor']}",
            path=where,
        )


def _from_document(doc: dict[str, Any]) -> SensorSettings:
    d, s, k = doc["depth"], doc["skin"], doc["keypoints"]
    return SensorSettings(
        weights=SensorWeights(**{key: float(v) for key, v in doc["weights"].items()}),
        depth=DepthSettings(
            kind=d["kind"],
            flying_pixels=FlyingPixelSettings(
                enabled=bool(d["flying_pixels"]["enabled"]),
                min_angle_deg=float(d["flying_pixels"]["min_angle_deg"]),
                min_support=int(d["flying_pixels"]["min_support"]),
            ),
            range_weighting=RangeWeighting(**{
                key: (bool(v) if key == "enabled" else float(v)) for key, v in d["range_weighting"].items()
            }),
            range_median=RangeMedian(
                enabled=bool(d["range_median"]["enabled"]), kernel_px=int(d["range_median"]["kernel_px"])
            ),
        ),
        skin=SkinSettings(
            enabled=bool(s["enabled"]),
            max_width_px=int(s["max_width_px"]),
            ycrcb_min=tuple(int(v) for v in s["ycrcb_min"]),
            ycrcb_max=tuple(int(v) for v in s["ycrcb_max"]),
            open_kernel_px=int(s["open_kernel_px"]),
            close_kernel_px=int(s["close_kernel_px"]),
            min_area_px=float(s["min_area_px"]),
            min_area_cm2=float(s.get("min_area_cm2", 0.0)),
            max_area_fraction=float(s["max_area_fraction"]),
            max_blobs=int(s["max_blobs"]),
            depth_gate=DepthGate(
                enabled=bool(s["depth_gate"]["enabled"]),
                max_range_m=float(s["depth_gate"]["max_range_m"]),
                max_jump_m=float(s["depth_gate"]["max_jump_m"]),
                drop_unknown=bool(s["depth_gate"]["drop_unknown"]),
                project_unregistered=bool(s["depth_gate"]["project_unregistered"]),
                min_known_fraction=float(s["depth_gate"]["min_known_fraction"]),
                range_tolerance_m=float(s["depth_gate"]["range_tolerance_m"]),
                max_speed_m_s=float(s["depth_gate"]["max_speed_m_s"]),
            ),
        ),
        keypoints=KeypointSettings(
            enabled=bool(k["enabled"]),
            min_confidence=float(k["min_confidence"]),
            weight_by_confidence=bool(k["weight_by_confidence"]),
            face_labels=tuple(k["face_labels"]),
            hand_labels=tuple(k["hand_labels"]),
        ),
        sensor_limbs={name: tuple(limbs) for name, limbs in doc.get("sensor_limbs", {}).items()},
        laser_scans=str(doc.get("laser", {}).get("scans", "nearest")),
    )


def load_sensor_settings(path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> SensorSettings:
    """The shipped defaults, with the file at `path` (JSON or .toml, any subset) and then `overrides`
    merged over them. Raises ConfigError naming the file (or "sensor settings overrides") and the
    first schema violation."""
    doc = default_settings_document()
    where = "sensor settings (shipped defaults)"
    if path is not None:
        doc = deep_merge(doc, read_settings_file(path, "sensor settings"))
        where = str(path)
    if overrides:
        doc = deep_merge(doc, overrides)
        where = f"{where} with overrides" if path is not None else "sensor settings overrides"
    validate(doc, SCHEMA_NAME, error=ConfigError, path=where)
    _check_consistency(doc, where)
    return _from_document(doc)
