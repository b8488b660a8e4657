#!/usr/bin/env python3
"""The real-data check of issue 4: track the real RGB-D log of a person and see whether the model lies on him.

    python evaluation/real_data.py            # ~20 s; writes evaluation/results/real/

`../shared/data/real/tue_hero_rgbd_person.mcap` holds 5 real RGB-D frames (a Toyota HSR head camera,
640x480, depth registered to colour, no TF) of one man about 2 m away, seen from the head to below the
knees, over 57 s. There is no joint ground truth, so:

1. it is tracked twice with the real `voodoo track`: every sensor (depth + colour) and depth only;
2. per frame, the median distance from the depth points assigned to the model to the model's surface
   (`voodoo_cli.evaluation.surface_fit`; target <= 3 cm) and the model support (how much of the model's
   visible surface has the person's depth behind it, so that a limb in the air is not missed);
3. per frame, whether the projected joints land on the person: the depth at a joint's pixel must be a
   body surface in front of the joint (between 35 cm in front of it and 5 cm behind it);
4. overlays with `voodoo render --points` (re-encoded as 256-colour PNGs to stay small), to look at;
5. arm angles per frame (`voodoo_cli.evaluation.angles`), against what the pictures show (labelled
   by eye in `FRAME_LABELS`): do the hands-on-hips frames differ from the arms-out frames?

Writes `evaluation/results/real/real_data.md`, `real_data.csv` and the PNGs.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
REAL_LOG = REPO.parent / "shared" / "data" / "real" / "tue_hero_rgbd_person.mcap"
VARIANTS = {"all": None, "tof": "tof"}  # name -> --sensors
TARGET_SURFACE_MM = 30.0
# What the colour images show (looked at frame by frame): the classes the arm angles must tell apart.
FRAME_LABELS = {
    0: "arms down (turned about 70 deg to his right, a phone in the right hand)",
    1: "hands on hips",
    2: "hands on hips",
    3: "arms out (both forearms out, palms up)",
    4: "arms out (right arm out, left hand out at the hip)",
}
CLASS_OF = {0: "down", 1: "hips", 2: "hips", 3: "out", 4: "out"}
ON_PERSON_FRONT_M = 0.35  # a joint is inside the body: the surface at its pixel is up to this much in front
ON_PERSON_BEHIND_M = 0.05  # ... or a little behind it (noise, a joint near the silhouette)


def _voodoo() -> list[str]:
    script = Path(sys.executable).with_name("voodoo")
    return [str(script)] if script.exists() else [sys.executable, "-m", "voodoo_cli.cli"]


def _run(args: list[str]) -> subprocess.CompletedProcess:
    shown = "voodoo " + " ".join(shlex.quote(str(Path(a).relative_to(REPO)) if a.startswith(str(REPO)) else a)
                                 for a in args)
    print(f"$ {shown}", flush=True)
    proc = subprocess.run([*_voodoo(), *args], capture_output=True, text=True, cwd=REPO)
    if proc.returncode != 0:
        raise SystemExit(f"failed (exit {proc.returncode}): {proc.stderr.strip()}")
    return proc


def track(log: Path, work: Path, sensors: str | None, calibrate: bool) -> Path:
    out = work / (sensors or "all")
    args = ["track", str(log), "-o", str(out), "--force"]
    if sensors:
        args += ["--sensors", sensors]
    if calibrate:
        args.append("--calibrate")
    print(_run(args).stdout.strip(), flush=True)
    return out / f"{log.stem}.poses.jsonl"


def joints_on_person(poses_path: Path, log: Path) -> dict[int, tuple[int, int, list[str]]]:
    """Per pose frame: (joints on the person, joints in the image, names of those off it), judged from
    the depth image at each joint's pixel."""
    from voodoo_cli.evaluation.overlay import Camera, project_points
    from voodoo_cli.evaluation.render import depth_image
    from voodoo_cli.ingest import open_log
    from voodoo_cli.outputs.poses import read_pose_sequence

    poses = read_pose_sequence(poses_path)
    by_stamp = {f.t_ns: f for f in poses.frames}
    out = {}
    with open_log(log, fixed_frame=poses.frame_id) as reader:
        for frame in reader.frames():
            pose = by_stamp.get(frame.stamp_ns)
            depth_m = depth_image(frame.depth)
            if pose is None or depth_m is None:
                continue
            camera = Camera(frame.depth.intrinsics, frame.depth.sensor2fixed)
            names = list(pose.joints_xyz)
            xyz = np.array([pose.joints_xyz[n] for n in names])
            uv, in_front = project_points(xyz, camera)
            fixed2cam = np.linalg.inv(camera.camera2fixed)
            z = xyz @ fixed2cam[2, :3] + fixed2cam[2, 3]
            h, w = depth_m.shape
            on, seen, off = 0, 0, []
            for name, (u, v), zj, ok in zip(names, uv, z, in_front):
                if not ok or not (0 <= u < w and 0 <= v < h):
                    continue
                seen += 1
                # the median over a 5x5 window: single missing or flying pixels do not decide
                win = depth_m[max(0, int(v) - 2): int(v) + 3, max(0, int(u) - 2): int(u) + 3]
                d = float(np.nanmedian(win)) if np.isfinite(win).any() else math.nan
                if math.isfinite(d) and zj - ON_PERSON_FRONT_M <= d <= zj + ON_PERSON_BEHIND_M:
                    on += 1
                else:
                    off.append(name)
            out[pose.index] = (on, seen, off)
    return out


