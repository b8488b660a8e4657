#!/usr/bin/env python3
"""The accuracy matrix of issue 4: simulate logs, track them, evaluate them, write the tables.

    python evaluation/run_matrix.py                 # the full matrix (~10-20 min on one core)
    python evaluation/run_matrix.py --quick         # a small subset (~2 min), results in results/quick/
    python evaluation/run_matrix.py --jobs 2 --tables fusion,recovery

What it runs, all through the real `voodoo` command (each command is printed before it runs):

1. `voodoo simulate` of every log of the plan (built-in motions bow/wave/walk and the real motion capture
   in ../shared/data/bvh/), for a nominal subject and two varied ones per motion (height +-10 %, girth
   +-20 %, distance 2-4 m, orientation +-30 deg), plus logs with leave/jump events. Fixed seeds: the
   logs are byte-identical from run to run and are reused when the command that made them and the
   simulator's code (`voodoo_cli/sim/`, fingerprinted) are unchanged (`--fresh` regenerates them).
2. `voodoo track` of every run (a log with a sensor selection, with or without `--calibrate`), always
   with `--force`: the tracker's code changes without its settings changing.
3. `voodoo eval --format json` of every run against the log's own ground truth; recovery runs are also
   analysed frame by frame (`voodoo_cli.evaluation.recovery`).
4. The tables, as Markdown (`accuracy.md`) and CSV (one per table) in `evaluation/results/`
   (`evaluation/results/quick/` with `--quick`).

Work files (logs, poses, per-run eval outputs) go to `evaluation/work/` (not committed).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import os
import shlex
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
BVH_DIR = REPO.parent / "shared" / "data" / "bvh"
TABLES = ("accuracy", "fusion", "laser", "calibration", "recovery")
TARGET_MEAN_MM = 35.0
TARGET_WITHIN_PCT = 98.0
TARGET_WRIST_CUT_PCT = 30.0
ALL_SENSORS = "tof,camera,laser"
# The person is in view when at least half the joints project into the depth image (truth
# `tof_visible_fraction`): the BVH walks start and end outside the view, where nothing can be tracked.
IN_VIEW_FRACTION = 0.5

# Subjects: nominal, and per motion two varied ones (height +-10 % of the default 1.75 m, girth +-20 %,
# distance 2 or 4 m, yaw +-30 deg from the motion's base heading), combined so that every extreme meets
# every other one somewhere in the matrix.
NOMINAL = (1.75, 1.0, 2.8, 0.0)
VARIANTS = {  # motion -> (A, B), each (height_m, girth, distance_m, yaw offset deg)
    "bow": ((1.925, 0.8, 2.0, 30.0), (1.575, 1.2, 4.0, -30.0)),
    "wave": ((1.925, 1.2, 2.0, -30.0), (1.575, 0.8, 4.0, 30.0)),
    "walk": ((1.925, 0.8, 4.0, -30.0), (1.575, 1.2, 2.0, 30.0)),
    "cmu_walk": ((1.925, 1.2, 4.0, 30.0), (1.575, 0.8, 2.0, -30.0)),
    "cmu_hop": ((1.925, 0.8, 2.0, -30.0), (1.575, 1.2, 4.0, 30.0)),
    "meredith_walk": ((1.925, 1.2, 4.0, -30.0), (1.575, 0.8, 2.0, 30.0)),
}
VARIANTS.update({f"{m}_across": VARIANTS[m] for m in ("cmu_walk", "cmu_hop", "meredith_walk")})
# motion -> (simulate arguments, base yaw deg, full duration s (None: the whole BVH file)). The motion capture
# walks, hops and turns on a treadmill (`--in-place`: the travel taken away), so that the person stays at the
# subject's distance and faces the robot within the subject's +-30 degrees, as the matrix asks.
_CMU_WALK, _CMU_HOP = str(BVH_DIR / "cmu_131_01_walk.bvh"), str(BVH_DIR / "cmu_131_03_hop.bvh")
_MEREDITH = str(BVH_DIR / "pymo_walk_meredith.bvh")
MOTIONS = {
    "bow": (("--motion", "bow"), 0.0, 10.0),
    "wave": (("--motion", "wave"), 0.0, 10.0),
    "walk": (("--motion", "walk"), 90.0, 8.0),
    "cmu_walk": (("--bvh", _CMU_WALK, "--in-place"), 0.0, None),
    "cmu_hop": (("--bvh", _CMU_HOP, "--in-place"), 0.0, None),
    "meredith_walk": (("--bvh", _MEREDITH, "--in-place"), 0.0, None),
}
# The same motion capture travelling across the view as recorded (yaw 90 +-30: beyond the issue's +-30
# degrees; the person walks in and out of a view 2.2 m wide at 2.8 m): a table of their own.
ACROSS = {
    "cmu_walk_across": (("--bvh", _CMU_WALK), 90.0, None),
    "cmu_hop_across": (("--bvh", _CMU_HOP), 90.0, None),
    "meredith_walk_across": (("--bvh", _MEREDITH), 90.0, None),
}
ALL_MOTIONS = {**MOTIONS, **ACROSS}
QUICK_DURATION_S = 4.0


# --- the plan ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LogSpec:
    name: str
    motion: str
    height_m: float
    girth: float
    distance_m: float
    yaw_deg: float
    seed: int
    duration_s: float | None
    events: tuple[str, ...] = ()

    @property
    def needs_bvh(self) -> bool:
        return ALL_MOTIONS[self.motion][0][0] == "--bvh"

    @property
    def across(self) -> bool:
        """The person travels across the view, in and out of it (`ACROSS`)."""
        return self.motion in ACROSS

    def simulate_args(self, path: Path) -> list[str]:
        args = [*ALL_MOTIONS[self.motion][0]]
        if self.duration_s is not None:
            args += ["--duration", f"{self.duration_s:g}"]
        args += ["--height", f"{self.height_m:g}", "--girth", f"{self.girth:g}",
                 "--distance", f"{self.distance_m:g}", "--yaw", f"{self.yaw_deg:g}", "--seed", str(self.seed)]
        for event in self.events:
            args += ["--event", event]
        return ["simulate", *args, "-o", str(path)]


@dataclass(frozen=True)
class RunSpec:
    log: LogSpec
    sensors: str | None = None  # None: every sensor of the log
    calibrate: bool = False
    init_from: RunSpec | None = None  # start from frame 0 of that run's poses (`voodoo track --init`)
    in_view_only: bool = False  # track only the longest stretch with the person in view (--start/--end)
    fixed_sizes: bool = False  # `voodoo track --fixed-sizes`: the body model's sizes, none learned
    ensemble: bool = False  # `voodoo track --ensemble`: several trackers, each frame from the best

    @property
    def tag(self) -> str:
        tag = (self.sensors or "default").replace(",", "+") + ("-calibrate" if self.calibrate else "")
        tag += ("-inview" if self.in_view_only else "") + ("-fixed-sizes" if self.fixed_sizes else "")
        tag += "-ensemble" if self.ensemble else ""
        return tag + (f"-init-{self.init_from.tag}" if self.init_from else "")

    @property
    def key(self) -> tuple[str, str, bool, str, bool, bool, bool]:
        return (self.log.name, self.sensors or "", self.calibrate, self.init_from.tag if self.init_from else "",
                self.in_view_only, self.fixed_sizes, self.ensemble)


@dataclass
class Plan:
    logs: dict[str, LogSpec] = field(default_factory=dict)
    accuracy: list[RunSpec] = field(default_factory=list)
    across: list[RunSpec] = field(default_factory=list)  # the walks across the view: in view only
    fusion: list[tuple[str, RunSpec]] = field(default_factory=list)  # (row label, run)
    laser: list[tuple[RunSpec, RunSpec]] = field(default_factory=list)  # (without, with)
    # (the body model's sizes kept, without --calibrate (the sizes learned while tracking), with it)
    calibration: list[tuple[RunSpec, RunSpec, RunSpec]] = field(default_factory=list)
    recovery: list[RunSpec] = field(default_factory=list)
    whole: list[tuple[RunSpec, RunSpec]] = field(default_factory=list)  # BVH logs: (whole log, in view only)

    def add_log(self, log: LogSpec) -> LogSpec:
        self.logs[log.name] = log
        return log

    def runs(self, tables: tuple[str, ...]) -> list[RunSpec]:
        chosen: list[RunSpec] = []
        if "accuracy" in tables:
            chosen += self.accuracy + self.across + [whole for whole, _ in self.whole]
        if "fusion" in tables:
            chosen += [r for _, r in self.fusion]
        if "laser" in tables:
            chosen += [r for pair in self.laser for r in pair]
        if "calibration" in tables:
            chosen += [r for pair in self.calibration for r in pair]
        if "recovery" in tables:
            chosen += self.recovery
        chosen += [r.init_from for r in chosen if r.init_from is not None]
        unique: dict[tuple, RunSpec] = {}
        for run in chosen:
            unique.setdefault(run.key, run)
        return list(unique.values())


def _subject_log(motion: str, variant: str, subject: tuple[float, float, float, float], seed: int,
                 duration_s: float | None) -> LogSpec:
    height, girth, distance, yaw_offset = subject
    return LogSpec(name=f"{motion}-{variant}", motion=motion, height_m=height, girth=girth, distance_m=distance,
                   yaw_deg=ALL_MOTIONS[motion][1] + yaw_offset, seed=seed, duration_s=duration_s)


def build_plan(*, quick: bool, sensors: str | None, calibrate: bool, with_bvh: bool, ensemble: bool = False) -> Plan:
    """Every log and run of the matrix. `sensors`/`calibrate`/`ensemble` apply to the accuracy table's runs."""
    plan = Plan()
    seed = 100
    if quick:
        cells = [("wave", "N"), ("walk", "A"), ("cmu_walk", "B")]
    else:
        cells = [(m, v) for m in ALL_MOTIONS for v in ("N", "A", "B")]
    seeds: dict[tuple[str, str], int] = {}
    for motion, variant in cells:
        seed += 1
        seeds[(motion, variant)] = seed
        if ALL_MOTIONS[motion][0][0] == "--bvh" and not with_bvh:
            continue
        subject = NOMINAL if variant == "N" else VARIANTS[motion]["AB".index(variant)]
        duration = QUICK_DURATION_S if quick else ALL_MOTIONS[motion][2]
        # a walk across has the noise of its motion in place (the seeds of the matrix before it had both)
        log_seed = seeds.get((motion.removesuffix("_across"), variant), seed)
        log = plan.add_log(_subject_log(motion, variant, subject, log_seed, duration))
        # The walks across start and end out of view (3-6.5 m across a view 2.2 m wide at 2.8 m): their
        # runs track the longest stretch with the person in view; the whole logs are tracked too, for
        # what the tracker does while nobody is there
        run = RunSpec(log, sensors=sensors or ALL_SENSORS, calibrate=calibrate, in_view_only=log.across,
                      ensemble=ensemble)  # fmt: skip
        if log.across:
            plan.across.append(run)
            plan.whole.append((RunSpec(log, sensors=sensors or ALL_SENSORS, calibrate=calibrate, ensemble=ensemble),
                               run))  # fmt: skip
        else:
            plan.accuracy.append(run)

    fusion_logs = ["wave-N"] if quick else ["wave-N", "walk-N"]
    for name in fusion_logs:
        log = plan.logs[name]
        fused = RunSpec(log, "tof,camera")
        # 2D only cannot find the person (no 3D points): it starts, like the paper's comparison, from a
        # right first pose, frame 0 of the fused run, and then has only the face and hand rays to follow
        plan.fusion += [("3D only", RunSpec(log, "tof")), ("2D only", RunSpec(log, "camera", init_from=fused)),
                        ("3D + 2D", fused)]
    # every log of the accuracy matrix (its runs with the laser are the accuracy runs): one log's leg error
    # swings by 10-20 % with any small change of the input, the laser's line of points among them, so a few
    # logs alone tell little (the four nominal ones of the matrix before 2026-12-15: lower on 2 of 4)
    laser_logs = ["walk-A"] if quick else [run.log.name for run in plan.accuracy]
    plan.laser = [(RunSpec(plan.logs[n], "tof,camera", in_view_only=plan.logs[n].across),
                   RunSpec(plan.logs[n], ALL_SENSORS, in_view_only=plan.logs[n].across))
                  for n in laser_logs if n in plan.logs]
    calib_logs = ["walk-A"] if quick else ["wave-A", "wave-B", "walk-A", "walk-B"]
    plan.calibration = [(RunSpec(plan.logs[n], ALL_SENSORS, fixed_sizes=True), RunSpec(plan.logs[n], ALL_SENSORS),
                         RunSpec(plan.logs[n], ALL_SENSORS, calibrate=True))
                        for n in calib_logs if n in plan.logs]

    recovery = [  # (name, motion, duration, events)
        ("recovery-leave-wave", "wave", 7.0 if quick else 10.0, ("leave:2.5-4",)),
        ("recovery-jump-wave", "wave", 5.0 if quick else 10.0, ("jump:2.5:0.4",)),
    ]
    if not quick:
        recovery += [("recovery-jump-walk", "walk", 8.0, ("jump:4:0.3,0.3",)),
                     ("recovery-leave-bow", "bow", 10.0, ("leave:5-6.5",))]
    seed = 100 + sum(m not in ACROSS for m, _ in cells)  # (their seeds from before the walks across were added)
    for name, motion, duration, events in recovery:
        seed += 1
        log = plan.add_log(LogSpec(name=name, motion=motion, height_m=NOMINAL[0], girth=NOMINAL[1],
                                   distance_m=NOMINAL[2], yaw_deg=MOTIONS[motion][1], seed=seed,
                                   duration_s=duration, events=events))
        plan.recovery.append(RunSpec(log, ALL_SENSORS))
    return plan


