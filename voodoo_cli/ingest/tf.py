"""A TF tree: static and time-stamped transforms between named frames, looked up at a time.

Edges are stored child -> parent as `child2parent` (ROS TF and Foxglove FrameTransform carry the
child frame's pose in its parent). A lookup `A2B` walks both frames up to their common ancestor.
Dynamic edges are interpolated between the two samples around the time (linear translation,
spherical-linear rotation) and clamped to the first/last sample outside their span; static edges
(from /tf_static) hold at every time. Frame ids are compared without a leading "/" (ROS 1 style).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

from voodoo_cli.ingest.messages import TransformSample

__all__ = ["TfTree", "matrix_from_xyz_xyzw"]


def matrix_from_xyz_xyzw(translation_xyz: tuple[float, ...] | np.ndarray,
                         rotation_xyzw: tuple[float, ...] | np.ndarray) -> np.ndarray:
    """4x4 homogeneous matrix from a translation (3,) and a quaternion (4,) in xyzw order (normalised here)."""
    x, y, z, w = np.asarray(rotation_xyzw, dtype=np.float64) / np.linalg.norm(rotation_xyzw)
    matrix = np.eye(4)
    matrix[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    matrix[:3, 3] = translation_xyz
    return matrix


def _slerp(q0: np.ndarray, q1: np.ndarray, fraction: float) -> np.ndarray:
    q0 = q0 / np.linalg.norm(q0)
    q1 = q1 / np.linalg.norm(q1)
    dot = float(np.dot(q0, q1))
    if dot < 0.0:  # take the short way round
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly parallel: linear interpolation is exact enough and stable
        q = q0 + fraction * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(dot)
    return (np.sin((1 - fraction) * theta) * q0 + np.sin(fraction * theta) * q1) / np.sin(theta)


@dataclass
class _Edge:
    parent: str
    static: bool
    stamps_ns: list[int] = field(default_factory=list)
    translations: list[np.ndarray] = field(default_factory=list)
    rotations: list[np.ndarray] = field(default_factory=list)

    def add(self, sample: TransformSample) -> None:
        t = np.asarray(sample.translation_xyz, dtype=np.float64)
        q = np.asarray(sample.rotation_xyzw, dtype=np.float64)
        if self.static:
            self.stamps_ns, self.translations, self.rotations = [sample.stamp_ns], [t], [q]
            return
        index = bisect.bisect_right(self.stamps_ns, sample.stamp_ns)
        if index > 0 and self.stamps_ns[index - 1] == sample.stamp_ns:
            self.translations[index - 1], self.rotations[index - 1] = t, q
            return
        self.stamps_ns.insert(index, sample.stamp_ns)
        self.translations.insert(index, t)
        self.rotations.insert(index, q)

    def at(self, stamp_ns: int) -> tuple[np.ndarray, int]:
        """child2parent at `stamp_ns` and the distance (ns) to the nearest sample used (0 inside the span)."""
        stamps = self.stamps_ns
        if self.static or len(stamps) == 1:
            return matrix_from_xyz_xyzw(self.translations[0], self.rotations[0]), 0
        index = bisect.bisect_left(stamps, stamp_ns)
        if index == 0:
            return matrix_from_xyz_xyzw(self.translations[0], self.rotations[0]), stamps[0] - stamp_ns
        if index == len(stamps):
            return matrix_from_xyz_xyzw(self.translations[-1], self.rotations[-1]), stamp_ns - stamps[-1]
        t0, t1 = stamps[index - 1], stamps[index]
        fraction = (stamp_ns - t0) / (t1 - t0)
        before, after = self.translations[index - 1], self.translations[index]
        translation = before + fraction * (after - before)
        rotation = _slerp(self.rotations[index - 1], self.rotations[index], fraction)
        return matrix_from_xyz_xyzw(translation, rotation), 0

    def prune_before(self, stamp_ns: int) -> None:
        """Forget dynamic samples older than `stamp_ns`, keeping the last one before it (for interpolation)."""
        if self.static:
            return
        index = bisect.bisect_left(self.stamps_ns, stamp_ns) - 1
        if index > 0:
            del self.stamps_ns[:index], self.translations[:index], self.rotations[:index]


class TfTree:
    """Transforms between frames; `lookup(A, B, t)` gives `A2B` (4x4) or None when not connected."""

    def __init__(self) -> None:
        self._edges: dict[str, _Edge] = {}  # child frame -> edge to its parent

    def add(self, sample: TransformSample, *, static: bool) -> None:
        """Add one transform sample (a static one replaces the edge's previous value)."""
        if not sample.child or not sample.parent or sample.child == sample.parent:
            return
        edge = self._edges.get(sample.child)
        if edge is None or edge.parent != sample.parent or (static and not edge.static):
            # A child has one parent; a re-parented child takes its newest parent, as tf2 does.
            edge = _Edge(sample.parent, static)
            self._edges[sample.child] = edge
        elif edge.static and not static:
            return  # /tf_static wins over a dynamic duplicate of the same edge
        edge.add(sample)

    @property
    def frames(self) -> tuple[str, ...]:
        """Every frame named by any edge, sorted."""
        names = set(self._edges)
        names.update(edge.parent for edge in self._edges.values())
        return tuple(sorted(names))

    @property
    def is_empty(self) -> bool:
        return not self._edges

    @property
    def has_dynamic(self) -> bool:
        return any(not edge.static for edge in self._edges.values())

    def _chain(self, frame: str) -> list[str]:
        """`frame`, its parent, its grandparent, ... up to its root (cycles are cut)."""
        chain = [frame]
        seen = {frame}
        while chain[-1] in self._edges:
            parent = self._edges[chain[-1]].parent
            if parent in seen:
                break
            chain.append(parent)
            seen.add(parent)
        return chain

    def root_of(self, frame: str) -> str:
        """The root of the tree that holds `frame` (`frame` itself when it has no parent)."""
        return self._chain(frame.lstrip("/"))[-1]

    def knows(self, frame: str) -> bool:
        frame = frame.lstrip("/")
        return frame in self._edges or any(edge.parent == frame for edge in self._edges.values())

    def lookup(self, source: str, target: str, stamp_ns: int) -> np.ndarray | None:
        """`source2target` at `stamp_ns`, or None when the two frames are not connected."""
        matrix, _ = self.lookup_with_gap(source, target, stamp_ns)
        return matrix

    def lookup_with_gap(self, source: str, target: str, stamp_ns: int) -> tuple[np.ndarray | None, int]:
        """Like `lookup`, plus the largest extrapolation (ns) any dynamic edge needed (0 = interpolated)."""
        source, target = source.lstrip("/"), target.lstrip("/")
        if source == target:
            return np.eye(4), 0
        up_source, up_target = self._chain(source), self._chain(target)
        common = next((frame for frame in up_source if frame in set(up_target)), None)
        if common is None:
            return None, 0
        gap = 0
        source2common = np.eye(4)
        for frame in up_source[: up_source.index(common)]:
            child2parent, edge_gap = self._edges[frame].at(stamp_ns)
            source2common = child2parent @ source2common
            gap = max(gap, edge_gap)
        target2common = np.eye(4)
        for frame in up_target[: up_target.index(common)]:
            child2parent, edge_gap = self._edges[frame].at(stamp_ns)
            target2common = child2parent @ target2common
            gap = max(gap, edge_gap)
        return np.linalg.inv(target2common) @ source2common, gap

    def prune_before(self, stamp_ns: int) -> None:
        """Forget dynamic samples no lookup at or after `stamp_ns` needs (bounded memory when streaming)."""
        for edge in self._edges.values():
            edge.prune_before(stamp_ns)