def render_small(poses_path: Path, log: Path, work: Path, dest: Path, variant: str, per_frame: bool) -> list[Path]:
    """`voodoo render` with `--points` and without (the model alone is easier to judge), into the work folder.

    `per_frame`: one picture per frame, the two renders side by side (`VARIANT.frameNNNNN.png`); else one
    montage of the plain renders at half size (`VARIANT.montage.png`). Re-encoded as 256-colour PNGs
    (about 150-250 KB each) for the repository.
    """
    from PIL import Image

    with_points, plain = work / f"render-{variant}-points", work / f"render-{variant}"
    _run(["render", str(poses_path), str(log), "-o", str(with_points), "--points"])
    _run(["render", str(poses_path), str(log), "-o", str(plain)])
    dest.mkdir(parents=True, exist_ok=True)
    pairs = [(Image.open(p).convert("RGB"), Image.open(plain / p.name).convert("RGB"))
             for p in sorted(with_points.glob("*.png"))]
    names = [p.name.split(".")[-2] for p in sorted(with_points.glob("*.png"))]
    pictures = []
    if per_frame:
        for name, (a, b) in zip(names, pairs):
            both = Image.new("RGB", (a.width + b.width, a.height))
            both.paste(a, (0, 0))
            both.paste(b, (a.width, 0))
            pictures.append((dest / f"{variant}.{name}.png", both))
    elif pairs:
        w, h = pairs[0][1].width // 2, pairs[0][1].height // 2
        montage = Image.new("RGB", (w * len(pairs), h))
        for k, (_, b) in enumerate(pairs):
            montage.paste(b.resize((w, h), Image.Resampling.LANCZOS), (k * w, 0))
        pictures.append((dest / f"{variant}.montage.png", montage))
    for target, image in pictures:
        image.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(target, optimize=True)
    return [t for t, _ in pictures]


