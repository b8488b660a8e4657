"""An MCAP that Foxglove shows: the tracked body over the log's own data, in the log's fixed frame.

Per pose frame (log time = the frame's stamp):

* `/voodoo/body` — `foxglove.SceneUpdate` with one entity `voodoo_body` in the poses' `frame_id`: one
  `CylinderPrimitive` per limb (its degenerate cylinder: the bounding box is 2·max(a0, a1) by
  2·max(b0, b1) by the length, centred half-way up the limb axis; `bottom_scale` / `top_scale` are the
  ends' diameters relative to it; Foxglove scales both half-axes of an end by one number, so when
  a0/a1 differs from b0/b1 the mean of the two ratios is used), one `SpherePrimitive` per joint and one
  `LinePrimitive` (line list) for the bones. Colour by status: tracking, reinitialised, lost.
* `/voodoo/tf` — `foxglove.FrameTransforms`: `frame_id` -> `voodoo/<limb>` per limb (the limb frame).
* `/voodoo/points` (with `--with-points LOG`) — `foxglove.PointCloud` of the depth points of the frame
  with the same stamp read again from the source log through ingest, in the same fixed frame, thinned to
  at most `max_points` by a regular stride.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from voodoo_cli.errors import InputError
from voodoo_cli.outputs.atomic import atomic_output
from voodoo_cli.outputs.poses import PoseSequence
from voodoo_cli.outputs.skeleton import HANIM_LOA1_PARENTS

__all__ = ["BODY_TOPIC", "POINTS_TOPIC", "TF_TOPIC", "McapSummary", "cylinder_fields", "limb_frame_id", "write_mcap"]

BODY_TOPIC = "/voodoo/body"
TF_TOPIC = "/voodoo/tf"
POINTS_TOPIC = "/voodoo/points"
ENTITY_ID = "voodoo_body"
_JOINT_DIAMETER_M = 0.05
_STATUS_RGBA = {
    "tracking": (0.86, 0.62, 0.48, 0.85),
    "reinitialised": (0.95, 0.65, 0.1, 0.85),
    "lost": (0.9, 0.15, 0.15, 0.6),
}


def limb_frame_id(limb: str) -> str:
    return f"voodoo/{limb}"


@dataclass(frozen=True)
class McapSummary:
    """What was written: pose frames, and point clouds found in the source log (0 without one)."""

    frames: int
    point_clouds: int


def _timestamp(t_ns: int):
    from google.protobuf.timestamp_pb2 import Timestamp

    return Timestamp(seconds=int(t_ns) // 1_000_000_000, nanos=int(t_ns) % 1_000_000_000)


def _pose(T: np.ndarray):
    from foxglove_schemas_protobuf.Pose_pb2 import Pose
    from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    return Pose(position=Vector3(x=T[0, 3], y=T[1, 3], z=T[2, 3]), orientation=Quaternion(x=x, y=y, z=z, w=w))


def cylinder_fields(
    bottom: np.ndarray, top: np.ndarray, length: float
) -> tuple[tuple[float, float, float], float, float]:
    """Foxglove cylinder (size xyz, bottom_scale, top_scale) of a limb's degenerate cylinder."""
    a_max, b_max = max(bottom[0], top[0]), max(bottom[1], top[1])
    size = (2.0 * a_max, 2.0 * b_max, float(length))

    def ratio(end):
        parts = [end[0] / a_max if a_max > 0 else 1.0, end[1] / b_max if b_max > 0 else 1.0]
        return float(np.mean(parts))

    return size, ratio(bottom), ratio(top)


def _scene_update(seq: PoseSequence, index: int):
    from foxglove_schemas_protobuf.Color_pb2 import Color
    from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
    from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
    from foxglove_schemas_protobuf.Point3_pb2 import Point3
    from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
    from google.protobuf.duration_pb2 import Duration

    frame = seq.frames[index]
    color = Color(**dict(zip("rgba", _STATUS_RGBA.get(frame.status, _STATUS_RGBA["tracking"]))))
    entity = SceneEntity(
        timestamp=_timestamp(frame.t_ns),
        frame_id=seq.frame_id,
        id=ENTITY_ID,
        lifetime=Duration(),  # until the next update replaces it
    )
    entity.metadata.add(key="status", value=frame.status)
    entity.metadata.add(key="frame", value=str(frame.index))
    for name, T in frame.limb2fixed.items():
        shape = frame.record["limbs"][name]
        size, bottom_scale, top_scale = cylinder_fields(
            np.asarray(shape["bottom_radii_m"]), np.asarray(shape["top_radii_m"]), shape["length_m"]
        )
        centre = T.copy()
        centre[:3, 3] = T[:3, 3] + T[:3, 2] * (shape["length_m"] / 2.0)  # foxglove cylinders are centred
        entity.cylinders.append(
            CylinderPrimitive(
                pose=_pose(centre),
                size=Vector3(x=size[0], y=size[1], z=size[2]),
                bottom_scale=bottom_scale,
                top_scale=top_scale,
                color=color,
            )
        )
    joint_color = Color(r=0.2, g=0.2, b=0.25, a=1.0)
    for name in seq.joint_names:
        if name in frame.joints_xyz:
            T = np.eye(4)
            T[:3, 3] = frame.joints_xyz[name]
            d = _JOINT_DIAMETER_M
            entity.spheres.append(SpherePrimitive(pose=_pose(T), size=Vector3(x=d, y=d, z=d), color=joint_color))
    bones = LinePrimitive(type=LinePrimitive.LINE_LIST, pose=_pose(np.eye(4)), thickness=3.0,
                          scale_invariant=True, color=joint_color)
    for name, xyz in frame.joints_xyz.items():
        parent = HANIM_LOA1_PARENTS.get(name)
        while parent is not None and parent not in frame.joints_xyz:
            parent = HANIM_LOA1_PARENTS[parent]
        if parent is not None:
            for p in (frame.joints_xyz[parent], xyz):
                bones.points.append(Point3(x=p[0], y=p[1], z=p[2]))
    if bones.points:
        entity.lines.append(bones)
    return SceneUpdate(entities=[entity])