# --- running ----------------------------------------------------------------------------------------
def _voodoo() -> list[str]:
    script = Path(sys.executable).with_name("voodoo")
    if script.exists():
        return [str(script)]
    found = shutil.which("voodoo")
    return [found] if found else [sys.executable, "-m", "voodoo_cli.cli"]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
        env[var] = "1"  # one core per job: the machine is shared and --jobs sets the parallelism
    return env


def _shown(args: list[str]) -> str:
    return "voodoo " + " ".join(shlex.quote(_short(a)) for a in args)


def _run(args: list[str], log_lines: list[str]) -> subprocess.CompletedProcess:
    cmd = [*_voodoo(), *args]
    shown = _shown(args)
    print(f"$ {shown}", flush=True)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=REPO)
    log_lines.append(f"$ {shown}  # exit {proc.returncode}, {time.perf_counter() - t0:.1f} s")
    return proc


def _short(path_or_arg: str) -> str:
    """Paths relative to the repository where possible, so the printed commands can be pasted."""
    try:
        return os.path.relpath(path_or_arg, REPO) if os.path.isabs(path_or_arg) else path_or_arg
    except ValueError:
        return path_or_arg


def _simulator_fingerprint() -> str:
    """A hash of the simulator's source: a log made by other simulator code is made again."""
    sim = Path(__file__).resolve().parent.parent / "voodoo_cli" / "sim"
    digest = hashlib.sha256()
    for source in sorted(sim.glob("*.py")):
        digest.update(source.name.encode() + b"\0" + source.read_bytes())
    return digest.hexdigest()[:16]


