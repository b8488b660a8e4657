"""Shape calibration: fit the body model's limb sizes to the person in the log itself (paper section 5).

`calibrate(frames, body, tracker_settings, settings, make_tracker)` takes the frames of a calibration
window (the first `window_s` seconds of the log, as measurements) and returns the body to track the
whole log with, plus the report that goes into the poses header (`calibration`):

1. round 0: track the window with the body model as given; the tracker scales it to the person's height
   at initialisation (when the floor or the feet are seen) — the "default (height-scaled) model";
2. from the round's good frames (status tracking, small residual, high inlier ratio; at most
   `max_frames`, spread over the window) fit every limb group's five sizes (`calibrate_fit.fit_group`:
   points on the surface, joint centres, the standing foot on the floor, priors toward the default
   proportions; left/right pairs jointly), and the person's overall scale (the mean of the fitted
   length ratios, which also scales the joints' lateral offsets); when the tracker measured the person's
   height at initialisation, the fitted lengths are scaled so the fitted body's stature stays within
   `stature_tolerance_rel` of that height (a sum of fitted lengths drifts; the measured height does not);
3. track the window again with the fitted body (the tracker's own height scaling off: the sizes are
   the calibration's) and repeat 2-3 `iterations` times;
4. keep the round whose window tracking fitted best (`keep_best`): most frames tracked, then the lowest
   median residual — so a calibration that does not help falls back to the height-scaled model;
5. search the proportions (`proportions`, `proportion_stage` "after_fit"): from the kept round's body,
   each search step scales its limb groups' lengths by each of its ratios (stature and girth kept), tracks
   the window with each, and keeps the ratio nearest 1 whose median residual is within
   `proportion_tie_rel` of the lowest. With "before_fit" the search runs after round 0 instead, and the
   fit keeps the proportions found as its prior.

The tracker reads no files: the caller (the pipeline) reads the window and passes a `make_tracker`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from voodoo_cli.errors import ConfigError
from voodoo_cli.model import BodyModel
from voodoo_cli.settings_io import deep_merge, shipped_document
from voodoo_cli.tracking.calibrate_body import limb_groups, resized_body, with_length_ratio
from voodoo_cli.tracking.calibrate_fit import (
    FitFrame,
    FitSettings,
    assign_points,
    fit_group,
    silhouette_width_ratio,
)
from voodoo_cli.tracking.settings import FIXED_SIZES, TrackerSettings
from voodoo_cli.validation import validate

__all__ = [
    "CalibrationFrame",
    "CalibrationResult",
    "CalibrationSettings",
    "calibrate",
    "calibration_settings_from_json",
    "load_calibration_settings",
]

FORMAT = "voodoo-calibration-settings"
METHOD = (
    "voodoo shape calibration v3: track the first window_s seconds with the height-scaled body model; size "
    "each thick limb group's girth from the width of its outline in the depth points and fit each limb "
    "group's length (left/right pairs jointly) to the points assigned to it (signed point-to-surface "
    "distance), the tracked joint centres and the floor, regularised toward the default proportions "
    "(scipy.optimize.least_squares, soft-L1); re-track the window and repeat; from the best round's sizes, "
    "search the proportions (each search step scales its limb groups' lengths by each of its ratios, the "
    "window tracked again, the best-fitting ratio nearest 1 kept); track the log with the result"
)


@dataclass(frozen=True)
class GoodFrame:
    max_residual_m: float
    min_inlier_ratio: float


@dataclass(frozen=True)
class ScaleBounds:
    min: float
    max: float


@dataclass(frozen=True)
class ProportionSearch:
    """One step of the proportion search: the lengths of `groups` scaled together by each of `ratios`."""

    name: str
    groups: tuple[str, ...]
    ratios: tuple[float, ...]
    tie_rel: float | None = None  # None: the settings' proportion_tie_rel


@dataclass(frozen=True)
class CalibrationSettings:
    """All calibration parameters (`schemas/calibration-config.schema.json` describes each)."""

    window_s: float
    skip_frames: int
    max_frames: int
    min_frames: int
    iterations: int
    keep_best: bool
    scaled_groups: tuple[str, ...]
    good_frame: GoodFrame
    scale: ScaleBounds
    fit: FitSettings
    stature_tolerance_rel: float | None = None  # fitted stature within this of the measured height (None: free)
    proportions: tuple[ProportionSearch, ...] = ()
    proportion_tie_rel: float = 0.01
    proportion_stage: str = "after_fit"  # or "before_fit"

    def to_json(self) -> dict[str, Any]:
        return {"format": FORMAT, "version": 1, **asdict(self)}


def calibration_settings_from_json(doc: dict[str, Any], where: str = "<calibration settings>") -> CalibrationSettings:
    """Check a complete settings document and build `CalibrationSettings`; `ConfigError` naming `where`."""
    validate(doc, "calibration-config", error=ConfigError, path=where)
    if doc["scale"]["min"] > doc["scale"]["max"]:
        raise ConfigError(f"scale.min ({doc['scale']['min']}) exceeds scale.max ({doc['scale']['max']})", path=where)
    if doc["min_frames"] > doc["max_frames"]:
        raise ConfigError(f"min_frames ({doc['min_frames']}) exceeds max_frames ({doc['max_frames']})", path=where)
    return CalibrationSettings(
        window_s=float(doc["window_s"]),
        skip_frames=int(doc["skip_frames"]),
        max_frames=int(doc["max_frames"]),
        min_frames=int(doc["min_frames"]),
        iterations=int(doc["iterations"]),
        keep_best=bool(doc["keep_best"]),
        scaled_groups=tuple(doc["scaled_groups"]),
        good_frame=GoodFrame(**doc["good_frame"]),
        scale=ScaleBounds(**doc["scale"]),
        fit=FitSettings(**doc["fit"]),
        stature_tolerance_rel=None if doc.get("stature_tolerance_rel") is None else float(doc["stature_tolerance_rel"]),
        proportions=tuple(
            ProportionSearch(str(p["name"]), tuple(p["groups"]), tuple(float(r) for r in p["ratios"]),
                             None if p.get("tie_rel") is None else float(p["tie_rel"]))
            for p in doc.get("proportions", ())
        ),
        proportion_tie_rel=float(doc.get("proportion_tie_rel", 0.01)),
        proportion_stage=str(doc.get("proportion_stage", "after_fit")),
    )


def load_calibration_settings(overrides: dict[str, Any] | None = None) -> CalibrationSettings:
    """The shipped defaults (`data/calibration-settings.json`) with `overrides` (nested or dotted keys)."""
    doc = shipped_document("calibration-settings.json")
    where = "calibration-settings.json (shipped)"
    if overrides:
        where = f"{where} with overrides {sorted(overrides)}"
        doc = deep_merge(doc, overrides)
    return calibration_settings_from_json(doc, where)


@dataclass(frozen=True)
class CalibrationFrame:
    """One frame of the calibration window: its index in the log, stamp and measurements (the tracker's
    input), the up direction of the fixed frame, and a forced start pose (`--init`: limb name -> limb2fixed)."""

    index: int
    stamp_ns: int
    measurements: Any  # voodoo_cli.sensors.types.Measurements
    up_fixed: tuple[float, float, float] = (0.0, 0.0, 1.0)
    init: dict[str, np.ndarray] | None = None


@dataclass(frozen=True)
class CalibrationResult:
    """The body to track the log with, the tracker settings for it, and the header's `calibration` object.

    `calibrated` is False when the calibration could not run (too few good frames: `report["reason"]`)
    or kept the uncalibrated round; `body` is then the body model as given and `tracker_settings` unchanged.
    """

    body: BodyModel
    tracker_settings: Any  # TrackerSettings
    report: dict[str, Any]
    calibrated: bool
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class _Round:
    """One tracking of the window: per frame the result and the body the tracker used."""

    results: list[Any]
    bodies: list[BodyModel]

    def quality(self, skip: int) -> tuple[float, float, float]:
        """(tracked fraction, median residual m, mean inlier ratio) over the window after `skip` frames."""
        rs = self.results[skip:] or self.results
        ok = [r for r in rs if r.status != "lost"]
        if not ok:
            return 0.0, float("nan"), float("nan")
        res = [r.residual_m for r in ok if np.isfinite(r.residual_m)]
        inl = [r.inlier_ratio for r in ok if np.isfinite(r.inlier_ratio)]
        return len(ok) / len(rs), float(np.median(res)) if res else float("nan"), float(np.mean(inl)) if inl else 0.0


def _track_window(frames: Sequence[CalibrationFrame], body: BodyModel, tracker_settings: Any,
                  make_tracker: Callable[..., Any]) -> _Round:  # fmt: skip
    if isinstance(tracker_settings, TrackerSettings) and tracker_settings.laser_legs.weight > 0:
        # the shins' pull onto the laser's leg sections is left out of the windows: its target lies the
        # body's own shin radius behind the seen arc, so the windows' residuals would rank the bodies by
        # their shin radius too (the default subject then got legs 0.94 as long); the log is tracked with it
        tracker_settings = replace(tracker_settings, laser_legs=replace(tracker_settings.laser_legs, weight=0.0))
    tracker = make_tracker(body, tracker_settings, frames[0].up_fixed)
    results, bodies = [], []
    for f in frames:
        results.append(tracker.track(f.stamp_ns, f.measurements, init=f.init))
        used = getattr(tracker, "body", body)  # the tracker scales the body it was given at initialisation
        bodies.append(used if isinstance(used, BodyModel) else body)
    return _Round(results, bodies)


def _good_frames(rnd: _Round, settings: CalibrationSettings) -> list[int]:
    """Indices into the window of the frames to fit: good ones, at most `max_frames`, spread evenly."""
    g = settings.good_frame
    good = [
        i for i, r in enumerate(rnd.results)
        if i >= settings.skip_frames and r.status == "tracking"
        and np.isfinite(r.residual_m) and r.residual_m <= g.max_residual_m
        and (not np.isfinite(r.inlier_ratio) or r.inlier_ratio >= g.min_inlier_ratio)
    ]  # fmt: skip
    if len(good) > settings.max_frames:
        pick = np.round(np.linspace(0, len(good) - 1, settings.max_frames)).astype(int)
        good = [good[i] for i in pick]
    return good


def _floor(points_xyz: np.ndarray, up: np.ndarray) -> float | None:
    """Floor height along `up`, or None when no floor is seen.

    The lowest 1 % of the points lies in the floor's noise below it; the floor is the median of the points
    up to 6 cm above that level, when they are a floor: at least 2 % of the points, spread over a metre.
    """
    if len(points_xyz) < 200:
        return None
    h = points_xyz @ up
    low = float(np.percentile(h, 1.0))
    near = h < low + 0.06
    if near.sum() < 0.02 * len(points_xyz):
        return None
    band = points_xyz[near]
    spread = band - np.outer(band @ up, up)
    if float(np.max(np.ptp(spread, axis=0))) < 1.0:
        return None
    return float(np.median(h[near]))


def _sizes_json(params: np.ndarray) -> dict[str, Any]:
    return {
        "bottom_radii_m": [round(float(params[0]), 5), round(float(params[1]), 5)],
        "top_radii_m": [round(float(params[2]), 5), round(float(params[3]), 5)],
        "length_m": round(float(params[4]), 5),
    }


def _fit_round(
    rnd: _Round, picked: list[int], frames: Sequence[CalibrationFrame], base: BodyModel, scale: float,
    settings: CalibrationSettings,
) -> tuple[np.ndarray, float, dict[str, Any]]:  # fmt: skip
    """New sizes (L, 5) for `base`'s limbs, the new overall scale, and per-group figures."""
    fit_frames = []
    for i in picked:
        r, body = rnd.results[i], rnd.bodies[i]
        m = frames[i].measurements
        up = np.asarray(frames[i].up_fixed, dtype=float)
        up = up / np.linalg.norm(up)
        pts = np.asarray(m.points_xyz, dtype=float).reshape(-1, 3)
        fit_frames.append(FitFrame(
            index=frames[i].index,
            limb2fixed=np.stack([r.limb2fixed[n] for n in body.limb_names]),
            body=body,
            points_xyz=pts,
            weights=np.asarray(m.point_weights, dtype=float),
            up=up,
            floor=_floor(pts, up),
        ))  # fmt: skip
    assigned = [assign_points(f, settings.fit) for f in fit_frames]
    current = fit_frames[0].body
    base_params = base.params()
    new = current.params().copy()
    figures: dict[str, Any] = {}
    lo, hi = settings.scale.min, settings.scale.max
    log_ratios, weights = [], []
    groups = limb_groups(base)
    # thick limbs first: their radii are fitted; limbs thinner than min_fit_radius_m (ToF noise and the
    # neighbours' points swamp their curvature and outline) take the thick limbs' mean girth factor and fit
    # their length. Judged on the body model's sizes, not the person's: a tall person's upper arm (5.1 cm
    # at 1.925 m) is still an arm beside the torso, whose outline read 1.8 times too wide
    thick = {g: float(np.mean(base_params[base.limb_names.index(n[0]), :4])) >= settings.fit.min_fit_radius_m
             for g, n in groups.items()}  # fmt: skip
    girth_logs, girth_w = [], []
    for group in sorted(groups, key=lambda g: not thick[g]):
        names = groups[group]
        i0 = base.limb_names.index(names[0])
        if group in settings.scaled_groups:
            continue  # sized with the overall scale below
        start = current.limb(names[0]).params.copy()
        radii = None if thick[group] else "fixed"
        width = None
        if thick[group] and settings.fit.radii == "width":
            # the girth from the outline, the length from the joints (a larger limb set further back fits
            # the visible front about as well: the points alone do not fix the girth)
            width = silhouette_width_ratio(names, fit_frames, assigned)
            if width is not None:
                start[:4] *= np.clip(width.ratio, lo, hi)
            radii = "fixed"
        elif not thick[group] and girth_logs:
            start[:4] = base_params[i0, :4] * scale * np.exp(np.average(girth_logs, weights=girth_w))
        fit = fit_group(names, fit_frames, assigned, base, start, scale, settings.fit, radii=radii)
        if fit is None:
            figures[group] = {"limbs": list(names), "instances": 0}
            continue
        params = np.clip(fit.params, base_params[i0] * lo * 0.5, base_params[i0] * hi * 1.5)
        params[4] = np.clip(fit.params[4], base_params[i0, 4] * lo, base_params[i0, 4] * hi)
        if thick[group]:
            girth_logs.append(float(np.mean(np.log(params[:4] / (base_params[i0, :4] * scale)))))
            girth_w.append(fit.points)
        for n in names:
            new[base.limb_names.index(n)] = params
        log_ratios.append(np.log(params[4] / base_params[i0, 4]))
        weights.append(base_params[i0, 4] * len(names))
        figures[group] = {
            "limbs": list(names),
            "radii": (settings.fit.radii if thick[group] else "girth of the thick limbs"),
            **({"width_ratio": round(width.ratio, 4), "width_instances": width.instances} if width else {}),
            "instances": fit.instances,
            "points": fit.points,
            "median_distance_mm_before": round(1000 * fit.median_distance_before_m, 2),
            "median_distance_mm_after": round(1000 * fit.median_distance_after_m, 2),
            "converged": fit.success,
        }
    new_scale = float(np.clip(np.exp(np.average(log_ratios, weights=weights)) if log_ratios else scale, lo, hi))
    for group in settings.scaled_groups:
        for n in groups.get(group, ()):
            new[base.limb_names.index(n)] = base_params[base.limb_names.index(n)] * new_scale
        if group in groups:
            figures[group] = {"limbs": list(groups[group]), "radii": "overall scale", "length": "overall scale"}
    return new, new_scale, figures