def _frame_transforms(seq: PoseSequence, index: int):
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    frame = seq.frames[index]
    out = FrameTransforms()
    for name, T in frame.limb2fixed.items():
        pose = _pose(T)
        out.transforms.append(
            FrameTransform(
                timestamp=_timestamp(frame.t_ns),
                parent_frame_id=seq.frame_id,
                child_frame_id=limb_frame_id(name),
                translation=pose.position,
                rotation=pose.orientation,
            )
        )
    return out


def _point_cloud(points_xyz: np.ndarray, t_ns: int, frame_id: str):
    from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud

    fields = [
        PackedElementField(name=axis, offset=4 * k, type=PackedElementField.FLOAT32) for k, axis in enumerate("xyz")
    ]
    return PointCloud(
        timestamp=_timestamp(t_ns),
        frame_id=frame_id,
        pose=_pose(np.eye(4)),
        point_stride=12,
        fields=fields,
        data=np.ascontiguousarray(points_xyz, dtype="<f4").tobytes(),
    )


def _log_points(seq: PoseSequence, positions: list[int], log_path: str | os.PathLike[str], max_points: int):
    """{pose position: (N, 3) depth points} for the pose frames whose stamp a depth message of the log has.

    A pose frame's `t_ns` is its depth message's stamp (docs/contracts.md); a stamp within half the median
    frame interval also matches, for logs whose stamps were rounded on the way.
    """
    from voodoo_cli.ingest import open_log

    stamps = np.array([seq.frames[i].t_ns for i in positions], dtype=np.int64)
    half = int(np.median(np.diff(stamps)) // 2) if len(stamps) > 1 else 1_000_000
    reader = open_log(log_path, fixed_frame=seq.frame_id, start_ns=int(stamps.min()) - half,
                      end_ns=int(stamps.max()) + half)
    found: dict[int, np.ndarray] = {}
    for frame in reader.frames():
        k = int(np.argmin(np.abs(stamps - frame.stamp_ns)))
        if abs(int(stamps[k]) - frame.stamp_ns) > half or positions[k] in found:
            continue
        pts = frame.depth.points_fixed_xyz
        lasers = [laser.points_fixed_xyz for laser in frame.lasers]
        if lasers:
            pts = np.vstack([pts, *lasers])
        if len(pts) > max_points:
            pts = pts[:: int(np.ceil(len(pts) / max_points))]
        found[positions[k]] = pts
    if not found:
        raise InputError(
            f"has no depth frame at the stamps of {seq.path} ({stamps.min()}..{stamps.max()} ns); "
            "is it the log these poses were tracked from?",
            path=log_path,
        )
    return found


def write_mcap(
    seq: PoseSequence,
    path: str | os.PathLike[str],
    positions: list[int],
    *,
    with_points: str | os.PathLike[str] | None = None,
    max_points: int = 100_000,
) -> McapSummary:
    """Write frames `positions` (indices into `seq.frames`) as a Foxglove MCAP."""
    from mcap_protobuf.writer import Writer

    from voodoo_cli import __version__

    points = _log_points(seq, positions, with_points, max_points) if with_points is not None else {}
    with atomic_output(path, "wb") as handle:
        writer = Writer(handle)
        writer.add_metadata("voodoo", {
            "voodoo_version": __version__,
            "poses": os.path.basename(seq.path),
            "source_log": str(seq.header.get("source_log", "")),
            "frame_id": seq.frame_id,
        })
        for i in positions:
            t_ns = seq.frames[i].t_ns
            writer.write_message(TF_TOPIC, _frame_transforms(seq, i), log_time=t_ns, publish_time=t_ns)
            writer.write_message(BODY_TOPIC, _scene_update(seq, i), log_time=t_ns, publish_time=t_ns)
            if i in points:
                writer.write_message(POINTS_TOPIC, _point_cloud(points[i], t_ns, seq.frame_id), log_time=t_ns,
                                     publish_time=t_ns)
        writer.finish()
    return McapSummary(frames=len(positions), point_clouds=len(points))