def simulate(log: LogSpec, work: Path, fresh: bool, lines: list[str]) -> Path:
    path = work / "logs" / f"{log.name}.mcap"
    stamp = path.with_suffix(".cmd")
    args = log.simulate_args(path)
    wanted = json.dumps({"command": args, "simulator": _simulator_fingerprint()})
    if not fresh and path.exists() and stamp.exists() and stamp.read_text() == wanted:
        print(f"  (reusing {_short(str(path))}: made by the same command)", flush=True)
        lines.append(f"$ {_shown(args)}")
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    proc = _run(args, lines)
    if proc.returncode != 0:
        raise RuntimeError(f"simulate {log.name} failed (exit {proc.returncode}): {proc.stderr.strip()[-400:]}")
    stamp.write_text(wanted)
    return path


def _out_dir(run: RunSpec, work: Path) -> Path:
    return work / "tracks" / run.log.name / run.tag


def track_and_eval(run: RunSpec, log_path: Path, work: Path, reuse: bool = False) -> dict[str, Any]:
    """Track one run and evaluate it: the eval JSON plus what the table writers need (also saved as
    `result.json` in the run's folder; `reuse` takes that instead of tracking again)."""
    out = _out_dir(run, work)
    saved = out / "result.json"
    result = None
    if reuse and saved.exists():
        earlier = json.loads(saved.read_text())
        if "error" not in earlier:  # failed runs are tried again
            print(f"  (reusing {_short(str(saved))})", flush=True)
            result = {**earlier, "run": run}
    if result is None:
        out.mkdir(parents=True, exist_ok=True)
        result = _track_and_eval(run, log_path, out, work)
        saved.write_text(json.dumps({k: v for k, v in result.items() if k != "run"}, indent=1, default=str))
    if "eval" in result:
        result["in_view"] = in_view_stats(out / f"{log_path.stem}.joint_errors.csv", log_path)
    return result


