"""Skin-colour segmentation of the colour image into candidate blobs (paper section 3.1).

"A standard skin-colour based algorithm": a fixed box in YCrCb (Chai & Ngan's chrominance ranges
Cr 133..173, Cb 77..127; a Y floor drops dark pixels whose chroma is noise), an elliptic opening
(speckle) and closing (holes: eyes, mouth), then connected components with area limits. Every
candidate region is handed on — the paper leaves the choice of face and hands to the tracker,
which knows where the model's head and hands are. Images wider than `max_width_px` are segmented
downscaled (INTER_AREA averages, which also smooths sensor noise); blobs are reported in
full-resolution pixel coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from voodoo_cli.sensors.settings import DepthGate, SensorSettings, SkinSettings

__all__ = ["SkinBlob", "chroma_crcb", "detect_skin_blobs", "skin_mask"]

# The fewest full-resolution pixels of a region kept by its area in square centimetres (`min_area_cm2`):
# the opening removes smaller specks of one or two working pixels, and a blob of fewer pixels has no
# centre to speak of.
_MIN_METRIC_BLOB_PX = 24.0


@dataclass(frozen=True)
class SkinBlob:
    """One skin-coloured candidate region, in full-resolution pixels of the input image.

    `centroid_uv` (u, v) column/row of the region's centre of mass (pixel centres at integers);
    `area_px` the region's area (estimated from the working image when it was downscaled);
    `bbox_xywh` (x, y, width, height) enclosing box; `mean_rgb` the region's mean colour (0..255).
    """

    centroid_uv: tuple[float, float]
    area_px: float
    bbox_xywh: tuple[int, int, int, int]
    mean_rgb: tuple[float, float, float]
    # Median depth (m, along the camera's optical axis) of the blob's pixels that have one, when a
    # depth image was given and at least `depth_gate.min_known_fraction` of them do; else NaN. The
    # tracker compares it with the depth of the face / hand it considers (docs/sensors.md).
    depth_m: float = float("nan")


def chroma_crcb(rgb: np.ndarray) -> np.ndarray:
    """(..., 2) chroma (Cr, Cb), 0..255 as the segmentation's YCrCb (OpenCV, BT.601), of colours (..., 3)
    RGB 0..255 (float: a blob's mean colour). The brightness is left out: a hand in shadow and the face
    in the light share their chroma."""
    rgb = np.asarray(rgb, dtype=np.float64)
    y = rgb @ np.array([0.299, 0.587, 0.114])
    return np.stack([(rgb[..., 0] - y) * 0.713 + 128.0, (rgb[..., 2] - y) * 0.564 + 128.0], axis=-1)


def _skin_settings(settings: SensorSettings | SkinSettings) -> SkinSettings:
    return settings.skin if isinstance(settings, SensorSettings) else settings


def _kernel(size_px: int) -> np.ndarray | None:
    import cv2

    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size_px, size_px)) if size_px > 1 else None


def _depth_gate(mask: np.ndarray, depth_m: np.ndarray, gate: DepthGate) -> None:
    """Clear (in place) skin pixels that are too far, behind a depth jump, or (drop_unknown) without depth.

    `depth_m` (h, w) float, already at the mask's size; NaN or <= 0 = unknown. A pixel is cleared
    when one of its 8 neighbours is nearer by more than `max_jump_m`: that cuts a skin-coloured wall
    off a face in front of it, along the far side of the silhouette only, so that a thin near blob
    (a hand seen edge-on, 3-5 working pixels wide) keeps its own pixels. 8 neighbours, not 4, so
    that no diagonal step of the cut leaves the two 8-connected.
    """
    known = np.isfinite(depth_m) & (depth_m > 0)
    bad = known & (depth_m > gate.max_range_m)
    padded = np.pad(np.where(known, depth_m, np.nan), 1, constant_values=np.nan)
    h, w = depth_m.shape
    with np.errstate(invalid="ignore"):
        for dv in (-1, 0, 1):  # 8 shifted slices over the whole image
            for du in (-1, 0, 1):
                if dv or du:
                    bad |= depth_m - padded[1 + dv : 1 + dv + h, 1 + du : 1 + du + w] > gate.max_jump_m
    if gate.drop_unknown:
        bad |= ~known
    mask[bad] = 0


def skin_mask(
    image_rgb: np.ndarray, settings: SensorSettings | SkinSettings, depth_m: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, float]:
    """Segment skin. Returns (mask (h, w) uint8 0/255, working image (h, w, 3) uint8 RGB, scale).

    The working image is the input downscaled so that its width is at most `max_width_px`;
    `scale` = full-resolution pixels per working pixel (1.0 when not downscaled). `depth_m`
    (H, W) metres registered to the image (NaN = unknown) enables the depth gate when set.
    """
    mask, work, scale, _ = _segment(image_rgb, _skin_settings(settings), depth_m)
    return mask, work, scale


def _segment(
    image_rgb: np.ndarray, skin: SkinSettings, depth_m: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray | None]:
    """`skin_mask` plus the depth at the working size (None without depth or gate)."""
    import cv2

    height, width = image_rgb.shape[:2]
    scale = 1.0
    work = image_rgb
    if width > skin.max_width_px:
        scale = width / skin.max_width_px
        size = (skin.max_width_px, max(1, round(height / scale)))
        work = cv2.resize(image_rgb, size, interpolation=cv2.INTER_AREA)
    ycrcb = cv2.cvtColor(np.ascontiguousarray(work), cv2.COLOR_RGB2YCrCb)
    mask = cv2.inRange(ycrcb, np.array(skin.ycrcb_min, np.uint8), np.array(skin.ycrcb_max, np.uint8))
    opening = _kernel(skin.open_kernel_px)
    if opening is not None:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, opening)
    closing = _kernel(skin.close_kernel_px)
    if closing is not None:
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, closing)
    small = None
    # The depth gate comes after the morphology, so that closing cannot bridge its cuts again.
    if depth_m is not None and skin.depth_gate.enabled:
        if depth_m.shape != (height, width):
            raise ValueError(f"depth_m must be registered to the image: shape {depth_m.shape} != {(height, width)}")
        small = depth_m if scale == 1.0 else cv2.resize(
            np.asarray(depth_m, np.float32), (work.shape[1], work.shape[0]), interpolation=cv2.INTER_NEAREST
        )
        _depth_gate(mask, small, skin.depth_gate)
    return mask, work, scale, small


def _blob_depths(labels: np.ndarray, depth: np.ndarray, chosen_labels: np.ndarray, min_known: float) -> np.ndarray:
    """(B,) median depth of each chosen label's pixels with a depth; NaN when too few have one."""
    from scipy import ndimage

    known = np.isfinite(depth) & (depth > 0)
    n_all = ndimage.sum_labels(np.ones_like(depth, dtype=np.float64), labels, chosen_labels)
    n_known = ndimage.sum_labels(known.astype(np.float64), labels, chosen_labels)
    med = np.full(chosen_labels.size, np.nan)
    ok = n_known >= np.maximum(1.0, min_known * n_all)
    if ok.any():
        med[ok] = ndimage.median(np.where(known, depth, 0.0), np.where(known, labels, 0), chosen_labels[ok])
    return med


def detect_skin_blobs(
    image_rgb: np.ndarray, settings: SensorSettings | SkinSettings, depth_m: np.ndarray | None = None,
    focal_px: float | None = None,
) -> list[SkinBlob]:
    """All skin-coloured candidate regions of `image_rgb` (H, W, 3) uint8 RGB, largest first.

    Regions smaller than `min_area_px` (full-resolution pixels) or larger than `max_area_fraction`
    of the image are dropped; at most `max_blobs` are kept. A smaller region is kept when it covers at
    least `min_area_cm2` at its own depth (`focal_px`, the camera's focal length in full-resolution
    pixels, and the gate's depth both given; at least `_MIN_METRIC_BLOB_PX` pixels): a hand 4 m away
    covers 70-250 pixels of a 640-pixel-wide image. A grey (mono) image has no chroma and gives no
    blobs. `depth_m` (H, W) metres registered to the image (optional): see `skin_mask`.
    """  # fmt: skip
    import cv2

    skin = _skin_settings(settings)
    if image_rgb.ndim != 3 or image_rgb.shape[2] != 3 or image_rgb.dtype != np.uint8:
        raise ValueError(f"image_rgb must be (H, W, 3) uint8, got {image_rgb.shape} {image_rgb.dtype}")
    if skin.max_blobs == 0:
        return []
    mask, work, scale, small_depth = _segment(image_rgb, skin, depth_m)
    n_labels, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n_labels <= 1:
        return []
    area_full = stats[1:, cv2.CC_STAT_AREA].astype(np.float64) * scale * scale
    image_area = float(image_rgb.shape[0] * image_rgb.shape[1])
    not_too_big = area_full <= skin.max_area_fraction * image_area
    ok = (area_full >= skin.min_area_px) & not_too_big
    # the pixel floor is set for a person 2-3 m away; farther, a hand is as large in square centimetres
    # but has fewer pixels: the smaller regions are judged by the area they cover at their depth
    by_area = skin.min_area_cm2 > 0 and bool(focal_px) and small_depth is not None
    small = ~ok & not_too_big & (area_full >= _MIN_METRIC_BLOB_PX) if by_area else np.zeros_like(ok)
    depths = np.full(n_labels, np.nan)  # per label (0: background), the blobs' median depth
    if small_depth is not None:
        measured = np.flatnonzero(ok | small)  # every candidate's depth at once (one pass over the labels)
        if measured.size:
            depths[measured + 1] = _blob_depths(labels, small_depth, measured + 1, skin.depth_gate.min_known_fraction)
    if by_area:
        with np.errstate(invalid="ignore"):
            covered_cm2 = area_full * (depths[1:] / focal_px) ** 2 * 1e4
        ok |= small & (covered_cm2 >= skin.min_area_cm2)
    chosen = np.flatnonzero(ok)
    chosen = chosen[np.argsort(-area_full[chosen], kind="stable")][: skin.max_blobs]
    if chosen.size == 0:
        return []
    # Mean colour of each kept blob inside its own box (a few small regions, not the whole image).
    mean_rgb = np.zeros((n_labels, 3))
    for i in chosen:
        x, y, w, h = stats[i + 1, :4]
        roi_labels = labels[y : y + h, x : x + w]
        mean_rgb[i + 1] = cv2.mean(work[y : y + h, x : x + w], mask=(roi_labels == i + 1).view(np.uint8))[:3]
    # Working pixel i covers full-resolution [i*scale, (i+1)*scale): its centre is (i + 0.5)*scale - 0.5.
    centre_full = (centroids[1:] + 0.5) * scale - 0.5
    x0 = np.floor(stats[1:, cv2.CC_STAT_LEFT] * scale).astype(int)
    y0 = np.floor(stats[1:, cv2.CC_STAT_TOP] * scale).astype(int)
    x1 = np.ceil((stats[1:, cv2.CC_STAT_LEFT] + stats[1:, cv2.CC_STAT_WIDTH]) * scale).astype(int)
    y1 = np.ceil((stats[1:, cv2.CC_STAT_TOP] + stats[1:, cv2.CC_STAT_HEIGHT]) * scale).astype(int)
    return [
        SkinBlob(
            centroid_uv=(float(centre_full[i, 0]), float(centre_full[i, 1])),
            area_px=float(area_full[i]),
            bbox_xywh=(int(x0[i]), int(y0[i]), int(x1[i] - x0[i]), int(y1[i] - y0[i])),
            mean_rgb=tuple(float(c) for c in mean_rgb[i + 1]),
            depth_m=float(depths[i + 1]),
        )
        for i in chosen
    ]
