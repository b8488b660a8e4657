"""Measurements: what the tracker fits the body model to, all in the fixed frame (paper section 5.1).

Three kinds, each with a sensor id and a weight (paper section 6: a weight says how accurate the
sensor is; it never multiplies computation):

- free 3D points (ToF, stereo, laser): the tracker decides which limb, if any, they belong to;
- rays from 2D image features (skin-colour blobs for face and hands, or keypoints recorded in the
  log): the closest point on the ray to the limb's reference point becomes the target;
- pre-assigned 3D points, already labelled with a limb.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

__all__ = ["DEFAULT_WEIGHTS", "DEPTH_SENSORS", "Measurements"]


def _shipped_weights() -> dict[str, float]:
    text = resources.files("voodoo_cli.data").joinpath("sensor-settings.json").read_text("utf-8")
    return {name: float(w) for name, w in json.loads(text)["weights"].items()}


# One source: the "weights" of the shipped `voodoo_cli/data/sensor-settings.json` (docs/sensors.md).
# Paper section 7: 3D points w = 1.0, face tracker w = 30, hand tracker w = 20. Laser and stereo are
# ours: a SICK beam (about 1 cm) is more accurate than a ToF pixel (several cm at 3 m): 1/sigma^2 makes it
# about 4 ToF points; stereo slightly below ToF (paper section 6). Keys: tof, stereo, laser, face, hand, keypoint.
DEFAULT_WEIGHTS: dict[str, float] = _shipped_weights()


# The names a depth sensor's points carry (`Measurements.sensor_names`; its `counts` say "tof" for either).
DEPTH_SENSORS: tuple[str, ...] = ("tof", "stereo")


def _empty(shape: tuple[int, ...], dtype: type = np.float64) -> np.ndarray:
    return np.zeros(shape, dtype=dtype)


@dataclass(frozen=True)
class Measurements:
    """All measurements of one frame.

    Free points: `points_xyz` (N, 3) float64 metres; `point_weights` (N,) float64;
    `point_sensor` (N,) int16 index into `sensor_names`.

    Rays: `ray_origins_xyz` (M, 3), `ray_directions_xyz` (M, 3) unit vectors, `ray_weights` (M,),
    `ray_features` length-M tuple of feature names ("face", "hand", "l_hand", "r_hand", an H-Anim
    joint name, or "skin"); the tracker associates an unlabelled "hand" with the nearer hand, and a
    "skin" candidate blob (paper 3.1: all skin-candidate regions are handed on) with the face or a
    hand by proximity of the ray to their reference points, or drops it. `ray_weights` of a "skin"
    candidate is NaN: the tracker gives it the face or hand weight of the feature it is assigned to.
    `ray_sizes_px` (M,) blob area in pixels (0 for keypoints), a hint for the association;
    `ray_top_directions_xyz` (M, 3) the direction through the top of the blob (see the field).
    `ray_chroma_crcb` (M, 2) the blob's mean chroma, against which the tracker checks the person's skin tone.
    `ray_ranges_m` (M,) distance from the ray's origin along it to the blob's surface, measured by
    the depth sensor (the blob's median depth), NaN where unknown (no depth fused, the blob outside the
    depth camera's view, a keypoint); with `range_tolerance_m` the tracker rejects a candidate whose
    range disagrees with the face's / hand's (a skin-coloured poster behind the person).

    Pre-assigned points: `labelled_xyz` (K, 3), `labelled_limbs` length-K tuple of limb names,
    `labelled_weights` (K,).

    `sensor_limbs` maps a point sensor name (in `sensor_names`) to the only limbs its points may be
    matched to (the laser: the lower legs); a sensor not in it is free.

    `init_points_xyz` (N, 3): the depth points of a frame whose depth sensor is *not* fused
    (`--sensors camera`), for the tracker's (re)initialisation only (docs/tracker.md "Fusion"); empty
    when the depth points are fused (they are then `points_xyz`).

    `counts` maps a sensor name to how many measurements it gave this frame (after validity
    filtering, before the tracker's box filters).
    """

    points_xyz: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    point_weights: np.ndarray = field(default_factory=lambda: _empty((0,)))
    point_sensor: np.ndarray = field(default_factory=lambda: _empty((0,), np.int16))
    sensor_names: tuple[str, ...] = ()
    ray_origins_xyz: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    ray_directions_xyz: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    ray_weights: np.ndarray = field(default_factory=lambda: _empty((0,)))
    ray_features: tuple[str, ...] = ()
    ray_sizes_px: np.ndarray = field(default_factory=lambda: _empty((0,)))
    ray_ranges_m: np.ndarray | None = None  # (M,) or None = all unknown (older producers)
    # (M, 3) unit direction from the ray's origin through the middle of the blob's top edge (its bounding
    # box's top row, at the centroid's column): a face's skin reaches up to the hairline, the nape's seen
    # past a head turned away only to below the hair. The ray's own direction for keypoints; None: unknown.
    ray_top_directions_xyz: np.ndarray | None = None
    # (M, 2) mean chroma (Cr, Cb; 0..255, OpenCV's YCrCb) of each skin blob, NaN for keypoints; None:
    # unknown. The tracker compares it with the person's face's (tracking/skin_tone.py).
    ray_chroma_crcb: np.ndarray | None = None
    range_tolerance_m: float = 0.4
    labelled_xyz: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    labelled_limbs: tuple[str, ...] = ()
    labelled_weights: np.ndarray = field(default_factory=lambda: _empty((0,)))
    counts: dict[str, int] = field(default_factory=dict)
    sensor_limbs: dict[str, tuple[str, ...]] = field(default_factory=dict)
    init_points_xyz: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    # (3,) where the depth sensor was (its optical centre in the fixed frame), so the tracker can tell
    # which side of a limb a point can have been seen on; None when unknown (e.g. hand-made inputs).
    viewpoint_xyz: np.ndarray | None = None
    # (2, 3) the laser scanner's position and its scan plane's unit normal (fixed frame) of the first fused
    # scan, so the tracker can cut the model's shins with that plane (tracking/laser_legs.py); None: no scan.
    laser_plane_xyz: np.ndarray | None = None
    # The weight a "skin" candidate ray takes once the tracker assigns it to the face or a hand
    # (the sensor settings' face/hand weights; defaults from the shipped settings).
    feature_weights: dict[str, float] = field(
        default_factory=lambda: {"face": DEFAULT_WEIGHTS["face"], "hand": DEFAULT_WEIGHTS["hand"]}
    )

    @property
    def n_points(self) -> int:
        return int(self.points_xyz.shape[0])

    @property
    def n_rays(self) -> int:
        return int(self.ray_origins_xyz.shape[0])