def in_view_window(log_path: Path) -> tuple[float, float]:
    """(start, end) seconds after the log's first message of the longest run of frames with the person in
    view (`IN_VIEW_FRACTION`), for `voodoo track --start/--end`, with 20 ms to spare either side."""
    import numpy as np
    from mcap.reader import make_reader

    from voodoo_cli.evaluation.recovery import read_truth_timeline

    timeline = read_truth_timeline(log_path)
    mask = np.concatenate([[0], (timeline.visible_fraction >= IN_VIEW_FRACTION).astype(np.int8), [0]])
    edges = np.diff(mask)
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    if not starts.size:
        raise RuntimeError(f"{log_path}: the person is never in view")
    k = int(np.argmax(ends - starts))
    with open(log_path, "rb") as handle:
        first_ns = make_reader(handle).get_summary().statistics.message_start_time
    start_s = max(0.0, (int(timeline.stamps_ns[starts[k]]) - first_ns) / 1e9 - 0.02)
    return start_s, (int(timeline.stamps_ns[ends[k] - 1]) - first_ns) / 1e9 + 0.02


def in_view_stats(errors_csv: Path, log_path: Path) -> dict[str, Any]:
    """The eval figures over the frames with the person in view (at least `IN_VIEW_FRACTION` of the joints
    project into the depth image, by the log's ground truth), in the shape of the eval JSON; plus how
    many frames were out of view and how many of those the tracker reported lost."""
    import numpy as np
    import pandas as pd

    from voodoo_cli.evaluation.recovery import read_truth_timeline

    timeline = read_truth_timeline(log_path)
    visible = dict(zip(timeline.stamps_ns.tolist(), timeline.visible_fraction.tolist()))
    rows = pd.read_csv(errors_csv)
    rows = rows[rows["error_mm"].notna()]
    rows["in_view"] = rows["truth_t_ns"].map(visible).fillna(0.0) >= IN_VIEW_FRACTION
    frames = rows.groupby("frame").agg(status=("status", "first"), in_view=("in_view", "first"))
    seen = rows[rows["in_view"]]
    out_frames = frames[~frames["in_view"]]

    def stats(e: pd.Series) -> dict[str, Any]:
        e = e.to_numpy(dtype=float)
        if not e.size:
            return {"mean_mm": None, "median_mm": None, "max_mm": None, "within_10cm_pct": None, "n": 0}
        return {"mean_mm": float(e.mean()), "median_mm": float(np.median(e)), "max_mm": float(e.max()),
                "within_10cm_pct": 100.0 * float(np.mean(e <= 100.0)), "n": int(e.size)}

    overall = stats(seen["error_mm"])
    in_view_frames = frames[frames["in_view"]]
    return {"poses": str(errors_csv).replace(".joint_errors.csv", ".poses.jsonl"),
            "pose_frames": len(in_view_frames), "all_frames": len(frames),
            "mean_error_mm": overall["mean_mm"], "median_error_mm": overall["median_mm"],
            "max_error_mm": overall["max_mm"], "within_10cm_pct": overall["within_10cm_pct"],
            "tracked_pct": 100.0 * float(np.mean(in_view_frames["status"] != "lost")) if len(in_view_frames)
            else None,
            "out_of_view_frames": len(out_frames),
            "out_of_view_lost_pct": 100.0 * float(np.mean(out_frames["status"] == "lost")) if len(out_frames)
            else None,
            "per_group": {g: stats(part["error_mm"]) for g, part in seen.groupby("group")},
            "per_joint": {j: stats(part["error_mm"]) for j, part in seen.groupby("joint")}}


def _track_and_eval(run: RunSpec, log_path: Path, out: Path, work: Path) -> dict[str, Any]:
    lines: list[str] = []
    args = ["track", str(log_path), "-o", str(out), "--force"]
    if run.sensors:
        args += ["--sensors", run.sensors]
    if run.calibrate:
        args.append("--calibrate")
    if run.fixed_sizes:
        args.append("--fixed-sizes")
    if run.ensemble:
        args.append("--ensemble")
    if run.init_from is not None:
        args += ["--init", f"{_out_dir(run.init_from, work) / (log_path.stem + '.poses.jsonl')}:0"]
    if run.in_view_only:
        start_s, end_s = in_view_window(log_path)
        args += ["--start", f"{start_s:.3f}", "--end", f"{end_s:.3f}"]
    t0 = time.perf_counter()
    proc = _run(args, lines)
    seconds = time.perf_counter() - t0
    result: dict[str, Any] = {"run": run, "track_s": seconds, "warnings": _warnings(proc.stderr), "commands": lines}
    poses = out / f"{log_path.stem}.poses.jsonl"
    if proc.returncode != 0 or not poses.exists():
        result["error"] = f"track exit {proc.returncode}: {(proc.stderr.strip().splitlines() or [''])[-1]}"
        return result
    result["summary"] = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""
    proc = _run(["eval", str(poses), "--truth", str(log_path), "-o", str(out), "--format", "json"], lines)
    if proc.returncode != 0:
        result["error"] = f"eval exit {proc.returncode}: {(proc.stderr.strip().splitlines() or [''])[-1]}"
        return result
    result["eval"] = json.loads(proc.stdout)
    result["header"] = _header_sizes(poses)
    if run.log.events:
        from voodoo_cli.evaluation import evaluate
        from voodoo_cli.evaluation.recovery import analyse_recovery, read_truth_timeline

        report = evaluate(poses, log_path)
        result["recovery"] = [r.to_dict() for r in analyse_recovery(report, read_truth_timeline(log_path))]
    return result


def _warnings(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if "warning" in line]


