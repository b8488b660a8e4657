"""The shape fit of calibration: each limb group's five sizes from tracked frames (robust least squares).

Input: frames tracked with the current model (`FitFrame`: limb poses, the body used, the free points).
Per frame the points are assigned to the limb with the nearest surface (within `assign_max_m`) and
thinned; per joint the anchors of both limbs are placed with the tracked poses. Then, one group at a
time (a limb, or a left/right pair fitted jointly: one set of sizes for both), `scipy.optimize.
least_squares` (trust region, soft-L1 loss, sparse finite-difference Jacobian) solves for

- the group's sizes, as logarithms (positive): bottom half-axes a0, b0, top half-axes a1, b1, length;
- a small rigid correction of every instance (frame x limb of the group) in its limb frame: the pose
  was tracked with the old sizes (a too-thick limb sits too far behind the visible surface);

with the residuals, each divided by its standard deviation (settings):

- every assigned point's signed distance to the limb's surface. A one-sided view constrains only the
  visible side, but the points must lie ON the surface: the curvature of the visible arc and the
  silhouette's width fix the half-axes; the hidden side follows through the priors below;
- every joint anchor on the limb against where the tracked neighbour holds that joint (`partner`) or
  the middle of both anchors (`midpoint`): the distance between consecutive joint centres is what fixes
  a limb's length (a side view of a cylinder does not), the proximal and distal anchors scale with it;
- for the limbs that stand on the floor in the rest pose (the lower legs), the lowest such limb's
  distal end on the floor, in every frame whose floor was seen (the ToF rarely sees the feet);
- priors toward the default proportions scaled to the person (`scale` x base sizes: each size, the
  ellipses' aspect ratios and the taper), and toward no correction.

No loop over points: each residual evaluation is one vectorised closest-point call for the group.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from voodoo_cli.model import BodyModel
from voodoo_cli.model.transforms import invert
from voodoo_cli.tracking.closest_point import closest_point_on_limbs

_FLOOR_MARGIN_M = 0.05  # points this close above the floor are not assigned to any limb

# the silhouette width is read between these fractions of a limb's length (the ends overlap the neighbours)
_WIDTH_SPAN = (0.15, 0.85)
# a pixel straddling an outline integrates the limb and what lies behind it (a ToF "mixed pixel"): the
# flying-pixel filter drops most of them, so the points miss about half a pixel column on either side
_EDGE_PIXELS = 1.0
_WIDTH_MIN_POINTS = 20

__all__ = [
    "FitFrame", "FitSettings", "GroupFit", "WidthRatio", "assign_points", "fit_group", "floor_limbs",
    "joint_targets", "silhouette_width_ratio",
]  # fmt: skip


@dataclass(frozen=True)
class FitSettings:
    """The fit's parameters (see `schemas/calibration-config.schema.json`, group `fit`)."""

    assign_max_m: float
    max_points_per_limb: int
    min_points_per_instance: int
    point_sigma_m: float
    joint_sigma_m: float
    floor_sigma_m: float
    robust_scale: float
    length_prior_rel: float
    radius_prior_rel: float
    aspect_prior_rel: float
    taper_prior_rel: float
    rotation_prior_rad: float
    translation_prior_m: float
    joint_target: str  # "partner" | "midpoint"
    radii: str  # "free" (four half-axes) | "girth" (one factor for all four) | "width" (that factor from the
    # silhouette width, then the length alone) | "fixed" (length only)
    min_fit_radius_m: float  # thinner groups (mean half-axis) take the others' girth instead of a fit
    max_evaluations: int


@dataclass(frozen=True)
class FitFrame:
    """One tracked frame: `limb2fixed` (L, 4, 4) in `body.limb_names` order, `body` the model it was tracked
    with, `points_xyz` (N, 3) fixed frame, `weights` (N,), `floor` the floor height along `up` (3,) or None
    when the floor was not seen."""

    index: int
    limb2fixed: np.ndarray
    body: BodyModel
    points_xyz: np.ndarray
    weights: np.ndarray
    up: np.ndarray
    floor: float | None


@dataclass(frozen=True)
class GroupFit:
    """The fitted sizes (5,) [a0, b0, a1, b1, length] of one group, and figures for the report."""

    params: np.ndarray
    instances: int
    points: int
    median_distance_before_m: float
    median_distance_after_m: float
    success: bool


@dataclass(frozen=True)
class WidthRatio:
    """Measured over model silhouette half-width of one group: the median `ratio` over `instances` views."""

    ratio: float
    instances: int


