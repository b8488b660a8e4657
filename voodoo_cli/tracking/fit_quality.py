"""How well a posed body explains a depth view: the score that picks among initialisation hypotheses.

ICP's own residual only looks from the data to the model, and only at the points it matched: a model
placed facing the sensor on a person seen in profile explains every point of the person (the arms take
the torso's sides) while its shoulders stick out into empty space. The score therefore has two halves,
both truncated at `tau_m` so that a few far points do not dominate:

- data -> model: every point of the person's cluster to the nearest limb surface (all limbs);
- model -> data: the model's surface that faces the sensor, compared with what the sensor saw in the same
  direction. The view is a grid over azimuth (about the up axis, from the sensor at the fixed frame's
  origin) and height, holding the nearest measured horizontal range per cell. A model sample whose cell
  holds nothing nearer than the sample itself should have been seen: it costs its range difference
  (up to `tau_m`; a cell seen *behind* the sample, i.e. seen through the model, costs `tau_m`). A cell
  seen well in front of the sample occludes it (no cost); an empty cell says nothing (no cost).

A person partly outside the sensor's field of view (walking in or out at its side, the head above a
near camera's top edge) is only scored on the part the sensor could see: model samples outside the
field (`FieldOfView`, the angular extent of the whole frame's points) neither cost nor count against
the support.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from voodoo_cli.tracking.boxes import PointGroups, candidate_pairs

__all__ = ["FieldOfView", "FitScore", "ViewGrid", "fit_score", "surface_samples"]

_AZIMUTH_BIN_RAD = np.deg2rad(0.75)
_HEIGHT_BIN_M = 0.04
_OCCLUSION_M = 0.08  # a measurement this much nearer than a model sample hides it
_FIELD_MARGIN_RAD = np.deg2rad(1.5)  # samples this close inside the field's border are treated as outside
_FIELD_PERCENTILES = (0.05, 99.95)  # a few stray points do not widen the field
_FIELD_SAMPLE = 4000  # points enough to find the field's extent


def _wrap(angle_rad: np.ndarray) -> np.ndarray:
    return (angle_rad + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class FieldOfView:
    """The angular extent of what a depth sensor at `origin_xyz` (fixed frame; the frame's origin when the
    measurements do not say where the sensor is) saw, from every point of a frame: azimuth about `up`
    relative to the points' mean direction `centre_rad` (so a view across the +-180 degree line is no
    special case), and elevation above the horizontal (rad). A 360-degree sensor has no sides
    (`full_turn`). The elevation needs the sensor's height: seen from the floor under a camera 1.35 m up,
    the far floor (elevation 0) would hide that the camera never sees the shins of a person 2 m away."""

    centre_rad: float
    azimuth_rad: tuple[float, float]
    elevation_rad: tuple[float, float]
    full_turn: bool
    origin_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def of_points(cls, points: np.ndarray, basis: np.ndarray,
                  origin_xyz: np.ndarray | None = None) -> FieldOfView | None:
        """From points (3, N) fixed frame, the (3, 3) horizontal basis (rows: two horizontals, up) and the
        sensor's position (3,) in the fixed frame (None: the origin)."""
        if points.shape[1] < 10:
            return None
        origin = np.zeros(3) if origin_xyz is None else np.asarray(origin_xyz, dtype=float).reshape(3)
        local = basis @ (points[:, :: max(1, points.shape[1] // _FIELD_SAMPLE)] - origin[:, None])
        az = np.arctan2(local[1], local[0])
        centre = float(np.arctan2(np.sin(az).mean(), np.cos(az).mean()))
        rel = _wrap(az - centre)
        el = np.arctan2(local[2], np.hypot(local[0], local[1]))
        a_lo, a_hi = np.percentile(rel, _FIELD_PERCENTILES)
        e_lo, e_hi = np.percentile(el, _FIELD_PERCENTILES)
        full = bool(a_hi - a_lo > np.deg2rad(300.0))
        return cls(centre, (float(a_lo), float(a_hi)), (float(e_lo), float(e_hi)), full,
                   (float(origin[0]), float(origin[1]), float(origin[2])))  # fmt: skip

    def _local(self, points: np.ndarray, basis: np.ndarray) -> np.ndarray:
        return basis @ (points - np.asarray(self.origin_xyz)[:, None])

    def inside(self, points: np.ndarray, basis: np.ndarray) -> np.ndarray:
        """(N,) bool: points (3, N) fixed frame well inside the field (`_FIELD_MARGIN_RAD` from its border)."""
        local = self._local(points, basis)
        el = np.arctan2(local[2], np.hypot(local[0], local[1]))
        ok = (el > self.elevation_rad[0] + _FIELD_MARGIN_RAD) & (el < self.elevation_rad[1] - _FIELD_MARGIN_RAD)
        if not self.full_turn:
            az = _wrap(np.arctan2(local[1], local[0]) - self.centre_rad)
            ok &= (az > self.azimuth_rad[0] + _FIELD_MARGIN_RAD) & (az < self.azimuth_rad[1] - _FIELD_MARGIN_RAD)
        return ok

    def at_side(self, points: np.ndarray, basis: np.ndarray, margin_rad: float) -> bool:
        """Whether any of the points (3, N) lies within `margin_rad` of the view's left or right side."""
        if self.full_turn or not points.shape[1]:
            return False
        local = self._local(points, basis)
        az = _wrap(np.arctan2(local[1], local[0]) - self.centre_rad)
        return bool(az.min() < self.azimuth_rad[0] + margin_rad or az.max() > self.azimuth_rad[1] - margin_rad)


@dataclass(frozen=True)
class FitScore:
    data_to_model_m: float  # RMS of the truncated point -> nearest surface distances
    model_to_data_m: float  # RMS of the truncated model -> view costs of the visible model samples
    n_model_samples: int  # model samples that were compared (not occluded, cell not empty)
    support: float  # of the visible model samples not hidden by a nearer measurement, those seen within tau_m
    # (each weighted by the cosine between its normal and the direction to the sensor, horizontally)
    in_view: float = 1.0  # of the model samples facing the sensor, those inside its field of view

    @property
    def total_m(self) -> float:
        return float(np.hypot(self.data_to_model_m, self.model_to_data_m))


class ViewGrid:
    """Nearest horizontal range per (azimuth, height) cell of a set of points (3, N), fixed frame.

    With `background` (N,) bool (the static background's points, `background.py`), `static` marks the
    cells whose nearest point is background: a model surface seen there lies on the scene, not on the
    person (a shelf the walker passes is as near as the walker's arm would be)."""

    def __init__(self, points: np.ndarray, basis: np.ndarray, background: np.ndarray | None = None) -> None:
        self.basis = basis  # (3, 3) rows: two horizontal unit vectors and up
        az, rng, h = self._polar(points)
        self.az0 = float(az.min()) if az.size else 0.0
        self.h0 = float(h.min()) if h.size else 0.0
        ia, ih = self._cells(az, h)
        self.shape = (int(ia.max()) + 2 if ia.size else 1, int(ih.max()) + 2 if ih.size else 1)
        self.nearest = np.full(self.shape, np.inf)
        np.minimum.at(self.nearest, (ia, ih), rng)
        self.static: np.ndarray | None = None
        if background is not None and np.any(background):
            nearest_fg = np.full(self.shape, np.inf)
            fg = ~np.asarray(background, dtype=bool)
            np.minimum.at(nearest_fg, (ia[fg], ih[fg]), rng[fg])
            self.static = np.isfinite(self.nearest) & (self.nearest < nearest_fg)

    def _polar(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        local = self.basis @ points
        return np.arctan2(local[1], local[0]), np.hypot(local[0], local[1]), local[2]

    def _cells(self, az: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (np.floor((az - self.az0) / _AZIMUTH_BIN_RAD).astype(np.int64),
                np.floor((h - self.h0) / _HEIGHT_BIN_M).astype(np.int64))  # fmt: skip

    def seen_range(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(range of each point (N,), nearest measured range in its cell (N,), inf where empty/outside)."""
        rng, seen, _ = self.seen(points)
        return rng, seen

    def seen(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`seen_range` plus (N,) bool: the cell's nearest point is static background (all False without)."""
        az, rng, h = self._polar(points)
        ia, ih = self._cells(az, h)
        inside = (ia >= 0) & (ia < self.shape[0]) & (ih >= 0) & (ih < self.shape[1])
        seen = np.full(rng.shape, np.inf)
        seen[inside] = self.nearest[ia[inside], ih[inside]]
        static = np.zeros(rng.shape, dtype=bool)
        if self.static is not None:
            static[inside] = self.static[ia[inside], ih[inside]]
        return rng, seen, static


def surface_samples(params: np.ndarray, n_around: int = 12, n_along: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Side samples of every limb: points (L, S, 3) and outward horizontal-ish normals (L, S, 3), limb frames."""
    theta = np.linspace(0.0, 2.0 * np.pi, n_around, endpoint=False)
    u = (np.arange(n_along) + 0.5) / n_along
    a = params[:, None, 0] + (params[:, None, 2] - params[:, None, 0]) * u  # (L, n_along)
    b = params[:, None, 1] + (params[:, None, 3] - params[:, None, 1]) * u
    c, s = np.cos(theta), np.sin(theta)
    x = a[:, :, None] * c
    y = b[:, :, None] * s
    z = np.broadcast_to((u * params[:, 4:5])[:, :, None], x.shape)
    pts = np.stack([x, y, z], axis=-1).reshape(len(params), -1, 3)
    nx = b[:, :, None] * c  # the cross-section ellipse's outward normal (b cos t, a sin t)
    ny = a[:, :, None] * s
    n = np.stack([nx, ny, np.zeros_like(nx)], axis=-1).reshape(len(params), -1, 3)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    return pts, n


def fit_score(
    cluster: np.ndarray,
    view: ViewGrid,
    limb2fixed: np.ndarray,
    params: np.ndarray,
    samples: tuple[np.ndarray, np.ndarray],
    tau_m: float,
    field: FieldOfView | None = None,
) -> FitScore:
    """Score the poses (L, 4, 4) against the person's points `cluster` (3, K) and the whole `view`.

    `samples` from `surface_samples(params)`; `field` the sensor's field of view (model samples outside
    it are not compared). Lower is better; both halves are in metres.
    """
    if cluster.shape[1]:
        _, pi, d = candidate_pairs(cluster, limb2fixed, params, tau_m)
        nearest = np.full(cluster.shape[1], tau_m)
        if pi.size:
            groups = PointGroups(pi)
            nearest[pi[groups.order][groups.starts]] = np.minimum.reduceat(d[groups.order], groups.starts)
        d2m = float(np.sqrt(np.mean(np.minimum(nearest, tau_m) ** 2)))
    else:
        d2m = float(tau_m)
    pts, normals = samples
    R = limb2fixed[:, :3, :3]
    world = np.einsum("lij,lsj->lsi", R, pts) + limb2fixed[:, None, :3, 3]  # (L, S, 3)
    wn = np.einsum("lij,lsj->lsi", R, normals)
    world = world.reshape(-1, 3)
    wn = wn.reshape(-1, 3)
    up = view.basis[2]
    horizontal = world - np.outer(world @ up, up)
    outward = np.einsum("ij,ij->i", wn, horizontal)  # (N,) normal along the line of sight, horizontally
    facing = outward < 0.0  # the normal points back towards the sensor
    in_view = 1.0
    if field is not None:
        n_facing = int(np.count_nonzero(facing))
        facing &= field.inside(world.T, view.basis)
        in_view = float(np.count_nonzero(facing) / n_facing) if n_facing else 0.0
    rng, seen, static = view.seen(world[facing].T)
    unhidden = seen > rng - _OCCLUSION_M  # includes empty cells (inf): nothing there, or outside the view
    compared = np.isfinite(seen) & unhidden
    # a sample on (or in front of) the static scene is seen through: the person is not where the shelf is
    cost = np.where(static[compared], tau_m, np.minimum(np.abs(rng[compared] - seen[compared]), tau_m))
    m2d = float(np.sqrt(np.mean(cost**2))) if cost.size else float(tau_m)
    # the support weighs each sample by how squarely it faces the sensor: a sample on the model's outline
    # is seen at a grazing angle (mixed pixels, dropouts), and a person thinner than the model leaves the
    # model's outline on the wall behind (a thin subject at 2 m: support 0.40-0.52 against the loss
    # threshold 0.45 while tracked well), where a model on nothing misses its front as well
    n_h = wn[facing] - np.outer(wn[facing] @ up, up)
    w = -outward[facing] / np.maximum(np.linalg.norm(n_h, axis=1) * np.linalg.norm(horizontal[facing], axis=1), 1e-9)
    w = np.clip(w, 0.0, 1.0)
    total_w = float(np.sum(w[unhidden]))
    support = float(np.sum(w[compared & (seen < rng + tau_m) & ~static]) / total_w) if total_w > 0 else 0.0
    return FitScore(d2m, m2d, int(cost.size), support, in_view)