def _header_sizes(poses: Path) -> dict[str, Any]:
    """Stature (rest-pose top of the head) and torso half-width of the body model in the poses header,
    and whether the header carries a calibration."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    with open(poses) as handle:
        header = json.loads(handle.readline())
    body = header.get("body_model") or {}
    top = math.nan
    torso_width = math.nan
    for limb in body.get("limbs", []):
        rest = limb.get("rest_pose") or {}
        w, x, y, z = rest.get("orientation_wxyz", [1, 0, 0, 0])
        tip = np.asarray(rest.get("position_m", [0, 0, 0])) + Rotation.from_quat([x, y, z, w]).apply(
            [0, 0, limb["length_m"]])
        top = tip[2] if not math.isfinite(top) else max(top, tip[2])
        if limb["name"] == "torso":
            torso_width = max(limb["bottom_radii_m"] + limb["top_radii_m"])
    return {"stature_m": top, "torso_half_width_m": torso_width, "calibration": header.get("calibration")}


# --- tables ------------------------------------------------------------------------------------------
def _pooled(stats: list[dict[str, Any]], key: str) -> float:
    n = sum(s["n"] for s in stats if s.get(key) is not None)
    return sum(s[key] * s["n"] for s in stats if s.get(key) is not None) / n if n else math.nan


def _joint_mean(ev: dict[str, Any], names: tuple[str, ...]) -> float:
    return _pooled([ev["per_joint"][n] for n in names if n in ev["per_joint"]], "mean_mm")


def _group(ev: dict[str, Any], group: str) -> float:
    s = ev["per_group"].get(group)
    return s["mean_mm"] if s and s.get("mean_mm") is not None else math.nan


def _n(ev: dict[str, Any]) -> int:
    return sum(s["n"] for s in ev["per_joint"].values())


def _f(value: Any, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _change(before: float, after: float) -> float:
    return 100.0 * (after - before) / before if before and math.isfinite(before) and math.isfinite(after) else math.nan


def _md(header: list[str], rows: list[list[Any]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(_f(v) for v in row) + " |" for row in rows]
    return out


def _write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(header)
        for row in rows:
            writer.writerow(["" if (isinstance(v, float) and not math.isfinite(v)) or v is None
                             else (f"{v:.3f}" if isinstance(v, float) else v) for v in row])


ACCURACY_HEADER = ["log", "motion", "height m", "girth", "distance m", "yaw deg", "sensors", "calibrate",
                   "frames in view / all", "mean mm", "median mm", "max mm", "within 10 cm %", "tracked %",
                   "torso/head mm", "arms mm", "legs mm", "mean all frames mm", "out of view: lost %"]


def _accuracy_rows(runs: list[RunSpec], results: dict[tuple, dict]) -> tuple[list[list[Any]], list[str]]:
    """One row per run of `ACCURACY_HEADER` (in-view figures), and the failed runs."""
    rows, errors = [], []
    for run in runs:
        r = results[run.key]
        log = run.log
        base = [log.name, log.motion, f"{log.height_m:g}", f"{log.girth:g}", f"{log.distance_m:g}",
                f"{log.yaw_deg:g}", run.sensors or "all", run.calibrate]
        if "eval" not in r:
            errors.append(f"{log.name}: {r.get('error')}")
            rows.append(base + [None] * 11)
            continue
        ev = r["in_view"]
        rows.append([*base, f"{ev['pose_frames']} / {ev['all_frames']}", ev["mean_error_mm"], ev["median_error_mm"],
                     ev["max_error_mm"], ev["within_10cm_pct"], ev["tracked_pct"], _group(ev, "torso/head"),
                     _group(ev, "arms"), _group(ev, "legs"), r["eval"]["mean_error_mm"],
                     ev["out_of_view_lost_pct"]])
    return rows, errors


def _overall_lines(runs: list[RunSpec], results: dict[tuple, dict]) -> list[str]:
    """The pooled in-view figures of `runs` against the targets."""
    evs = [results[run.key]["in_view"] for run in runs
           if "eval" in results[run.key] and results[run.key]["in_view"]["pose_frames"]]
    alls = [results[run.key]["eval"] for run in runs if "eval" in results[run.key]]
    if not evs:
        return []
    n = sum(_n(e) for e in evs)
    mean = sum(e["mean_error_mm"] * _n(e) for e in evs) / n
    within = sum(e["within_10cm_pct"] * _n(e) for e in evs) / n
    frames = sum(e["pose_frames"] for e in evs)
    tracked = sum(e["tracked_pct"] * e["pose_frames"] for e in evs) / frames
    every = all(e["tracked_pct"] >= 100.0 for e in evs)
    worst = max(evs, key=lambda e: e["mean_error_mm"])
    n_all = sum(_n(e) for e in alls)
    mean_all = sum(e["mean_error_mm"] * _n(e) for e in alls) / n_all
    # each log's per-joint constant offset taken away (`voodoo eval`, docs/eval.md "Constant offsets")
    offsets = [e.get("constant_offsets") for e in alls]
    steady = (sum(o["mean_error_without_offsets_mm"] * _n(e) for o, e in zip(offsets, alls)) / n_all
              if all(o and o.get("mean_error_without_offsets_mm") is not None for o in offsets) else None)
    out_frames = sum(e["out_of_view_frames"] for e in evs)
    out_lost = sum((e["out_of_view_lost_pct"] or 0.0) * e["out_of_view_frames"] / 100.0 for e in evs)
    return [
        f"Overall, {len(evs)} logs, {frames} frames with the person in view (at least "
        f"{IN_VIEW_FRACTION:.0%} of the joints in the depth image), {n} joint estimates, pooled over every "
        "frame and joint:",
        "",
        "| figure | measured | target | met |",
        "|---|---|---|---|",
        f"| mean joint error | {mean:.1f} mm | <= {TARGET_MEAN_MM:.0f} mm | {_f(mean <= TARGET_MEAN_MM)} |",
        f"| joints within 10 cm | {within:.2f} % | >= {TARGET_WITHIN_PCT:.0f} % | "
        f"{_f(within >= TARGET_WITHIN_PCT)} |",
        f"| frames tracked | {tracked:.2f} % | every frame | {_f(every)} |",
        "",
        f"Worst log: {Path(worst['poses']).parent.parent.name} ({worst['mean_error_mm']:.1f} mm mean). "
        f"Over every frame of these runs, in view or not: {mean_all:.1f} mm mean"
        + ("" if steady is None else f" ({steady:.1f} mm without each log's constant offset per joint)")
        + (f"; {out_frames} frames out of view, {100.0 * out_lost / out_frames:.1f} % of them reported lost."
           if out_frames else "."),
    ]


def accuracy_table(plan: Plan, results: dict[tuple, dict]) -> tuple[list[str], list[str], list[list[Any]], list[str]]:
    """The issue's matrix (rows and overall), then the walks across the view in a section of their own.
    Returns (header, lines after the table, rows, failed runs); the CSV holds the rows of both."""
    rows, errors = _accuracy_rows(plan.accuracy, results)
    lines = _overall_lines(plan.accuracy, results)
    if plan.across:
        across_rows, across_errors = _accuracy_rows(plan.across, results)
        errors += across_errors
        lines += [
            "",
            "### Walking across the view",
            "",
            "The same motion capture as recorded, travelling across the view (yaw 90 +-30 degrees: beyond the "
            "issue's +-30; the person walks in and out of a view 2.2 m wide at 2.8 m), not part of the figures "
            "above. These runs track only the longest stretch with the person in view (`voodoo track "
            "--start/--end`, from the truth's `tof_visible_fraction`).",
            "",
            *_md(ACCURACY_HEADER, across_rows),
            "",
            *_overall_lines(plan.across, results),
            "",
            "Tracked whole (the person walks into the view after the tracker started), they give:",
            "",
            *_md(["log", "frames in view / all", "mean in view mm", "within 10 cm in view %", "tracked in view %",
                  "mean all frames mm", "out of view: lost %"],
                 [[w.log.name, f"{e['pose_frames']} / {e['all_frames']}", e["mean_error_mm"], e["within_10cm_pct"],
                   e["tracked_pct"], results[w.key]["eval"]["mean_error_mm"], e["out_of_view_lost_pct"]]
                  for w, _ in plan.whole if "eval" in results[w.key]
                  for e in [results[w.key]["in_view"]]]),
        ]
        rows += across_rows
    if errors:
        lines += ["", "Runs that failed: " + "; ".join(errors)]
    return ACCURACY_HEADER, lines, rows, errors


def fusion_table(plan: Plan, results: dict[tuple, dict]) -> tuple[list[str], list[str], list[list[Any]]]:
    header = ["log", "row", "sensors", "wrists mm", "waving wrist (r) mm", "torso/head mm", "legs mm",
              "all joints mm", "within 10 cm %", "tracked %", "wrist error vs 3D only %"]
    rows = []
    base_wrist: dict[str, float] = {}
    for label, run in plan.fusion:
        r = results[run.key]
        name = run.log.name
        if "eval" not in r:
            rows.append([name, label, _sensor_label(run), *[None] * 8])
            continue
        ev = r["in_view"]
        wrist = _joint_mean(ev, ("l_radiocarpal", "r_radiocarpal"))
        if label == "3D only":
            base_wrist[name] = wrist
        rows.append([name, label, _sensor_label(run), wrist, _joint_mean(ev, ("r_radiocarpal",)),
                     _group(ev, "torso/head"), _group(ev, "legs"), ev["mean_error_mm"], ev["within_10cm_pct"],
                     ev["tracked_pct"], _change(base_wrist.get(name, math.nan), wrist)])
    lines = [f"Target (on `wave`): fusion cuts the wrist error of 3D only by at least {TARGET_WRIST_CUT_PCT:.0f} %; "
             "2D only has clearly (here: > 20 %) worse torso and leg errors than fusion. 2D only starts from frame 0 "
             "of the fused run (it has no 3D points to find the person with). `walk` is added because on `wave` "
             "the trunk and legs hardly move, so a model that stands still scores well there."]
    for name in dict.fromkeys(run.log.name for _, run in plan.fusion):
        mine = {row[1]: row for row in rows if row[0] == name}
        fused, two_d = mine.get("3D + 2D"), mine.get("2D only")
        if fused and fused[3] is not None and math.isfinite(base_wrist.get(name, math.nan)):
            cut = -fused[-1]
            lines.append(f"- `{name}`: fusion changes the wrist error of 3D only by {fused[-1]:+.1f} % "
                         f"({'met' if cut >= TARGET_WRIST_CUT_PCT else 'not met'})")
        if fused and two_d and fused[5] is not None and two_d[5] is not None:
            worse = two_d[5] > 1.2 * fused[5] and two_d[6] > 1.2 * fused[6]
            lines.append(f"- `{name}`: 2D only vs fusion: torso/head {two_d[5]:.1f} vs {fused[5]:.1f} mm, legs "
                         f"{two_d[6]:.1f} vs {fused[6]:.1f} mm "
                         f"({'clearly worse: met' if worse else 'not clearly worse: not met'})")
    return header, lines, rows


def _sensor_label(run: RunSpec) -> str:
    return run.sensors + (f" (`--init` frame 0 of {run.init_from.sensors})" if run.init_from else "")


def _log_desc(log: LogSpec) -> str:
    text = (f"{log.motion}, height {log.height_m:g} m, girth x{log.girth:g}, {log.distance_m:g} m, "
            f"yaw {log.yaw_deg:g} deg")
    return text + (f", {log.duration_s:g} s" if log.duration_s else "")


def laser_table(plan: Plan, results: dict[tuple, dict]) -> tuple[list[str], list[str], list[list[Any]]]:
    header = ["log", "legs without laser mm", "legs with laser mm", "legs change %", "all without mm",
              "all with mm", "tracked without %", "tracked with %"]
    rows = []
    for without, with_ in plan.laser:
        a, b = results[without.key].get("in_view"), results[with_.key].get("in_view")
        if a is None or b is None:
            rows.append([without.log.name, *[None] * 7])
            continue
        rows.append([without.log.name, _group(a, "legs"), _group(b, "legs"),
                     _change(_group(a, "legs"), _group(b, "legs")), a["mean_error_mm"], b["mean_error_mm"],
                     a["tracked_pct"], b["tracked_pct"]])
    lines = [f"Without: `--sensors tof,camera`; with: `--sensors {ALL_SENSORS}`. Target: leg error lower with the "
             "laser."]
    better = [r for r in rows if r[1] is not None and r[2] < r[1]]
    lines.append(f"Measured: lower with the laser on {len(better)} of {len(rows)} logs.")
    pooled = _pooled_legs(plan, results)
    if pooled is not None:
        (mean_a, mean_b), (pool_a, pool_b) = pooled
        lines.append(f"Over these logs: the mean of the per-log leg errors {mean_a:.1f} mm without, {mean_b:.1f} mm "
                     f"with the laser ({_change(mean_a, mean_b):+.1f} %); pooled over every leg joint estimate "
                     f"{pool_a:.1f} -> {pool_b:.1f} mm ({_change(pool_a, pool_b):+.1f} %).")
    return header, lines, rows


def _pooled_legs(plan: Plan, results: dict[tuple, dict]) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """((mean of the per-log leg errors without, with), (pooled over every leg estimate without, with)) in mm
    over the laser pairs that both ran; None when none did."""
    pairs = [(results[a.key].get("in_view"), results[b.key].get("in_view")) for a, b in plan.laser]
    legs = [(a["per_group"]["legs"], b["per_group"]["legs"]) for a, b in pairs
            if a is not None and b is not None and a["per_group"].get("legs") and b["per_group"].get("legs")]
    if not legs:
        return None
    means = tuple(sum(pair[k]["mean_mm"] for pair in legs) / len(legs) for k in (0, 1))
    pooled = tuple(sum(pair[k]["mean_mm"] * pair[k]["n"] for pair in legs) / sum(pair[k]["n"] for pair in legs)
                   for k in (0, 1))  # fmt: skip
    return means, pooled


def calibration_table(plan: Plan, results: dict[tuple, dict]) -> tuple[list[str], list[str], list[list[Any]]]:
    header = ["log", "height m", "girth", "mean body model's sizes mm", "mean without mm", "mean with mm",
              "change %", "change against the body model's sizes %", "within 10 cm without %",
              "within 10 cm with %", "model stature without m", "model stature with m", "thigh girth fitted",
              "thigh girth true", "calibration in header", "warnings with --calibrate"]
    rows = []
    for fixed, without, with_ in plan.calibration:
        ra, rb = results[without.key], results[with_.key]
        a, b, f = ra.get("in_view"), rb.get("in_view"), results[fixed.key].get("in_view")
        log = without.log
        if a is None or b is None or f is None:
            rows.append([log.name, f"{log.height_m:g}", f"{log.girth:g}", *[None] * 13])
            continue
        rows.append([log.name, f"{log.height_m:g}", f"{log.girth:g}", f["mean_error_mm"], a["mean_error_mm"],
                     b["mean_error_mm"], _change(a["mean_error_mm"], b["mean_error_mm"]),
                     _change(f["mean_error_mm"], b["mean_error_mm"]), a["within_10cm_pct"], b["within_10cm_pct"],
                     f"{ra['header']['stature_m']:.3f}", f"{rb['header']['stature_m']:.3f}",
                     _thigh_girth(rb["header"]["calibration"]), f"{log.height_m / 1.75 * log.girth:.3f}",
                     rb["header"]["calibration"] is not None,
                     "; ".join(w.split(".mcap: ", 1)[-1] for w in rb["warnings"])[:200] or "none"])
    lines = ["Subjects at least 10 % off the default body (1.75 m, girth x1); tracked with every sensor, without and "
             "with `--calibrate`, and with `--fixed-sizes` (the body model's sizes: no scaling to the height, no "
             "proportion trials, no girth reading). Without `--calibrate` the tracker learns the sizes itself while "
             "tracking (docs/calibration.md \"Against the tracker's own sizes\"): \"change %\" is `--calibrate` "
             "against that, \"change against the body model's sizes %\" against no size fitting at all. Target: "
             "the error drops measurably with calibration and the fitted sizes are in the poses header. "
             "Model stature = rest-pose top of the head of the header's body model. Thigh girth "
             "= the thigh half-axes of the body the log was tracked with over the body model's (the chosen round's: "
             "the height scale alone when the calibration kept the height-scaled model); true: the simulated "
             "subject's, height / 1.75 x girth."]
    return header, lines, rows


def _thigh_girth(calibration: dict[str, Any] | None) -> str | None:
    """Mean thigh half-axis ratio (fitted / body model) of a poses header's calibration report."""
    limb = (calibration or {}).get("limbs", {}).get("l_upper_leg")
    return f"{sum(limb['ratio'][:4]) / 4:.3f}" if limb else None