def silhouette_width_ratio(group: tuple[str, ...], frames: list[FitFrame],
                           assigned: list[tuple[np.ndarray, np.ndarray]]) -> WidthRatio | None:
    """How much wider the person's limbs of `group` look than the model they were tracked with.

    A depth sensor sees a limb's front and its outline: the points' spread across the line of sight (and
    across the limb's axis) is the limb's width, whatever the depth noise, while the curvature of the arc
    is lost in a few centimetres of ToF noise and a larger cylinder set further back fits the front as
    well. Pixels sample the image evenly, so the points' offsets across the limb are evenly spread between
    the two outlines, and their variance gives the width. The line of sight is taken from the fixed
    frame's origin: for the upright torso and thighs that are measured, the sensor's height runs along
    the limb and does not turn it.
    Per instance (frame x limb, the middle of the limb, at least `_WIDTH_MIN_POINTS` points, not seen
    end-on) the measured half-width is divided by the model's across that line of sight (the elliptic
    section's support, tapered as the points lie); None when no instance qualifies.
    """
    ratios = []
    for frame, (pidx, plimb) in zip(frames, assigned):
        idx = frame.body.limb_index()
        params = frame.body.params()
        for name in group:
            i = idx[name]
            a0, b0, a1, b1, length = params[i]
            T = frame.limb2fixed[i]
            q = _to_limb(T, frame.points_xyz[pidx[plimb == i]])  # (3, n) limb frame
            s = q[2] / length
            middle = (s > _WIDTH_SPAN[0]) & (s < _WIDTH_SPAN[1])
            q, s = q[:, middle], s[middle]
            if s.size < _WIDTH_MIN_POINTS:
                continue
            sight = T[:3, :3].T @ (T[:3, :3] @ np.array([0.0, 0.0, 0.5 * length]) + T[:3, 3])  # limb frame
            across_norm = float(np.hypot(sight[0], sight[1]))
            if across_norm < 0.5 * float(np.linalg.norm(sight)):
                continue  # seen nearly end-on: no outline to measure
            c = np.array([-sight[1], sight[0]]) / across_norm  # across the limb and the line of sight
            u = c @ q[:2]  # (n,) offsets across the limb as the sensor sees them
            # the points sit at pixel centres: n columns a pitch apart across a width W = n pitch have the
            # variance (W^2 - pitch^2) / 12, whether the columns are few (a thigh at 4 m: five) or many. The
            # pitch is the points' median spacing across the line of sight, where range noise leaves them.
            across = np.column_stack([u, q[2]])
            pitch = float(np.median(cKDTree(across).query(across, k=2)[0][:, 1]))
            measured = 0.5 * float(np.sqrt(12.0 * np.var(u) + pitch**2))
            # once more without the points beyond that outline (another limb's, a stray pixel)
            keep = np.abs(u - np.median(u)) <= measured + pitch
            measured = 0.5 * (float(np.sqrt(12.0 * np.var(u[keep]) + pitch**2)) + _EDGE_PIXELS * pitch)
            a = a0 + (a1 - a0) * s
            b = b0 + (b1 - b0) * s
            model = float(np.mean(np.sqrt((a * c[0]) ** 2 + (b * c[1]) ** 2)))
            ratios.append(measured / model)
    if not ratios:
        return None
    return WidthRatio(float(np.median(ratios)), len(ratios))


