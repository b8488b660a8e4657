"""One ICP step of the tracker: per-stage medians at 1,000 / 3,000 / 10,000 measurements, against
baselines run in the same process: the former pure-numpy closest point and moments
(tests/tracking/closest_point_reference.py, swapped in for a second, interleaved run), linear scaling, and
naive per-point / per-limb variants.

    /work/venv/bin/python benchmarks/bench_icp.py            # timing
    /work/venv/bin/python benchmarks/bench_icp.py --ratio    # the r-direction experiment (docs/tracker.md)

Synthetic data: the default human rendered from its own model (tests/tracking/tracking_synth.py).
Prints medians and ratios only; wall-clock numbers depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "tracking"))

import closest_point_reference
from tracking_synth import (
    facing_camera,
    joint_errors,
    measurements,
    perturb,
    pose_body,
    random_rotvecs,
    render,
)

from voodoo_cli.model import load_body_model
from voodoo_cli.tracking import Tracker, icp, load_settings
from voodoo_cli.tracking.closest_point import closest_point_on_limbs
from voodoo_cli.tracking.icp import run_icp
from voodoo_cli.tracking.rigid_fit import fit_rigid, moments
from voodoo_cli.tracking.types import STEP_STAGES


def _frame(body, n_points: int, rng):
    truth = pose_body(body, facing_camera(2.5), random_rotvecs(body, rng, 0.5))
    # a ToF-like view (one side, self-occlusion, 1 cm noise along the rays) at a resolution giving n points
    scale = np.sqrt(n_points / 2400.0)
    cloud = render(body, truth, width=int(176 * scale) + 1, height=int(144 * scale) + 1, noise_m=0.01, rng=rng)
    cloud = cloud[rng.choice(len(cloud), size=min(n_points, len(cloud)), replace=False)]
    settings = load_settings(
        overrides={
            "downsampling.factor": 1.0,
            "downsampling.max_points_per_limb": 100000,
            # never converge: every run times exactly the steps asked for
            "icp.epsilon_m": 0.0,
        }
    )  # fmt: skip
    tracker = Tracker(body, settings)
    start = perturb(truth, rng, 0.02, 0.02)
    start_arr = np.stack([start[n] for n in body.limb_names])
    frame, counts, _ = tracker.prepare_frame(
        np.ascontiguousarray(cloud.T), np.ones(len(cloud)), measurements(cloud), start_arr
    )
    return tracker, frame, start_arr, counts


_PATHS = {
    "compiled": (icp.closest_point_on_limbs, icp.moments),
    "numpy": (closest_point_reference.closest_point_on_limbs_numpy, closest_point_reference.moments_numpy),
}


def _use(path: str) -> None:
    """Swap the closest point and the moments that `run_icp` calls (module attributes of icp.py)."""
    icp.closest_point_on_limbs, icp.moments = _PATHS[path]


def bench_steps(repeats: int) -> None:
    body = load_body_model()
    rng = np.random.default_rng(0)
    print(f"one ICP step: cold = the first (full closest-point search), warm = the second; median of {repeats},")
    print("the compiled path and the former numpy path interleaved in this process")
    print(
        f"{'points':>7} {'rows':>6} {'path':>8} "
        + " ".join(f"{k:>13}" for k in STEP_STAGES)
        + f" {'cold us':>8} {'warm us':>8} {'us/point':>8}"
    )
    per_point = {}
    for n in (1000, 3000, 10000):
        tracker, frame, start, counts = _frame(body, n, rng)
        cold = {p: {k: [] for k in (*STEP_STAGES, "step")} for p in _PATHS}
        warm = {p: [] for p in _PATHS}
        for path in _PATHS:  # warm-up (compiles on a first run without cache)
            _use(path)
            run_icp(start, frame, tracker.tables, tracker.settings, 2, time.perf_counter)
        for _ in range(repeats):
            for path in _PATHS:
                _use(path)
                r = run_icp(start, frame, tracker.tables, tracker.settings, 2, time.perf_counter)
                for k in STEP_STAGES:
                    cold[path][k].append(r.steps[0].seconds[k])
                cold[path]["step"].append(sum(r.steps[0].seconds.values()))
                warm[path].append(sum(r.steps[1].seconds.values()))
        _use("compiled")
        med = {}
        for path in _PATHS:
            m = {k: 1e6 * float(np.median(v)) for k, v in cold[path].items()}
            m["warm"] = 1e6 * float(np.median(warm[path]))
            med[path] = m
            if path == "compiled":
                per_point[n] = m["warm"] / counts[2]
            print(f"{counts[2]:>7} {frame.limb.size:>6} {path:>8} "
                  + " ".join(f"{m[k]:>10.0f} us" for k in STEP_STAGES)
                  + f" {m['step']:>8.0f} {m['warm']:>8.0f} {m['warm'] / counts[2]:>8.3f}")  # fmt: skip
        c, p = med["compiled"], med["numpy"]
        print(f"{'':>7} {'':>6} {'numpy/compiled':>8}: closest point x{p['closest_point'] / c['closest_point']:.1f}, "
              f"joints x{p['joints'] / c['joints']:.1f}, cold step x{p['step'] / c['step']:.1f}, "
              f"warm step x{p['warm'] / c['warm']:.1f}")  # fmt: skip
    print(
        f"linear scaling (compiled, warm step): us/point at 10k / at 1k = {per_point[10000] / per_point[1000]:.2f} "
        "(1 = linear; < 1: fixed costs amortised)"
    )

    # naive baselines, same process: a Python loop over limbs for the fit, and over points for the closest point
    tracker, frame, start, _ = _frame(body, 3000, rng)
    L = tracker.tables.n_limbs
    x = rng.normal(size=(3, frame.limb.size))
    p = x + 0.01
    w = np.ones(frame.limb.size)

    def naive_fit():
        out = []
        for k in range(L):
            m = frame.limb == k
            xs, ps, ws = x[:, m], p[:, m], w[m]
            mx = (xs * ws).sum(1) / ws.sum()
            mp = (ps * ws).sum(1) / ws.sum()
            H = ((xs - mx[:, None]) * ws) @ (ps - mp[:, None]).T
            U, _, Vt = np.linalg.svd(H)
            out.append(Vt.T @ U.T)
        return out

    def batched_fit():
        return fit_rigid(moments(x, p, w, frame.limb, L))

    t_naive = _median(naive_fit, repeats)
    t_batch = _median(batched_fit, repeats)
    print(f"fit over {frame.limb.size} rows: per-limb loop {t_naive * 1e6:.0f} us, batched {t_batch * 1e6:.0f} us "
          f"(x{t_naive / t_batch:.1f})")  # fmt: skip
    q = rng.normal(0, 0.1, (3, 300))
    params = np.repeat(tracker.tables.params[0][:, None], 300, axis=1)

    def per_point():
        for i in range(q.shape[1]):
            closest_point_on_limbs(q[:, i : i + 1], params[:, i : i + 1])

    t_loop = _median(per_point, 3) / 300
    t_vec = _median(lambda: closest_point_on_limbs(q, params), repeats) / 300
    print(f"closest point per point: Python loop over points {t_loop * 1e6:.1f} us, vectorised {t_vec * 1e6:.3f} us "
          f"(x{t_loop / t_vec:.0f})")  # fmt: skip


def _median(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def ratio_experiment(sequences: int, frames: int) -> None:
    """Both readings of the paper's ratio r on moving, one-sided, noisy synthetic sequences."""
    body = load_body_model()
    configs = [
        (reading, r) for reading in ("artificial_per_measured", "measured_per_artificial") for r in (0.4, 0.55, 0.7)
    ]
    print(
        f"mean / 95th-percentile joint error over {sequences} sequences x {frames} frames (one-sided view, 1 cm noise)"
    )
    for reading, r in configs:
        settings = load_settings(overrides={"joints.ratio": r, "joints.ratio_reading": reading})
        errs = []
        for seq in range(sequences):
            rng = np.random.default_rng(100 + seq)
            a, b = random_rotvecs(body, rng), random_rotvecs(body, rng)
            tracker = Tracker(body, settings)
            for i in range(frames):
                s = i / (frames - 1)
                rv = {k: (1 - s) * a[k] + s * b[k] for k in a}
                truth = pose_body(body, facing_camera(2.6, -0.3 + 0.6 * s), rv)
                pts = render(body, truth, noise_m=0.01, rng=rng)
                init = perturb(truth, rng, 0.03, 0.03) if i == 0 else None
                res = tracker.track(i, measurements(pts), init=init)
                errs += list(joint_errors(body, res.limb2fixed, truth).values())
        errs = np.array(errs)
        print(
            f"  {reading:>24} r={r:<4}: mean {1000 * errs.mean():5.1f} mm, p95 {1000 * np.percentile(errs, 95):5.1f} mm"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ratio", action="store_true", help="run the r-direction experiment instead of the timing")
    ap.add_argument("--repeats", type=int, default=50)
    args = ap.parse_args()
    if args.ratio:
        ratio_experiment(sequences=6, frames=25)
    else:
        bench_steps(args.repeats)


if __name__ == "__main__":
    main()