def analyse(poses_path: Path, log: Path) -> list[dict[str, Any]]:
    from voodoo_cli.evaluation.angles import arm_angles
    from voodoo_cli.evaluation.surface_fit import surface_fit_log
    from voodoo_cli.outputs.poses import read_pose_sequence

    fits = {f.frame: f for f in surface_fit_log(poses_path, log)}
    on_person = joints_on_person(poses_path, log)
    rows = []
    for pose in read_pose_sequence(poses_path).frames:
        fit = fits.get(pose.index)
        on, seen, off = on_person.get(pose.index, (0, 0, []))
        row = {"frame": pose.index, "label": FRAME_LABELS.get(pose.index, ""), "status": pose.status,
               "joints": len(pose.joints_xyz), "icp_steps": pose.record.get("icp_steps"),
               "residual_mm": 1e3 * pose.record["residual_m"] if pose.record.get("residual_m") is not None
               else math.nan,
               "surface_median_mm": fit.median_mm if fit else math.nan,
               "surface_p90_mm": fit.p90_mm if fit else math.nan,
               "within_3cm_pct": fit.within_3cm_pct if fit else math.nan,
               "assigned_points": fit.n_assigned if fit else 0,
               "support_pct": fit.support_pct if fit else math.nan,
               "joints_on_person": f"{on}/{seen}", "joints_off_person": " ".join(off)}
        row.update(arm_angles(pose.joints_xyz))
        row["class_from_angles"] = arm_class(row)
        rows.append(row)
    return rows


ANGLE_COLUMNS = ("elbow_flexion", "shoulder_abduction", "forearm_outward", "wrist_hip_m")


def arm_class(row: dict[str, Any]) -> str:
    """The arm posture the angles say, by fixed rules written before looking at the tracker's output:
    hands on hips = both elbows bent >= 60 deg and both wrists within 0.25 m of their hips; arms out = a
    forearm pointing out of the sagittal plane by >= 15 deg; arms down = both elbows bent < 40 deg."""
    if min(row["l_elbow_flexion"], row["r_elbow_flexion"]) >= 60 and max(row["l_wrist_hip_m"],
                                                                         row["r_wrist_hip_m"]) <= 0.25:
        return "hips"
    if max(row["l_forearm_outward"], row["r_forearm_outward"]) >= 15:
        return "out"
    if max(row["l_elbow_flexion"], row["r_elbow_flexion"]) < 40:
        return "down"
    return "other"


def separation(rows: list[dict[str, Any]]) -> list[str]:
    """Which arm features separate the hands-on-hips frames from the arms-out frames (the two classes'
    ranges do not overlap), per side and for the mean of both sides."""
    lines = []
    for feature in ANGLE_COLUMNS:
        for side in ("l", "r", "mean"):
            keys = (f"l_{feature}", f"r_{feature}") if side == "mean" else (f"{side}_{feature}",)

            def value(row: dict[str, Any], keys: tuple[str, ...] = keys) -> float:
                return float(np.mean([row[k] for k in keys]))

            hips = [value(r) for r in rows if CLASS_OF.get(r["frame"]) == "hips"]
            out = [value(r) for r in rows if CLASS_OF.get(r["frame"]) == "out"]
            if not hips or not out:
                continue
            apart = max(hips) < min(out) or max(out) < min(hips)
            unit = "m" if feature.endswith("_m") else "deg"
            lines.append(f"| {side} {feature} | {min(hips):.2f}..{max(hips):.2f} {unit} | "
                         f"{min(out):.2f}..{max(out):.2f} {unit} | {'yes' if apart else 'no'} |")
    return lines


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "—" if not math.isfinite(v) else f"{v:.1f}"
    return str(v)