def _within_stature(params: np.ndarray, scale: float, base: BodyModel, measured_height_m: float | None,
                    tolerance_rel: float | None) -> tuple[BodyModel, float]:
    """`resized_body(base, params, scale)` and its scale, with its lengths (and `scale`) multiplied by one
    factor so its stature lies within `tolerance_rel` of `measured_height_m` (unchanged when either is None).

    The stature is a sum of fitted lengths, and their errors add up: on the motion-capture subjects of the
    accuracy matrix, whose trunk is shorter and legs longer than the default proportions, the free fit
    made a 1.75 m person 1.84-1.89 m tall, while the height measured at initialisation (head cluster to
    floor) read 1.72-1.73 m (docs/calibration.md "Stature")."""
    name = f"{base.name}-calibrated"
    model = resized_body(base, params, scale, name=name)
    if measured_height_m is None or tolerance_rel is None:
        return model, scale
    fitted = model.height_m()
    low_m, high_m = measured_height_m * (1.0 - tolerance_rel), measured_height_m * (1.0 + tolerance_rel)
    wanted = float(np.clip(fitted, low_m, high_m))
    if abs(wanted - fitted) < 1e-6:
        return model, scale
    factor = wanted / fitted
    params = params.copy()
    params[:, 4] *= factor
    return resized_body(base, params, scale * factor, name=name), scale * factor


