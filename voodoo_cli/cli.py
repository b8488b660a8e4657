"""The `voodoo` command line: options, messages and exit codes, nothing else.

Each command parses its options, calls one library function, prints what it returns, and turns a
`VoodooError` into one line on stderr and the documented exit code (see `voodoo_cli/errors.py`).
Heavy libraries (OpenCV, open3d, matplotlib, Dask) are imported inside the commands that use them,
so `voodoo --help` stays instant.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import click

from voodoo_cli import __version__
from voodoo_cli.errors import VoodooError

__all__ = ["cli", "main"]

CONTEXT_SETTINGS = {"help_option_names": ["-h", "--help"], "max_content_width": 100}


@click.group(context_settings=CONTEXT_SETTINGS)
@click.version_option(__version__, "-V", "--version", prog_name="voodoo")
def cli() -> None:
    """Track the 3D posture of a person in recorded robot sensor logs (MCAP).

    \b
    Examples:
      voodoo info sample_logs/wave.mcap                 what a log holds
      voodoo track sample_logs/wave.mcap -o out/        poses + timing reports
      voodoo bench out/ -o out/bench/                   timing plots (paper Figs. 7-9)
      voodoo convert out/wave.poses.jsonl --to hanim -o wave.x3d
      voodoo simulate --motion bow -o bow.mcap          a synthetic log with ground truth
      voodoo eval out/wave.poses.jsonl --truth sample_logs/wave.mcap
      voodoo render out/wave.poses.jsonl sample_logs/wave.mcap -o wave.mp4

    Exit codes: 0 ok, 1 internal error, 2 usage, 3 bad input file, 4 bad configuration,
    5 output not writable, 6 some of several logs failed.
    """


# --- command: info (owner: ingest) ---
@cli.command("info")
@click.argument("logs", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=str))
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True,
              help="Output format.")
@click.option("--quick", is_flag=True, help="Only the summary and first messages; do not read every frame.")
@click.option("--tof-topic", default=None, help="Use this topic as the depth sensor (point cloud or depth image).")
@click.option("--camera-topic", default=None, help="Use this topic as the colour camera.")
@click.option("--laser-topic", default=None, help="Use this topic as the (only) laser.")
@click.option("--frame", "fixed_frame", default=None, help="Fixed frame (default: the TF root, or the depth frame).")
@click.option("--up", default=None, help="Up axis in the fixed frame: z, -y, +x or x,y,z (default: from the frame).")
def info_command(logs: tuple[str, ...], fmt: str, quick: bool, tof_topic: str | None, camera_topic: str | None,
                 laser_topic: str | None, fixed_frame: str | None, up: str | None) -> int:
    """What each LOG holds: duration, channels, sensors chosen, TF frames, fixed frame, problems.

    \b
    Examples:
      voodoo info sample_logs/wave.mcap
      voodoo info --format json --quick log1.mcap log2.mcap
      voodoo info robot.mcap --tof-topic /camera/depth/points --frame base_link

    Exit code 3 when a log cannot be used or a problem was found (everything readable is still
    shown), 6 when only some of several logs failed.
    """
    from voodoo_cli.info import info_logs

    result = info_logs(list(logs), fmt=fmt, quick=quick, tof_topic=tof_topic, camera_topic=camera_topic,
                       laser_topic=laser_topic, fixed_frame=fixed_frame, up=up)
    click.echo(result.text)
    for message in result.messages:
        click.echo(f"voodoo: {message}", err=True)
    return result.exit_code
# --- end info ---

# --- command: simulate (owner: sim) ---
@cli.command("simulate")
@click.option("-o", "--output", "output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="MCAP log to write (written atomically).")
@click.option("--motion", type=click.Choice(["bow", "wave", "walk"]), default="wave", show_default=True,
              help="Built-in motion (ignored with --bvh).")
@click.option("--bvh", "bvh_path", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Motion from a BVH motion-capture file instead.")
@click.option("--bvh-scale", type=float, default=None, help="Metres per BVH unit [default: guessed from the size].")
@click.option("--bvh-fps", type=float, default=None, help="BVH frame rate [default: from the file's Frame Time].")
@click.option("--in-place", is_flag=True, default=False,
              help="With --bvh: take the subject's travel away (a treadmill), so a walk stays at --distance.")
@click.option("--duration", "duration_s", type=float, default=None,
              help="Seconds [default: 10, or the whole BVH file].")
@click.option("--encoding", type=click.Choice(["ros2", "foxglove"]), default="ros2", show_default=True,
              help="ROS 2 CDR messages or Foxglove protobuf messages.")
@click.option("--depth-format", type=click.Choice(["image", "cloud"]), default="image", show_default=True,
              help="ToF as a 16UC1 depth image + calibration, or as a point cloud.")
@click.option("--tof-resolution", default="176x144", show_default=True, help="176x144 or 160x124.")
@click.option("--tof-rate", "tof_rate_hz", type=float, default=15.0, show_default=True, help="ToF frames per second.")
@click.option("--camera-rate", "camera_rate_hz", type=float, default=15.0, show_default=True,
              help="Colour frames per second.")
@click.option("--laser-rate", "laser_rate_hz", type=float, default=25.0, show_default=True,
              help="Laser scans per second.")
@click.option("--color-format", type=click.Choice(["jpeg", "png", "raw"]), default="jpeg", show_default=True,
              help="Colour images as JPEG or PNG CompressedImage, or raw rgb8.")
@click.option("--jpeg-quality", type=int, default=80, show_default=True, help="JPEG quality 1-100.")
@click.option("--height", "height_m", type=float, default=None,
              help="Subject height in metres [default: 1.75, or the BVH subject's own].")
@click.option("--girth", "girth_scale", type=float, default=1.0, show_default=True, help="Scale of body widths.")
@click.option("--distance", "distance_m", type=float, default=2.8, show_default=True,
              help="Person's distance in front of the robot (m).")
@click.option("--yaw", "yaw_deg", type=float, default=None,
              help="Person's heading relative to facing the robot, degrees [default: 0; walk: 90].")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed (same seed, same log).")
@click.option("--noise", "noise_scale", type=float, default=1.0, show_default=True,
              help="Scale of all sensor imperfections (0: ideal sensors).")
@click.option("--event", "events", multiple=True, metavar="SPEC",
              help="leave:T0-T1 (out of view from T0 to T1 s) or jump:T:DY / jump:T:DX,DY (m); repeatable.")
@click.option("--compression", type=click.Choice(["zstd", "lz4"]), default="zstd", show_default=True,
              help="MCAP chunk compression.")
def simulate_command(output: Path, bvh_path: Path | None, tof_resolution: str, events: tuple[str, ...],
                     **options) -> int:
    """Render a moving person into a realistic MCAP log with ground truth.

    \b
    Examples:
      voodoo simulate --motion bow -o bow.mcap
      voodoo simulate --motion walk --duration 6 --encoding foxglove -o walk.mcap
      voodoo simulate --bvh ../shared/data/bvh/cmu_131_03_hop.bvh --yaw 90 -o hop.mcap
      voodoo simulate --bvh ../shared/data/bvh/cmu_131_01_walk.bvh --in-place --yaw 20 -o tread.mcap
      voodoo simulate --motion wave --event leave:4-5.5 --event jump:7:0.4 -o recovery.mcap

    The log holds ToF depth, a colour camera, a laser scan, /tf_static, and per depth frame the
    H-Anim joint positions on /voodoo/ground_truth. See docs/simulate.md.
    """
    from voodoo_cli.sim import SimOptions, parse_event, parse_resolution, simulate_log

    sim_options = SimOptions(bvh_path=bvh_path, tof_resolution=parse_resolution(tof_resolution),
                             events=tuple(parse_event(e) for e in events), **options)
    summary = simulate_log(output, sim_options)
    for line in summary.lines():
        click.echo(line)
    return 0
# --- end simulate ---

# --- command: track (owner: pipeline) ---
@cli.command("track", context_settings=CONTEXT_SETTINGS)
@click.argument("logs", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("voodoo-out"), show_default=True,
              help="Folder for NAME.poses.jsonl, .timing.csv, .steps.csv.")
@click.option("--body", type=click.Path(dir_okay=False, path_type=Path),
              help="Body model JSON (default: the shipped human).")
@click.option("--config", type=click.Path(dir_okay=False, path_type=Path),
              help="JSON or TOML file with optional sections 'tracker' and 'sensors', merged over the defaults.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override one setting, e.g. tracker.icp.max_steps=3 or sensors.weights.laser=2.5 (repeatable).")
@click.option("--sensors", metavar="LIST", help="Sensors to fuse, comma separated: tof,camera,laser (default: all).")
@click.option("--init", "init", metavar="POSES_FILE[:FRAME]",
              help="Start from a pose of a poses file (default frame 0).")
@click.option("--start", "start_s", type=float, metavar="S", help="Track from S seconds after the log's start.")
@click.option("--end", "end_s", type=float, metavar="S", help="Track until S seconds after the log's start.")
@click.option("--tof-topic", help="Depth topic (default: found by schema).")
@click.option("--camera-topic", help="Colour image topic (default: found by schema).")
@click.option("--laser-topic", help="Laser scan topic (default: found by schema).")
@click.option("--frame", "fixed_frame", help="Fixed frame of the outputs (default: the root of the TF tree).")
@click.option("--up", help="Up direction in the fixed frame, e.g. +z or -y (default: from the frame).")
@click.option("-j", "--jobs", type=click.IntRange(min=1), default=1, show_default=True,
              help="Logs tracked at once in a local process pool.")
@click.option("--scheduler", metavar="ADDRESS", help="Dask distributed scheduler to run the logs on (voodoo[dask]).")
@click.option("--calibrate", is_flag=True, help="Calibrate the body's limb sizes from the log (shape calibration).")
@click.option("--fixed-sizes", is_flag=True,
              help="Keep the body model's limb sizes: no scaling to the person's height, no proportion trials, "
                   "no girth reading (for a --body measured from the person).")
@click.option("--ensemble", is_flag=True,
              help="Track with several trackers at once (tracker.ensemble.members) and write each frame from the "
                   "one that explains the data best: fewer wrong turns, about one tracking time per member.")
@click.option("--force", is_flag=True, help="Re-track logs whose outputs are already complete.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar, no summary lines (warnings and errors still).")
def track(logs, out_dir, body, config, overrides, sensors, init, start_s, end_s, tof_topic, camera_topic,
          laser_topic, fixed_frame, up, jobs, scheduler, calibrate, fixed_sizes, ensemble, force, quiet) -> int:
    """Track the person in each LOG: write poses and timing reports to -o.

    \b
    Per log NAME.mcap: NAME.poses.jsonl, NAME.timing.csv, NAME.steps.csv (docs/track.md).
    Logs whose outputs are complete for the same settings are skipped (--force redoes them).
    Exit codes: 0 ok, 3 bad or truncated log, 4 bad configuration, 6 some of several logs failed.

    \b
    Examples:
      voodoo track sample_logs/wave.mcap -o out/
      voodoo track logs/*.mcap -o out/ --jobs 2 --sensors tof,laser
      voodoo track big.mcap -o out/ --start 10 --end 20 --set tracker.icp.max_steps=3
    """
    from voodoo_cli.batch import exit_on_sigterm, track_logs
    from voodoo_cli.pipeline_config import TrackOptions, parse_overrides, parse_sensors
    from voodoo_cli.pipeline_progress import ConsoleProgress, terminal_is_interactive

    options = TrackOptions(
        body=body, config=config, overrides=parse_overrides(overrides), sensors=parse_sensors(sensors), init=init,
        start_s=start_s, end_s=end_s, tof_topic=tof_topic, camera_topic=camera_topic, laser_topic=laser_topic,
        fixed_frame=fixed_frame, up=up, calibrate=calibrate, fixed_sizes=fixed_sizes, ensemble=ensemble, force=force,
        jobs=jobs, scheduler=scheduler,
    )
    progress = ConsoleProgress(show_bar=terminal_is_interactive(), quiet=quiet)
    exit_on_sigterm()  # a terminated run removes its partial files like Ctrl-C does
    try:
        report = track_logs(list(logs), out_dir, options, progress=progress)
    finally:
        progress.batch_finished()
    return report.exit_code


# --- end track ---

# --- command: bench (owner: bench) ---
@cli.command("bench")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(path_type=Path),
              help="Directory for the figures (PNG + SVG) and summary.csv / summary.md.")
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True,
              help="How to print the summary.")
@click.option("--no-plots", is_flag=True, help="Write only the summary tables.")
def bench_command(inputs: tuple[Path, ...], out_dir: Path, fmt: str, no_plots: bool) -> None:
    """Timing plots and summary from NAME.timing.csv / NAME.steps.csv files or directories of them.

    \b
    Figures (paper section 7): fig7_icp_steps (ICP steps per frame), fig8_time_vs_icp_steps
    (time per frame vs. ICP steps), fig9_step_time_vs_measurements (time per ICP step vs.
    measurements, with the least-squares slope in µs per measurement), stage_breakdown.
    """
    from voodoo_cli.bench import run_bench

    report = run_bench(inputs, out_dir, plots=not no_plots)
    if fmt == "json":
        click.echo(report.to_json())
    else:
        click.echo(report.to_text().rstrip() + f"\n\nwrote {len(report.files)} files to {out_dir}")
# --- end bench ---

# --- command: convert (owner: convert) ---
from voodoo_cli.convert import FORMATS as _CONVERT_FORMATS  # noqa: E402  (light: the writers load lazily)


@cli.command("convert")
@click.argument("poses", type=click.Path(path_type=Path, dir_okay=False))
@click.option("--to", "to", required=True, type=click.Choice(list(_CONVERT_FORMATS)), help="Output format.")
@click.option("-o", "--output", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="Output file [default: beside POSES, NAME.x3d / .bvh / .mcap / .tum / .joints.csv / .ply].")
@click.option("--frame", type=click.IntRange(min=0), default=None,
              help="Export only the frame with this index (H-Anim: a static pose).")
@click.option("--with-points", "with_points", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="mcap only: add the depth points of this source log (the log the poses came from).")
def convert_command(poses: Path, to: str, output: Path | None, frame: int | None, with_points: Path | None) -> None:
    """Convert a pose sequence (NAME.poses.jsonl) for other tools.

    \b
    Formats:
      hanim  X3D 4.0, H-Anim 2.0 LOA 1 humanoid, animated (TimeSensor + interpolators)
      bvh    BVH skeleton (H-Anim joint names, Y up, metres) and motion
      mcap   Foxglove: SceneUpdate cylinders/spheres, FrameTransforms, --with-points LOG
      tum    root trajectory, TUM RGB-D format (timestamp tx ty tz qx qy qz qw)
      csv    one row per frame and joint (frame,t_ns,status,joint,x_m,y_m,z_m)
      ply    the fitted body of one frame as a coloured mesh (-o x.obj/.glb/.stl too)

    \b
    Examples:
      voodoo convert out/wave.poses.jsonl --to hanim -o wave.x3d
      voodoo convert out/wave.poses.jsonl --to hanim --frame 10 -o wave-10.x3d
      voodoo convert out/wave.poses.jsonl --to mcap --with-points sample_logs/wave.mcap
      voodoo convert out/wave.poses.jsonl --to ply --frame 40 -o wave-40.ply
    """
    from voodoo_cli.convert import convert

    result = convert(poses, to, output, frame=frame, with_points=with_points)
    click.echo(result.summary)
# --- end convert ---

# --- command: eval (owner: evaluation) ---
@cli.command("eval")
@click.argument("poses", type=click.Path(path_type=Path))
@click.option("--truth", "truth", required=True, type=click.Path(path_type=Path),
              help="Simulated MCAP log with /voodoo/ground_truth, or a JSON Lines / JSON / CSV truth file.")
@click.option("-o", "--output", "out_dir", type=click.Path(path_type=Path), default=None,
              help="Directory for NAME.joint_errors.csv/.png and NAME.eval.json [default: beside POSES].")
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
@click.option("--joints", default=None, metavar="NAME,NAME", help="Evaluate only these H-Anim joints.")
@click.option("--tolerance-ms", type=click.FloatRange(min=0), default=None,
              help="Largest stamp difference of a pose/truth match [default: half the median frame period].")
def eval_command(poses: Path, truth: Path, out_dir: Path | None, fmt: str, joints: str | None,
                 tolerance_ms: float | None) -> None:
    """Accuracy of a pose sequence against ground truth: per-joint position errors in mm.

    \b
    Prints the mean error overall, per joint group and per joint, the share of joints within
    10 cm, the share of frames tracked (status not "lost") and the worst frames.
    """
    from voodoo_cli.evaluation import run_eval

    report = run_eval(
        poses, truth, out_dir=out_dir,
        joints=None if joints is None else [j.strip() for j in joints.split(",") if j.strip()],
        tolerance_ns=None if tolerance_ms is None else round(tolerance_ms * 1e6),
    )  # fmt: skip
    click.echo(report.to_json() if fmt == "json" else report.to_text())
# --- end eval ---

# --- command: render (owner: evaluation) ---
def _frame_list(ctx: click.Context, param: click.Parameter, value: str | None) -> list[int] | None:
    if value is None:
        return None
    try:
        frames = [int(v) for v in value.split(",") if v.strip()]
    except ValueError:
        raise click.BadParameter(f"expected frame indices like 0,10,20, got {value!r}") from None
    if not frames or min(frames) < 0:
        raise click.BadParameter(f"expected non-negative frame indices like 0,10,20, got {value!r}")
    return frames


@cli.command("render")
@click.argument("poses", type=click.Path(path_type=Path))
@click.argument("log", type=click.Path(path_type=Path))
@click.option("-o", "--output", "out", required=True, type=click.Path(path_type=Path),
              help="Directory for one PNG per frame, or a .mp4 / .gif path for a video.")
@click.option("--frames", callback=_frame_list, default=None, metavar="I,J,K", help="Pose frame indices to draw.")
@click.option("--every", type=click.IntRange(min=1), default=None, metavar="N", help="Draw every N-th frame.")
@click.option("--video", type=click.Path(path_type=Path), default=None,
              help="Also write the chosen frames as a video (.mp4 or .gif).")
@click.option("--points", is_flag=True, help="Draw the depth/laser points, coloured by the limb they lie on.")
@click.option("--rays", is_flag=True,
              help="Draw the 2D features the tracker got (depth-gated skin blobs, keypoints), the model "
              "feature points and which feature pulled on which.")
@click.option("--depth", is_flag=True, help="Add a colourised depth image with the model drawn over it.")
@click.option("--truth", type=click.Path(path_type=Path), default=None,
              help="Also draw the true skeleton (white) from a simulated log or a truth file, as `voodoo eval` "
              "reads it.")
def render_command(poses: Path, log: Path, out: Path, frames: list[int] | None, every: int | None,
                   video: Path | None, points: bool, rays: bool, depth: bool, truth: Path | None) -> None:
    """Draw the tracked model over the log's colour (and depth) images: PNGs, MP4 or GIF.

    \b
    Examples:
      voodoo render out/wave.poses.jsonl wave.mcap -o pics/ --frames 0,10,20 --depth
      voodoo render out/wave.poses.jsonl wave.mcap -o wave.mp4 --points --rays
      voodoo render out/wave.poses.jsonl wave.mcap -o pics/ --every 10 --truth wave.mcap
    """
    from voodoo_cli.evaluation.render import RenderOptions, render

    report = render(poses, log, out, frames=frames, every=every, video=video,
                    options=RenderOptions(points=points, rays=rays, depth=depth), truth=truth)
    click.echo(report.to_text())
# --- end render ---


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point: run the group, map errors to exit codes."""
    try:
        result = cli.main(args=argv, prog_name="voodoo", standalone_mode=False)
        sys.stdout.flush()  # surface a closed pipe here, not at interpreter exit
    except VoodooError as error:
        click.echo(f"voodoo: error: {error}", err=True)
        return error.exit_code
    except click.exceptions.Exit as done:
        return done.exit_code
    except click.ClickException as error:
        error.show()
        return error.exit_code
    except click.exceptions.Abort:
        click.echo("voodoo: aborted", err=True)
        return 130
    except KeyboardInterrupt:
        click.echo("voodoo: interrupted; completed outputs were kept, partial ones removed", err=True)
        return 130
    except BrokenPipeError:
        # The reader (e.g. `| head`) went away: stop quietly, and point stdout at /dev/null so the
        # interpreter's final flush does not fail again and turn the exit status into 1.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    return int(result or 0) if isinstance(result, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

