"""`voodoo render`: the tracked model drawn over what the sensors saw, as PNGs and MP4/GIF videos.

The log's frames come from `voodoo_cli.ingest.open_log(log).frames()`; each is matched to a pose
frame by stamp (nearest within half the median frame period). A picture is the colour image with the
model on it, and with `depth=True` the colourised depth image with the model on it beside it (or
alone when the log has no colour camera). Optional overlays: the depth (and laser) points coloured by
the limb they lie on, and the 2D features (skin-colour blobs, recorded keypoints) with the model's
feature points they pull on (paper Fig. 6 shows the same).

MP4 is written by cv2.VideoWriter ('mp4v'); GIF by Pillow (OpenCV's video writer has no GIF encoder).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from voodoo_cli.errors import ConfigError, ExportError, InputError
from voodoo_cli.evaluation.metrics import check_truth_frame, match_by_time
from voodoo_cli.evaluation.overlay import (
    UNASSIGNED_BGR,
    Camera,
    assign_points_to_limbs,
    colourise_depth,
    draw_features,
    draw_label,
    draw_model,
    draw_points,
    draw_truth,
    limb_colour,
    project_points,
)
from voodoo_cli.ingest.types import DepthObservation, Frame
from voodoo_cli.outputs.atomic import atomic_output
from voodoo_cli.outputs.poses import PoseFrame, PoseSequence, read_pose_sequence

__all__ = ["VIDEO_SUFFIXES", "RenderOptions", "RenderReport", "compose_picture", "depth_image", "render"]

VIDEO_SUFFIXES = (".mp4", ".gif")
GIF_MAX_WIDTH = 640
LASER_BGR = (255, 0, 255)


@dataclass(frozen=True)
class RenderOptions:
    points: bool = False  # depth/laser points, coloured by the limb they lie on
    rays: bool = False  # 2D features: skin blobs, recorded keypoints, model feature points
    depth: bool = False  # a colourised depth panel


@dataclass(frozen=True)
class RenderReport:
    frames_rendered: int
    pictures: tuple[str, ...]
    video: str | None
    missing_frames: tuple[int, ...]  # selected pose frames with no log frame at their stamp
    notes: tuple[str, ...] = field(default=())

    def to_text(self) -> str:
        lines = [f"rendered {self.frames_rendered} frames"]
        if self.pictures:
            folder = str(Path(self.pictures[0]).parent)
            lines.append(f"wrote {len(self.pictures)} pictures to {folder}")
        if self.video:
            lines.append(f"wrote video {self.video}")
        if self.missing_frames:
            shown = ", ".join(str(i) for i in self.missing_frames[:10])
            more = f" … ({len(self.missing_frames) - 10} more)" if len(self.missing_frames) > 10 else ""
            lines.append(f"no log frame at the stamp of pose frames {shown}{more}")
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


def depth_image(depth: DepthObservation) -> np.ndarray | None:
    """(H, W) float depth in metres (NaN where no point) of an organized depth observation, or None
    when it is not organized. Depth is the optical z when the source has a calibration, else range."""
    if depth.pixel_uv is None or depth.image_shape is None:
        return None
    h, w = depth.image_shape
    fixed2sensor = np.linalg.inv(depth.sensor2fixed)
    p = depth.points_fixed_xyz @ fixed2sensor[:3, :3].T + fixed2sensor[:3, 3]
    values = p[:, 2] if depth.intrinsics is not None else np.linalg.norm(p, axis=1)
    out = np.full((h, w), np.nan)
    uv = np.asarray(depth.pixel_uv, dtype=np.int64)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    out[uv[inside, 1], uv[inside, 0]] = values[inside]
    return out


def _feature_points(pose: PoseFrame, header: dict[str, Any]) -> dict[str, np.ndarray]:
    """The body model's feature reference points (face, hands) in the fixed frame."""
    features = (header.get("body_model") or {}).get("features") or {}
    out = {}
    for name, spec in features.items():
        try:
            T = pose.limb2fixed[spec["limb"]]
            out[name] = T[:3, :3] @ np.asarray(spec["position_m"], dtype=float) + T[:3, 3]
        except (KeyError, TypeError, ValueError):
            continue
    return out