def recovery_table(plan: Plan, results: dict[tuple, dict]) -> tuple[list[str], list[str], list[list[Any]]]:
    header = ["log", "event", "event from s", "reference s", "frames lost", "lost detected", "reinitialised at s",
              "recovered at s", "recovery s", "error after mm", "error 1 s after mm", "met"]
    rows = []
    for run in plan.recovery:
        r = results[run.key]
        if "recovery" not in r:
            rows.append([run.log.name, " ".join(run.log.events), *[None] * 10])
            continue
        for rep in r["recovery"]:
            met = rep["lost_detected"] and rep["recovery_s"] is not None and rep["recovery_s"] <= 1.0
            rows.append([run.log.name, " ".join(run.log.events), rep["event_start_s"], rep["reference_s"],
                         rep["frames_lost"], rep["lost_detected"], rep["reinitialised_s"], rep["recovered_s"],
                         rep["recovery_s"], rep["error_after_mm"], rep["error_at_1s_mm"], met])
    lines = ["Reference = the person fully visible again (leave) or the jump's frame. Recovered = from that frame on, "
             "for 0.3 s, every frame not lost and its mean joint error under 10 cm. Target: lost detected and "
             "recovery within 1 s. Times are seconds after the log's first frame."]
    return header, lines, rows


def write_results(plan: Plan, results: dict[tuple, dict], tables: tuple[str, ...], out: Path, argv: list[str],
                  commands: list[str]) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    md = ["# Accuracy matrix", "",
          f"Written by `python evaluation/run_matrix.py {' '.join(argv)}` (see `docs/accuracy.md`). "
          "Errors are Euclidean distances between estimated and true H-Anim joints, millimetres.", ""]
    builders = {"accuracy": accuracy_table, "fusion": fusion_table, "laser": laser_table,
                "calibration": calibration_table, "recovery": recovery_table}
    titles = {"accuracy": "Accuracy per log", "fusion": "Fusion (paper Fig. 6)", "laser": "Laser and the legs",
              "calibration": "Shape calibration", "recovery": "Recovery"}
    for name in tables:
        built = builders[name](plan, results)
        header, lines, rows = built[0], built[1], built[2]
        md += [f"## {titles[name]}", ""]
        if name == "accuracy":
            md += [*_md(header, rows), "", *lines, ""]
        else:
            md += [*lines, "", *_md(header, rows), ""]
        _write_csv(out / f"{name}.csv", header, rows)
    md += ["## Commands", "", "```", *commands, "```", ""]
    # a subset of the tables does not overwrite the full page
    path = out / ("accuracy.md" if set(tables) == set(TABLES) else f"accuracy.{'+'.join(tables)}.md")
    path.write_text("\n".join(md))
    return path


