"""The fitted body as a triangle mesh (PLY, OBJ, GLB...) for mesh tools such as MeshLab or Blender.

Each limb's degenerate cylinder (docs/contracts.md: elliptic half-axes interpolated linearly from
z = 0 to z = length in the limb frame) is tessellated into rings plus two capped ends, moved to the
frame's `limb2fixed`, coloured per limb, and written with open3d (the file type follows the
extension). Coordinates stay in the poses file's fixed frame, metres.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from voodoo_cli.errors import ExportError
from voodoo_cli.outputs.poses import PoseSequence

__all__ = ["limb_mesh", "write_mesh"]

# Distinct, colour-blind-safe limb colours (Okabe-Ito), cycled when a body has more limbs.
_PALETTE = np.array(
    [[0.90, 0.62, 0.0], [0.34, 0.71, 0.91], [0.0, 0.62, 0.45], [0.94, 0.89, 0.26],
     [0.0, 0.45, 0.70], [0.84, 0.37, 0.0], [0.80, 0.47, 0.65], [0.6, 0.6, 0.6]]
)


def limb_mesh(
    bottom_radii_m, top_radii_m, length_m: float, limb2fixed: np.ndarray, *, segments: int = 24, rings: int = 6
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) in the fixed frame and triangles (T, 3) int32 of one limb's closed surface.

    V = rings * segments + 2 (the two cap centres last), T = 2 * segments * (rings - 1) + 2 * segments.
    """
    z = np.linspace(0.0, float(length_m), rings)
    t = z / max(float(length_m), 1e-12)
    a = (1.0 - t) * bottom_radii_m[0] + t * top_radii_m[0]  # (rings,)
    b = (1.0 - t) * bottom_radii_m[1] + t * top_radii_m[1]
    theta = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    side = np.stack(
        [a[:, None] * np.cos(theta)[None], b[:, None] * np.sin(theta)[None], np.repeat(z[:, None], segments, 1)],
        axis=-1,
    ).reshape(-1, 3)
    local = np.vstack([side, [[0.0, 0.0, 0.0], [0.0, 0.0, float(length_m)]]])
    ring = np.arange(rings - 1)[:, None] * segments
    j = np.arange(segments)[None]
    j1 = (j + 1) % segments
    quads_a = np.stack([ring + j, ring + j1, ring + segments + j1], axis=-1).reshape(-1, 3)
    quads_b = np.stack([ring + j, ring + segments + j1, ring + segments + j], axis=-1).reshape(-1, 3)
    bottom_c, top_c = rings * segments, rings * segments + 1
    jj = np.arange(segments)
    cap_bottom = np.stack([np.full(segments, bottom_c), (jj + 1) % segments, jj], axis=-1)
    last = (rings - 1) * segments
    cap_top = np.stack([np.full(segments, top_c), last + jj, last + (jj + 1) % segments], axis=-1)
    triangles = np.vstack([quads_a, quads_b, cap_bottom, cap_top]).astype(np.int32)
    T = np.asarray(limb2fixed, dtype=float)
    return local @ T[:3, :3].T + T[:3, 3], triangles


def _open3d():
    try:
        import open3d
    except ImportError as exc:  # most often libusb: open3d's wheel links it
        hint = " (install Debian's libusb-1.0-0)" if "libusb" in str(exc) else " (pip install open3d)"
        raise ExportError(f"mesh export needs open3d, which cannot be imported: {exc}{hint}") from None
    return open3d


def write_mesh(seq: PoseSequence, path: str | os.PathLike[str], position: int) -> tuple[int, int]:
    """Write frame `seq.frames[position]`'s body as one mesh to `path`; returns (vertices, triangles)."""
    o3d = _open3d()
    frame = seq.frames[position]
    vertices, triangles, colours = [], [], []
    offset = 0
    for k, (name, limb) in enumerate(frame.record["limbs"].items()):
        v, t = limb_mesh(limb["bottom_radii_m"], limb["top_radii_m"], limb["length_m"], frame.limb2fixed[name])
        vertices.append(v)
        triangles.append(t + offset)
        colours.append(np.repeat(_PALETTE[k % len(_PALETTE)][None], len(v), axis=0))
        offset += len(v)
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.vstack(vertices)), o3d.utility.Vector3iVector(np.vstack(triangles))
    )
    mesh.vertex_colors = o3d.utility.Vector3dVector(np.vstack(colours))
    mesh.compute_vertex_normals()
    target = Path(path)
    # open3d chooses the file type by extension, so the partial file keeps it: NAME.partial.EXT.
    tmp = target.with_name(f"{target.stem}.partial{target.suffix}")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        ok = o3d.io.write_triangle_mesh(str(tmp), mesh, write_ascii=False, write_vertex_colors=True)
        if not ok:
            raise ExportError(f"open3d could not write a {target.suffix or 'extension-less'} mesh", path=target)
        os.replace(tmp, target)
    except OSError as exc:
        raise ExportError(f"cannot write: {exc.strerror or exc}", path=target) from exc
    finally:
        if tmp.exists():
            tmp.unlink()
    return len(mesh.vertices), len(mesh.triangles)
