"""The tracked person's skin tone: which skin-colour blobs can be their face or hands.

The skin detector (paper 3.1, `sensors/skin.py`) is a fixed chroma box that any person's skin passes
under any light; so do some things that are not skin, such as a red-orange print on a shirt, and those
blobs lie on the person, where the model's hands are when the arms hang or rest on the hips. The
person's own face and hands share one chroma (Cr, Cb), however bright each is lit. So the tracker
learns it: the chroma of the blob it takes for the face (a blob where the model's face is, whose top
reaches up to the hairline: `heading.face_seen`), the median over the last `WINDOW` frames with a face
seen; a "skin" candidate whose chroma lies farther than the tolerance from it is dropped before the
frame is fitted. Until a face has been seen, every candidate is kept, as the paper hands them all on.

Measured on the real RGB-D log (`../shared/data/real/tue_hero_rgbd_person.mcap`): face 139/114, hands
137-140/111-121, the shirt's stripes 163-168/108-114 (Cr/Cb); on the simulated logs face and hands
142-147/111-117 and a skin-coloured poster 159-166/118-120.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace

import numpy as np

from voodoo_cli.sensors.types import Measurements

__all__ = ["WINDOW", "SkinTone", "off_tone", "select_rays"]

WINDOW = 30  # frames with a face seen whose chroma the reference is the median of


def select_rays(measurements: Measurements, keep: np.ndarray) -> Measurements:
    """`measurements` with only the rays where `keep` (M,) bool is set (every per-ray field sliced)."""
    keep = np.asarray(keep, dtype=bool)
    if keep.all():
        return measurements

    def part(values: np.ndarray | None) -> np.ndarray | None:
        return None if values is None else np.asarray(values)[keep]

    return replace(
        measurements,
        ray_origins_xyz=np.asarray(measurements.ray_origins_xyz)[keep],
        ray_directions_xyz=np.asarray(measurements.ray_directions_xyz)[keep],
        ray_weights=np.asarray(measurements.ray_weights)[keep],
        ray_features=tuple(f for f, k in zip(measurements.ray_features, keep) if k),
        ray_sizes_px=np.asarray(measurements.ray_sizes_px)[keep],
        ray_ranges_m=part(measurements.ray_ranges_m),
        ray_top_directions_xyz=part(measurements.ray_top_directions_xyz),
        ray_chroma_crcb=part(measurements.ray_chroma_crcb),
    )


def off_tone(measurements: Measurements, reference_crcb: np.ndarray | None, tolerance: float) -> np.ndarray:
    """(M,) bool: the "skin" candidate rays whose chroma lies farther than `tolerance` from
    `reference_crcb` (2,). None reference, tolerance 0 or no chroma: none. Labelled rays (keypoints, a
    labelled face or hand) and blobs of unknown chroma are never off tone."""
    m = measurements.n_rays
    chroma = measurements.ray_chroma_crcb
    if reference_crcb is None or chroma is None or tolerance <= 0.0 or not m:
        return np.zeros(m, dtype=bool)
    chroma = np.asarray(chroma, dtype=float).reshape(-1, 2)
    skin = np.array([f == "skin" for f in measurements.ray_features], dtype=bool)
    with np.errstate(invalid="ignore"):
        far = np.linalg.norm(chroma - np.asarray(reference_crcb, dtype=float)[None, :], axis=1) > tolerance
    return skin & far  # (NaN distances compare False: not far)


class SkinTone:
    """The person's face chroma, learned while tracking, and the filter it makes of skin candidates.

    `tolerance` in chroma units (Cr, Cb 0..255), 0 = keep every blob. `seen` the number of face chromas
    the reference is made of (at most `WINDOW`).
    """

    def __init__(self, tolerance: float, window: int = WINDOW) -> None:
        self.tolerance = float(tolerance)
        self._faces: deque[np.ndarray] = deque(maxlen=window)
        self.dropped = 0  # candidate blobs dropped so far (for the run's report and tests)

    @property
    def seen(self) -> int:
        return len(self._faces)

    @property
    def reference(self) -> np.ndarray | None:
        """(2,) the median face chroma (Cr, Cb), or None before a face was seen."""
        if not self._faces:
            return None
        return np.median(np.stack(self._faces), axis=0)

    def observe_face(self, measurements: Measurements, ray: int | None) -> None:
        """Learn from the blob of ray index `ray` (into `measurements`' rays) taken for the face; None or
        a ray without a measured chroma (a keypoint) teaches nothing."""
        chroma = measurements.ray_chroma_crcb
        if ray is None or chroma is None or self.tolerance <= 0.0:
            return
        value = np.asarray(chroma, dtype=float).reshape(-1, 2)[int(ray)]
        if np.all(np.isfinite(value)):
            self._faces.append(value)

    def keep(self, measurements: Measurements) -> Measurements:
        """`measurements` without the "skin" candidates whose chroma is farther than the tolerance from
        the reference. Labelled rays (keypoints, a labelled face or hand) and blobs of unknown chroma stay."""
        drop = off_tone(measurements, self.reference, self.tolerance)
        self.dropped += int(drop.sum())
        return select_rays(measurements, ~drop)
