"""The tracker: one call per frame (paper Fig. 4). Reads no files, prints nothing, times itself with an
injected clock.

Per frame: a starting pose (given, automatic initialisation, or a prediction from the previous frames),
the whole-body box, the limb boxes with the overlap policy, per-limb downsampling, then the ICP loop
(`icp.run_icp`), then loss detection.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from voodoo_cli.model.body import BodyModel
from voodoo_cli.model.transforms import invert
from voodoo_cli.sensors.types import DEPTH_SENSORS, Measurements
from voodoo_cli.tracking.background import StaticBackground
from voodoo_cli.tracking.boxes import PointGroups, body_box_mask, candidate_pairs, downsample, resolve_overlap
from voodoo_cli.tracking.calibrate_body import with_length_ratio
from voodoo_cli.tracking.calibrate_fit import FitFrame
from voodoo_cli.tracking.features import associate_rays, depth_only, sensor_limb_rows, without_points, without_rays
from voodoo_cli.tracking.fit_quality import FieldOfView, ViewGrid, fit_score, surface_samples
from voodoo_cli.tracking.free_space import LineOfSight
from voodoo_cli.tracking.girth import GirthEstimate, with_girth
from voodoo_cli.tracking.heading import crown_height, face_ray, mirror_limbs, turn_around
from voodoo_cli.tracking.icp import BodyTables, FrameInputs, IcpResult, body_tables, run_icp
from voodoo_cli.tracking.init import (
    Person,
    bend_forward,
    estimate_floor,
    find_people,
    find_person,
    heading_hypotheses,
    horizontal_basis,
    place_body,
)
from voodoo_cli.tracking.joint_limits import limit_bends
from voodoo_cli.tracking.laser_legs import leg_sections, plane_crossings
from voodoo_cli.tracking.laser_lift import flexion, seen_through, set_flexion
from voodoo_cli.tracking.limb_postures import (
    ARM_POSTURES,
    CHAIN_POSTURES,
    arm_sides,
    chains,
    pose_arm,
    pose_chain,
    pose_chain_along,
    pose_chain_bend_kept,
    reach_directions,
)
from voodoo_cli.tracking.limb_search import chains_to_search, surface_distances, unexplained_points
from voodoo_cli.tracking.loss import LossMonitor, frame_is_bad
from voodoo_cli.tracking.predict import predict
from voodoo_cli.tracking.proportions import ProportionTrials, shoulder_gap_m
from voodoo_cli.tracking.settings import TrackerSettings
from voodoo_cli.tracking.skin_tone import SkinTone
from voodoo_cli.tracking.types import STAGES, STEP_STAGES, FrameResult, FrameTiming

__all__ = ["Tracker"]

_HISTORY = 3
_PATH_CHORDS = 3  # the heading check measures the root's path over its window in this many chords
_SUSTAINED_WINDOWS, _SUSTAINED_SHARE = 2.0, 0.7  # ... and asks the walk to go on over two windows
_HEADING_TIE = 0.03  # initialisation fits whose scores are within 3 % of the best are a tie (front / back)
# a periodic check (`init.recheck_s`) replaces the track only by a fresh start scoring this much better
_RECHECK_MARGIN = 0.05
_FIRST_CANDIDATES = 3  # a first start may score this many of the largest person-sized clusters (`_likeliest_person`)
_PLAIN_START_M = 0.06  # ... when the body fits the largest worse than this (init.max_score_m is 0.12)
_OTHER_CLUSTER_MARGIN = 0.5  # ... and takes another only when it fits that one at most half as far off
_FACE_AWAY_COSINE = -0.34  # the model's front more than 110 degrees away from the camera that sees the face
# ... while tracking: more than 135 degrees. A person walking across the view shows the face in profile, and
# a model 20 degrees off a true 90 was turned 180 degrees by the 110-degree rule (walk-N 76 -> 137 mm).
_FACE_AWAY_TRACKING_COSINE = -0.71
_BOW_MARGIN = 0.1  # a bowed initialisation hypothesis must score this much (relative) better than upright ones
_POSTURE_MARGIN = 0.05  # an arm posture hypothesis must score this much (relative) better than the arm down
_SHIFT_FACTOR = 3  # this many times search.min_unexplained unexplained points: the whole body is tried shifted
_MAX_SHIFT_M = 0.4  # ... toward them by at most this much (a person gliding 5 m/s: 0.4 m a frame at 15 Hz)
# the frames the girth is read from: well fitted, as `--calibrate`'s good frames (calibration-settings.json)
_GIRTH_MAX_RESIDUAL_M = 0.04
_GIRTH_MIN_INLIERS = 0.6
# the support at the frame's start (the prediction) collapsed: below this times the recent median (a 0.42 m
# jump of a walking person: 0.06 of 0.70, 0.09; a 0.4 m jump of a waving one at 10 Hz: 0.13-0.14 of 0.91,
# 0.14-0.16; a quick sidestep out of the view, 2.5 m/s: 0.32 of 0.85; a hop's landing that the fit followed
# to 28 mm, cmu_hop-A: 0.21 of 0.90, 0.24, which 0.25 gave up)
_START_COLLAPSE_RATIO = 0.2
_START_CHECK_BELOW = 0.85  # ... looked at only when the fitted support fell below this times that median (0.73)
# a searched arm posture whose hand reaches the hand's skin blob (which the tracked arm's did not) replaces the
# tracked arm even when its depth score is up to this much (relative) worse
_HAND_MARGIN = 0.1
_FACE_CLEAR_M = 0.2  # a free skin blob this near the model's face point is the face, not a hand to reach for
# ... nor is one whose 3D point lies this near the surface of the neck and shoulders (the head, the top
# `_SHOULDER_TOP` of the trunk, the other upper arm): skin the model already explains. A neck seen in
# profile is a blob of its own below the face, and its range, read from the depth at its pixels, is often
# the near shoulder's: 1-6 cm from the model's trunk top or upper arm on the walk, whose hands lay 7.7-10 cm
# from them. Lower down a hanging hand touches the hip and the thigh.
_BODY_CLEAR_M = 0.065
_SHOULDER_TOP = 0.25
_KEPT_BEND_MIN_RAD = np.deg2rad(20.0)  # a tracked chain bent less is its postures' straight ones (`search.keep_bend`)
_SEARCH_CLUSTER_POINTS = 600  # the person's points a limb search scores with (as many as the initialisation's)


def _depth_rows(measurements: Measurements) -> np.ndarray:
    """(N,) bool: the points of `measurements` from the depth sensor (ToF or stereo, not the laser)."""
    depth = [i for i, name in enumerate(measurements.sensor_names) if name in DEPTH_SENSORS]
    return np.isin(np.asarray(measurements.point_sensor), depth)


def _has_rays(measurements: Measurements) -> bool:
    """The frame has 2D features (face, hand or skin rays, keypoints): the proportions' shoulder rule needs them."""
    return len(measurements.ray_features) > 0


