"""What the tracker returns per frame. The tracker reads no files and prints nothing.

The tracker's entry point (implemented in `voodoo_cli/tracking/tracker.py`)::

    tracker = Tracker(body: BodyModel, settings: TrackerSettings, clock=time.perf_counter)
    result: FrameResult = tracker.track(stamp_ns, measurements, init=None)

`init` (a `dict[str, np.ndarray]` of limb name -> limb2fixed (4, 4)) forces the starting pose, e.g.
from `--init FILE`; otherwise the first frame initialises automatically from the measurements and
later frames start from a prediction from the previous frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["STAGES", "STEP_STAGES", "FrameResult", "FrameTiming", "StepTiming"]

# Per-frame stages, in loop order (paper Fig. 4): seconds of each are reported in timing.csv.
STAGES = (
    "background",  # the static background's voxels: removing their points, and learning them (ours)
    "body_box",  # whole-body bounding-box check
    "limb_boxes",  # per-limb bounding boxes, overlap policy
    "downsampling",  # per-limb point-number reduction
    "closest_point",  # closest point on the limb surface (summed over ICP steps)
    "rays",  # closest point on 2D feature rays (summed over ICP steps)
    "joints",  # elastic-band artificial correspondences (summed over ICP steps)
    "fit",  # weighted closed-form rigid fit per limb (summed over ICP steps)
    "limb_search",  # after the ICP: limb chains that left points unexplained, re-fitted from postures
)
# Stages repeated in every ICP step: seconds of each are reported in steps.csv.
STEP_STAGES = ("closest_point", "rays", "joints", "fit")


@dataclass(frozen=True)
class StepTiming:
    """One ICP step (a row of steps.csv)."""

    step: int
    n_measurements: int  # points after downsampling plus rays entering this step
    n_measured_correspondences: int  # measured pairs kept (within the maximum distance)
    n_artificial_correspondences: int  # joint-band pairs (weighted rows, counted once each)
    error_m: float  # weighted RMS distance of the measured correspondences after the fit
    seconds: dict[str, float]  # keys: STEP_STAGES


@dataclass(frozen=True)
class FrameTiming:
    """One frame (a row of timing.csv)."""

    n_after_body_box: int
    n_after_limb_boxes: int  # point-limb assignments (a shared point counts once per limb)
    n_after_downsampling: int
    n_correspondences: int  # measured correspondences in the last step
    seconds: dict[str, float]  # keys: STAGES, plus "total"
    n_background: int = 0  # free points removed as static background before the body box


@dataclass(frozen=True)
class FrameResult:
    """The tracker's estimate for one frame.

    `limb2fixed` maps each limb name to its (4, 4) pose; `shapes` maps each limb name to
    (bottom_radii_m (2,), top_radii_m (2,), length_m) actually used (they change under shape
    calibration); `joints_xyz` maps each H-Anim joint name the body defines to (3,) metres.
    """

    stamp_ns: int
    status: str  # "tracking" | "lost" | "reinitialised"
    icp_steps: int
    residual_m: float
    inlier_ratio: float
    limb2fixed: dict[str, np.ndarray]
    shapes: dict[str, tuple[np.ndarray, np.ndarray, float]]
    joints_xyz: dict[str, np.ndarray]
    timing: FrameTiming
    steps: tuple[StepTiming, ...] = field(default=())
    # skin-colour candidate blobs not used because their chroma is not the person's skin tone (skin_tone.py)
    skin_off_tone: int = 0
    # the person's skin tone (Cr, Cb) the frame's candidates were checked against; None: not known yet
    skin_tone_crcb: tuple[float, float] | None = None