# --- main ---------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="a small subset with short logs")
    parser.add_argument("--jobs", type=int, default=1, help="commands at once (default 1; the machine is shared)")
    parser.add_argument("--tables", default=",".join(TABLES), help=f"comma separated, of {', '.join(TABLES)}")
    parser.add_argument("--sensors", default=None, help=f"sensor set of the accuracy runs (default {ALL_SENSORS})")
    parser.add_argument("--calibrate", action="store_true", help="track the accuracy runs with --calibrate")
    parser.add_argument("--ensemble", action="store_true", help="track the accuracy runs with --ensemble")
    parser.add_argument("--fresh", action="store_true", help="regenerate the logs even when unchanged")
    parser.add_argument("--reuse-tracks", action="store_true",
                        help="take the saved results of earlier successful runs instead of tracking again")
    parser.add_argument("--work", type=Path, default=REPO / "evaluation" / "work", help="logs and track outputs")
    parser.add_argument("--out", type=Path, default=None, help="tables (default evaluation/results[/quick])")
    args = parser.parse_args(argv)
    argv = list(sys.argv[1:] if argv is None else argv)
    tables = tuple(t for t in args.tables.split(",") if t)
    unknown = [t for t in tables if t not in TABLES]
    if unknown:
        parser.error(f"unknown table(s) {', '.join(unknown)}; choose from {', '.join(TABLES)}")
    with_bvh = BVH_DIR.is_dir()
    if not with_bvh:
        print(f"note: {BVH_DIR} not found: the motion-capture logs are left out", flush=True)
    plan = build_plan(quick=args.quick, sensors=args.sensors, calibrate=args.calibrate, with_bvh=with_bvh,
                      ensemble=args.ensemble)  # fmt: skip
    out = args.out or REPO / "evaluation" / "results" / ("quick" if args.quick else "")
    work = args.work / ("quick" if args.quick else "full")
    runs = plan.runs(tables)
    needed = {r.log.name: r.log for r in runs}
    print(f"{len(needed)} logs, {len(runs)} runs, tables {', '.join(tables)}, jobs {args.jobs}", flush=True)
    sim_lines: dict[str, list[str]] = {name: [] for name in needed}
    t0 = time.perf_counter()
    first = [r for r in runs if r.init_from is None]
    second = [r for r in runs if r.init_from is not None]  # they start from a first-phase run's poses
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        paths = dict(zip(needed, pool.map(lambda log: simulate(log, work, args.fresh, sim_lines[log.name]),
                                          needed.values())))
        results = {}
        for phase in (first, second):
            done = pool.map(lambda run: track_and_eval(run, paths[run.log.name], work, args.reuse_tracks), phase)
            results.update({run.key: res for run, res in zip(phase, done)})
    for run in runs:
        if "error" in results[run.key]:
            print(f"FAILED {run.log.name} [{run.tag}]: {results[run.key]['error']}", flush=True)
    commands = [c for name in needed for c in sim_lines[name]]
    commands += [c for run in [*first, *second] for c in results[run.key]["commands"]]
    path = write_results(plan, results, tables, out, argv, [c.split("  # ")[0] for c in commands])
    print(f"wrote {_short(str(path))} and the CSVs beside it in {time.perf_counter() - t0:.0f} s", flush=True)
    print(path.read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