def _scoring_cluster(person: Person) -> np.ndarray:
    """The person's cluster points (3, K), evenly strided down to about 600 for scoring hypotheses."""
    return np.ascontiguousarray(person.points_xyz[:: max(1, len(person.points_xyz) // 600)].T)


class Tracker:
    """Tracks one body through a sequence of frames; state: the last poses, the body's current sizes.

    `up_fixed` is the gravity-up direction in the fixed frame (used to find the floor and to stand the
    model up at initialisation); the sensor is assumed near the fixed frame's origin.
    """

    def __init__(
        self,
        body: BodyModel,
        settings: TrackerSettings,
        *,
        up_fixed=(0.0, 0.0, 1.0),
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.settings = settings
        # initialisation fits the paper's bands (`joints.root_band_weight` "own"): a model started off the
        # person is dragged onto it by its limbs; tracking keeps the configured weight
        self._init_settings = replace(settings, joints=replace(settings.joints, root_band_weight="own"))
        # a frame of 2D features only has no limb with depth data: relaxing every limb toward its rest posture
        # would only fight the hand and face rays (the waving arm of the 2D-only wave hung down: wrists 253 ->
        # 447 mm), so such frames keep the start's postures
        self._rays_settings = replace(settings, joints=replace(settings.joints, posture_relax=0.0))
        self.up_fixed = np.asarray(up_fixed, dtype=float) / np.linalg.norm(up_fixed)
        self.clock = clock
        self._base_body = body  # as given: every (re)initialisation scales this one to the person
        self._set_body(body)
        self._history: list[tuple[int, np.ndarray]] = []
        self._poses: np.ndarray | None = None
        self._good_poses: np.ndarray | None = None  # the last frame's poses that fitted well
        self._trusted_poses: np.ndarray | None = None  # the same, of a track that saw the whole person
        self.init_score = None  # FitScore of the last (re)initialisation's chosen hypothesis
        self.last_fit = None  # FitScore of the last frame's final poses (support)
        self._lost = False
        self._floor: float | None = None  # floor height along up_fixed, found when (re)initialising
        self._floor_contact: float | None = None  # the same when the floor itself was seen: the feet rest on it
        self._monitor = LossMonitor(settings.loss)
        cp = settings.closest_point
        # one-sided view: points are matched on the limbs' side facing the sensor (visible_side.py)
        self._viewpoint = np.array(cp.viewpoint_m) if cp.visible_side else None
        # (stamp_ns, root position, the root's horizontal forward axis (3,)) of the recent frames
        self._track_xyz: list[tuple[int, np.ndarray, np.ndarray]] = []
        self._backwards = 0  # frames in a row in which the person seemed to walk backwards
        # the frames come in reverse time order, their stamps mirrored (the refined start's backward pass,
        # pipeline_refine.py): a person walking forwards then seems to walk backwards (`_check_heading`)
        self.time_reversed = False
        self._face_away = 0  # frames in a row in which the camera saw a face behind the model's back
        self._skin_tone = SkinTone(settings.features.skin_tone_tolerance)  # the person's face chroma, learned
        self._off_tone = 0  # skin blobs of the current frame dropped as not the person's skin tone
        self._tone: tuple[float, float] | None = None  # the skin tone (Cr, Cb) they were checked against
        self._field: FieldOfView | None = None  # the depth sensor's field of view in the current frame
        # the track started on a person cut by the side of the view: initialise again, with the tracked
        # pose among the hypotheses, once the whole person is in view (`_initialise`)
        self._provisional = False
        self._provisional_scale = False  # ... and the body's size came from that partial view

        self._recent_support: list[float] = []  # support of the last good tracked frames (`_support_collapsed`)
        self._checked_ns: int | None = None  # when the track was last checked against a fresh start (`recheck_s`)
        self._good_ns: int | None = None  # stamp of the last frame that fitted (not bad)
        self.searched = 0  # limb chains searched again while tracking (`_search_limbs`), and those replaced
        self.replaced = 0
        self.uncrossed = 0  # crossed legs uncrossed (`_uncross_legs`)
        self.lifted = 0  # shins lifted out of the scan plane where the laser saw through them (`_lift_shins`)
        # frames left lost although a person was found and fitted: too little of the model in the depth view
        self.starts_out_of_view = 0
        self._proportions = ProportionTrials(settings.proportions, body)  # the legs' length (proportions.py)
        self._girth = GirthEstimate(settings.girth, body)  # the limbs' radii (girth.py)
        bg = settings.background
        self._background = StaticBackground(bg.voxel_m, bg.memory_s, bg.min_occupancy, bg.body_margin_m,
                                            bg.hold_near_person)
        self.n_background = 0  # the current frame's free points removed as static background

    @property
    def shape_settled(self) -> bool:
        """The body's sizes will not change again by themselves: the person was found and measured from a whole
        view (not `_provisional_scale`), and the proportion trials and the girth reading have decided (or are
        off). A re-initialisation keeps the sizes from then on (`_initialise` rescales only the first time and
        when a provisional scale sees the whole person). The pipeline re-tracks the frames before this point
        with the settled body (`tracker.refine`, pipeline_refine.py)."""
        return (self._good_poses is not None and not self._provisional_scale and not self._proportions.active
                and not self._girth.active)  # fmt: skip

    def _set_body(self, body: BodyModel) -> None:
        self.body = body
        self.tables: BodyTables = body_tables(body, self.settings)
        self._root = body.limb_names.index(body.root)
        # the upper arms hanging from a parent (the torso): the proportions' shoulder gap
        self._upper_arms = [i for i, n in enumerate(body.limb_names)
                            if n.endswith("upper_arm") and self.tables.parent[i] >= 0]  # fmt: skip
        self._mirror = mirror_limbs(body.limb_names)
        self._samples = surface_samples(self.tables.params)
        self._limb_of = body.limb_index()
        self._feature_of = {n: i for i, n in enumerate(self.tables.features.names)}
        self._chains = {(kind, side): limbs for kind in CHAIN_POSTURES for side, limbs in chains(body, kind).items()}
        self._chain_reach = {k: body.limbs[u].length_m + body.limbs[lo].length_m for k, (u, lo) in self._chains.items()}
        # per side, the hand point's distance along the lower arm, and its reach from the shoulder
        hand_z = self.tables.features.point_limb[2]
        self._hand_along_m = {side: float(hand_z[self._feature_of[f"{side}_hand"]])
                              for (kind, side) in self._chains if kind == "arm" and f"{side}_hand" in self._feature_of}
        self._hand_reach_m = {side: body.limbs[self._chains[("arm", side)][0]].length_m + along
                              for side, along in self._hand_along_m.items()}  # fmt: skip

    # --- one frame ----------------------------------------------------------------------------
    def track(
        self, stamp_ns: int, measurements: Measurements, init: dict[str, np.ndarray] | None = None
    ) -> FrameResult:
        """Estimate the pose at `stamp_ns`; `init` (limb name -> limb2fixed (4, 4)) forces the start.

        A track given up in this frame (the loss monitor's `loss.frames`-th bad frame in a row, the person
        gone, a jump, a collapsed support) looks for the person again in the same frame: a person found at
        once is "reinitialised", not "lost". When that attempt finds nobody it is undone (the tracker's
        state as the first attempt left it), the frame stays lost and the next frames look again."""
        t_start = self.clock()
        tracked = init is None and self._poses is not None and not self._lost
        # the legs' proportions are judged on depth points: no trial in a frame without them (2D only)
        has_points = bool(np.asarray(measurements.points_xyz).size)
        trial = self._proportions.next_ratio(_has_rays(measurements)) if tracked and has_points else None
        before = self._snapshot() if trial is not None else None  # the state before the frame, for the trial
        result = self._track(stamp_ns, measurements, init)
        if before is not None and result.status == "tracking":
            self._try_proportions(trial, before, stamp_ns, measurements, result)
            result.timing.seconds["total"] = self.clock() - t_start
        if result.status == "tracking" and init is None:
            self._proportions.count_tracked()
            if has_points:
                self._read_girth(stamp_ns, measurements, result)
        if not (tracked and result.status == "lost" and has_points):
            return result
        given_up = self._snapshot()
        again = self._track(stamp_ns, measurements, None)
        if again.status == "lost":
            self.__dict__ = given_up
            again = result
        again.timing.seconds["total"] = self.clock() - t_start  # both attempts: the frame's cost
        return again

    def _snapshot(self) -> dict:
        """A copy of the tracker's state to return to (`self.__dict__ = snapshot`); the proportion trials'
        bookkeeping (and its trial bodies) is shared, not copied: an undone attempt keeps what it measured."""
        return copy.deepcopy(self.__dict__, {id(self._proportions): self._proportions})

    def _shoulder_gap(self, result: FrameResult) -> float:
        """`proportions.shoulder_gap_m` of the frame's fit, with the joints of the tracker's current body."""
        t = self.tables
        poses = np.stack([result.limb2fixed[n] for n in self.body.limb_names])
        return shoulder_gap_m(poses, t.joint_in_limb, t.joint_in_parent, t.parent, self._upper_arms)

    def _try_proportions(self, ratio: float, before: dict, stamp_ns: int, measurements: Measurements,
                         result: FrameResult) -> None:  # fmt: skip
        """Track this frame again from where it started (`before`, the tracker's state then) with legs `ratio`
        times as long (tracking/proportions.py), note the residual against `result`'s, and undo that fit;
        once the trials decide, go on with the chosen body (and re-initialise with it)."""
        after, trials = self.__dict__, self._proportions  # `trials` is shared by both states (`_snapshot`)
        limbs = trials.limbs
        self.__dict__ = before
        self._set_body(trials.variant(self.body, ratio, lambda: with_length_ratio(self.body, limbs, ratio)))
        trial = self._track(stamp_ns, measurements, None)
        trial_gap = self._shoulder_gap(trial) if trial.status == "tracking" else np.nan  # the trial body's joints
        self.__dict__ = after
        # the ICP's residual (the matched points' weighted RMS distance); the two-sided fit score of the
        # initialisation (`fit_score`, truncated at 10 cm) told no ratio from another (all within 1 %)
        chosen = trials.record(ratio, trial.residual_m if trial.status == "tracking" else np.inf, result.residual_m,
                               trial_gap, self._shoulder_gap(result), _has_rays(measurements))  # fmt: skip
        if chosen is not None and chosen != 1.0:
            self._set_body(trials.variant(self.body, chosen, lambda: with_length_ratio(self.body, limbs, chosen)))
            self._base_body = with_length_ratio(self._base_body, limbs, chosen)

    def _read_girth(self, stamp_ns: int, measurements: Measurements, result: FrameResult) -> None:
        """Offer a well-fitted frame of a track that sees the whole person to the girth reading (girth.py);
        once it decides on another girth, go on with that body (and re-initialise with it)."""
        if self._provisional or not self._girth.wants(stamp_ns):
            return
        if result.residual_m > _GIRTH_MAX_RESIDUAL_M or result.inlier_ratio < _GIRTH_MIN_INLIERS:
            return
        frame = FitFrame(index=0, limb2fixed=np.stack([result.limb2fixed[n] for n in self.body.limb_names]),
                         body=self.body, points_xyz=np.asarray(measurements.points_xyz, dtype=float).reshape(-1, 3),
                         weights=np.asarray(measurements.point_weights, dtype=float), up=self.up_fixed,
                         floor=self._floor)  # fmt: skip
        decision = self._girth.offer(stamp_ns, frame)
        if decision is not None and decision.ratio != 1.0:
            keep = self.settings.girth.keep_groups
            self._set_body(with_girth(self.body, decision.ratio, keep))
            self._base_body = with_girth(self._base_body, decision.ratio, keep)

    def _track(
        self, stamp_ns: int, measurements: Measurements, init: dict[str, np.ndarray] | None = None
    ) -> FrameResult:
        """One attempt at the frame (`track`)."""
        s = self.settings
        t_start = self.clock()
        # skin blobs that are not the person's skin tone (a print on the shirt) are no face or hand
        as_seen, measurements = measurements, self._keep_skin_tone(measurements)
        points = np.ascontiguousarray(np.asarray(measurements.points_xyz, dtype=float).T)  # (3, N)
        weights = np.asarray(measurements.point_weights, dtype=float)
        initialising = False
        reinit = False
        if not points.shape[1] and init is None and (self._poses is None or self._lost):
            # 2D-only (--sensors camera, docs/tracker.md "Fusion"): the depth camera, not fused, still finds
            # the person and fits a (re)initialisation frame; every other frame sees the rays only
            points = np.ascontiguousarray(np.asarray(measurements.init_points_xyz, dtype=float).reshape(-1, 3).T)
            weights = np.ones(points.shape[1])
        rays_only = not points.shape[1]
        self._field = self._field_of_view(measurements, points)
        if init is not None:
            start = np.stack([np.asarray(init[n], dtype=float) for n in self.body.limb_names])
            initialising = True
            self._history.clear()
            self._checked_ns = int(stamp_ns)
        elif self._poses is None or self._lost or self._stale(int(stamp_ns)):
            after_gap = not self._lost and self._poses is not None  # a frame long after the last: a fresh start
            reinit = self._lost or after_gap
            # a person lost for longer than a gap (gone from the view and back) is a fresh start for the arms
            # too: the last good pose's arms say nothing about them (the waving arm hung down for a second)
            long_lost = bool(self._lost and self._good_ns is not None
                             and int(stamp_ns) - self._good_ns > s.init.max_gap_s * 1e9)  # fmt: skip
            self._history.clear()
            start = self._initialise_depth(points, weights, measurements, after_gap=after_gap, long_lost=long_lost)
            if start is None:
                return self._lost_result(stamp_ns, t_start)
            initialising = True
            self._checked_ns = int(stamp_ns)
        else:
            # without 3D data nothing would correct a wrong prediction: a rays-only frame starts where the last ended
            start = None if rays_only else predict(self._history, stamp_ns, s.prediction.mode, s.prediction.gain,
                                                   s.prediction.max_gap_frames, self._root,
                                                   s.prediction.max_speed_mps, self.tables.parent,
                                                   s.prediction.max_turn_rad_s)  # fmt: skip
            if start is None:
                start = self._poses
            if self._provisional and not rays_only:
                whole = self._initialise_depth(points, weights, measurements, extra=start, whole=True)
                if whole is not None:
                    start, initialising = whole, True
                    self._history.clear()  # or the prediction would extrapolate the correction as a motion
            elif not rays_only and self._recheck_due(int(stamp_ns)):
                again = self._initialise_depth(points, weights, measurements, extra=start, recheck=True)
                if again is not None:
                    start, initialising = again, True
                    self._history.clear()

        if init is not None and points.shape[1]:
            # the floor: the lowest points along up (kept until the next initialisation)
            self._floor, seen = estimate_floor(points.T, self.up_fixed)
            self._floor_contact = self._floor if seen else None
        if self._skin_tone.reference is None and measurements.n_rays:
            # no face seen before: the face where the frame starts (after an initialisation, fitted to the
            # depth) gives the skin tone before the fit's hands can be pulled onto a print on the shirt
            self._skin_tone.observe_face(as_seen, self._face_ray(start, as_seen, shaped=False))
            if self._skin_tone.reference is not None:
                measurements = self._keep_skin_tone(as_seen)
        # the static background leaves the frame's fit only: the initialisation and the fit scores judge a
        # model against the whole view (a wall behind a limb where the person is not is evidence)
        t_background = self.clock()
        depth_fused = self._background.enabled and bool(np.asarray(measurements.points_xyz).size)
        voxels = self._background.voxels(points) if depth_fused else None
        scene = self._background.background_mask(int(stamp_ns), voxels) if depth_fused else None
        self.n_background = 0 if scene is None else int(scene.sum())
        fit_points, fit_weights, fit_measurements = points, weights, measurements
        if self.n_background:
            fit_measurements = without_points(measurements, scene)
            fit_points, fit_weights = np.ascontiguousarray(points[:, ~scene]), weights[~scene]
        s_background = self.clock() - t_background
        if not initialising and self.tables.bend_limits is not None:
            # an elbow bent backwards is carried on by the prediction frame after frame, with the data
            # holding it there (the seen forearm is beyond its closest-point reach); the frame starts
            # with it bent no further back than the limit. Only the start: limited in every ICP step the
            # forearm fights wrongly assigned points, and the fight turns the upper arm and the torso.
            start = start.copy()
            limit_bends(start, self.tables.bend_limits)
        view_points = None
        if s.free_space.weight > 0 and not rays_only and points.shape[1] == measurements.n_points:
            view_points = points[:, _depth_rows(measurements)]  # the whole view, the static background too
        frame, counts, seconds = self.prepare_frame(fit_points, fit_weights, fit_measurements, start, view_points)

        step_settings = self._init_settings if initialising else (self._rays_settings if rays_only else s)
        result = run_icp(start, frame, self.tables, step_settings,
                         s.icp.init_steps if initialising else s.icp.max_steps, self.clock)  # fmt: skip
        poses = result.limb2fixed
        support = self._support(points, poses, scene)
        in_view = 1.0 if self.last_fit is None else self.last_fit.in_view
        bad = frame_is_bad(s.loss, counts[0], result.inlier_ratio, result.residual_m, support, in_view)
        if rays_only:  # 2D-only: lost when no feature could be associated
            bad = result.n_rays == 0
        status = self._update_status(bad, initialising, reinit)
        if status == "tracking" and not initialising and (
            self._person_gone(counts[0], points.shape[1])
            or self._implausible_jump(int(stamp_ns), poses)
            or self._support_collapsed(support, counts[0])
            or (self._support_dropped(support)
                and self._support_collapsed(self._start_support(points, start, scene), counts[0],
                                            _START_COLLAPSE_RATIO))
        ):
            # no person moves like that between two frames, and a person does not vanish from under a model
            # that fitted well a frame ago: the person jumped in the data or the model was carried off; lose
            # the track at once and find the person again
            status, bad = "lost", True
            self._lost = True
            self._history.clear()
        t_search = self.clock()
        if status == "tracking" and not initialising and not rays_only:
            searched = self._search_limbs(poses, fit_points, fit_weights, fit_measurements, points, scene)
            if searched is not poses:
                poses = searched
                support = self._support(points, poses, scene)
        if status == "tracking" and not initialising and not rays_only:
            uncrossed = self._uncross_legs(poses, fit_points, fit_weights, fit_measurements, points, scene)
            if uncrossed is not poses:
                poses = uncrossed
                support = self._support(points, poses, scene)
        s_search = self.clock() - t_search
        if status == "tracking" and s.laser_legs.lift_rad > 0 and not rays_only:
            poses = self._lift_shins(poses, measurements)
        if status == "lost" or initialising:
            self._recent_support.clear()
            # a jump or a re-found person is no walk: the heading check starts its window afresh
            self._track_xyz.clear()
            self._backwards = 0
            self._face_away = 0
        elif not bad:
            self._recent_support = [*self._recent_support[-(_HISTORY - 1) :], support]
        if not bad:
            self._good_poses = poses
            self._good_ns = int(stamp_ns)
            if not self._provisional:
                self._trusted_poses = poses
        if status == "tracking" and not rays_only:  # (a 2D-only track's root drifts: no heading from it)
            poses = self._check_heading(int(stamp_ns), poses)
        if status == "tracking" and not initialising:
            poses = self._check_face(poses, measurements)
        if status != "lost":
            self._history = [*self._history[-(_HISTORY - 1) :], (int(stamp_ns), poses)]
        if status == "tracking" and not bad and depth_fused:
            # the scene teaches where the person is not (the relabelling above moved no surface)
            t_learn = self.clock()
            away = ~body_box_mask(points, poses, self.tables.params, self._background.body_margin_m)
            self._background.learn(int(stamp_ns), voxels, away)
            s_background += self.clock() - t_learn
        if not bad:  # the blob where the fitted face is teaches the person's skin tone (all blobs, as seen)
            self._skin_tone.observe_face(as_seen, self._face_ray(poses, as_seen, shaped=False))
        self._poses = poses
        seconds.update(result.seconds)
        seconds["limb_search"] = s_search
        seconds["background"] = s_background
        seconds["total"] = self.clock() - t_start
        timing = FrameTiming(
            n_after_body_box=counts[0],
            n_after_limb_boxes=counts[1],
            n_after_downsampling=counts[2],
            n_correspondences=result.n_correspondences,
            seconds=seconds,
            n_background=self.n_background,
        )
        return self._result(stamp_ns, status, result, poses, timing)

    def prepare_frame(
        self, points: np.ndarray, weights: np.ndarray, measurements: Measurements, start: np.ndarray,
        view_points: np.ndarray | None = None,
    ) -> tuple[FrameInputs, tuple[int, int, int], dict[str, float]]:
        """Steps 1-3 at the start poses (L, 4, 4): body box, limb boxes, downsampling.

        `points` (3, N) fixed frame, `weights` (N,). Returns what the ICP loop matches, the counts after
        each filter (body box, limb boxes, downsampling) and the seconds of each stage. With `view_points`
        (3, M), all of the depth sensor's points of the frame, the frame also holds the free space
        (free_space.py), the person being the depth points in the body box.
        """
        s = self.settings
        t0 = self.clock()
        in_body = self._in_body_box(points, start)
        pts = points[:, in_body]
        w = weights[in_body]
        t1 = self.clock()
        li, pi, dist = candidate_pairs(pts, start, self.tables.params, s.limb_boxes.enlargement_m)
        if measurements.sensor_limbs and pi.size:  # e.g. laser points: lower legs only (features.py)
            ok = sensor_limb_rows(measurements.sensor_names, measurements.sensor_limbs, self.body.limb_names,
                                  np.asarray(measurements.point_sensor)[in_body][pi], li)  # fmt: skip
            if ok is not None:
                li, pi, dist = li[ok], pi[ok], dist[ok]
        groups = PointGroups(pi)
        n_assigned = int(resolve_overlap(dist, li, groups, s.limb_boxes.overlap_policy, self.tables.adjacency,
                                         s.limb_boxes.share_margin_m).sum())  # fmt: skip
        t2 = self.clock()
        # downsample points per "home" limb (the nearest at the start pose), then keep every candidate row of
        # the kept points within candidate_margin_m of its nearest: the policy re-decides among them in each
        # ICP step
        home = groups.nearest_limb(dist, li)[groups.order][groups.starts]
        point_of_group = pi[groups.order][groups.starts]
        by_home = np.argsort(home, kind="stable")
        ds = s.downsampling
        kept = downsample(home[by_home], self.tables.n_limbs, ds.factor, ds.min_points_per_limb, ds.max_points_per_limb)
        kept_point = np.zeros(pts.shape[1], dtype=bool)
        kept_point[point_of_group[by_home[kept]]] = True
        near = dist <= groups.group_min(dist) + s.limb_boxes.candidate_margin_m
        rows = kept_point[pi] & near
        frame = self._frame_inputs(pts[:, pi[rows]], li[rows], w[pi[rows]], pi[rows], measurements)
        if self.settings.laser_legs.weight > 0 and measurements.laser_plane_xyz is not None:
            frame = replace(frame, leg_sections=self._leg_sections(pts, measurements, in_body, start),
                            laser_plane=np.asarray(measurements.laser_plane_xyz, dtype=float))  # fmt: skip
        sensor_at = measurements.viewpoint_xyz if measurements.viewpoint_xyz is not None else frame.viewpoint
        if view_points is not None and sensor_at is not None:
            person = pts[:, _depth_rows(measurements)[in_body]] if measurements.n_points == points.shape[1] else pts
            view = LineOfSight.build(np.asarray(sensor_at, float), self.up_fixed, view_points, person,
                                     np.deg2rad(self.settings.free_space.cell_deg))
            frame = replace(frame, free_space=view)
        t3 = self.clock()
        counts = (int(in_body.sum()), n_assigned, int(kept.sum()))
        return frame, counts, {"body_box": t1 - t0, "limb_boxes": t2 - t1, "downsampling": t3 - t2}

    # --- initialisation -----------------------------------------------------------------------
    def _initialise_depth(self, points: np.ndarray, weights: np.ndarray, measurements: Measurements,
                          extra: np.ndarray | None = None, whole: bool = False,
                          after_gap: bool = False, recheck: bool = False, long_lost: bool = False) -> np.ndarray | None:
        """`_initialise` on the depth camera's points only (a laser's single line of points does not find
        a person, features.py)."""
        init_m = depth_only(measurements)
        if init_m is measurements:
            return self._initialise(points, weights, measurements, extra, whole, after_gap, recheck, long_lost)
        return self._initialise(np.ascontiguousarray(init_m.points_xyz.T), init_m.point_weights, init_m, extra, whole,
                                after_gap, recheck, long_lost)  # fmt: skip

    def _initialise(self, points: np.ndarray, weights: np.ndarray, measurements: Measurements,
                    extra: np.ndarray | None = None, whole: bool = False,
                    after_gap: bool = False, recheck: bool = False, long_lost: bool = False) -> np.ndarray | None:
        """Start poses (L, 4, 4) for a first or re-initialised frame, or None when no person is found.

        The person's cluster gets the rest model at every heading hypothesis, each fitted by a few ICP
        steps and scored by `fit_quality.fit_score` (points -> model and the model's visible surface ->
        view); the best one starts the frame's `init_steps`. The first initialisation scales the body to
        the person's height; a re-initialisation keeps the body, prefers the cluster nearest to where the
        person was, and adds two hypotheses: the last good pose moved onto the cluster (a person who
        jumped or came back usually still stands the same way) and the last heading. A cluster cut by the
        side of the view is a start only with `init.at_view_edge` (the person walking into the view): the
        track is then provisional, and the first frame that sees the whole person initialises again
        (`whole`), the tracked pose `extra` (L, 4, 4) among the hypotheses, the body rescaled if its size
        came from the partial view. A best fit scoring worse than `init.max_score_m` is no start: the
        frame is lost and the next one tries again. A `recheck` (`init.recheck_s`) returns None, changing
        nothing, unless a fresh start beats the tracked pose `extra` by `_RECHECK_MARGIN`; the winner gets
        the tracked arms (`_with_arms_of`).

        Then the colour camera's face blob may turn the fit around (`_faces_away`), and each arm may be
        re-started from typical postures (`_arm_postures`; `init.arm_hypotheses`: by default only when
        `after_gap`, a frame more than `init.max_gap_s` after the last one, on a re-initialisation after a
        loss longer than that (`long_lost`), and on the `whole` look).
        """
        s = self.settings
        first = self._good_poses is None
        last_root = None if first else self._good_poses[self._root]
        if first:
            people = find_people(points.T, self.up_fixed, s.init, None, self._field, most=_FIRST_CANDIDATES)
            person = self._likeliest_person(people, points, weights, measurements)
        else:
            person = find_person(points.T, self.up_fixed, s.init, last_root[:3, 3], self._field)
        if person is None or (person.at_view_edge and (whole or recheck or not s.init.at_view_edge)):
            return None
        rescale = first or (whole and self._provisional_scale)
        kept_floor = (self._floor, self._floor_contact)  # (a recheck that keeps the track keeps its floor)
        self._floor = person.floor
        self._floor_contact = person.floor if person.floor_seen else None
        body = self._base_body if rescale else self.body
        placement = place_body(body, person.points_xyz, person.floor, self.up_fixed, s.init,
                               floor_seen=person.floor_seen, scale=rescale, top=person.top,
                               top_cut=person.top_cut)  # fmt: skip
        self._set_body(placement.body)
        yaws = list(heading_hypotheses(s.init))
        starts = [self._upright_start(person, yaw) for yaw in yaws]
        ref = 0.0  # prefer facing the sensor, or the last heading
        if not first:
            # the heading of a provisional track (started on part of the person) is a guess: prefer the last
            # one of a track that saw the whole person
            heading_of = self._trusted_poses if self._provisional and self._trusted_poses is not None else None
            ref = self._yaw_of(last_root if heading_of is None else heading_of[self._root], placement.body2fixed)
            if len(yaws) > 1:
                starts.append(self._upright_start(person, ref))
            n_rest = len(starts)
            # the last good pose, and the last one of a track that saw the whole person, moved onto the cluster
            for good in {id(p): p for p in (self._good_poses, self._trusted_poses) if p is not None}.values():
                moved = good.copy()
                shift = placement.body2fixed[:3, 3] - good[self._root, :3, 3]
                moved[:, :3, 3] += shift - (shift @ self.up_fixed) * self.up_fixed
                starts.append(moved)
        if first:
            n_rest = len(starts)  # the rest-pose hypotheses; those after them carry a tracked posture
        i_extra = len(starts)
        if extra is not None:
            starts.append(extra)
        B = horizontal_basis(self.up_fixed)
        cluster = _scoring_cluster(person)
        view = ViewGrid(points, B)
        fitted, scores = [], []

        steps = s.init.hypothesis_steps

        def try_starts(candidates: list[np.ndarray]) -> None:
            for start in candidates:
                fit, score = self._fit_hypothesis(start, points, weights, measurements, cluster, view, steps,
                                                  self._init_settings)  # fmt: skip
                fitted.append(fit)
                scores.append(score)

        try_starts(starts)
        n_upright = len(fitted)
        if s.init.bow_hypotheses_deg:
            # a standing model does not find a person who is bowing (the torso would have to turn through
            # tens of degrees against the legs within a few steps): the two best headings again, bowed
            order = np.argsort([sc.total_m for sc in scores])[:2]
            headings = [self._yaw_of(fitted[i][self._root], placement.body2fixed) for i in order]
            try_starts(self._bowed_starts(person, headings, s.init.bow_hypotheses_deg))
        # Depth alone hardly tells a person's front from their back (the fits of yaw and yaw + 180 degrees
        # score within a millimetre): among the near-best fits take the one facing the sensor the most, or
        # on a re-initialisation the one closest to the last track's heading. Walking then settles the
        # rest (`_check_heading`).
        total = np.array([sc.total_m for sc in scores])
        # a bowed fit must explain the view clearly better than the upright ones: on a partial view (a person
        # walking in at the side) a bowed model fits the few points about as well
        total[n_upright:] *= 1.0 + _BOW_MARGIN
        near_best = np.flatnonzero(total <= total.min() * (1.0 + _HEADING_TIE))
        # a tracked posture (the last good pose moved, the provisional track) agrees with the last heading by
        # construction: it wins the tie only when it is the best fit, else an arm it had wrong stays wrong
        best_i = int(np.argmin(total))
        near_best = np.array([i for i in near_best if i < n_rest or i == best_i], dtype=np.intp)
        agree = [np.cos(self._yaw_of(fitted[i][self._root], placement.body2fixed) - ref) for i in near_best]
        best = int(near_best[int(np.argmax(agree))])
        if recheck and (best == i_extra or total[best] > total[i_extra] * (1.0 - _RECHECK_MARGIN)):
            self._floor, self._floor_contact = kept_floor
            return None  # the track explains the data as well as any fresh start: keep it
        if recheck:
            # the fresh start's arms hang down: keep the tracked arms on its trunk (the hand and face rays
            # placed them, where the depth of a thin arm alone hardly shows them; a waving arm dropped by
            # a recheck was not found again)
            # ... unless they explain the view clearly worse than its own: arms that the limb search fitted
            # to a person the trunk was far from (a model sunk 35 cm) are no help to the fresh start
            carried = self._with_arms_of(fitted[best], extra)
            carried_score = self._score(cluster, view, carried)
            if carried_score.total_m <= scores[best].total_m * (1.0 + _POSTURE_MARGIN):
                fitted[best], scores[best] = carried, carried_score
        # the face decides front / back only where nothing else does: a re-initialisation after a loss has
        # the last heading (and walking its direction), and the skin of a neck or an ear seen past a head
        # turned away lies where a face would (the walking jump of tests/accuracy/test_recovery.py)
        poses, score = fitted[best], scores[best]
        if (first or after_gap) and self._faces_away(poses, measurements):
            poses = turn_around(poses, self._mirror)
        arms = s.init.arm_hypotheses
        # (and when a provisional track first sees the whole person: its arms were fitted to part of them)
        if (arms == "always" and not self._lost) or (arms != "never" and (after_gap or whole or long_lost)):
            # (the arms of a provisional track were fitted to part of the person: no benefit of the doubt)
            poses, score = self._arm_postures(poses, score, points, weights, measurements, cluster, view,
                                              0.0 if whole else _POSTURE_MARGIN)  # fmt: skip
        self.init_score = score
        start_in_view = s.loss.min_in_view if s.init.min_in_view is None else s.init.min_in_view
        if score.total_m > s.init.max_score_m or score.support < s.loss.min_support:
            return None
        if score.in_view < start_in_view:
            if not (whole or recheck):  # the frame stays lost for it: the run's report says why
                self.starts_out_of_view += 1
            return None
        self._provisional = person.at_view_edge
        self._provisional_scale = person.at_view_edge and rescale
        return poses

    def _likeliest_person(self, people: list[Person], points: np.ndarray, weights: np.ndarray,
                          measurements: Measurements) -> Person | None:
        """Of the person-sized clusters `people` (largest first), the largest, unless the standing body fits
        it poorly (`_PLAIN_START_M`) and another clearly better (`_OTHER_CLUSTER_MARGIN`): the body placed
        upright on each, facing the sensor and away from it, fitted by `init.hypothesis_steps` ICP steps and
        scored (`_score`, against that cluster).

        A first start has no last position to go by, and the largest cluster is not always the person:
        from a ToF 0.95 m up and tilted 12 degrees down, a person 2.8 m away loses the head from the view,
        and a bookshelf behind them (4135 points against 1940) was tracked instead, 2.9 m off in every
        frame; the body scored 0.093 m on the shelf, 0.034 on the person. Only a poor fit looks further,
        and only a clearly better one no farther from the sensor wins: a sparse, noisy cluster far away
        can score better than a person seen close and cut by the view (bow-A of the matrix, 2 m: 0.058 m
        on the person, 0.043 on something 5.6 m away, where the ToF's range noise is 5 cm; cmu_walk_across-B,
        the person walking in at the side of the view 2 m away, was started on a cluster 5.2 m away)."""
        if not people:
            return None
        s = self.settings
        view = ViewGrid(points, horizontal_basis(self.up_fixed))

        def fits(person: Person) -> float:
            cluster = _scoring_cluster(person)
            return min(self._fit_hypothesis(self._upright_start(person, yaw), points, weights, measurements, cluster,
                                            view, s.init.hypothesis_steps, self._init_settings)[1].total_m
                       for yaw in (0.0, np.pi))  # fmt: skip

        if len(people) < 2:
            return people[0]
        largest_m = fits(people[0])
        if largest_m <= _PLAIN_START_M:
            return people[0]
        # only clusters no farther from the sensor than the largest: a far cluster's few, noisy points fit
        # a standing body deceptively well (the score is truncated at init.score_tau_m)
        sensor = np.zeros(3) if measurements.viewpoint_xyz is None else np.asarray(measurements.viewpoint_xyz, float)
        reach = [float(np.linalg.norm(np.median(p.points_xyz, axis=0) - sensor)) for p in people]
        others = [(fits(p), k) for k, p in enumerate(people[1:], start=1) if reach[k] <= reach[0]]
        if not others:
            return people[0]
        best_m, best = min(others)
        return people[best] if best_m < largest_m * (1.0 - _OTHER_CLUSTER_MARGIN) else people[0]

    def _upright_start(self, person: Person, yaw_rad: float) -> np.ndarray:
        """The current body standing on the cluster of `person` at heading `yaw_rad`, unscaled: (L, 4, 4)."""
        return place_body(self.body, person.points_xyz, person.floor, self.up_fixed, self.settings.init,
                          yaw_rad=yaw_rad, floor_seen=person.floor_seen, scale=False, top=person.top).limb2fixed

    def _keep_skin_tone(self, measurements: Measurements) -> Measurements:
        """`measurements` without the skin candidates off the person's skin tone (`SkinTone.keep`); notes the
        tone they were checked against and how many were dropped, for the frame's result."""
        tone = self._skin_tone.reference
        self._tone = None if tone is None else (float(tone[0]), float(tone[1]))
        kept = self._skin_tone.keep(measurements)
        self._off_tone = measurements.n_rays - kept.n_rays
        return kept

    def _face_ray(self, poses: np.ndarray, measurements: Measurements, shaped: bool = True) -> int | None:
        """The index of the ray whose blob is the face the colour camera sees where the head of `poses`
        (L, 4, 4) is (`heading.face_ray`, gate `init.face_gate_m`), or None. `shaped` False: any skin blob
        there, without the checks of its top edge (a nape, an ear or a partly detected face is skin too)."""
        gate = self.settings.init.face_gate_m
        face = self.body.features.get("face")
        if gate <= 0 or face is None or not measurements.ray_features:
            return None
        T = poses[self._limb_of[face.limb]]
        skull = self.body.hanim_joints.get("skullbase")
        skull_xyz = None if skull is None else skull.at(poses[self._limb_of[skull.limb]])
        face_xyz = face.at(T)
        crown = None
        if shaped:  # the top of the head where the depth sees it (none in 2D only)
            points = np.asarray(measurements.points_xyz, dtype=float).reshape(-1, 3).T
            crown = crown_height(points, face_xyz, self.up_fixed)
        return face_ray(face_xyz, np.asarray(measurements.ray_origins_xyz, dtype=float).reshape(-1, 3),
                        np.asarray(measurements.ray_directions_xyz, dtype=float).reshape(-1, 3),
                        tuple(measurements.ray_features), measurements.ray_ranges_m, gate,
                        float(measurements.range_tolerance_m), head_up=T[:3, 2] if shaped else None,
                        head_length_m=self.body.limb(face.limb).length_m,
                        tops=measurements.ray_top_directions_xyz, skullbase_xyz=skull_xyz, crown_m=crown,
                        up=self.up_fixed)  # fmt: skip

    def _faces_away(self, poses: np.ndarray, measurements: Measurements, cosine: float = _FACE_AWAY_COSINE) -> bool:
        """The colour camera sees a face where the head of `poses` (L, 4, 4) is, but the model's front faces
        away from that camera (depth alone hardly tells front from back)."""
        ray = self._face_ray(poses, measurements)
        if ray is None:
            return False
        face = self.body.features["face"]
        face_xyz = face.at(poses[self._limb_of[face.limb]])
        origin = np.asarray(measurements.ray_origins_xyz, dtype=float).reshape(-1, 3)[ray]
        up = self.up_fixed
        to_camera = origin - face_xyz
        to_camera -= (to_camera @ up) * up
        fwd = self._forward(poses)
        # a face seen in profile is skin-coloured too: only a model clearly facing away is turned around
        return bool(fwd @ to_camera < cosine * max(np.linalg.norm(to_camera), 1e-9))

    def _arm_postures(self, poses, score, points, weights, measurements, cluster, view, margin=_POSTURE_MARGIN):
        """Each side's arm started from every posture of `ARM_POSTURES` (the other side as fitted so far),
        fitted by `init.hypothesis_steps` ICP steps (depth only: `without_rays`) and scored like the
        headings. The fit so far or the arm hanging down, whichever scores better, is kept unless another
        posture scores `margin` (`_POSTURE_MARGIN`) better: a forearm held in front of the torso explains a view of
        the torso almost as well as one hanging by it, and the depth has to say clearly that the arm is
        elsewhere. Returns (poses (L, 4, 4), its FitScore)."""
        s = self.settings
        measurements = without_rays(measurements)
        for side in arm_sides(self.body):
            fits = [(poses, score)]
            for name in ARM_POSTURES:
                start = pose_arm(self.body, poses, side, name)
                fits.append(self._fit_hypothesis(start, points, weights, measurements, cluster, view,
                                                 s.init.hypothesis_steps, self._init_settings))  # fmt: skip
            conservative = [fits[0]] + [f for f, n in zip(fits[1:], ARM_POSTURES) if n == "down"]
            plain = min(conservative, key=lambda f: f[1].total_m)
            best = min(fits, key=lambda f: f[1].total_m)
            poses, score = best if best[1].total_m < plain[1].total_m * (1.0 - margin) else plain
        return poses, score

    def _search_limbs(self, poses: np.ndarray, points: np.ndarray, weights: np.ndarray, measurements: Measurements,
                      view_points: np.ndarray, background: np.ndarray | None) -> np.ndarray:
        """Find an arm or a leg that the frame's ICP left behind (`limb_search.py`): each chain with at
        least `search.min_unexplained` unexplained points of the person within its reach is started from
        every posture of its kind (`CHAIN_POSTURES`), each fitted by `search.steps` ICP steps and scored
        like the initialisation's hypotheses (`fit_score`; only the `search.candidates` best as they stand
        are fitted); the best replaces the fitted poses (L, 4, 4) when it scores `search.margin` (relative)
        better. In the first frame after a (re)initialisation, with `_SHIFT_FACTOR` times as many unexplained
        points, the whole body is also tried moved toward them. Points (3, N) and weights (N,) fixed frame:
        the frame's without its static background, which is neither to be explained nor fitted; the view
        is `view_points` (3, M), all of the frame's, with `background` (M,) bool marking the static ones
        (None: no map; `ViewGrid`): the wall seen through a limb is evidence, and a limb laid onto a shelf beside the
        person explains nothing (the walker passing a shelf at 4.5 m had an arm, then a leg, moved onto it)."""
        s = self.settings
        ss = s.search
        if ss.min_unexplained <= 0:
            return poses
        cluster, stride = self._search_cluster(points, poses)
        tau = s.init.score_tau_m
        unexplained = unexplained_points(cluster, poses, self.tables.params, tau)
        todo = chains_to_search(unexplained, poses, self._chains, self._chain_reach, ss.min_unexplained,
                                float(stride))  # fmt: skip
        # ... and each arm within reach of a skin blob that neither the face nor a hand holds (a waving hand
        # the arm lost: at 4 m its forearm gives a handful of depth points, its blob is plain in colour)
        free = self._free_hand_targets(poses, measurements) if ss.free_blobs else {}
        todo += [("arm", side) for side in free if ("arm", side) in self._chains and ("arm", side) not in todo]
        if not todo:
            return poses
        view = ViewGrid(view_points, horizontal_basis(self.up_fixed), background)
        score = self._score(cluster, view, poses)
        self.searched += len(todo)

        def fitted(start: np.ndarray):
            return self._fit_hypothesis(start, points, weights, measurements, cluster, view, ss.steps)

        if len(self._history) < 2 and unexplained.shape[1] * stride >= ss.min_unexplained * _SHIFT_FACTOR:
            # the whole person beside the model (a step faster than the ICP follows, right after a
            # (re)initialisation with no velocity to predict): the body moved toward what it left unexplained
            for start in self._shifted_toward(poses, unexplained):
                fit, fit_s = fitted(start)
                if fit_s.total_m < score.total_m * (1.0 - ss.margin):
                    poses, score = fit, fit_s
                    self.replaced += 1
        for kind, side in todo:
            starts = [pose_chain(self.body, poses, kind, side, name) for name in CHAIN_POSTURES[kind]]
            # ... and the `keep_bend` postures' upper limbs with the tracked bend below them: the postures
            # bend a knee one way each, and a march's thigh rises faster than the ICP follows (20 cm a
            # frame) while the shank the ICP did follow stays folded back behind it
            bent = [pose_chain_bend_kept(self.body, poses, kind, side, name, _KEPT_BEND_MIN_RAD)
                    for name in CHAIN_POSTURES[kind] if name in ss.keep_bend]  # fmt: skip
            starts += [b for b in bent if b is not None]
            if 0 < ss.candidates < len(starts):
                # only the postures that explain the view best as they stand are fitted (a fit costs
                # `steps` ICP steps of the whole body, a score about a millisecond)
                raw = [self._score(cluster, view, p).total_m for p in starts]
                starts = [starts[i] for i in np.argsort(raw)[: ss.candidates]]
            if kind == "arm":  # the arm reaching for each free skin blob within its reach (elbow hanging)
                upper, _ = self._chains[(kind, side)]
                upper_m, along_m = self.body.limbs[upper].length_m, self._hand_along_m.get(side, 0.0)
                starts += [pose_chain_along(self.body, poses, kind, side,
                                            *reach_directions(poses[upper, :3, 3], target, upper_m, along_m,
                                                              -self.up_fixed))
                           for target in free.get(side, [])]  # fmt: skip
            # an arm's hand held by a 2D feature ray (its skin blob within features.gate_m) is worth more than
            # the depth says: at 4 m a raised forearm gives a handful of points, and the arm hanging by the
            # torso explains the view about as well
            hand = f"{side}_hand" if ss.free_blobs and kind == "arm" and measurements.n_rays else None
            held_now = hand is not None and hand in self._held_features(poses, measurements)
            fits = [fitted(start) for start in starts]
            holds = [hand is not None and hand in self._held_features(f, measurements) for f, _ in fits]
            if held_now:  # never let go of the hand's ray
                fits = [f for f, h in zip(fits, holds) if h]
            elif any(holds):  # a posture that reaches the hand's ray: those only, with a benefit of the doubt
                fits = [f for f, h in zip(fits, holds) if h]
            if not fits:
                continue
            best, best_score = min(fits, key=lambda f: f[1].total_m)
            margin = -_HAND_MARGIN if (hand is not None and not held_now and any(holds)) else ss.margin
            if best_score.total_m < score.total_m * (1.0 - margin):
                poses, score = best, best_score
                self.replaced += 1
        return poses

    def _search_cluster(self, points: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, int]:
        """The person's points (3, N) in the body box at the poses (L, 4, 4), evenly strided down to about
        `_SEARCH_CLUSTER_POINTS` for scoring hypotheses, and the stride (each kept point stands for that many)."""
        near = points[:, self._in_body_box(points, poses)]
        stride = max(1, near.shape[1] // _SEARCH_CLUSTER_POINTS)
        return np.ascontiguousarray(near[:, ::stride]), stride

    def _crossed_legs(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The knees and ankles (2, 3) of the left and the right leg (the lower legs' two ends), fixed
        frame, when both the knees and the ankles lie the wrong way round across the body (the left one
        `search.uncross_m` or more to the right of the right one, along the trunk's left axis); else None
        (also with `search.uncross_m` 0)."""
        gap = self.settings.search.uncross_m
        legs = [self._chains.get(("leg", side)) for side in ("l", "r")]
        if gap <= 0 or None in legs:
            return None
        lengths = self.tables.params[:, 4]
        left_axis = (poses[self._root] @ np.linalg.inv(self.body.rest_limb2body()[self.body.root]))[:3, 1]
        knees = np.array([poses[low, :3, 3] for _, low in legs])
        ankles = np.array([poses[low, :3, 3] + lengths[low] * poses[low, :3, 2] for _, low in legs])
        if (knees[0] - knees[1]) @ left_axis > -gap or (ankles[0] - ankles[1]) @ left_axis > -gap:
            return None
        return knees, ankles

    def _uncross_legs(self, poses: np.ndarray, points: np.ndarray, weights: np.ndarray, measurements: Measurements,
                      view_points: np.ndarray, background: np.ndarray | None) -> np.ndarray:
        """Legs fitted crossed (`_crossed_legs`) are each swung onto the other's knee and ankle, fitted by
        `search.steps` ICP steps and scored (`fit_score`, as `_search_limbs`); the uncrossed fit replaces the
        poses (L, 4, 4) unless it scores `search.uncross_margin` (relative) worse."""
        crossed = self._crossed_legs(poses)
        if crossed is None:
            return poses
        knees, ankles = crossed
        start = poses
        lengths = self.tables.params[:, 4]
        for side, other in (("l", 1), ("r", 0)):
            upper, _ = self._chains[("leg", side)]
            hip = poses[upper, :3, 3]
            u = knees[other] - hip
            u /= max(float(np.linalg.norm(u)), 1e-9)
            f = ankles[other] - (hip + lengths[upper] * u)
            f /= max(float(np.linalg.norm(f)), 1e-9)
            start = pose_chain_along(self.body, start, "leg", side, u, f)
        cluster, _ = self._search_cluster(points, poses)
        view = ViewGrid(view_points, horizontal_basis(self.up_fixed), background)
        score = self._score(cluster, view, poses)
        ss = self.settings.search
        fit, fit_score = self._fit_hypothesis(start, points, weights, measurements, cluster, view, ss.steps)
        if fit_score.total_m > score.total_m * (1.0 + ss.uncross_margin):
            return poses
        self.uncrossed += 1
        return fit

    def _free_hand_targets(self, poses: np.ndarray, measurements: Measurements) -> dict[str, list[np.ndarray]]:
        """Side -> the 3D points (3,) of the skin blobs (a "skin" ray with a measured range) that no feature
        holds at the poses (L, 4, 4), within reach of that side's shoulder (upper arm plus the hand point's
        distance along the lower arm), not at the face (`_FACE_CLEAR_M` from the face point), for each arm
        whose hand no ray holds."""
        m = measurements
        if not m.n_rays or m.ray_ranges_m is None:
            return {}
        ref, kept, feat = self._associated_rays(poses, m)
        held = {self.tables.features.names[int(f)] for f in feat}
        origins = np.asarray(m.ray_origins_xyz, dtype=float).reshape(-1, 3)
        dirs = np.asarray(m.ray_directions_xyz, dtype=float).reshape(-1, 3)
        ranges = np.asarray(m.ray_ranges_m, dtype=float)
        taken = set(kept.tolist())
        free = [i for i, f in enumerate(m.ray_features) if f == "skin" and i not in taken and np.isfinite(ranges[i])]
        face = self._feature_of.get("face")
        head = None if face is None else int(self.tables.features.limb[face])
        out: dict[str, list[np.ndarray]] = {}
        for side, reach in self._hand_reach_m.items():
            if f"{side}_hand" in held or ("arm", side) not in self._chains:
                continue
            shoulder = poses[self._chains[("arm", side)][0], :3, 3]
            # the neck and shoulders as this arm sees them: the head and the other upper arms (the trunk's top
            # is tested on its own)
            upper_arms = [u for (kind, sd), (u, _) in self._chains.items() if kind == "arm" and sd != side]
            neck = ([] if head is None else [head]) + upper_arms
            for i in free:
                p = origins[i] + ranges[i] * dirs[i]
                if face is not None and np.linalg.norm(p - ref[face]) < _FACE_CLEAR_M:
                    continue
                if np.linalg.norm(p - shoulder) > reach:
                    continue
                if self._on_shoulders(p, poses, neck):
                    continue
                out.setdefault(side, []).append(p)
        return out

    def _on_shoulders(self, point: np.ndarray, poses: np.ndarray, neck: list[int]) -> bool:
        """The point (3,) lies within `_BODY_CLEAR_M` of the limbs `neck` or of the trunk's top `_SHOULDER_TOP`
        (by its length) at the poses (L, 4, 4)."""
        params = self.tables.params
        root = poses[self._root]
        height = float((point - root[:3, 3]) @ root[:3, 2])  # along the trunk, from its bottom
        limbs = neck + ([self._root] if height >= (1.0 - _SHOULDER_TOP) * params[self._root, 4] else [])
        return bool(limbs) and bool(surface_distances(point, poses[limbs], params[limbs]).min() < _BODY_CLEAR_M)

    def _held_features(self, poses: np.ndarray, measurements: Measurements) -> set[str]:
        """The model features (face, hands) that a 2D feature ray is associated with at the poses (L, 4, 4)."""
        if not measurements.n_rays:
            return set()
        _, _, feat = self._associated_rays(poses, measurements)
        return {self.tables.features.names[int(f)] for f in feat}

    def _associated_rays(self, poses: np.ndarray, m: Measurements) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The feature table's reference points (F, 3) at the poses (L, 4, 4), and the rays of `m` associated
        with them as the ICP associates them (`features.associate_rays`): (ref, ray indices, feature indices)."""
        table = self.tables.features
        T = poses[table.limb]
        ref = np.einsum("fij,jf->fi", T[:, :3, :3], table.point_limb) + T[:, :3, 3]  # (F, 3)
        ranges = None if m.ray_ranges_m is None else np.asarray(m.ray_ranges_m, dtype=float)
        kept, feat, _ = associate_rays(table, ref, np.asarray(m.ray_origins_xyz, dtype=float).reshape(-1, 3),
                                       np.asarray(m.ray_directions_xyz, dtype=float).reshape(-1, 3),
                                       tuple(m.ray_features), np.asarray(m.ray_weights, dtype=float),
                                       self.settings.features.gate_m, ranges, float(m.range_tolerance_m))  # fmt: skip
        return ref, kept, feat

    def _shifted_toward(self, poses: np.ndarray, unexplained: np.ndarray) -> list[np.ndarray]:
        """The poses (L, 4, 4) moved horizontally half and all of the way from the root toward the centroid
        of the unexplained points (3, U), by at most `_MAX_SHIFT_M`; none when the centroid is over the root."""
        up = self.up_fixed
        shift = unexplained.mean(axis=1) - poses[self._root, :3, 3]
        shift -= (shift @ up) * up
        norm = float(np.linalg.norm(shift))
        if norm <= 1e-3:
            return []
        shift *= min(norm, _MAX_SHIFT_M) / norm
        out = []
        for f in (0.5, 1.0):
            moved = poses.copy()
            moved[:, :3, 3] += f * shift
            out.append(moved)
        return out

    def _forward(self, poses: np.ndarray) -> np.ndarray:
        """(3,) the root limb's forward axis, horizontal, unit."""
        up = self.up_fixed
        rest = self.body.rest_limb2body()[self.body.root]
        fwd = (poses[self._root] @ np.linalg.inv(rest))[:3, 0]
        fwd = fwd - (fwd @ up) * up
        return fwd / max(np.linalg.norm(fwd), 1e-9)

    def _stale(self, stamp_ns: int) -> bool:
        """The last tracked frame is more than `init.max_gap_s` ago: its pose says nothing about this one."""
        gap = self.settings.init.max_gap_s
        if gap <= 0 or not self._history:
            return False
        dt = (stamp_ns - self._history[-1][0]) * 1e-9
        return dt > gap

    def _bowed_starts(self, person: Person, headings: list[float], pitches_deg: tuple[float, ...]) -> list[np.ndarray]:
        """Start poses (L, 4, 4) bowed forward by each of `pitches_deg` at each of `headings` (rad, relative
        to facing the sensor). A bowing person's upper body leans out over the feet: the body stands where
        the points of its lower half are (below the rest model's root), not at the whole cluster's middle."""
        s = self.settings
        low_z = self.body.rest_limb2body()[self.body.root][2, 3]
        height = person.points_xyz @ self.up_fixed - person.floor
        lower = person.points_xyz[height < low_z]
        if len(lower) < 20:
            lower = person.points_xyz
        out = []
        for yaw in headings:
            whole = place_body(self.body, person.points_xyz, person.floor, self.up_fixed, s.init, yaw_rad=yaw,
                               floor_seen=person.floor_seen, scale=False).body2fixed  # fmt: skip
            feet = place_body(self.body, lower, person.floor, self.up_fixed, s.init, yaw_rad=yaw,
                              floor_seen=person.floor_seen, scale=False).body2fixed  # fmt: skip
            shift = feet[:3, 3] - whole[:3, 3]
            whole[:3, 3] += shift - (shift @ self.up_fixed) * self.up_fixed
            out += [bend_forward(self.body, whole, np.deg2rad(p)) for p in pitches_deg]
        return out

    def _check_heading(self, stamp_ns: int, poses: np.ndarray) -> np.ndarray:
        """Turn the model's front to the back when the person walks backwards (DESIGN.md: front and back
        look alike to a depth sensor; people walk forwards).

        Over the last `heading.window_s`, when the root moved faster than `heading.min_speed_mps` along a
        straight path (displacement at least `heading.min_straightness` of the path) and the body's
        forward axis points against the motion (with `time_reversed`: along it; cosine below
        `-heading.min_cosine`) in
        `heading.frames` frames in a row, the model is relabelled: left and right limbs swap poses and
        every limb turns 180 degrees about its own axis. Every surface stays where it was (the fit to the
        data is unchanged), only front and back, left and right are exchanged.
        """
        h = self.settings.heading
        up = self.up_fixed
        root_xyz = poses[self._root, :3, 3]
        fwd = poses[self._root, :3, 0] - (poses[self._root, :3, 0] @ up) * up
        fwd /= max(np.linalg.norm(fwd), 1e-9)
        self._track_xyz.append((stamp_ns, root_xyz.copy(), fwd))
        while self._track_xyz and stamp_ns - self._track_xyz[0][0] > _SUSTAINED_WINDOWS * h.window_s * 1e9:
            self._track_xyz.pop(0)
        window = [entry for entry in self._track_xyz if stamp_ns - entry[0] <= h.window_s * 1e9]
        recent = [(t, p) for t, p, _ in window]
        t0, p0 = recent[0]
        dt = (stamp_ns - t0) * 1e-9
        if dt < 0.5 * h.window_s or h.frames <= 0:
            return poses
        v = (root_xyz - p0) / dt
        v -= (v @ up) * up
        speed = float(np.linalg.norm(v))
        # in reversed time the root's path runs against the walk: the model should face against it
        along = -(fwd @ v) if self.time_reversed else fwd @ v
        backwards = speed > h.min_speed_mps and along / speed < -h.min_cosine
        if backwards and h.min_straightness > 0:
            backwards = self._walked_straight(recent, v)
        if backwards and h.max_turn_deg > 0:
            # a model that turned over the window is no walker going one way: the hop's spin of CMU 131_03
            # carried the root backwards while the model faced each way in turn, and the check turned a
            # correctly tracked person round (cmu_hop-N frames 115-116: shoulders 30 cm off)
            backwards = min(float(f @ fwd) for _, _, f in window) >= np.cos(np.deg2rad(h.max_turn_deg))
        self._backwards = self._backwards + 1 if backwards else 0
        if self._backwards < h.frames:
            return poses
        return self._turn_track(poses)

    def _walked_straight(self, recent: list[tuple[int, np.ndarray]], v_mps: np.ndarray) -> bool:
        """Whether the root's horizontal path over the heading window (`recent`: (stamp_ns, (3,) position)
        pairs, the last `heading.window_s`; `v_mps` (3,) its horizontal velocity from the first to the last)
        is a walk rather than a person staying in place (swaying, hopping, a treadmill), who moves back and
        forth: a half swing backwards is no walk (in-place motion capture: 0.3-0.6 m/s over 0.6 s).

        Straight frame by frame (the displacement at least `heading.min_straightness` of the path summed over the
        window's frames), or straight in `_PATH_CHORDS` chords and going on that way over
        `_SUSTAINED_WINDOWS` windows at `_SUSTAINED_SHARE` of the speed. The fitted root jitters a few
        centimetres a frame at 4 m, and summed frame by frame the jitter made a straight walk a crooked one
        (0.55-0.77 against 0.8: a walker at 4.3 m stayed turned round for 3 s; at 30 Hz twice as many steps
        sum twice the jitter); the chords see through the jitter but also through the reversal of a hop,
        which the longer span catches (it reverses within a second)."""
        h = self.settings.heading
        up = self.up_fixed

        def path_m(track: np.ndarray) -> float:
            steps = np.diff(track, axis=0)
            steps -= np.outer(steps @ up, up)
            return float(np.linalg.norm(steps, axis=1).sum())

        speed = float(np.linalg.norm(v_mps))
        displacement_m = speed * (recent[-1][0] - recent[0][0]) * 1e-9
        track = np.array([p for _, p in recent])
        if displacement_m >= h.min_straightness * path_m(track):
            return True
        picks = np.unique(np.rint(np.linspace(0, len(track) - 1, _PATH_CHORDS + 1)).astype(int))
        if displacement_m < h.min_straightness * path_m(track[picks]):
            return False
        (t_long, p_long, _), (t_now, p_now, _) = self._track_xyz[0], self._track_xyz[-1]
        span_s = (t_now - t_long) * 1e-9
        ahead_m = float((p_now - p_long) @ (v_mps / speed))
        return span_s >= 0.95 * _SUSTAINED_WINDOWS * h.window_s and ahead_m >= _SUSTAINED_SHARE * speed * span_s

    def _turn_track(self, poses: np.ndarray) -> np.ndarray:
        """`poses` (L, 4, 4) turned around (`heading.turn_around`), with the prediction history relabelled
        too (else the prediction would extrapolate the half turn) and the walking-direction check started
        afresh with the new front."""
        self._backwards = 0
        self._track_xyz.clear()
        self._history = [(t, turn_around(p, self._mirror)) for t, p in self._history]
        return turn_around(poses, self._mirror)

    def _check_face(self, poses: np.ndarray, measurements: Measurements) -> np.ndarray:
        """Turn the model's front to the camera when the camera has seen a face where the model's head is
        but behind its back (`_faces_away`, the front more than 135 degrees away from the camera) in
        `heading.face_frames` frames in a row: depth alone hardly
        tells front from back, and a model turned the wrong way in a crouch or a turn stays so (its fit to
        the depth is as good) until something that is not depth says otherwise. Relabelled like
        `_check_heading`: the surfaces stay where they are."""
        n = self.settings.heading.face_frames
        if n <= 0:
            return poses
        away = self._faces_away(poses, measurements, _FACE_AWAY_TRACKING_COSINE)
        self._face_away = self._face_away + 1 if away else 0
        if self._face_away < n:
            return poses
        self._face_away = 0
        return self._turn_track(poses)

    def _with_arms_of(self, poses: np.ndarray, donor: np.ndarray) -> np.ndarray:
        """`poses` (L, 4, 4) with the arm limbs of `donor` (L, 4, 4), carried by the torso (the same pose
        relative to the root limb)."""
        out = poses.copy()
        carry = poses[self._root] @ invert(donor[self._root])
        arms = [i for i, n in enumerate(self.body.limb_names) if n.endswith(("upper_arm", "lower_arm"))]
        out[arms] = carry @ donor[arms]
        return out

    def _recheck_due(self, stamp_ns: int) -> bool:
        """`init.recheck_s` has passed since the last (re)initialisation or check (and marks the check)."""
        every = self.settings.init.recheck_s
        if every <= 0:
            return False
        if self._checked_ns is not None and stamp_ns - self._checked_ns < every * 1e9:
            return False
        self._checked_ns = stamp_ns
        return True

    def _implausible_jump(self, stamp_ns: int, poses: np.ndarray) -> bool:
        """The root moved faster than `loss.max_speed_mps` since the last frame."""
        limit = self.settings.loss.max_speed_mps
        if limit <= 0 or not self._history:
            return False
        t_last, last = self._history[-1]
        dt = (stamp_ns - t_last) * 1e-9
        # (stamps less than a millisecond apart are frame numbers, not times: no speed to judge)
        return bool(dt >= 1e-3 and np.linalg.norm(poses[self._root, :3, 3] - last[self._root, :3, 3]) > limit * dt)

    def _in_body_box(self, points: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """(N,) bool: points (3, N) in the whole-body box at the poses (L, 4, 4) and above the floor margin
        (floor points near the feet would pull the shanks down and keep a vanished person "tracked")."""
        s = self.settings
        in_body = body_box_mask(points, poses, self.tables.params, s.body_box.enlargement_m)
        if self._floor is not None:
            in_body &= self.up_fixed @ points > self._floor + s.body_box.floor_margin_m
        return in_body

    def _score(self, cluster: np.ndarray, view: ViewGrid, poses: np.ndarray):
        """`fit_score` of the poses (L, 4, 4) against the person's points `cluster` (3, K) and the `view`."""
        return fit_score(cluster, view, poses, self.tables.params, self._samples, self.settings.init.score_tau_m,
                         self._field)  # fmt: skip

    def _fit_hypothesis(self, start: np.ndarray, points: np.ndarray, weights: np.ndarray,
                        measurements: Measurements, cluster: np.ndarray, view: ViewGrid, steps: int,
                        settings: TrackerSettings | None = None):
        """A hypothesis (L, 4, 4) fitted by `steps` ICP steps (`_hypothesis_frame`) and scored (`_score`):
        (poses (L, 4, 4), FitScore)."""
        frame = self._hypothesis_frame(points, weights, measurements, start)
        fit = run_icp(start, frame, self.tables, settings or self.settings, steps, self.clock).limb2fixed
        return fit, self._score(cluster, view, fit)

    def _hypothesis_frame(self, points: np.ndarray, weights: np.ndarray, measurements: Measurements,
                          start: np.ndarray) -> FrameInputs:
        """`prepare_frame` for an initialisation hypothesis: the closest points without the visible-side
        rule (`closest_point.visible_side`), which assumes the model already near the data (a hypothesis
        bowed 15 degrees off the person's bow has many of the person's points deep inside its torso, and
        matching those to the side facing the sensor kept it from turning onto them: 90 against 70 mm)."""
        frame, _, _ = self.prepare_frame(points, weights, measurements, start)
        return replace(frame, viewpoint=None) if frame.viewpoint is not None else frame

    def _field_of_view(self, measurements: Measurements, points: np.ndarray) -> FieldOfView | None:
        """The depth sensor's field of view this frame (a restricted sensor such as a 180-degree laser
        does not widen it)."""
        depth = depth_only(measurements)
        xyz = points if depth is measurements else np.asarray(depth.points_xyz, dtype=float).T
        origin = measurements.viewpoint_xyz if measurements.viewpoint_xyz is not None else self._viewpoint
        return FieldOfView.of_points(xyz, horizontal_basis(self.up_fixed), origin) if xyz.size else None

    def _support_collapsed(self, support: float, n_body_box: int, ratio: float | None = None) -> bool:
        """The support fell below `loss.min_support` and below `loss.collapse_ratio` times the median of the
        last good frames' (a jump of the person, or of the model: 0.7 -> 0.2 in one frame; tracking through
        fast motion or partial occlusion loses at most about a third of it from one frame to the next),
        while the body box still holds `loss.min_points` points: the data is there, not where the model is.
        (A frame without data, a dropout or the person gone, is left to the `loss.frames` count.) `ratio`
        replaces `loss.collapse_ratio` (the check at the frame's start poses, `_START_COLLAPSE_RATIO`)."""
        loss = self.settings.loss
        if loss.collapse_ratio <= 0 or not self._recent_support or n_body_box < loss.min_points:
            return False
        ratio = loss.collapse_ratio if ratio is None else ratio
        return bool(support < loss.min_support and support < ratio * np.median(self._recent_support))

    def _person_gone(self, n_body_box: int, n_points: int) -> bool:
        """Fewer than `loss.min_points` of the frame's `n_points` depth points lie in the body box, though the
        frame has that many: the data is there, the person not (stepped out of the view, or moved away faster
        than the box follows: the same frame's re-initialisation, `track`, finds them then). A frame without
        data (a dropout) is left to the `loss.frames` count."""
        m = self.settings.loss.min_points
        return n_body_box < m <= n_points

    def _support(self, points: np.ndarray, poses: np.ndarray, background: np.ndarray | None = None) -> float:
        """Fraction of the model's visible surface that the sensor saw where the model is (0..1).

        Low when the person left (the model stands on nothing), jumped away or walked out of the view.
        Looks at the points (3, N) in the body box at the final poses (also kept as `last_fit`); surface
        seen on the static `background` (N,) bool supports nothing (`ViewGrid`).
        """
        self.last_fit = self._support_fit(points, poses, background)
        return 0.0 if self.last_fit is None else self.last_fit.support

    def _support_dropped(self, support: float) -> bool:
        """The fitted support is below `_START_CHECK_BELOW` times the recent median: worth the start check
        (about 0.8 ms, 6 % of a frame; most frames keep their support)."""
        return bool(self._recent_support and support < _START_CHECK_BELOW * np.median(self._recent_support))

    def _start_support(self, points: np.ndarray, start: np.ndarray, background: np.ndarray | None = None) -> float:
        """`_support` at the frame's start poses (L, 4, 4), the prediction: a person who jumped is no longer
        under it, though the ICP may carry the model half-way after them onto a fit that still touches
        them (the walk's 0.42 m diagonal jump: support 0.84 before, 0.51 after the fit, 0.06 at the start)."""
        fit = self._support_fit(points, start, background)
        return 0.0 if fit is None else fit.support

    def _support_fit(self, points: np.ndarray, poses: np.ndarray, background: np.ndarray | None = None):
        """The FitScore behind `_support` at the poses (L, 4, 4); None without points in the body box."""
        s = self.settings
        in_box = body_box_mask(points, poses, self.tables.params, s.body_box.enlargement_m)
        near = points[:, in_box]
        if near.shape[1] == 0:
            return None
        view = ViewGrid(near, horizontal_basis(self.up_fixed), None if background is None else background[in_box])
        return self._score(np.zeros((3, 0)), view, poses)

    def _yaw_of(self, limb2fixed: np.ndarray, facing2fixed: np.ndarray) -> float:
        """Heading (rad, about up) of a root pose relative to a body frame facing the sensor."""
        rest = self.body.rest_limb2body()[self.body.root]
        body2fixed = limb2fixed @ np.linalg.inv(rest)
        fwd, ref = body2fixed[:3, 0], facing2fixed[:3, 0]
        return float(np.arctan2(self.up_fixed @ np.cross(ref, fwd), ref @ fwd))

    # --- helpers --------------------------------------------------------------------------------
    def _lift_shins(self, poses: np.ndarray, m: Measurements) -> np.ndarray:
        """`poses` (L, 4, 4) with each lower leg lifted out of the scan plane where the laser saw through it
        and the depth sensor does not see it (laser_lift.py); `poses` itself when none is."""
        limits = self.tables.hinge_limits
        if (m.laser_plane_xyz is None or "laser" not in m.sensor_names or self._field is None or limits is None
                or not self.tables.feet.size):  # fmt: skip
            return poses
        is_laser = np.asarray(m.point_sensor) == m.sensor_names.index("laser")
        laser = np.asarray(m.points_xyz, dtype=float).reshape(-1, 3)[is_laser].T
        if not laser.shape[1]:
            return poses
        ll = self.settings.laser_legs
        origin, normal = np.asarray(m.laser_plane_xyz, dtype=float)
        basis = horizontal_basis(self.up_fixed)
        feet = self.tables.feet
        knees, axes, lengths = poses[feet, :3, 3], poses[feet, :3, 2], self.tables.params[feet, 4]
        reach = plane_crossings(knees, axes, lengths, origin, normal)
        crossings = knees + np.nan_to_num(reach)[:, None] * axes
        out = poses
        for k, foot in enumerate(feet):
            hinge = np.flatnonzero(limits.child == foot)
            if not hinge.size or not np.isfinite(reach[k]):
                continue
            crossing, sole = crossings[k], knees[k] + lengths[k] * axes[k]
            if self._field.inside(np.column_stack([crossing, sole]), basis).any():
                continue  # the depth sensor sees it: its points say where it is
            if not seen_through(laser, origin, normal, crossing[:, None], ll.lift_margin_m)[0]:
                continue
            # a leg the laser sees within reach that the other shin does not stand on: the shin is beside
            # its crossing, not above the plane (the leg sections' pull moves it there)
            gap = np.linalg.norm(laser - crossing[:, None], axis=0)
            others = [j for j in range(len(feet)) if j != k and np.isfinite(reach[j])]
            taken = np.zeros(laser.shape[1], dtype=bool)
            for j in others:
                taken |= np.linalg.norm(laser - crossings[j][:, None], axis=0) <= ll.claim_m
            if np.any((gap <= ll.max_distance_m) & ~taken):
                continue
            # ... and the other leg stands where the laser sees it: with both shins lifted nothing holds the
            # body up (the ground contact pulls a folded leg's sole to the floor), and a track that had just
            # found a person walking in from the side fell over and flew 4 m off
            if not taken.any():
                continue
            if flexion(out, limits, int(hinge[0])) >= ll.lift_rad:
                continue
            out = out.copy() if out is poses else out
            set_flexion(out, limits, int(hinge[0]), ll.lift_rad)
            self.lifted += 1
        return out

    def _leg_sections(self, pts: np.ndarray, m: Measurements, in_body: np.ndarray, start: np.ndarray) -> np.ndarray:
        """(C, 3) the leg sections (laser_legs.py) among the laser points of the body box `pts` (3, B), within
        `laser_legs.max_from_root_m` of the torso's origin at the start poses `start` (L, 4, 4)."""
        if "laser" not in m.sensor_names:
            return np.zeros((0, 3))
        laser = np.asarray(m.point_sensor)[in_body] == m.sensor_names.index("laser")
        feet = self.tables.feet
        if not feet.size or not laser.any():
            return np.zeros((0, 3))
        radius = float(self.tables.params[feet, :4].mean())  # the shins' mean semi-axis
        ll = self.settings.laser_legs
        origin, normal = np.asarray(m.laser_plane_xyz, dtype=float)
        return leg_sections(pts[:, laser], origin, normal, ll.gap_m, ll.max_width_m, ll.min_points,
                            2.0 * radius / np.pi, start[self._root, :3, 3], ll.max_from_root_m)  # fmt: skip

    def _frame_inputs(
        self, pts: np.ndarray, limb: np.ndarray, w: np.ndarray, pid: np.ndarray, m: Measurements
    ) -> FrameInputs:
        """Surface rows from the sampled points plus the labelled points; rays as given."""
        lab_xyz = np.asarray(m.labelled_xyz, dtype=float).reshape(-1, 3)
        lab_w = np.asarray(m.labelled_weights, dtype=float)
        on_limb = np.array([n in self._limb_of for n in m.labelled_limbs], dtype=bool)
        on_feature = np.array([n not in self._limb_of and n in self._feature_of for n in m.labelled_limbs], dtype=bool)
        surf_limb = np.array([self._limb_of[n] for n, ok in zip(m.labelled_limbs, on_limb) if ok], dtype=np.intp)
        p2p_feature = np.array(
            [self._feature_of[n] for n, ok in zip(m.labelled_limbs, on_feature) if ok], dtype=np.intp
        )
        points = np.concatenate([pts, lab_xyz[on_limb].T], axis=1) if on_limb.any() else pts
        order = np.argsort(np.concatenate([limb, surf_limb]), kind="stable")
        limbs = np.concatenate([limb, surf_limb])[order]
        return FrameInputs(
            points=np.ascontiguousarray(points[:, order]),
            limb=limbs,
            weight=np.concatenate([w, lab_w[on_limb]])[order],
            gated=np.concatenate([np.ones(limb.size, bool), np.zeros(surf_limb.size, bool)])[order],
            point_id=np.concatenate([pid, np.arange(surf_limb.size) + (pid.max() + 1 if pid.size else 0)])[order],
            ray_origins=np.asarray(m.ray_origins_xyz, dtype=float).reshape(-1, 3),
            ray_dirs=np.asarray(m.ray_directions_xyz, dtype=float).reshape(-1, 3),
            ray_features=tuple(m.ray_features),
            ray_weights=np.asarray(m.ray_weights, dtype=float),
            ray_ranges=None if m.ray_ranges_m is None else np.asarray(m.ray_ranges_m, dtype=float),
            range_tolerance_m=float(m.range_tolerance_m),
            p2p_points=np.ascontiguousarray(lab_xyz[on_feature].T),
            p2p_feature=p2p_feature,
            p2p_weight=lab_w[on_feature],
            floor=self._floor_contact,
            up=self.up_fixed,
            viewpoint=None
            if self._viewpoint is None
            else (self._viewpoint if m.viewpoint_xyz is None else np.asarray(m.viewpoint_xyz, dtype=float)),
        )

    def _update_status(self, bad: bool, initialising: bool, reinit: bool) -> str:
        if initialising:
            self._monitor.reset()
            if bad and not reinit and self._poses is None and self._lost is False:
                # a first frame that does not fit: try again from the next frame's measurements
                self._lost = True
                return "lost"
            if bad and reinit:
                return "lost"
            self._lost = False
            return "reinitialised" if reinit else "tracking"
        if self._monitor.update(bad):
            self._lost = True
            self._history.clear()
            return "lost"
        return "tracking"

    def _lost_result(self, stamp_ns: int, t_start: float) -> FrameResult:
        """No person found: report the last (or the rest) pose as lost."""
        self._lost = True
        if self._poses is None:
            rest = self.body.rest_limb2body()
            poses = np.stack([rest[n] for n in self.body.limb_names])
        else:
            poses = self._poses
        seconds = dict.fromkeys(STAGES, 0.0)
        seconds["total"] = self.clock() - t_start
        empty = IcpResult(poses, (), dict.fromkeys(STEP_STAGES, 0.0), float("nan"), float("nan"), 0, 0)
        timing = FrameTiming(0, 0, 0, 0, seconds)
        return self._result(stamp_ns, "lost", empty, poses, timing)

    def _result(self, stamp_ns: int, status: str, r: IcpResult, poses: np.ndarray, timing: FrameTiming) -> FrameResult:
        limb2fixed = {n: poses[i].copy() for i, n in enumerate(self.body.limb_names)}
        return FrameResult(
            stamp_ns=int(stamp_ns),
            status=status,
            icp_steps=len(r.steps),
            residual_m=r.residual_m,
            inlier_ratio=r.inlier_ratio,
            limb2fixed=limb2fixed,
            shapes=self.body.shapes(),
            joints_xyz=self.body.joints_xyz(limb2fixed),
            timing=timing,
            steps=r.steps,
            skin_off_tone=self._off_tone,
            skin_tone_crcb=self._tone,
        )