def _to_limb(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    """p (N, 3) fixed -> (3, N) in the frame of T (4, 4)."""
    return T[:3, :3].T @ (p.T - T[:3, 3:4])


def assign_points(frame: FitFrame, settings: FitSettings) -> tuple[np.ndarray, np.ndarray]:
    """Points of `frame` near the model: (K,) point indices and (K,) limb index of each, exclusive to the
    limb whose surface is nearest (within `assign_max_m`), at most `max_points_per_limb` per limb (strided)."""
    body = frame.body
    params = body.params()
    L = len(params)
    pts = np.asarray(frame.points_xyz, dtype=float)
    if len(pts) == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    # a cheap pre-filter: the axis-aligned box around all limbs, enlarged by the assignment distance
    ends = np.concatenate([frame.limb2fixed[:, :3, 3], (frame.limb2fixed[:, :3, :3] @ np.column_stack(
        [np.zeros(L), np.zeros(L), params[:, 4]])[..., None])[..., 0] + frame.limb2fixed[:, :3, 3]])  # fmt: skip
    margin = float(params[:, :4].max()) + settings.assign_max_m
    lo, hi = ends.min(axis=0) - margin, ends.max(axis=0) + margin
    inside = np.all((pts >= lo) & (pts <= hi), axis=1)
    if frame.floor is not None:  # the floor around the feet is not the feet (as the tracker's body box)
        inside &= pts @ frame.up > frame.floor + _FLOOR_MARGIN_M
    near = np.flatnonzero(inside)
    if near.size == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    P = pts[near]
    d_all = np.empty((L, near.size))
    for i in range(L):  # a loop over limbs (10), each call vectorised over the points
        q = _to_limb(frame.limb2fixed[i], P)
        _, d, _ = closest_point_on_limbs(q, np.repeat(params[i][:, None], near.size, axis=1))
        d_all[i] = d
    limb = np.argmin(d_all, axis=0)
    ok = d_all[limb, np.arange(near.size)] <= settings.assign_max_m
    idx, limb = near[ok], limb[ok]
    keep = np.zeros(idx.size, bool)
    for i in range(L):
        rows = np.flatnonzero(limb == i)
        stride = max(1, int(np.ceil(rows.size / settings.max_points_per_limb)))
        keep[rows[::stride]] = True
    return idx[keep], limb[keep]


def joint_targets(frame: FitFrame) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Joint name -> (parent's anchor origin, child's anchor origin), (3,) each in the fixed frame."""
    idx = frame.body.limb_index()
    out = {}
    for j in frame.body.joints:
        on_parent = frame.limb2fixed[idx[j.parent_limb]] @ j.anchor2parent[:, 3]
        on_child = frame.limb2fixed[idx[j.child_limb]] @ j.anchor2child[:, 3]
        out[j.name] = (on_parent[:3], on_child[:3])
    return out


def floor_limbs(body: BodyModel, tolerance_m: float = 0.02) -> tuple[str, ...]:
    """Limbs whose distal end is on the floor (z = 0) in the rest pose: the lower legs of a human."""
    out = []
    for limb in body.limbs:
        end = limb.rest_limb2body @ np.array([0.0, 0.0, limb.length_m, 1.0])
        if end[2] < tolerance_m:
            out.append(limb.name)
    return tuple(out)


def _signed_distance(q: np.ndarray, params_rows: np.ndarray) -> np.ndarray:
    """Distance (N,) of points q (3, N) (limb frames) to their limb surfaces, negative inside."""
    _, d, _ = closest_point_on_limbs(q, params_rows)
    a0, b0, a1, b1, length = params_rows
    s = np.clip(q[2] / length, 0.0, 1.0)
    a = a0 + (a1 - a0) * s
    b = b0 + (b1 - b0) * s
    inside = (q[2] > 0.0) & (q[2] < length) & ((q[0] / a) ** 2 + (q[1] / b) ** 2 < 1.0)
    return np.where(inside, -d, d)


@dataclass(frozen=True)
class _Instance:
    """One limb of the group in one frame: its tracked pose, points (3, n) fixed frame and weights, anchors."""

    pose: np.ndarray  # (4, 4) limb2fixed as tracked
    points: np.ndarray  # (3, n)
    weights: np.ndarray  # (n,)
    anchor_base: np.ndarray  # (A, 3) anchors on this limb, base body limb frame
    anchor_target: np.ndarray  # (A, 3) where they should be, fixed frame
    floor: float | None  # floor height when this instance is the standing foot of its frame
    up: np.ndarray


def _instances(
    group: tuple[str, ...], frames: list[FitFrame], assigned: list[tuple[np.ndarray, np.ndarray]], base: BodyModel,
    feet: tuple[str, ...], settings: FitSettings,
) -> list[_Instance]:  # fmt: skip
    out = []
    base_idx = base.limb_index()
    for frame, (pidx, plimb) in zip(frames, assigned):
        idx = frame.body.limb_index()
        targets = joint_targets(frame)
        standing = None
        if frame.floor is not None:
            on_floor = [n for n in feet if n in idx]
            if on_floor:
                heights = [float(frame.up @ (frame.limb2fixed[idx[n]] @ np.array(
                    [0.0, 0.0, frame.body.limb(n).length_m, 1.0]))[:3]) for n in on_floor]  # fmt: skip
                standing = on_floor[int(np.argmin(heights))]
        for name in group:
            i = idx[name]
            rows = pidx[plimb == i]
            anchors, goals = [], []
            for j in base.joints:
                if name not in (j.parent_limb, j.child_limb):
                    continue
                on_parent, on_child = targets[j.name]
                mine, theirs = (on_parent, on_child) if j.parent_limb == name else (on_child, on_parent)
                anchors.append((j.anchor2parent if j.parent_limb == name else j.anchor2child)[:3, 3])
                goals.append(theirs if settings.joint_target == "partner" else 0.5 * (mine + theirs))
            if rows.size < settings.min_points_per_instance and not anchors:
                continue
            out.append(_Instance(
                pose=frame.limb2fixed[i],
                points=np.ascontiguousarray(frame.points_xyz[rows].T),
                weights=np.asarray(frame.weights[rows], dtype=float),
                anchor_base=np.array(anchors).reshape(-1, 3),
                anchor_target=np.array(goals).reshape(-1, 3),
                floor=frame.floor if (standing == name and name in base_idx) else None,
                up=np.asarray(frame.up, dtype=float),
            ))  # fmt: skip
    return out


def _prior_rows(theta_log: np.ndarray, prior_log: np.ndarray, s: FitSettings) -> np.ndarray:
    """Regularisation toward the default proportions (log sizes): each size, aspect ratios, tapers."""
    la0, lb0, la1, lb1, lL = theta_log
    pa0, pb0, pa1, pb1, pL = prior_log
    return np.array([
        (la0 - pa0) / s.radius_prior_rel, (lb0 - pb0) / s.radius_prior_rel,
        (la1 - pa1) / s.radius_prior_rel, (lb1 - pb1) / s.radius_prior_rel,
        (lL - pL) / s.length_prior_rel,
        ((la0 - lb0) - (pa0 - pb0)) / s.aspect_prior_rel, ((la1 - lb1) - (pa1 - pb1)) / s.aspect_prior_rel,
        ((la1 - la0) - (pa1 - pa0)) / s.taper_prior_rel, ((lb1 - lb0) - (pb1 - pb0)) / s.taper_prior_rel,
    ])  # fmt: skip


def fit_group(
    group: tuple[str, ...],
    frames: list[FitFrame],
    assigned: list[tuple[np.ndarray, np.ndarray]],
    base: BodyModel,
    start: np.ndarray,
    scale: float,
    settings: FitSettings,
    radii: str | None = None,
) -> GroupFit | None:
    """Fit one set of sizes (5,) for the limbs `group` (a pair shares it) from the tracked `frames`.

    `assigned[f]` = `assign_points(frames[f])`; `base` the body whose proportions the prior keeps (sizes
    `scale` x base, lateral anchor offsets `scale` x base); `start` (5,) the sizes to start from (the
    current model's); `radii` overrides `settings.radii`. Returns None when the group has no usable instance.
    """
    inst = _instances(group, frames, assigned, base, floor_limbs(base), settings)
    if not inst:
        return None
    base_params = base.limb(group[0]).params
    base_length = float(base_params[4])
    prior_log = np.log(base_params * scale)
    n_inst = len(inst)
    n_pts = np.array([i.points.shape[1] for i in inst])
    n_anch = np.array([len(i.anchor_base) for i in inst])
    n_floor = np.array([int(i.floor is not None) for i in inst])
    P = np.concatenate([i.points for i in inst], axis=1) if n_pts.sum() else np.zeros((3, 0))
    W = np.sqrt(np.concatenate([i.weights for i in inst])) if n_pts.sum() else np.zeros(0)
    owner = np.repeat(np.arange(n_inst), n_pts)
    poses = np.stack([i.pose for i in inst])
    inv_poses = invert(poses)
    A_base = np.concatenate([i.anchor_base for i in inst]) if n_anch.sum() else np.zeros((0, 3))
    A_goal = np.concatenate([i.anchor_target for i in inst]) if n_anch.sum() else np.zeros((0, 3))
    A_owner = np.repeat(np.arange(n_inst), n_anch)
    # a joint counts like its share of the limb's points (as the tracker's bands do, paper 4.3), at least 1
    A_w = np.sqrt(np.maximum(1.0, 0.5 * n_pts[A_owner] / np.maximum(n_anch[A_owner], 1)))
    F_inst = np.flatnonzero(n_floor)
    F_floor = np.array([inst[k].floor for k in F_inst], dtype=float)
    F_up = np.array([inst[k].up for k in F_inst]).reshape(-1, 3)
    # points into the tracked limb frames once; the correction acts in the limb frame
    P_limb = np.einsum("nij,jn->in", inv_poses[owner, :3, :3], P) + inv_poses[owner, :3, 3].T if P.size else P

    start_log = np.log(np.maximum(np.asarray(start, dtype=float), 1e-4))
    # the size variables: all five logs, or (log girth factor, log length), or the log length alone
    n_theta = {"free": 5, "girth": 2, "fixed": 1}[radii or settings.radii]

    def theta_log(x: np.ndarray) -> np.ndarray:
        if n_theta == 5:
            return x[:5]
        girth = x[0] if n_theta == 2 else 0.0
        return np.append(start_log[:4] + girth, x[n_theta - 1])

    def unpack(x):
        theta = np.exp(theta_log(x))
        rot = x[n_theta:].reshape(n_inst, 6)
        return theta, Rotation.from_rotvec(rot[:, :3]).as_matrix(), rot[:, 3:]

    corr_sigma = np.array([settings.rotation_prior_rad] * 3 + [settings.translation_prior_m] * 3)

    def residuals(x: np.ndarray) -> np.ndarray:
        theta, R, t = unpack(x)
        # point in the corrected frame: q = R^T (p_limb - t)
        d = P_limb - t[owner].T
        q = np.einsum("nji,jn->in", R[owner], d)
        r_pts = W * _signed_distance(q, np.repeat(theta[:, None], q.shape[1], axis=1)) / settings.point_sigma_m
        along = theta[4] / base_length
        a_limb = A_base * np.array([scale, scale, along])
        a_fixed = np.einsum("nij,nj->ni", poses[A_owner, :3, :3], np.einsum("nij,nj->ni", R[A_owner], a_limb)
                            + t[A_owner]) + poses[A_owner, :3, 3]  # fmt: skip
        r_joint = ((a_fixed - A_goal) * A_w[:, None] / settings.joint_sigma_m).ravel()
        end = np.array([0.0, 0.0, theta[4]])
        end_fixed = np.einsum("nij,nj->ni", poses[F_inst, :3, :3], np.einsum("nij,j->ni", R[F_inst], end)
                              + t[F_inst]) + poses[F_inst, :3, 3]  # fmt: skip
        r_floor = (np.einsum("ni,ni->n", end_fixed, F_up) - F_floor) / settings.floor_sigma_m
        rot = x[n_theta:].reshape(n_inst, 6)
        r_corr = (rot / corr_sigma).ravel()  # instance-major, as the Jacobian's sparsity below
        return np.concatenate([r_pts, r_joint, r_floor, _prior_rows(theta_log(x), prior_log, settings), r_corr])

    n_rows = int(n_pts.sum() + 3 * n_anch.sum() + F_inst.size + 9 + 6 * n_inst)
    S = lil_matrix((n_rows, n_theta + 6 * n_inst), dtype=np.int8)
    row = 0
    for block_owner in (owner, np.repeat(A_owner, 3), F_inst):
        for k in range(n_inst):  # a loop over instances (tens) to lay out the sparsity, not over points
            rows = row + np.flatnonzero(block_owner == k)
            if rows.size:
                S[rows[:, None], np.arange(n_theta)[None, :]] = 1
                S[rows[:, None], (n_theta + 6 * k + np.arange(6))[None, :]] = 1
        row += block_owner.size
    S[row : row + 9, :n_theta] = 1
    row += 9
    for k in range(6 * n_inst):
        S[row + k, n_theta + k] = 1

    x0 = np.concatenate([start_log if n_theta == 5 else [0.0, start_log[4]][2 - n_theta :], np.zeros(6 * n_inst)])
    theta0 = np.exp(theta_log(x0))
    before = _median_abs_distance(P_limb, theta0)
    # the variables' typical steps: 5 % of a size (log), 1 degree, 1 cm ("jac" scaling stalls the sizes here)
    x_scale = np.concatenate([np.full(n_theta, 0.05), np.tile([0.02, 0.02, 0.02, 0.01, 0.01, 0.01], n_inst)])
    result = least_squares(
        residuals, x0, jac_sparsity=S.tocsr(), method="trf", loss="soft_l1", f_scale=settings.robust_scale,
        x_scale=x_scale, diff_step=1e-4, max_nfev=settings.max_evaluations,
    )  # fmt: skip
    theta, R, t = unpack(result.x)
    q = np.einsum("nji,jn->in", R[owner], P_limb - t[owner].T) if P.size else P
    after = _median_abs_distance(q, theta)
    return GroupFit(
        params=theta,
        instances=n_inst,
        points=int(n_pts.sum()),
        median_distance_before_m=before,
        median_distance_after_m=after,
        success=bool(result.success),
    )


def _median_abs_distance(q: np.ndarray, theta: np.ndarray) -> float:
    if q.shape[1] == 0:
        return float("nan")
    return float(np.median(np.abs(_signed_distance(q, np.repeat(theta[:, None], q.shape[1], axis=1)))))