def _search_proportions(
    frames: Sequence[CalibrationFrame], body: BodyModel, first: _Round, tracker_settings: Any,
    settings: CalibrationSettings, make_tracker: Callable[..., Any],
) -> tuple[BodyModel, _Round | None, list[dict[str, Any]]]:  # fmt: skip
    """The body with the proportions that track the window best, its round (None: `body` kept), a report.

    `body` is the body `first` was tracked with, `tracker_settings` those it was tracked with (scaling to
    the person's height or not). Why a search and not the size fit: the fit sizes one limb group at a time
    against joint centres the tracker found with the old proportions, so a leg 12 cm short stays within a
    few centimetres of where it was (docs/calibration.md "Proportions"). Tracking the window with longer
    legs moves the hips, knees and ankles together, and the window's residual tells which legs the person
    has. Every candidate has `body`'s stature and girth (`calibrate_body.with_length_ratio`).
    """
    groups = limb_groups(body)
    skip = settings.skip_frames
    current, current_round, report = body, first, []
    for step in settings.proportions:
        names = [n for g in step.groups if g in groups for n in groups[g]]
        if not names:
            report.append({"name": step.name, "groups": list(step.groups),
                           "skipped": "the body model has no such limbs"})  # fmt: skip
            continue
        tried: list[tuple[float, BodyModel, _Round]] = [(1.0, current, current_round)]
        for ratio in sorted(set(step.ratios) - {1.0}):
            model = with_length_ratio(current, names, ratio)
            tried.append((ratio, model, _track_window(frames, model, tracker_settings, make_tracker)))
        quality = [rnd.quality(skip) for _, _, rnd in tried]
        res = [q[1] if np.isfinite(q[1]) else np.inf for q in quality]
        tracked = [round(q[0], 2) for q in quality]
        best = min(range(len(tried)), key=lambda i: (-tracked[i], res[i]))
        # nearest to the proportions already found, among those that fit as well as the best
        near = sorted(range(len(tried)), key=lambda i: abs(np.log(tried[i][0])))
        tie = settings.proportion_tie_rel if step.tie_rel is None else step.tie_rel
        chosen = next(i for i in near if tracked[i] >= tracked[best] and res[i] <= res[best] * (1.0 + tie))
        ratio, current, current_round = tried[chosen]
        report.append({
            "name": step.name, "groups": [g for g in step.groups if g in groups],
            "ratios": [round(r, 4) for r, _, _ in tried],
            "tracked_pct": [round(100 * q[0], 2) for q in quality],
            "median_residual_m": [_finite(q[1]) for q in quality],
            "chosen_ratio": round(ratio, 4),
        })  # fmt: skip
    return current, (None if current is body else current_round), report


