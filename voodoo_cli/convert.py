"""`voodoo convert`: a pose-sequence file to the formats other tools read (docs/convert.md).

One writer per format, chosen from `FORMATS`; every writer writes atomically (`outputs/atomic.py`).
This module is imported by the command line, so the writers (numpy, scipy, protobuf) load only when used.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from voodoo_cli.errors import ConfigError

__all__ = ["EXTENSIONS", "FORMATS", "ConvertResult", "convert", "default_output"]

# format -> what it is (for --help and docs)
FORMATS: dict[str, str] = {
    "hanim": "X3D 4.0 with an H-Anim 2.0 LOA 1 humanoid, animated (TimeSensor, interpolators, ROUTEs)",
    "bvh": "Biovision hierarchy: the tracked skeleton (H-Anim joints, Y up, metres) and its motion",
    "mcap": "Foxglove MCAP: SceneUpdate cylinders and spheres, FrameTransforms, optionally the log's points",
    "tum": "TUM RGB-D trajectory of the root: timestamp tx ty tz qx qy qz qw per line",
    "csv": "one row per frame and joint: frame,t_ns,status,joint,x_m,y_m,z_m",
    "ply": "the fitted body of one frame (--frame N, default the first) as a coloured triangle mesh (open3d; "
    "-o NAME.obj/.glb/.stl for other mesh types)",
}
EXTENSIONS: dict[str, str] = {
    "hanim": ".x3d",
    "bvh": ".bvh",
    "mcap": ".mcap",
    "tum": ".tum",
    "csv": ".joints.csv",
    "ply": ".ply",
}


@dataclass(frozen=True)
class ConvertResult:
    """What `convert` wrote: the file, its format, the frames exported, and a one-line summary."""

    output: str
    format: str
    frames: int
    summary: str


def default_output(poses: str | os.PathLike[str], to: str) -> Path:
    """`NAME.poses.jsonl` -> `NAME<extension of the format>` beside it."""
    poses = Path(poses)
    stem = poses.name
    for suffix in (".poses.jsonl", ".jsonl"):
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
            break
    return poses.with_name(stem + EXTENSIONS[to])


def convert(
    poses: str | os.PathLike[str],
    to: str,
    output: str | os.PathLike[str] | None = None,
    *,
    frame: int | None = None,
    with_points: str | os.PathLike[str] | None = None,
) -> ConvertResult:
    """Convert the pose file `poses` to format `to` (a key of FORMATS), written to `output`.

    `frame` exports only the frame with that index (a static pose for H-Anim). `with_points` (mcap only)
    is the source log whose depth points are added. Raises InputError for a missing or invalid poses file
    or a frame it does not have, ConfigError for an unknown format or an option that does not apply,
    ExportError when the output cannot be written.
    """
    from voodoo_cli.outputs.poses import read_pose_sequence
    from voodoo_cli.outputs.skeleton import select_frames

    if to not in FORMATS:
        raise ConfigError(f"unknown format {to!r}; expected one of {', '.join(FORMATS)}")
    if with_points is not None and to != "mcap":
        raise ConfigError(f"--with-points applies to --to mcap only, not {to!r}")
    target = Path(output) if output is not None else default_output(poses, to)
    seq = read_pose_sequence(poses)
    positions = select_frames(seq, frame)
    detail = ""
    if to == "hanim":
        from voodoo_cli.outputs.hanim import write_hanim

        write_hanim(seq, target, positions)
        detail = "static pose" if len(positions) == 1 else "animated"
    elif to == "bvh":
        from voodoo_cli.outputs.bvh import write_bvh

        motion = write_bvh(seq, target, positions)
        detail = f"{len(motion.joint_names)} joints"
    elif to == "mcap":
        from voodoo_cli.outputs.foxglove_mcap import write_mcap

        written = write_mcap(seq, target, positions, with_points=with_points)
        detail = f"{written.point_clouds} point clouds" if with_points is not None else "no points"
    elif to == "ply":
        from voodoo_cli.outputs.mesh import write_mesh

        positions = positions[:1]  # a mesh file holds one pose
        vertices, triangles = write_mesh(seq, target, positions[0])
        detail = f"frame {seq.frames[positions[0]].index}, {vertices} vertices, {triangles} triangles"
    elif to == "tum":
        from voodoo_cli.outputs.tables import write_tum

        write_tum(seq, target, positions)
        detail = f"frame {seq.frame_id}"
    else:
        from voodoo_cli.outputs.tables import write_joints_csv

        rows = write_joints_csv(seq, target, positions)
        detail = f"{rows} rows"
    summary = f"wrote {target} ({to}, {len(positions)} frame{'s' if len(positions) != 1 else ''}, {detail})"
    return ConvertResult(output=str(target), format=to, frames=len(positions), summary=summary)