@dataclass(frozen=True)
class FeatureOverlay:
    """What one frame's 2D features were to the tracker: each ray's image point `centres_uv` (R, 2) (skin
    blobs, then recorded keypoints), the skin blobs' boxes, and `links` (ray index, feature name): which
    model feature point each ray pulled on at the frame's final pose."""

    centres_uv: np.ndarray
    boxes: list[tuple[int, int, int, int]]
    links: list[tuple[int, str]]


class _Features:
    """The 2D features as the tracker got them, from the poses header's sensor settings, fused sensors,
    body model and tracker settings: the depth-gated skin blobs and the recorded keypoints as rays
    (`voodoo_cli.sensors`), associated with the model's face and hands as the ICP does
    (`tracking.features.associate_rays`). Nothing is drawn (noted once) when that part is missing."""

    def __init__(self, header: dict[str, Any]) -> None:
        self.note: str | None = None
        self._ready = False
        try:
            from voodoo_cli.model import load_body_model
            from voodoo_cli.model.io import body_from_json
            from voodoo_cli.sensors import DEFAULT_SENSORS, load_sensor_settings
            from voodoo_cli.tracking import load_settings
            from voodoo_cli.tracking.features import feature_table

            try:  # the run's own settings, body and sensors where the header has them
                self._sensor_settings = load_sensor_settings(overrides=header.get("sensor_settings") or None)
            except Exception:  # (an older or a hand-written header)
                self._sensor_settings = load_sensor_settings()
            fused = (header.get("run") or {}).get("sensors_fused")
            self._sensors = frozenset(fused) if fused else DEFAULT_SENSORS
            try:
                self._body = body_from_json(header["body_model"])
            except Exception:
                self._body = load_body_model()
            features = (header.get("tracker_settings") or {}).get("features") or {}
            defaults = load_settings().features
            self._gate_m = float(features.get("gate_m", defaults.gate_m))
            self._tone_tolerance = float(features.get("skin_tone_tolerance", 0.0))
            self._table = feature_table(self._body, float(features.get("face_weight", defaults.face_weight)),
                                        float(features.get("hand_weight", defaults.hand_weight)))  # fmt: skip
            self._ready = True
        except Exception as exc:  # the overlay is optional: a missing or broken part must not stop rendering
            self.note = f"2D features not drawn ({type(exc).__name__}: {exc})"

    def __call__(self, frame: Frame, pose: PoseFrame, camera: Camera) -> FeatureOverlay:
        empty = FeatureOverlay(np.zeros((0, 2)), [], [])
        if not self._ready:
            return empty
        from voodoo_cli.sensors import build_measurements, frame_skin_blobs
        from voodoo_cli.tracking.features import associate_rays
        from voodoo_cli.tracking.skin_tone import off_tone

        blobs = frame_skin_blobs(frame, self._sensor_settings, self._sensors)
        m = build_measurements(frame, self._sensor_settings, self._sensors, skin_blobs=blobs)
        origins, dirs = np.asarray(m.ray_origins_xyz, float), np.asarray(m.ray_directions_xyz, float)
        if not len(origins):
            return empty
        ranges = np.asarray(m.ray_ranges_m, float)
        # a ray's image point: where it meets its blob's measured range (any point of it, for the camera's own)
        along = np.where(np.isfinite(ranges), ranges, 2.0)
        uv, _ = project_points(origins + along[:, None] * dirs, camera)
        links: list[tuple[int, str]] = []
        try:
            T = np.stack([pose.limb2fixed[n] for n in self._body.limb_names])[self._table.limb]  # (F, 4, 4)
            ref = np.einsum("fij,jf->fi", T[:, :3, :3], self._table.point_limb) + T[:, :3, 3]  # (F, 3)
            # the candidates the tracker did not use, not of the person's skin tone (tracking/skin_tone.py),
            # are drawn without a link
            used = np.flatnonzero(~off_tone(m, pose.record.get("skin_tone_crcb"), self._tone_tolerance))
            kept, feat, _ = associate_rays(self._table, ref, origins[used], dirs[used],
                                           tuple(m.ray_features[i] for i in used),
                                           np.asarray(m.ray_weights, float)[used], self._gate_m, ranges[used],
                                           m.range_tolerance_m)  # fmt: skip
            links = [(int(used[r]), self._table.names[int(f)]) for r, f in zip(kept, feat)]
        except (KeyError, IndexError, ValueError):  # a pose without the body's limbs: rays without links
            links = []
        return FeatureOverlay(uv, [b.bbox_xywh for b in blobs], links)


