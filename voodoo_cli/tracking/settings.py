"""Tracker settings: every parameter of the loop, one source of defaults (`data/tracker-settings.json`).

A user file (or `overrides`) may give any subset; it is merged over the shipped defaults and the whole is
checked against `schemas/tracker-config.schema.json`. Groups mirror the loop's stages (paper 5.2).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from voodoo_cli.errors import ConfigError
from voodoo_cli.settings_io import deep_merge, read_settings_file, shipped_document
from voodoo_cli.validation import validate

__all__ = ["FIXED_SIZES", "TrackerSettings", "load_settings", "settings_from_json"]

FORMAT = "voodoo-tracker-settings"
# the settings by which the tracker resizes the body while it tracks, each off (dotted keys, for
# `TrackerSettings.replace` and the loaders' overrides): the scaling to the height the first view measured,
# the paired trials of other leg lengths, the girth read from the first well-fitted frames' outlines
FIXED_SIZES: dict[str, Any] = {"init.scale_to_height": False, "proportions.trials": 0, "girth.frames": 0}


@dataclass(frozen=True)
class BodyBox:
    enlargement_m: float
    floor_margin_m: float


@dataclass(frozen=True)
class LimbBoxes:
    enlargement_m: float
    overlap_policy: str  # "shared" | "exclusive" | "adjacent"
    share_margin_m: float
    candidate_margin_m: float


@dataclass(frozen=True)
class Downsampling:
    factor: float
    min_points_per_limb: int
    max_points_per_limb: int


@dataclass(frozen=True)
class ClosestPoint:
    max_distance_m: float
    robust_scale_m: float
    visible_side: bool = False  # match inside points on the limb side facing the sensor (visible_side.py)
    # where the depth sensor is assumed to be (fixed frame) when the measurements do not say (they do
    # when built from a log: the depth sensor's pose from TF); the fixed frame's origin by default
    viewpoint_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "viewpoint_m", tuple(float(v) for v in self.viewpoint_m))


@dataclass(frozen=True)
class Features:
    face_weight: float
    hand_weight: float
    gate_m: float
    # a skin blob whose chroma (Cr, Cb) lies farther than this from the person's face's is no hand or face
    # of theirs (a print on the shirt): `skin_tone.py`; 0 keeps every blob
    skin_tone_tolerance: float = 0.0


@dataclass(frozen=True)
class Joints:
    ratio: float
    ratio_reading: str  # "artificial_per_measured" | "measured_per_artificial"
    band_target: str  # "partner" | "midpoint"
    min_limb_weight: float
    hold_weight: float
    posture_weight: float
    floor_weight: float
    # "own" (paper: a limb's band rows scale with its own measured weight) | "weaker": the root's rows with
    # the smaller of its and the neighbour's (a hidden arm's guessed place does not turn the torso)
    root_band_weight: str = "own"
    # the posture a limb short of data keeps: its start posture (relative to its parent) turned this share
    # of the way to its rest posture, every frame (0, as for an older settings file: the start's)
    posture_relax: float = 0.0
    # a joint's band point on the child may part from the parent's by at most this (m) after each ICP step:
    # the child (with what hangs on it) is moved back toward the joint (0: no limit, the bands alone)
    max_gap_m: float = 0.0
    gap_limbs: tuple[str, ...] = ()  # the children so limited, by limb name (empty: every limb with a parent)

    def __post_init__(self) -> None:
        object.__setattr__(self, "gap_limbs", tuple(str(n) for n in self.gap_limbs))

    @property
    def artificial_per_measured(self) -> float:
        """Artificial weight per unit of measured weight on a limb, for a joint of weight 1."""
        return self.ratio if self.ratio_reading == "artificial_per_measured" else 1.0 / self.ratio


@dataclass(frozen=True)
class Icp:
    max_steps: int
    epsilon_m: float
    min_motion_m: float
    init_steps: int
    max_root_turn_rad: float
    motion_per_noise: float = 0.0  # stop rule: RMS shift of the measured model points below this x residual


@dataclass(frozen=True)
class Prediction:
    mode: str  # "none" | "root" | "limbs" | "joints"
    gain: float
    max_gap_frames: float
    max_speed_mps: float
    # a root that turned faster than this (rad/s) in the last frame is not carried on (0: no limit, as for a
    # settings file from before): that was a symmetric fit flipping, and carried on it flips every frame
    max_turn_rad_s: float = 0.0


@dataclass(frozen=True)
class Loss:
    min_points: int
    min_inlier_ratio: float
    max_residual_m: float
    frames: int
    min_support: float
    max_speed_mps: float
    min_in_view: float  # the share of the model's sensor-facing surface inside the depth sensor's view
    collapse_ratio: float


@dataclass(frozen=True)
class Heading:
    window_s: float
    min_speed_mps: float
    min_cosine: float
    frames: int
    face_frames: int = 0  # a face seen behind the model's back this many frames in a row turns it (0: off)
    # the root's horizontal displacement over the window at least this share of its path: a walk (0: any path)
    min_straightness: float = 0.0
    # ... and the model's forward axis within this angle of its present one over the window (0: any turn)
    max_turn_deg: float = 0.0


@dataclass(frozen=True)
class Init:
    voxel_m: float
    floor_margin_m: float
    max_range_m: float
    min_cluster_points: int
    scale_to_height: bool
    min_scale: float
    max_scale: float
    yaw: str  # "toward_sensor" | "principal_axis" | "hypotheses"
    yaw_hypotheses: int
    hypothesis_steps: int
    score_tau_m: float
    max_score_m: float
    at_view_edge: bool  # start on a cluster cut by the side of the view (scored on what the sensor sees)
    bow_hypotheses_deg: tuple[float, ...]  # forward bows tried at the two best headings (empty: none)
    max_gap_s: float = 0.0  # frames further apart start afresh (0: never)
    face_gate_m: float = 0.0  # a skin blob this near the face point: the front faces the camera (0: off)
    arm_hypotheses: str = "never"  # "never" | "after_gap" | "always": try arm postures per side after the heading
    recheck_s: float = 0.0  # this often, the track competes with a fresh start's hypotheses (0: never)
    top_edge_pixels: float = 2.0  # pixel pitches between the highest depth points and the head's top (stature.py)
    # (mean, standard deviation) m of adult statures: the height of a person whose head the view cut off is
    # the expected stature of one at least as tall as what is seen (None: what is seen)
    stature_prior_m: tuple[float, float] | None = (1.72, 0.09)
    # a start needs this share of the model's sensor-facing surface inside the depth view, more than a
    # track needs to go on (`Loss.min_in_view`): a start on a sliver of the person fits it badly (None: the same)
    min_in_view: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "bow_hypotheses_deg", tuple(float(v) for v in self.bow_hypotheses_deg))
        if self.stature_prior_m is not None:
            object.__setattr__(self, "stature_prior_m", tuple(float(v) for v in self.stature_prior_m))


@dataclass(frozen=True)
class Search:
    min_unexplained: int  # unexplained points within a chain's reach that start a search of it (0: off)
    steps: int  # ICP steps per posture hypothesis
    margin: float  # the best hypothesis must score this much (relative) better than the tracked fit
    candidates: int = 0  # postures fitted per chain: those scoring best as they stand (0: every posture)
    free_blobs: bool = True  # also search each arm within reach of a skin blob no feature holds (reaching for it)
    # postures (`CHAIN_POSTURES` names) also started with the tracked bend of the lower limb under their upper
    # limb (`limb_postures.pose_chain_bend_kept`; empty: the postures only, as for a settings file from before)
    keep_bend: tuple[str, ...] = ()
    # legs fitted with both the knees and the ankles crossed by this much are tried uncrossed (0: off) ...
    uncross_m: float = 0.0
    # ... and uncrossed unless that fit scores this much (relative) worse
    uncross_margin: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "keep_bend", tuple(str(k) for k in self.keep_bend))


@dataclass(frozen=True)
class Proportions:
    trials: int = 0  # frames each leg-length ratio is tried on (0: no search, as for a settings file from before)
    groups: tuple[str, ...] = ("upper_leg", "lower_leg")  # limb groups whose lengths are scaled together
    ratios: tuple[float, ...] = (0.94, 1.06, 1.12, 1.18, 1.24, 1.3)
    start_frames: int = 5  # tracked frames before the first trial (the track settles after its start)
    tie_rel: float = 0.025  # a ratio further from 1 must fit this much (relative residual) better
    # how the ratio is chosen: "residual" (the ratio nearest 1 among the best mean residual ratios) or
    # "shoulders" (the longest legs whose shoulder gap, the frames' own plus the trials' change, stays above
    # `shoulder_above_m`; `proportions.shoulder_gap_m`)
    rule: str = "residual"
    shoulder_above_m: float = -0.003

    def __post_init__(self) -> None:
        object.__setattr__(self, "groups", tuple(str(g) for g in self.groups))
        object.__setattr__(self, "ratios", tuple(float(r) for r in self.ratios))


@dataclass(frozen=True)
class Background:
    voxel_m: float = 0.0  # edge of the static-background voxels (0: off, as for a settings file from before)
    memory_s: float = 2.0  # time constant of a voxel's occupancy (exponential moving average)
    min_occupancy: float = 0.5  # voxels at least this often occupied are background
    body_margin_m: float = 0.15  # only points this far outside the tracked body's box teach the map
    hold_near_person: bool = False  # voxels with points within that margin keep their occupancy (False: fade)


@dataclass(frozen=True)
class LaserLegs:
    weight: float = 0.0  # pull of a shin's scan-plane crossing to its leg section (0: off, as for older files)
    gap_m: float = 0.08  # neighbouring scan points farther apart start a new section
    max_width_m: float = 0.22  # wider runs of points are no leg
    min_points: int = 2
    max_distance_m: float = 0.35  # a shin takes a section at most this far from its crossing
    robust_scale_m: float = 0.2  # the pull's weight falls as 1 / (1 + (distance / scale)^2)
    max_from_root_m: float = 0.5  # sections farther from the torso's origin (in the scan plane) are no leg
    claim_m: float = 0.12  # a section this near a shin's crossing is that shin's: no other shin takes it
    # knee flexion (rad) a shin out of the depth view is lifted to where the laser saw through its crossing
    # (laser_lift.py; 0: off, as for a settings file from before), and how far beyond it the beam must reach
    lift_rad: float = 0.0
    lift_margin_m: float = 0.15


@dataclass(frozen=True)
class FreeSpace:
    # pull of one limb-axis sample that lies where the depth sensor saw through it (free_space.py; 0: off,
    # as for a settings file from before), in units of one ToF point's weight
    weight: float = 0.0
    margin_m: float = 0.1  # a sample is in free space when its line of sight was seen this much beyond it
    cell_deg: float = 0.5  # azimuth and elevation of one line-of-sight cell
    fractions: tuple[float, ...] = (0.2, 0.45, 0.7, 0.95)  # the samples along each limb's axis, of its length
    data_poor_only: bool = True  # only limbs with less measured weight than joints.min_limb_weight are pulled

    def __post_init__(self) -> None:
        object.__setattr__(self, "fractions", tuple(float(f) for f in self.fractions))


@dataclass(frozen=True)
class Girth:
    frames: int = 0  # well-fitted tracked frames whose outlines are read (0: off, as for a settings file from before)
    spacing_s: float = 0.1  # the frames kept are at least this far apart
    groups: tuple[str, ...] = ("torso", "upper_leg")  # limb groups whose outline width is read
    min_instances: int = 8  # limb views (frame x limb) needed; fewer keep the body's girth
    dead_band_rel: float = 0.05  # a measured ratio this close to 1 keeps the body's girth
    min_ratio: float = 0.75
    max_ratio: float = 1.3
    keep_groups: tuple[str, ...] = ("head",)  # limb groups whose radii are not scaled

    def __post_init__(self) -> None:
        object.__setattr__(self, "groups", tuple(str(g) for g in self.groups))
        object.__setattr__(self, "keep_groups", tuple(str(g) for g in self.keep_groups))


@dataclass(frozen=True)
class Smoothing:
    # a local polynomial fit in time with Gaussian weights over each run of tracked frames, as the poses are
    # written (`outputs/smoothing.py`; 0: off, the frames' own fits, as for a settings file from before)
    sigma_s: float = 0.0
    reach_sigmas: float = 3.0  # frames this many sigma away are not mixed in (the writer's lag)
    degree: int = 0  # of the polynomial in time fitted around each frame (0: the weighted mean)


@dataclass(frozen=True)
class Refine:
    # re-track the frames tracked before the body's sizes settled (the proportion trials and the girth reading
    # decided) with the settled body, and write those fits instead (pipeline_refine.py; False: as tracked,
    # as for a settings file from before)
    enabled: bool = False
    max_frames: int = 300  # frames held back for it at most; a body not settled by then keeps their first fits
    # "backward": the second tracker starts from the first one's fit of the last held frame and tracks the
    # held frames in reverse order (a track's start, without history, is its weakest: an initialisation
    # turned round in profile); "forward": from the first frame, initialised afresh (as for a file from
    # before); "both": both, each frame taking the forward fit unless only the backward one faces the walk
    direction: str = "forward"
    max_held_mb: float = 1024.0  # the backward pass holds the frames' measurements; above this it goes forward


@dataclass(frozen=True)
class Ensemble:
    # track the log with several trackers at once, each frame written from the one with the lowest residual
    # (pipeline_ensemble.py; False: the run's settings alone, as for a settings file from before)
    enabled: bool = False
    # the further members, each the run's settings with these overrides (dotted keys) merged over them
    members: tuple[dict[str, Any], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "members", tuple(dict(m) for m in self.members))


@dataclass(frozen=True)
class TrackerSettings:
    """All tracker parameters, grouped by loop stage (see the schema's descriptions)."""

    body_box: BodyBox
    limb_boxes: LimbBoxes
    downsampling: Downsampling
    closest_point: ClosestPoint
    features: Features
    joints: Joints
    icp: Icp
    prediction: Prediction
    loss: Loss
    init: Init
    heading: Heading
    search: Search
    proportions: Proportions = Proportions()
    background: Background = Background()
    laser_legs: LaserLegs = LaserLegs()
    free_space: FreeSpace = FreeSpace()
    girth: Girth = Girth()
    smoothing: Smoothing = Smoothing()
    refine: Refine = Refine()
    ensemble: Ensemble = Ensemble()

    def to_json(self) -> dict[str, Any]:
        """The settings file format (as written into every pose-sequence header)."""
        # through JSON: tuples (viewpoint_m) become lists, as in the file
        return json.loads(json.dumps({"format": FORMAT, "version": 1, **asdict(self)}))

    def replace(self, overrides: dict[str, Any]) -> TrackerSettings:
        """A copy with `overrides` (nested or dotted keys, e.g. {"icp.max_steps": 10}) applied and checked."""
        return settings_from_json(deep_merge(self.to_json(), overrides), "<overrides>")


def _shipped() -> dict[str, Any]:
    return shipped_document("tracker-settings.json")


def settings_from_json(doc: dict[str, Any], where: str = "<tracker settings>") -> TrackerSettings:
    """Check a complete settings document and build `TrackerSettings`; `ConfigError` naming `where`."""
    validate(doc, "tracker-config", error=ConfigError, path=where)
    ds = doc["downsampling"]
    if ds["min_points_per_limb"] > ds["max_points_per_limb"]:
        raise ConfigError(
            f"downsampling.min_points_per_limb ({ds['min_points_per_limb']}) exceeds "
            f"max_points_per_limb ({ds['max_points_per_limb']})",
            path=where,
        )
    if doc["init"]["min_scale"] > doc["init"]["max_scale"]:
        raise ConfigError("init.min_scale exceeds init.max_scale", path=where)
    groups = {}
    for f in fields(TrackerSettings):
        cls = f.type if isinstance(f.type, type) else globals()[f.type]
        groups[f.name] = cls(**doc.get(f.name, {}))
    return TrackerSettings(**groups)


def load_settings(path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> TrackerSettings:
    """Shipped defaults, merged with the file at `path` (any subset of keys), then with `overrides`."""
    doc = _shipped()
    where = "tracker-settings.json (shipped)"
    if path is not None:
        where = str(path)
        user = read_settings_file(path, "tracker settings")
        doc = deep_merge(doc, user)
    if overrides:
        where = f"{where} with overrides {sorted(overrides)}"
        doc = deep_merge(doc, overrides)
    return settings_from_json(doc, where)