def write(results: dict[str, list[dict[str, Any]]], images: dict[str, list[Path]], out: Path, argv: list[str],
          timing: dict[str, float]) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    columns = list(next(iter(results.values()))[0])
    with open(out / "real_data.csv", "w", newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(["variant", *columns])
        for variant, rows in results.items():
            for row in rows:
                writer.writerow([variant, *[f"{row[c]:.4f}" if isinstance(row[c], float) else row[c]
                                            for c in columns]])
    md = ["# Real RGB-D data: tue_hero_rgbd_person.mcap", "",
          f"Written by `python evaluation/real_data.py {' '.join(argv)}` (see `docs/accuracy.md`).", ""]
    for variant, rows in results.items():
        med = [r["surface_median_mm"] for r in rows]
        overall = float(np.nanmedian(med)) if rows else math.nan
        met = all(math.isfinite(m) and m <= TARGET_SURFACE_MM for m in med)
        md += [f"## `{variant}` ({'every sensor' if VARIANTS[variant] is None else '--sensors ' + VARIANTS[variant]},"
               f" tracked in {timing[variant]:.1f} s)", "",
               f"Median surface distance per frame {', '.join(_fmt(m) for m in med)} mm; the median of those "
               f"{overall:.1f} mm; target <= {TARGET_SURFACE_MM:.0f} mm in every frame: {'met' if met else 'not met'}.",
               "",
               "| frame | what the picture shows | status | surface median mm | p90 mm | within 3 cm % | "
               "model support % | joints on the person | off the person |",
               "|---|---|---|---|---|---|---|---|---|"]
        md += [f"| {r['frame']} | {r['label']} | {r['status']} | {_fmt(r['surface_median_mm'])} | "
               f"{_fmt(r['surface_p90_mm'])} | {_fmt(r['within_3cm_pct'])} | {_fmt(r['support_pct'])} | "
               f"{r['joints_on_person']} | {r['joints_off_person'] or '—'} |" for r in rows]
        md += ["", "Arm angles (deg; wrist to hip in m):", "",
               "| frame | class (picture) | class (angles) | l elbow flex | r elbow flex | l abduction | r abduction | "
               "l forearm out | r forearm out | l wrist-hip | r wrist-hip |", "|" + "---|" * 11]
        md += [f"| {r['frame']} | {CLASS_OF.get(r['frame'], '')} | {r['class_from_angles']} | "
               f"{r['l_elbow_flexion']:.0f} | {r['r_elbow_flexion']:.0f} | {r['l_shoulder_abduction']:.0f} | "
               f"{r['r_shoulder_abduction']:.0f} | "
               f"{r['l_forearm_outward']:.0f} | {r['r_forearm_outward']:.0f} | {r['l_wrist_hip_m']:.2f} | "
               f"{r['r_wrist_hip_m']:.2f} |" for r in rows]
        agree = sum(r["class_from_angles"] == CLASS_OF.get(r["frame"]) for r in rows)
        md += ["", f"The angles' class (`arm_class`: fixed rules) agrees with the picture in {agree} of {len(rows)} "
               "frames.", "", "Hands on hips (frames 1, 2) against arms out (frames 3, 4): feature ranges (with two "
               "frames a class, a feature is 'apart' by chance one time in three: read it with the rules above)", "",
               "| feature | hands on hips | arms out | apart |", "|---|---|---|---|", *separation(rows), ""]
        md += ["Overlays: " + ", ".join(f"[{p.name}]({p.name})" for p in images.get(variant, [])), ""]
    path = out / "real_data.md"
    path.write_text("\n".join(md))
    (out / "real_data.json").write_text(json.dumps(results, indent=1))
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--log", type=Path, default=REAL_LOG)
    parser.add_argument("--calibrate", action="store_true", help="track with --calibrate")
    parser.add_argument("--work", type=Path, default=REPO / "evaluation" / "work" / "real")
    parser.add_argument("--out", type=Path, default=REPO / "evaluation" / "results" / "real")
    parser.add_argument("--no-render", action="store_true", help="figures only, no pictures")
    args = parser.parse_args(argv)
    argv = list(sys.argv[1:] if argv is None else argv)
    if not args.log.exists():
        print(f"{args.log} not found: nothing to do (the real data lives in ../shared/data)", file=sys.stderr)
        return 1
    results, images, timing = {}, {}, {}
    for variant, sensors in VARIANTS.items():
        t0 = time.perf_counter()
        poses = track(args.log, args.work, sensors, args.calibrate)
        timing[variant] = time.perf_counter() - t0
        results[variant] = analyse(poses, args.log)
        if not args.no_render:
            images[variant] = render_small(poses, args.log, args.work, args.out, variant, per_frame=variant == "all")
    path = write(results, images, args.out, argv, timing)
    print(path.read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
