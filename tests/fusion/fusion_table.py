"""The Fig. 6 table of docs/tracker.md "Fusion": every sensor combination on the sample logs, through the
real commands (`voodoo track --sensors ...`, then `voodoo eval --format json`), mean joint error per group.

    python tests/fusion/fusion_table.py [--out DIR] [--logs sample_logs/wave.mcap ...] [--sensors tof camera ...]

Not a test (no `test_` prefix): it takes a few minutes. Groups: torso/head and legs as `voodoo eval`
reports them, arms = shoulders and elbows, wrists = l/r_radiocarpal.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ROWS = {"tof": "3D only", "camera": "2D only", "tof,camera": "3D + 2D", "tof,laser": "3D + laser",
        "tof,camera,laser": "3D + 2D + laser"}  # fmt: skip
WRISTS = ("l_radiocarpal", "r_radiocarpal")
ARMS = ("l_shoulder", "l_elbow", "r_shoulder", "r_elbow")


def _mean(per_joint: dict, joints: tuple[str, ...]) -> float:
    rows = [per_joint[j] for j in joints if j in per_joint]
    return sum(r["mean_mm"] * r["n"] for r in rows) / sum(r["n"] for r in rows)


def measure(log: Path, sensors: str, out: Path) -> dict:
    run_dir = out / f"{log.stem}_{sensors.replace(',', '+')}"
    voodoo = [sys.executable, "-m", "voodoo_cli.cli"]
    subprocess.run([*voodoo, "track", str(log), "-o", str(run_dir), "--sensors", sensors, "-q", "--force"], check=True)
    text = subprocess.run([*voodoo, "eval", str(run_dir / f"{log.stem}.poses.jsonl"), "--truth", str(log),
                           "--format", "json", "-o", str(run_dir)], check=True, capture_output=True, text=True).stdout
    summary = json.loads(text)
    return {
        "mean": summary["mean_error_mm"],
        "torso/head": summary["per_group"]["torso/head"]["mean_mm"],
        "arms": _mean(summary["per_joint"], ARMS),
        "wrists": _mean(summary["per_joint"], WRISTS),
        "legs": summary["per_group"]["legs"]["mean_mm"],
        "tracked": summary["tracked_pct"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("fusion-out"))
    parser.add_argument("--logs", type=Path, nargs="+", default=[ROOT / "sample_logs" / f"{n}.mcap"
                                                                  for n in ("wave", "bow", "walk")])  # fmt: skip
    parser.add_argument("--sensors", nargs="+", default=list(ROWS))
    args = parser.parse_args()
    print("| log | sensors | mean | torso/head | arms | wrists | legs | tracked |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for log in args.logs:
        for sensors in args.sensors:
            r = measure(log, sensors, args.out)
            row = " | ".join(f"{r[k]:.1f}" for k in ("mean", "torso/head", "arms", "wrists", "legs"))
            name = f"{ROWS.get(sensors, sensors)} (`{sensors}`)"
            print(f"| {log.stem} | {name} | {row} | {r['tracked']:.0f} % |", flush=True)


if __name__ == "__main__":
    main()
