"""The ICP loop of one frame (paper 5.2 steps "Closest Point" .. "Least squares", repeated; DESIGN.md 4-8).

All limbs at once: correspondences are flat columns with a limb index per row, coordinates in rows
(3, N). Per step: points into their limb frames (gathered rotations), closest surface points, drop
pairs beyond the maximum distance, rays and labelled points, elastic bands scaled to the measured weight
per limb, one batched weighted Kabsch fit, and every limb moves by its own increment (in its own frame:
limb2fixed <- limb2fixed @ delta). Only Python loop: over the ICP steps.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from voodoo_cli.model.body import BodyModel
from voodoo_cli.model.transforms import invert
from voodoo_cli.tracking.bands import BandTable, band_rows, band_table
from voodoo_cli.tracking.boxes import PointGroups, resolve_overlap
from voodoo_cli.tracking.closest_point import closest_point_on_limbs
from voodoo_cli.tracking.features import FeatureTable, associate_rays, feature_table, ray_targets
from voodoo_cli.tracking.free_space import LineOfSight, axis_samples, free_space_rows
from voodoo_cli.tracking.joint_limits import (
    BendLimits,
    GapLimits,
    HingeLimits,
    SwingLimits,
    limit_gaps,
    limit_hinges,
    limit_swings,
)
from voodoo_cli.tracking.laser_legs import assign_sections, plane_crossings
from voodoo_cli.tracking.rigid_fit import N_MOMENTS, fit_rigid, moments, residual_sq
from voodoo_cli.tracking.settings import LaserLegs, TrackerSettings
from voodoo_cli.tracking.types import STEP_STAGES, StepTiming
from voodoo_cli.tracking.visible_side import front_side_points

__all__ = ["BodyTables", "FrameInputs", "IcpResult", "body_tables", "run_icp"]


@dataclass(frozen=True)
class BodyTables:
    """Arrays derived once from a body model for the hot loop."""

    names: tuple[str, ...]
    params: np.ndarray  # (L, 5) [a0, b0, a1, b1, length]
    adjacency: np.ndarray  # (L, L) bool
    bands: BandTable
    features: FeatureTable
    hold_limb: np.ndarray  # (H,) limb of each hold row
    hold_points: np.ndarray  # (3, H) points in their limb frame: model = data, tiny weight
    parent: np.ndarray  # (L,) index of each limb's parent limb, -1 for the root
    reach: np.ndarray  # (L,) farthest surface point from the limb origin (rotation -> displacement)
    # (4, L) homogeneous: each limb's joint with its parent (the joint's anchor) in the limb's own frame and
    # in the parent's frame; a zero column for the root
    joint_in_limb: np.ndarray
    joint_in_parent: np.ndarray
    # (L, 4, 4) each limb's rest pose in its parent's frame (identity for the root): the posture a limb
    # without data relaxes to (`Joints.posture_relax`)
    rest_in_parent: np.ndarray
    feet: np.ndarray = field(default_factory=lambda: np.zeros(0, np.intp))  # lower legs: their far end is a sole
    hinge_limits: HingeLimits | None = None  # hinges with a flexion range
    swing_limits: SwingLimits | None = None  # joints with a swing range (the hips)
    bend_limits: BendLimits | None = None  # joints that bend forwards only (the elbows; at a frame's start)
    gap_limits: GapLimits | None = None  # joints whose band points may part by at most joints.max_gap_m
    # (L, S, 3) points on each limb's axis, limb frames, looked up in the free space (free_space.py)
    axis_samples: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))

    @property
    def n_limbs(self) -> int:
        return len(self.names)


def body_tables(body: BodyModel, settings: TrackerSettings) -> BodyTables:
    params = body.params()
    L = len(params)
    # hold rows: the limb's origin and the ends of its three axes, so that a limb with too little data
    # (one band, collinear points) still has a well-defined, minimal-motion fit
    pts = np.zeros((L, 4, 3))
    pts[:, 1, 0] = params[:, 0]
    pts[:, 2, 1] = params[:, 1]
    pts[:, 3, 2] = params[:, 4]
    parent = np.array([-1 if b.parent is None else body.limb_names.index(b.parent) for b in body.limbs], np.intp)
    joint_in_limb, joint_in_parent = _parent_joints(body)
    rest = body.rest_limb2body()
    rest_in_parent = np.stack([
        np.eye(4) if b.parent is None else invert(rest[b.parent]) @ rest[b.name] for b in body.limbs
    ])  # fmt: skip
    return BodyTables(
        names=body.limb_names,
        params=params,
        adjacency=body.adjacency(),
        bands=band_table(body),
        features=feature_table(body, settings.features.face_weight, settings.features.hand_weight),
        hold_limb=np.repeat(np.arange(L), 4),
        hold_points=np.ascontiguousarray(pts.reshape(-1, 3).T),
        parent=parent,
        reach=np.hypot(params[:, 4], np.max(params[:, :4], axis=1)),
        feet=np.array([i for i, n in enumerate(body.limb_names) if n.endswith("lower_leg")], dtype=np.intp),
        hinge_limits=HingeLimits.of(body),
        swing_limits=SwingLimits.of(body),
        bend_limits=BendLimits.of(body),
        gap_limits=GapLimits.of(body, settings.joints.max_gap_m, settings.joints.gap_limbs),
        joint_in_limb=joint_in_limb,
        joint_in_parent=joint_in_parent,
        rest_in_parent=rest_in_parent,
        axis_samples=axis_samples(params, settings.free_space.fractions),
    )


def _parent_joints(body: BodyModel) -> tuple[np.ndarray, np.ndarray]:
    """(4, L) homogeneous points: each limb's joint with its parent (its anchor's origin, the middle of its
    band points), in the limb's frame and in the parent's (zero columns for the root)."""
    idx = body.limb_index()
    in_limb, in_parent = np.zeros((4, len(body.limbs))), np.zeros((4, len(body.limbs)))
    for j in body.joints:
        child = idx[j.child_limb]
        if body.limbs[child].parent == j.parent_limb:
            in_limb[:, child] = j.anchor2child[:, 3]
            in_parent[:, child] = j.anchor2parent[:, 3]
    return in_limb, in_parent


@dataclass(frozen=True)
class FrameInputs:
    """What one frame's ICP matches, after the box filters and downsampling.

    Surface rows (points matched to the closest point of their limb's surface): `points` (3, K) fixed
    frame, `limb` (K,), `weight` (K,), `gated` (K,) bool — False for pre-assigned points, which neither
    the maximum distance nor the overlap policy drops. A point inside several limb boxes has one row per
    candidate limb; the overlap policy picks among them again in every step, by the exact surface
    distance at the current poses (so an assignment made from a poor start is corrected in the loop).
    Rays: `ray_origins` / `ray_dirs` (M, 3), `ray_features`, `ray_weights` (M,) (NaN = use the feature's
    default). Point-to-point rows (labelled points naming a feature or H-Anim joint): `p2p_points`
    (3, J) fixed frame, `p2p_feature` (J,) index into the feature table, `p2p_weight` (J,).
    """

    points: np.ndarray
    limb: np.ndarray
    weight: np.ndarray
    gated: np.ndarray
    point_id: np.ndarray  # (K,) rows of one point (in several limb boxes) share an id
    ray_origins: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ray_dirs: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ray_features: tuple[str, ...] = ()
    ray_weights: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ray_ranges: np.ndarray | None = None  # (M,) measured range along each ray (NaN/None = unknown), features.py
    range_tolerance_m: float = 0.4
    p2p_points: np.ndarray = field(default_factory=lambda: np.zeros((3, 0)))
    p2p_feature: np.ndarray = field(default_factory=lambda: np.zeros(0, np.intp))
    p2p_weight: np.ndarray = field(default_factory=lambda: np.zeros(0))
    floor: float | None = None  # floor height along `up` (feet rest on it), None: unknown
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    viewpoint: np.ndarray | None = None  # (3,) sensor position (fixed frame): match on the limbs' visible side
    # leg sections of the laser scan (laser_legs.py): (C, 3) centres in the fixed frame, and the scan plane
    # (2, 3: the scanner's position, the plane's unit normal); None: no scan fused
    leg_sections: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    laser_plane: np.ndarray | None = None
    free_space: LineOfSight | None = None  # the depth sensor's lines of sight (free_space.py); None: not used


@dataclass(frozen=True)
class IcpResult:
    limb2fixed: np.ndarray  # (L, 4, 4)
    steps: tuple[StepTiming, ...]
    seconds: dict[str, float]  # STEP_STAGES summed over the steps
    residual_m: float  # weighted RMS of the measured correspondences after the last fit
    inlier_ratio: float  # gated rows within the maximum distance, last step
    n_correspondences: int  # measured correspondences in the last step
    n_rays: int  # rays used in the last step


def _to_limb(R: np.ndarray, t: np.ndarray, limb: np.ndarray, p: np.ndarray) -> np.ndarray:
    """p (3, N) fixed frame -> each column in the frame of its limb (R (L,3,3), t (L,3)): q = R^T (p - t).

    Rotations are gathered as nine rows (9, N) so that every operation runs on contiguous memory.
    """
    Rg = R.reshape(-1, 9)[limb].T  # row 3*j + i holds R[j, i] of each column's limb
    tg = t[limb].T
    d0 = p[0] - tg[0]
    d1 = p[1] - tg[1]
    d2 = p[2] - tg[2]
    return np.stack([Rg[0] * d0 + Rg[3] * d1 + Rg[6] * d2, Rg[1] * d0 + Rg[4] * d1 + Rg[7] * d2,
                     Rg[2] * d0 + Rg[5] * d1 + Rg[8] * d2])  # fmt: skip


def _turn_towards(R_from: np.ndarray, R_to: np.ndarray, share: float) -> np.ndarray:
    """(P, 3, 3) rotations `share` (0..1) of the way from `R_from` to `R_to` (P, 3, 3), along the shortest turn."""
    step = Rotation.from_matrix(np.swapaxes(R_from, -1, -2) @ R_to).as_rotvec() * share
    return R_from @ Rotation.from_rotvec(step).as_matrix()


def _as_transforms(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = np.zeros((R.shape[0], 4, 4))
    out[:, :3, :3] = R
    out[:, :3, 3] = t
    out[:, 3, 3] = 1.0
    return out


def _limit_turn(dR: np.ndarray, dt: np.ndarray, m: np.ndarray, limb: int, max_angle: float) -> None:
    """Scale limb `limb`'s step rotation (in place) down to `max_angle` rad, keeping its rows' weighted
    centroid where the fit put it (`m`: that limb's moments). The root may not spin: a whole body turning
    by tens of degrees in one frame is a wrong fit (a fast sidestep, a half-seen body), not a person."""
    angle = np.arccos(np.clip((np.trace(dR[limb]) - 1.0) / 2.0, -1.0, 1.0))
    if angle <= max_angle or m[0] <= 0:
        return
    rotvec = Rotation.from_matrix(dR[limb]).as_rotvec()
    R = Rotation.from_rotvec(rotvec * (max_angle / angle)).as_matrix()
    mx, mp = m[1:4] / m[0], m[4:7] / m[0]
    dt[limb] = mp - R @ mx
    dR[limb] = R


def _leg_section_moments(
    R: np.ndarray, t: np.ndarray, frame: FrameInputs, tables: BodyTables, legs: LaserLegs, L: int
) -> np.ndarray:
    """Moments of the rows pulling each lower leg's scan-plane crossing onto its leg section (laser_legs.py).

    `R` (L, 3, 3), `t` (L, 3): the current limb poses; the model point is the crossing on the shin's axis,
    at its distance from the knee (the limb's origin) along the limb's z axis.
    """
    origin, normal = frame.laser_plane
    feet = tables.feet
    s = plane_crossings(t[feet], R[feet, :, 2], tables.params[feet, 4], origin, normal)
    crossing = t[feet] + s[:, None] * R[feet, :, 2]
    chosen = assign_sections(crossing, frame.leg_sections, legs.max_distance_m, legs.claim_m)
    pulled = np.flatnonzero(chosen >= 0)
    if not pulled.size:
        return np.zeros((L, N_MOMENTS))
    limb = feet[pulled]
    x = np.zeros((3, pulled.size))
    x[2] = s[pulled]
    target = frame.leg_sections[chosen[pulled]]
    p = np.einsum("kji,kj->ik", R[limb], target - t[limb])  # (3, P) in each shin's frame
    # Cauchy: a section far from the shin is more likely clutter (a box beside the foot) than the leg
    r = np.linalg.norm(target - crossing[pulled], axis=1) / legs.robust_scale_m
    return moments(x, p, legs.weight / (1.0 + r * r), limb, L)


def run_icp(
    limb2fixed: np.ndarray,
    frame: FrameInputs,
    tables: BodyTables,
    settings: TrackerSettings,
    max_steps: int,
    clock: Callable[[], float],
) -> IcpResult:
    """Iterate closest points + bands + fit from the start poses `limb2fixed` (L, 4, 4)."""
    T = limb2fixed.copy()
    L = tables.n_limbs
    params_rows = np.ascontiguousarray(tables.params[frame.limb].T)  # (5, K) gathered once per frame
    max_d = settings.closest_point.max_distance_m
    robust = settings.closest_point.robust_scale_m
    max_turn = settings.icp.max_root_turn_rad
    root = int(np.flatnonzero(tables.parent < 0)[0]) if tables.parent.size else -1
    k_art = settings.joints.artificial_per_measured
    groups = PointGroups(frame.point_id)
    gated_group = frame.gated[groups.order][groups.starts] if frame.gated.size else np.zeros(0, bool)
    n_gated = int(gated_group.sum())
    policy = settings.limb_boxes.overlap_policy
    margin = settings.limb_boxes.share_margin_m
    feat = tables.features
    hold_w = np.full(tables.hold_limb.size, settings.joints.hold_weight)
    # posture rows: a limb with little data keeps its orientation relative to its parent at the frame's
    # start (a hidden arm is carried by the torso instead of spinning freely about a one-point shoulder band)
    has_parent = tables.parent >= 0
    posture_limb = np.flatnonzero(has_parent[tables.hold_limb])
    parent_rows = tables.parent[has_parent]
    start_rel = invert(limb2fixed[parent_rows]) @ limb2fixed[has_parent]  # (P, 4, 4) limb in parent
    relax = settings.joints.posture_relax
    if relax > 0:
        # ... turned part of the way to its rest posture: a limb that leaves the view (a shin below a near
        # camera's view) drifts with the prediction and would otherwise keep a folded guess for good
        start_rel = start_rel.copy()
        start_rel[:, :3, :3] = _turn_towards(start_rel[:, :3, :3], tables.rest_in_parent[has_parent, :3, :3], relax)
    # ... hinged at its joint: the start's gap between the limb's and the parent's joint points is not
    # carried along (a hidden arm kept a gap of the start frame after frame, and its band, always
    # stretched, twisted the torso toward it: 22 degrees in one profile frame of cmu_walk-N fitted from the truth)
    joint_child = tables.joint_in_limb[:, has_parent]  # (4, P)
    joint_parent = tables.joint_in_parent[:, has_parent]
    hinged = tables.joint_in_limb[3, has_parent, None] > 0  # (P, 1)
    min_w = settings.joints.min_limb_weight
    legs = settings.laser_legs
    free = settings.free_space
    seconds = dict.fromkeys(STEP_STAGES, 0.0)
    steps: list[StepTiming] = []
    residual = np.nan
    inlier_ratio = np.nan
    inliers = 0
    direction = None
    n_meas = 0
    n_rays = 0
    for step in range(max_steps):
        t0 = clock()
        R = T[:, :3, :3]
        t = T[:, :3, 3]
        q = _to_limb(R, t, frame.limb, frame.points)
        # the first step searches fully; later ones start from the previous step's directions (the limbs
        # moved little), one alternation: about a third of the cost at the same accuracy (tests)
        if direction is None:
            c, d, direction = closest_point_on_limbs(q, params_rows)
        else:
            c, d, direction = closest_point_on_limbs(q, params_rows, start=direction, ellipse_iterations=(1,))
        if frame.viewpoint is not None and frame.limb.size:
            # one-sided view: a seen point lies on the limb's side facing the sensor (visible_side.py)
            view = _to_limb(R, t, frame.limb, np.broadcast_to(frame.viewpoint[:, None], q.shape))
            # (which limb a point belongs to, and how much it pulls, stays with its plain distance: a point
            # deep inside a limb that is far off, as in an initialisation hypothesis, would otherwise be
            # handed to a neighbour or dropped, and the limb could not move onto its points)
            c, _, _ = front_side_points(q, c, d, params_rows, view)
        keep = ((d <= max_d) & resolve_overlap(d, frame.limb, groups, policy, tables.adjacency, margin)) | ~frame.gated
        x_m, p_m, w_m, l_m = c[:, keep], q[:, keep], frame.weight[keep], frame.limb[keep]
        if robust > 0:
            # Cauchy weights: a point far from its limb's surface (another limb's point taken by the wrong
            # limb, a flying pixel) pulls less than one on it; labelled points keep their weight
            r = d[keep] / robust
            w_m = np.where(frame.gated[keep], w_m / (1.0 + r * r), w_m)
        if n_gated:
            nearest_d = np.minimum.reduceat(d[groups.order], groups.starts)
            inliers = int(np.count_nonzero((nearest_d <= max_d) & gated_group))
        t1 = clock()

        # rays and point-to-point rows: model = the reference point, data = its measured position
        ref_fixed = (np.einsum("fij,jf->if", R[feat.limb], feat.point_limb) + t[feat.limb].T).T  # (F, 3)
        ray_i, ray_f, ray_w = associate_rays(
            feat, ref_fixed, frame.ray_origins, frame.ray_dirs, frame.ray_features, frame.ray_weights,
            settings.features.gate_m, frame.ray_ranges, frame.range_tolerance_m,
        )  # fmt: skip
        goal = np.concatenate([ray_targets(ref_fixed[ray_f], frame.ray_origins[ray_i], frame.ray_dirs[ray_i]).T,
                               frame.p2p_points], axis=1)  # fmt: skip
        f_all = np.concatenate([ray_f, frame.p2p_feature])
        l_f = feat.limb[f_all]
        x_f = feat.point_limb[:, f_all]
        p_f = _to_limb(R, t, l_f, goal)
        w_f = np.concatenate([ray_w, frame.p2p_weight])
        x_meas = np.concatenate([x_m, x_f], axis=1)
        p_meas = np.concatenate([p_m, p_f], axis=1)
        w_meas = np.concatenate([w_m, w_f])
        l_meas = np.concatenate([l_m, l_f])
        t2 = clock()

        measured_per_limb = np.bincount(l_meas, weights=w_meas, minlength=L)
        m_meas = moments(x_meas, p_meas, w_meas, l_meas, L)
        m_hold = moments(tables.hold_points, tables.hold_points, hold_w, tables.hold_limb, L)
        # predictor: every limb fitted to its own measurements; the bands then pull towards where the
        # neighbours are going, not where they were (a whole-body motion is not held back by the bands)
        R_own, t_own = fit_rigid(m_meas + m_hold)
        goal = T @ _as_transforms(R_own, t_own)
        root_weight = settings.joints.root_band_weight
        x_b, p_b, w_b = band_rows(
            tables.bands, T, measured_per_limb, k_art, settings.joints.min_limb_weight, settings.joints.band_target,
            goal, root_weight,
        )  # fmt: skip
        m_posture = 0.0
        if posture_limb.size and settings.joints.posture_weight > 0:
            wanted = np.zeros((L, 4, 4))
            carried = goal[parent_rows] @ start_rel
            on_parent = np.einsum("pij,jp->pi", goal[parent_rows], joint_parent)
            gap = on_parent - np.einsum("pij,jp->pi", carried, joint_child)
            carried[:, :3, 3] += np.where(hinged, gap[:, :3], 0.0)
            wanted[has_parent] = carried
            wanted[~has_parent] = T[~has_parent]
            D = invert(T) @ wanted  # the wanted pose in the current limb frame
            li = tables.hold_limb[posture_limb]
            x_h = tables.hold_points[:, posture_limb]
            p_h = np.einsum("kij,jk->ik", D[li, :3, :3], x_h) + D[li, :3, 3].T
            missing = np.maximum(min_w - measured_per_limb, 0.0)
            w_h = settings.joints.posture_weight * missing[li] / 4.0
            m_posture = moments(x_h, p_h, w_h, li, L)
        if frame.floor is not None and tables.feet.size and settings.joints.floor_weight > 0:
            # ground contact: the lowest sole rests on the floor (the feet are often below a ToF camera's view,
            # and nothing else stops the body from sliding up or down along its axes)
            sole_limb = np.zeros((3, tables.feet.size))
            sole_limb[2] = tables.params[tables.feet, 4]  # a lower leg runs from the knee (origin) to the sole
            soles = np.einsum("fij,jf->fi", R[tables.feet], sole_limb) + t[tables.feet]
            lowest = int(np.argmin(soles @ frame.up))
            foot = tables.feet[lowest]
            target = soles[lowest] - (soles[lowest] @ frame.up - frame.floor) * frame.up
            p_f = R[foot].T @ (target - t[foot])
            w_floor = settings.joints.floor_weight * max(min_w, measured_per_limb[foot])
            m_posture = m_posture + moments(sole_limb[:, lowest : lowest + 1], p_f[:, None], np.array([w_floor]),
                                            np.array([foot]), L)  # fmt: skip
        if frame.laser_plane is not None and frame.leg_sections.shape[0] and tables.feet.size and legs.weight > 0:
            m_posture = m_posture + _leg_section_moments(R, t, frame, tables, legs, L)
        if frame.free_space is not None and free.weight > 0 and tables.axis_samples.size:
            # the model where the sensor saw through it is pulled back toward the person (free_space.py)
            x_s, p_s, w_s, l_s = free_space_rows(R, t, tables.axis_samples, frame.free_space, free.margin_m,
                                                 free.weight)  # fmt: skip
            if free.data_poor_only and w_s.size:
                poor = measured_per_limb[l_s] < min_w
                x_s, p_s, w_s, l_s = x_s[:, poor], p_s[:, poor], w_s[poor], l_s[poor]
            if w_s.size:
                m_posture = m_posture + moments(x_s, p_s, w_s, l_s, L)
        t3 = clock()

        m_all = m_meas + m_hold + m_posture + moments(x_b, p_b, w_b, tables.bands.limb, L)
        dR, dt = fit_rigid(m_all)
        if max_turn > 0 and root >= 0:
            _limit_turn(dR, dt, m_all[root], root, max_turn)
        T = T @ _as_transforms(dR, dt)
        limit_hinges(T, tables.hinge_limits)
        limit_swings(T, tables.swing_limits)
        limit_gaps(T, tables.gap_limits)
        W = m_meas[:, 0].sum()
        before = (
            np.sqrt(residual_sq(m_meas, np.broadcast_to(np.eye(3), (L, 3, 3)), np.zeros((L, 3))).sum() / W)
            if W > 0
            else np.nan
        )
        residual = np.sqrt(residual_sq(m_meas, dR, dt).sum() / W) if W > 0 else np.nan
        t4 = clock()

        stage = {"closest_point": t1 - t0, "rays": t2 - t1, "joints": t3 - t2, "fit": t4 - t3}
        for k, v in stage.items():
            seconds[k] += v
        n_meas = int(w_meas.size)
        n_rays = int(ray_i.size)
        inlier_ratio = inliers / n_gated if n_gated else np.nan
        steps.append(
            StepTiming(
                step=step,
                n_measurements=int(groups.starts.size + frame.ray_origins.shape[0] + frame.p2p_weight.size),
                n_measured_correspondences=n_meas,
                n_artificial_correspondences=int(w_b.size),
                error_m=float(residual),
                seconds=stage,
            )
        )
        # paper 3.2 step 6: stop when this step no longer lowers the error by epsilon and no longer moves
        # the model where the data are: the RMS shift of the measured model points, against the noise
        # (the residual). The largest shift of any limb never settled: a limb with 40 noisy points swings
        # by 5-10 mm from step to step (docs/tracker.md "Speed"). The step that converged counts.
        icp_s = settings.icp
        shift = np.sqrt(residual_sq(moments(x_meas, x_meas, w_meas, l_meas, L), dR, dt).sum() / W) if W > 0 else 0.0
        if not np.isfinite(before) or (
            before - residual < icp_s.epsilon_m and shift < max(icp_s.min_motion_m, icp_s.motion_per_noise * residual)
        ):
            break
    return IcpResult(
        limb2fixed=T,
        steps=tuple(steps),
        seconds=seconds,
        residual_m=float(residual),
        inlier_ratio=float(inlier_ratio),
        n_correspondences=n_meas,
        n_rays=n_rays,
    )