def _panel(
    base_bgr: np.ndarray,
    camera: Camera,
    frame: Frame,
    pose: PoseFrame,
    header: dict[str, Any],
    options: RenderOptions,
    features: FeatureOverlay | None,
    truth_xyz: dict[str, np.ndarray] | None = None,
) -> np.ndarray:
    image = base_bgr.copy()
    limbs = pose.record["limbs"]
    scale = image.shape[1] / 640
    draw_model(image, limbs, pose.joints_xyz, camera, scale=scale)
    if truth_xyz:
        draw_truth(image, truth_xyz, camera, scale=scale)
    if options.points:
        points = frame.depth.points_fixed_xyz
        owner = assign_points_to_limbs(points, limbs)
        palette = np.array([limb_colour(n) for n in limbs], dtype=np.uint8)
        # Every depth point is drawn; those on no limb only faintly, so the image stays readable.
        free = owner < 0
        draw_points(image, points[free], camera, np.tile(np.uint8(UNASSIGNED_BGR), (int(free.sum()), 1)), alpha=0.3)
        draw_points(image, points[~free], camera, palette[owner[~free]])
        for laser in frame.lasers:
            colours = np.tile(np.array(LASER_BGR, np.uint8), (laser.points_fixed_xyz.shape[0], 1))
            draw_points(image, laser.points_fixed_xyz, camera, colours)
    if options.rays and features is not None:
        draw_features(image, features.centres_uv, features.boxes, _feature_points(pose, header), camera,
                      features.links)  # fmt: skip
    return image


def compose_picture(
    frame: Frame,
    pose: PoseFrame,
    header: dict[str, Any],
    options: RenderOptions,
    feature_source: _Features | None = None,
    label: str | None = None,
    truth_xyz: dict[str, np.ndarray] | None = None,
) -> np.ndarray | None:
    """The BGR picture of one frame: colour panel (and depth panel), model and overlays drawn, `label`
    (default: frame index, status, ICP steps) on top; `truth_xyz` (joint name -> (3,) fixed frame) the
    ground-truth skeleton drawn over every panel. None when the frame has neither a colour image nor a
    calibrated organized depth image."""
    import cv2

    panels = []
    if frame.color is not None:
        colour = frame.color
        base = cv2.cvtColor(np.ascontiguousarray(colour.image_rgb), cv2.COLOR_RGB2BGR)
        camera = Camera(colour.intrinsics, colour.camera2fixed)
        features = None
        if options.rays:
            features = (feature_source or _Features(header))(frame, pose, camera)
        panels.append(_panel(base, camera, frame, pose, header, options, features, truth_xyz))
    depth = frame.depth
    if (options.depth or not panels) and depth.intrinsics is not None:
        depth_m = depth_image(depth)
        if depth_m is not None:
            camera = Camera(depth.intrinsics, depth.sensor2fixed)
            # The depth panel shows every depth point already: no point overlay to hide its colours.
            depth_options = RenderOptions(points=False, rays=False, depth=True)
            panels.append(_panel(colourise_depth(depth_m), camera, frame, pose, header, depth_options, None,
                                 truth_xyz))  # fmt: skip
    if not panels:
        return None
    height = panels[0].shape[0]
    panels = [
        p if p.shape[0] == height else cv2.resize(p, (round(p.shape[1] * height / p.shape[0]), height))
        for p in panels
    ]
    picture = np.ascontiguousarray(np.hstack(panels))
    if label is None:
        label = f"frame {pose.index}  {pose.status}  ICP {pose.record.get('icp_steps', '?')}"
    draw_label(picture, label)
    return picture


def _selected(poses: PoseSequence, frames: Sequence[int] | None, every: int | None) -> list[int]:
    """Positions (into poses.frames) of the frames to draw."""
    if frames is not None:
        by_index = {f.index: i for i, f in enumerate(poses.frames)}
        unknown = [i for i in frames if i not in by_index]
        if unknown:
            lo, hi = (poses.frames[0].index, poses.frames[-1].index) if poses.frames else (0, -1)
            raise ConfigError(
                f"--frames: {', '.join(map(str, unknown))} not in {poses.path} (frames {lo}..{hi})"
            )
        return sorted({by_index[i] for i in frames})
    step = 1 if every is None else every
    if step < 1:
        raise ConfigError(f"--every must be >= 1, got {step}")
    return list(range(0, len(poses.frames), step))


