"""The tracker: one call per frame (paper Fig. 4). Reads no files, prints nothing, times itself with an
injected clock.

Per frame: a starting pose (given, automatic initialisation, or a prediction from the previous frames),
the whole-body box, the limb boxes with the overlap policy, per-limb downsampling, then the ICP loop
(`icp.run_icp`), then loss detection.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from voodoo_cli.model.body import BodyModel
from voodoo_cli.sensors.types import Measurements
from voodoo_cli.tracking.boxes import PointGroups, body_box_mask, candidate_pairs, downsample, resolve_overlap
from voodoo_cli.tracking.icp import BodyTables, FrameInputs, IcpResult, body_tables, run_icp
from voodoo_cli.tracking.init import find_person, place_body
from voodoo_cli.tracking.loss import LossMonitor, frame_is_bad
from voodoo_cli.tracking.predict import predict
from voodoo_cli.tracking.settings import TrackerSettings
from voodoo_cli.tracking.types import STAGES, STEP_STAGES, FrameResult, FrameTiming

__all__ = ["Tracker"]

_HISTORY = 3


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
        self.up_fixed = np.asarray(up_fixed, dtype=float) / np.linalg.norm(up_fixed)
        self.clock = clock
        self._set_body(body)
        self._history: list[tuple[int, np.ndarray]] = []
        self._poses: np.ndarray | None = None
        self._lost = False
        self._floor: float | None = None  # floor height along up_fixed, found when (re)initialising
        self._monitor = LossMonitor(settings.loss)

    def _set_body(self, body: BodyModel) -> None:
        self.body = body
        self.tables: BodyTables = body_tables(body, self.settings)
        self._root = body.limb_names.index(body.root)
        self._limb_of = body.limb_index()
        self._feature_of = {n: i for i, n in enumerate(self.tables.features.names)}

    # --- one frame ----------------------------------------------------------------------------
    def track(
        self, stamp_ns: int, measurements: Measurements, init: dict[str, np.ndarray] | None = None
    ) -> FrameResult:
        """Estimate the pose at `stamp_ns`; `init` (limb name -> limb2fixed (4, 4)) forces the start."""
        s = self.settings
        t_start = self.clock()
        points = np.ascontiguousarray(np.asarray(measurements.points_xyz, dtype=float).T)  # (3, N)
        weights = np.asarray(measurements.point_weights, dtype=float)
        initialising = False
        reinit = False
        if init is not None:
            start = np.stack([np.asarray(init[n], dtype=float) for n in self.body.limb_names])
            initialising = True
            self._history.clear()
        elif self._poses is None or self._lost:
            found = find_person(points.T, self.up_fixed, s.init)
            if found is None:
                return self._lost_result(stamp_ns, t_start)
            placement = place_body(self.body, found[0], found[1], self.up_fixed, s.init)
            self._set_body(placement.body)
            start = placement.limb2fixed
            initialising = True
            reinit = self._lost
        else:
            start = predict(self._history, stamp_ns, s.prediction.mode, s.prediction.gain,
                            s.prediction.max_gap_frames, self._root)  # fmt: skip
            if start is None:
                start = self._poses

        if initialising and points.shape[1]:
            # the floor: the lowest points along up (kept until the next initialisation)
            self._floor = float(np.percentile(self.up_fixed @ points, 1.0))
        frame, counts, seconds = self.prepare_frame(points, weights, measurements, start)

        result = run_icp(
            start, frame, self.tables, s, s.icp.init_steps if initialising else s.icp.max_steps, self.clock
        )
        poses = result.limb2fixed
        status = self._update_status(
            frame_is_bad(s.loss, counts[0], result.inlier_ratio, result.residual_m), initialising, reinit
        )
        if status != "lost":
            self._history = [*self._history[-(_HISTORY - 1) :], (int(stamp_ns), poses)]
        self._poses = poses
        seconds.update(result.seconds)
        seconds["total"] = self.clock() - t_start
        timing = FrameTiming(
            n_after_body_box=counts[0],
            n_after_limb_boxes=counts[1],
            n_after_downsampling=counts[2],
            n_correspondences=result.n_correspondences,
            seconds=seconds,
        )
        return self._result(stamp_ns, status, result, poses, timing)

    def prepare_frame(
        self, points: np.ndarray, weights: np.ndarray, measurements: Measurements, start: np.ndarray
    ) -> tuple[FrameInputs, tuple[int, int, int], dict[str, float]]:
        """Steps 1-3 at the start poses (L, 4, 4): body box, limb boxes, downsampling.

        `points` (3, N) fixed frame, `weights` (N,). Returns what the ICP loop matches, the counts after
        each filter (body box, limb boxes, downsampling) and the seconds of each stage.
        """
        s = self.settings
        t0 = self.clock()
        in_body = body_box_mask(points, start, self.tables.params, s.body_box.enlargement_m)
        if self._floor is not None:
            # floor points near the feet would pull the shanks down and keep a vanished person "tracked"
            in_body &= self.up_fixed @ points > self._floor + s.body_box.floor_margin_m
        pts = points[:, in_body]
        w = weights[in_body]
        t1 = self.clock()
        li, pi, dist = candidate_pairs(pts, start, self.tables.params, s.limb_boxes.enlargement_m)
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
        t3 = self.clock()
        counts = (int(in_body.sum()), n_assigned, int(kept.sum()))
        return frame, counts, {"body_box": t1 - t0, "limb_boxes": t2 - t1, "downsampling": t3 - t2}

    # --- helpers --------------------------------------------------------------------------------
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
            p2p_points=np.ascontiguousarray(lab_xyz[on_feature].T),
            p2p_feature=p2p_feature,
            p2p_weight=lab_w[on_feature],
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
        )