def _body_scale(used: BodyModel, base: BodyModel) -> float:
    """The overall scale of a body relative to `base` (length-weighted mean of the length ratios)."""
    a, b = used.params()[:, 4], base.params()[:, 4]
    return float(np.exp(np.average(np.log(a / b), weights=b)))


def calibrate(
    frames: Sequence[CalibrationFrame],
    body: BodyModel,
    tracker_settings: Any,
    settings: CalibrationSettings,
    make_tracker: Callable[..., Any],
) -> CalibrationResult:
    """Fit `body`'s limb sizes to the person seen in `frames` (see the module docstring).

    `make_tracker(body, tracker_settings, up_fixed)` returns a fresh `voodoo_cli.tracking.Tracker` (or a
    stand-in with the same `track`); `tracker_settings` are the run's. Never raises for data that does not
    allow a calibration: the result says why and carries the body as given.
    """
    # the calibration searches the proportions itself (step 5) and reads the girth itself (step 2): the
    # tracker's own search and reading while tracking (`proportions`, `girth`) are off in every tracking
    # of the window and of the log
    run_settings = tracker_settings
    tracker_settings = tracker_settings.replace({"proportions.trials": 0, "girth.frames": 0})
    fixed_settings = tracker_settings.replace(FIXED_SIZES)
    base_report: dict[str, Any] = {
        "method": METHOD,
        "settings": settings.to_json(),
        "window": {
            "frames": len(frames),
            "first_frame": frames[0].index if frames else None,
            "last_frame": frames[-1].index if frames else None,
            "start_ns": int(frames[0].stamp_ns) if frames else None,
            "end_ns": int(frames[-1].stamp_ns) if frames else None,
        },
    }

    def failed(reason: str) -> CalibrationResult:
        report = {**base_report, "status": "failed", "reason": reason}
        return CalibrationResult(body, run_settings, report, False, (f"--calibrate: {reason}; tracking with "
                                                                         "the body model's sizes",))  # fmt: skip

    if len(frames) < settings.min_frames:
        return failed(f"the calibration window holds {len(frames)} frames, at least {settings.min_frames} needed")
    rounds = [_track_window(frames, body, tracker_settings, make_tracker)]
    models: list[BodyModel] = [rounds[0].bodies[-1]]
    kinds = ["height_scaled"]

    def add_round(rnd: _Round, model: BodyModel, kind: str) -> None:
        rounds.append(rnd)
        models.append(model)
        kinds.append(kind)

    base, searched, proportion_report = body, None, []
    if settings.proportion_stage == "before_fit":  # the size fit then keeps them as its prior (`base`)
        base, searched, proportion_report = _search_proportions(frames, body, rounds[0], tracker_settings, settings,
                                                                make_tracker)  # fmt: skip
    if searched is not None:
        add_round(searched, searched.bodies[-1], "proportions")
    scale = _body_scale(models[-1], base)
    # a tracker that measured the person's height (feet on the floor) replaced the body by a scaled copy
    measured_height_m = models[-1].height_m() if models[-1] is not base else None
    used_frames: list[int] = []
    group_figures: dict[str, Any] = {}
    for k in range(settings.iterations):
        picked = _good_frames(rounds[-1], settings)
        if len(picked) < settings.min_frames:
            if k == 0 and searched is None:
                return failed(f"only {len(picked)} good frames in the calibration window, at least "
                              f"{settings.min_frames} needed")  # fmt: skip
            break
        params, scale, group_figures = _fit_round(rounds[-1], picked, frames, base, scale, settings)
        used_frames = [frames[i].index for i in picked]
        model, scale = _within_stature(params, scale, base, measured_height_m, settings.stature_tolerance_rel)
        add_round(_track_window(frames, model, fixed_settings, make_tracker), model, "fit")
    qualities = [r.quality(settings.skip_frames) for r in rounds]
    chosen = len(rounds) - 1
    if settings.keep_best:
        key = [(-round(t, 2), res if np.isfinite(res) else np.inf) for t, res, _ in qualities]
        chosen = min(range(len(rounds)), key=lambda i: key[i])
    if settings.proportion_stage == "after_fit":
        # the girth is the fit's by now: a too-thick model no longer passes for other proportions
        start_settings = fixed_settings if chosen > 0 else tracker_settings
        _, searched, proportion_report = _search_proportions(frames, models[chosen], rounds[chosen],
                                                             start_settings, settings, make_tracker)  # fmt: skip
        if searched is not None:
            add_round(searched, searched.bodies[-1], "proportions")
            qualities.append(searched.quality(settings.skip_frames))
            chosen = len(rounds) - 1
    history = [_round_json(k, kinds[k], models[k], body, q, len(_good_frames(r, settings)))
               for k, (r, q) in enumerate(zip(rounds, qualities))]  # fmt: skip
    final = models[chosen]
    limbs = {
        n: {"default": _sizes_json(body.limbs[i].params), "fitted": _sizes_json(final.limbs[i].params),
            "ratio": [round(float(v), 4) for v in final.limbs[i].params / body.limbs[i].params]}
        for i, n in enumerate(body.limb_names)
    }  # fmt: skip
    report = {
        **base_report,
        "status": "calibrated" if chosen > 0 else "kept_height_scaled",
        "frames_used": used_frames,
        "proportions": proportion_report,
        "rounds": history,
        "chosen_round": chosen,
        "scale": round(_body_scale(final, body), 4),
        "height_m": {"body_model": round(body.height_m(), 4), "height_scaled": round(models[0].height_m(), 4),
                     "calibrated": round(final.height_m(), 4)},
        "limbs": limbs,
        "groups": group_figures,
        "residual_m": {
            "before": _finite(qualities[0][1]),
            "after": _finite(qualities[chosen][1]),
            "what": "median over the window's tracked frames of the tracker's residual (weighted RMS distance of "
            "the measured correspondences)",
        },
    }
    warnings: tuple[str, ...] = ()
    if chosen == 0:
        warnings = ("--calibrate: the fitted sizes did not track the calibration window better than the "
                    "height-scaled body model; tracking as without --calibrate",)  # fmt: skip
    # nothing calibrated: the log is tracked as without --calibrate, the tracker's own girth reading and
    # proportion trials on (as when the calibration fails; off, walk-B of the matrix: 51.8 -> 55.3 mm)
    return CalibrationResult(final, fixed_settings if chosen > 0 else run_settings, report, chosen > 0, warnings)


def _finite(v: float) -> float | None:
    return round(float(v), 5) if np.isfinite(v) else None


def _round_json(k: int, kind: str, model: BodyModel, base: BodyModel, q: tuple[float, float, float],
                good: int) -> dict[str, Any]:  # fmt: skip
    return {
        "round": k,
        "kind": kind,
        "scale": round(_body_scale(model, base), 4),
        "height_m": round(model.height_m(), 4),
        "tracked_pct": round(100 * q[0], 2),
        "median_residual_m": _finite(q[1]),
        "mean_inlier_ratio": _finite(q[2]),
        "good_frames": good,
    }