def _frames_of(log_path: Path, fixed_frame: str, start_ns: int, end_ns: int) -> Iterator[Frame]:
    from voodoo_cli.ingest import open_log

    # The log is read in the poses' frame (whatever --frame tracking used), and only the window of
    # the chosen frames is decoded (a few frames of a long log stay quick).
    try:
        log = open_log(log_path, fixed_frame=fixed_frame, start_ns=start_ns, end_ns=end_ns)
    except ConfigError as exc:
        raise InputError(
            f"cannot draw poses given in frame {fixed_frame!r} over this log ({exc})", path=log_path
        ) from None
    with log:
        yield from log.frames()


class _VideoSink:
    """Frames to an MP4 (cv2.VideoWriter 'mp4v') or a GIF (Pillow), written to a partial file first."""

    def __init__(self, path: Path, fps: float) -> None:
        self.path = path
        self.fps = fps
        self.kind = path.suffix.lower()
        self.size: tuple[int, int] | None = None
        self._writer = None
        self._gif: list[Any] = []
        # OpenCV picks the container from the suffix, so the partial file keeps it.
        self._tmp = path.with_name(path.stem + ".partial" + path.suffix)

    def add(self, picture_bgr: np.ndarray) -> None:
        import cv2

        if self.size is None:
            h, w = picture_bgr.shape[:2]
            if self.kind == ".gif" and w > GIF_MAX_WIDTH:
                h, w = round(h * GIF_MAX_WIDTH / w), GIF_MAX_WIDTH
            self.size = (w + w % 2, h + h % 2)  # even sizes: most MP4 decoders need them
            if self.kind == ".mp4":
                try:
                    self.path.parent.mkdir(parents=True, exist_ok=True)
                except OSError as exc:
                    raise ExportError(f"cannot write: {exc.strerror or exc}", path=self.path) from exc
                self._writer = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, self.size)
                if not self._writer.isOpened():
                    raise ExportError("OpenCV cannot open an MP4 ('mp4v') writer here", path=self.path)
        if (picture_bgr.shape[1], picture_bgr.shape[0]) != self.size:
            picture_bgr = cv2.resize(picture_bgr, self.size, interpolation=cv2.INTER_AREA)
        if self.kind == ".mp4":
            self._writer.write(picture_bgr)
        else:
            from PIL import Image

            rgb = cv2.cvtColor(picture_bgr, cv2.COLOR_BGR2RGB)
            # Quantised at once: 1 byte a pixel in memory until the GIF is saved.
            self._gif.append(Image.fromarray(rgb).quantize(colors=256, method=Image.Quantize.MEDIANCUT))

    def close(self, ok: bool) -> None:
        if self._writer is not None:
            self._writer.release()
            if ok:
                os.replace(self._tmp, self.path)
            else:
                with contextlib.suppress(OSError):
                    self._tmp.unlink()
        if self.kind == ".gif" and ok and self._gif:
            with atomic_output(self.path, "wb") as handle:
                self._gif[0].save(
                    handle, format="GIF", save_all=True, append_images=self._gif[1:],
                    duration=round(1000 / self.fps), loop=0, optimize=False,
                )  # fmt: skip
        self._gif = []


def _write_png(path: Path, picture: np.ndarray) -> None:
    import cv2

    ok, data = cv2.imencode(".png", picture)
    if not ok:
        raise ExportError("OpenCV could not encode the PNG", path=path)
    with atomic_output(path, "wb") as handle:
        handle.write(data.tobytes())


def _truth_lookup(poses: PoseSequence, truth_path: str | os.PathLike[str]):
    """A function (pose stamp ns, tolerance ns) -> the truth joints nearest that stamp within the
    tolerance (joint name -> (3,) fixed frame), or None. The truth must be in the poses' frame."""
    from voodoo_cli.evaluation.truth import read_truth

    frames = read_truth(truth_path)  # never empty, sorted by stamp
    check_truth_frame(frames, poses, truth_path)
    stamps = np.array([f.stamp_ns for f in frames], dtype=np.int64)

    def at(t_ns: int, tolerance_ns: int) -> dict[str, np.ndarray] | None:
        hit = int(match_by_time(np.array([t_ns]), stamps, tolerance_ns)[0])
        if hit < 0:
            return None
        return {name: np.asarray(xyz, dtype=float) for name, xyz in frames[hit].joints_xyz.items()}

    return at


def render(
    poses_path: str | os.PathLike[str],
    log_path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    frames: Sequence[int] | None = None,
    every: int | None = None,
    video: str | os.PathLike[str] | None = None,
    options: RenderOptions = RenderOptions(),
    log_frames: Iterator[Frame] | None = None,
    truth: str | os.PathLike[str] | None = None,
) -> RenderReport:
    """Draw the pose sequence at `poses_path` over the log at `log_path`.

    `out` is a directory for one PNG per chosen frame (`NAME.frame00012.png`), or a path ending in
    .mp4 / .gif for a video of the chosen frames. `video` adds a video besides the PNGs. Frames are
    chosen by pose frame index (`frames`) or every N-th pose frame (`every`); default all.
    `log_frames` replaces reading the log (tests, callers that already hold the frames). `truth` (a
    simulated log or a truth file, as `voodoo eval --truth` reads it) adds the true skeleton, matched
    to each pose frame by stamp like `voodoo eval` does.
    """
    poses = read_pose_sequence(poses_path)
    if not poses.frames:
        raise InputError("has no frames to render", path=poses_path)
    truth_at = _truth_lookup(poses, truth) if truth is not None else None
    out = Path(out)
    video_path = Path(video) if video is not None else None
    picture_dir: Path | None = out
    if out.suffix.lower() in VIDEO_SUFFIXES:
        if video_path is not None:
            raise ConfigError(f"-o {out} is already a video; --video {video_path} would be a second one")
        video_path, picture_dir = out, None
    if video_path is not None and video_path.suffix.lower() not in VIDEO_SUFFIXES:
        raise ConfigError(f"--video must end in .mp4 or .gif, got {video_path.name}")
    chosen = _selected(poses, frames, every)
    pose_t = poses.times_ns()
    chosen_t = pose_t[chosen]
    period = float(np.median(np.diff(pose_t))) if len(pose_t) > 1 else 0.0
    tolerance = int(period // 2)
    step_period = float(np.median(np.diff(chosen_t))) if len(chosen_t) > 1 else 0.0
    fps = float(np.clip(1e9 / step_period, 1.0, 60.0)) if step_period > 0 else 10.0
    stem = Path(poses_path).name.removesuffix(".poses.jsonl").removesuffix(".jsonl")

    sink = _VideoSink(video_path, fps) if video_path is not None else None
    feature_source = _Features(poses.header) if options.rays else None
    pictures: list[str] = []
    done: set[int] = set()
    notes: list[str] = []
    no_camera = 0
    ok = False
    window = (int(chosen_t.min()) - tolerance, int(chosen_t.max()) + tolerance)
    source = log_frames if log_frames is not None else _frames_of(Path(log_path), poses.frame_id, *window)
    try:
        for frame in source:
            hit = int(match_by_time(np.array([frame.stamp_ns]), chosen_t, tolerance)[0])
            if hit < 0 or hit in done:
                continue
            pose = poses.frames[chosen[hit]]
            label = (
                f"frame {pose.index}  t={(pose.t_ns - int(pose_t[0])) / 1e9:.2f} s  {pose.status}"
                f"  ICP {pose.record.get('icp_steps', '?')}"
            )
            truth_xyz = truth_at(pose.t_ns, tolerance) if truth_at is not None else None
            picture = compose_picture(frame, pose, poses.header, options, feature_source, label, truth_xyz)
            done.add(hit)
            if picture is None:
                no_camera += 1
                continue
            if picture_dir is not None:
                path = picture_dir / f"{stem}.frame{pose.index:05d}.png"
                _write_png(path, picture)
                pictures.append(str(path))
            if sink is not None:
                sink.add(picture)
        ok = True
    finally:
        if sink is not None:
            sink.close(ok and sink.size is not None)
    if no_camera:
        notes.append(f"{no_camera} frames had no colour image and no calibrated depth image to draw on")
    if feature_source is not None and feature_source.note:
        notes.append(feature_source.note)
    rendered = len(done) - no_camera
    if rendered == 0:
        raise InputError(
            "no frame could be drawn: "
            + ("no log frame has the stamp of a chosen pose frame" if not done
               else "the log has no colour image and no calibrated depth image"),
            path=log_path,
        )  # fmt: skip
    missing = tuple(poses.frames[chosen[i]].index for i in range(len(chosen)) if i not in done)
    return RenderReport(
        frames_rendered=rendered,
        pictures=tuple(pictures),
        video=str(video_path) if sink is not None and sink.size is not None else None,
        missing_frames=missing,
        notes=tuple(notes),
    )
