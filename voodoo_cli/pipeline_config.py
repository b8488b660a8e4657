"""What `voodoo track` tracks with: options, the resolved settings, and the run's fingerprint.

`TrackOptions` is what the command line gives (paths and strings, all picklable, so a process pool or
a Dask worker can resolve it again). `resolve(options)` turns it into a `ResolvedRun`: the body model,
the tracker and sensor settings (shipped defaults, then the `--config` file's "tracker" and "sensors"
sections, then the `--set` overrides, validated), and the starting pose of `--init`. Its
`settings_sha256` fingerprints everything that changes the outputs; a rerun skips a log whose poses
header carries the same fingerprint (docs/track.md "Reruns").
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from voodoo_cli import __version__
from voodoo_cli.errors import ConfigError, InputError
from voodoo_cli.settings_io import deep_merge, read_settings_file

__all__ = [
    "ALL_SENSORS",
    "InitPose",
    "ResolvedRun",
    "TrackOptions",
    "header_roles",
    "parse_init",
    "parse_overrides",
    "parse_sensors",
    "read_config_file",
    "resolve",
    "to_jsonable",
]

ALL_SENSORS = ("tof", "camera", "laser")  # the default selection and the header's sensor roles
CONFIG_SECTIONS = ("tracker", "sensors", "calibration")


@dataclass(frozen=True)
class TrackOptions:
    """Everything `voodoo track` was told, before any file is read.

    `overrides` holds `--set` pairs ("tracker.icp.max_steps", "3") in order; values are parsed as
    JSON where they parse (numbers, true/false, lists), else kept as strings. `sensors` is the
    selection to fuse (names of `voodoo_cli.sensors.parse_sensor_selection`; None: every sensor the
    log has, absent ones skipped silently). `init` is `--init POSES_FILE[:FRAME]` as given.
    `start_s`/`end_s` are seconds from the log's first message. `calibrate` asks for shape
    calibration (docs/calibration.md: the limb sizes fitted to the person in the log's first seconds,
    then the log tracked with them; settings in the config section "calibration"). `fixed_sizes` tracks with
    the body model's limb sizes as they are (`FIXED_SIZES`: no scaling to the measured height, no leg
    proportion trials, no girth reading; the config file and `--set` still go over them), for a `--body`
    measured from the person. `ensemble` tracks with the settings' ensemble (`tracker.ensemble.enabled`:
    several trackers, each frame from the best, pipeline_ensemble.py; `--set` still goes over it). `jobs` > 1
    runs logs in a local process pool; `scheduler` (a Dask distributed address) runs them on a cluster instead.
    """

    body: Path | None = None
    config: Path | None = None
    overrides: tuple[tuple[str, str], ...] = ()
    sensors: frozenset[str] | None = None
    init: str | None = None
    start_s: float | None = None
    end_s: float | None = None
    tof_topic: str | None = None
    camera_topic: str | None = None
    laser_topic: str | None = None
    fixed_frame: str | None = None
    up: str | None = None
    calibrate: bool = False
    fixed_sizes: bool = False
    ensemble: bool = False
    force: bool = False
    jobs: int = 1
    scheduler: str | None = None


@dataclass(frozen=True)
class InitPose:
    """A starting pose read from a poses file: limb name -> limb2fixed (4, 4)."""

    path: str
    frame: int
    frame_id: str
    limb2fixed: dict[str, np.ndarray]


@dataclass(frozen=True)
class ResolvedRun:
    """The options with every file read and validated (body, settings, init pose)."""

    options: TrackOptions
    body: Any  # voodoo_cli.model BodyModel
    body_json: dict[str, Any]
    tracker_settings: Any  # voodoo_cli.tracking TrackerSettings
    tracker_json: dict[str, Any]
    sensor_settings: Any  # voodoo_cli.sensors SensorSettings
    sensor_json: dict[str, Any]
    init: InitPose | None = None
    warnings: tuple[str, ...] = field(default=())
    calibration_settings: Any = None  # voodoo_cli.tracking.calibrate CalibrationSettings
    calibration_json: dict[str, Any] | None = None

    def run_fingerprint(self) -> dict[str, Any]:
        """Everything that changes a log's outputs, except the log itself (JSON-able)."""
        o = self.options
        return {
            "voodoo_version": __version__,
            "body_model": self.body_json,
            "tracker_settings": self.tracker_json,
            "sensor_settings": self.sensor_json,
            "sensors": None if o.sensors is None else sorted(o.sensors),
            "topics": {"tof": o.tof_topic, "camera": o.camera_topic, "laser": o.laser_topic},
            "fixed_frame": o.fixed_frame,
            "up": o.up,
            "window_s": [o.start_s, o.end_s],
            "init": None if self.init is None else {"path": self.init.path, "frame": self.init.frame},
            "calibrate": o.calibrate,
            # only with --calibrate, so that the fingerprints of runs without it stay as they were
            **({"calibration_settings": self.calibration_json} if o.calibrate else {}),
        }

    def settings_sha256(self, log_identity: dict[str, Any]) -> str:
        """SHA-256 of the run fingerprint plus the log's identity (its size and modification time)."""
        doc = {"run": self.run_fingerprint(), "log": log_identity}
        text = json.dumps(to_jsonable(doc), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode("utf-8")).hexdigest()


def to_jsonable(value: Any) -> Any:
    """Settings objects and numpy values to plain JSON types (dicts, lists, numbers, strings)."""
    if hasattr(value, "to_json") and callable(value.to_json):
        return to_jsonable(value.to_json())
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "__dataclass_fields__"):
        import dataclasses

        return to_jsonable(dataclasses.asdict(value))
    return value


def parse_sensors(text: str | None) -> frozenset[str] | None:
    """'tof,camera' -> frozenset; None or '' -> None (every sensor the log has).

    Names as `voodoo_cli.sensors.parse_sensor_selection` accepts them: tof, camera, laser, and the
    camera's two halves skin and keypoints. Raise ConfigError for an unknown name.
    """
    if not text:
        return None
    from voodoo_cli.sensors import parse_sensor_selection

    return parse_sensor_selection(text)


def header_roles(fused: frozenset[str]) -> dict[str, bool]:
    """Which of the header's sensor roles (tof, camera, laser) a selection uses."""
    return {"tof": "tof" in fused, "camera": bool(fused & {"camera", "skin", "keypoints"}), "laser": "laser" in fused}


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_overrides(pairs: list[str] | tuple[str, ...]) -> tuple[tuple[str, str], ...]:
    """`--set KEY=VALUE` strings -> (("tracker.icp.max_steps", "3"), ...); KEY starts with a section."""
    out = []
    for item in pairs:
        key, sep, value = item.partition("=")
        key = key.strip()
        section = key.split(".", 1)[0]
        if not sep or "." not in key or section not in CONFIG_SECTIONS:
            raise ConfigError(
                f"--set {item!r}: expected KEY=VALUE with KEY starting with one of {list(CONFIG_SECTIONS)} "
                "(e.g. tracker.icp.max_steps=3, sensors.weights.laser=2.5)"
            )
        out.append((key, value.strip()))
    return tuple(out)


def read_config_file(path: Path) -> dict[str, dict[str, Any]]:
    """A `--config` file (JSON, or TOML by its .toml suffix) -> {"tracker": {...}, "sensors": {...}}."""
    path = Path(path)
    doc = read_settings_file(path, "config")
    if not isinstance(doc, dict):
        raise ConfigError(f"config must be an object with sections {list(CONFIG_SECTIONS)}", path=path)
    unknown = sorted(set(doc) - set(CONFIG_SECTIONS))
    if unknown:
        raise ConfigError(f"unknown config section(s) {unknown}, expected {list(CONFIG_SECTIONS)}", path=path)
    out: dict[str, dict[str, Any]] = {}
    for section in CONFIG_SECTIONS:
        value = doc.get(section, {})
        if not isinstance(value, dict):
            raise ConfigError(f"section {section!r} must be an object, got {type(value).__name__}", path=path)
        out[section] = value
    return out


def _section_overrides(options: TrackOptions) -> dict[str, dict[str, Any]]:
    """The config file's sections, then the `--set` pairs as dotted keys over them."""
    sections: dict[str, dict[str, Any]] = {s: {} for s in CONFIG_SECTIONS}
    if options.config is not None:
        sections = read_config_file(options.config)
    for key, value in options.overrides:
        section, rest = key.split(".", 1)
        sections[section] = {**sections[section], rest: _parse_value(value)}
    return sections


def _where(options: TrackOptions) -> str:
    parts = []
    if options.config is not None:
        parts.append(str(options.config))
    if options.overrides:
        parts.append("--set")
    return " and ".join(parts)


def _prefix(error: ConfigError, options: TrackOptions, section: str) -> ConfigError:
    where = _where(options)
    if not where or where in str(error):
        return error
    return ConfigError(f"{where} [{section}]: {error}")


def parse_init(text: str) -> tuple[Path, int]:
    """`POSES_FILE[:FRAME]` -> (path, frame index; 0 when not given)."""
    path = Path(text)
    if path.exists():
        return path, 0
    head, sep, tail = text.rpartition(":")
    if sep and tail.strip().lstrip("-").isdigit():
        return Path(head), int(tail)
    return path, 0


def _load_init(text: str, limb_names: list[str]) -> InitPose:
    from voodoo_cli.outputs.poses import read_pose_sequence

    path, index = parse_init(text)
    sequence = read_pose_sequence(path)
    if not sequence.frames:
        raise InputError("--init: the poses file holds no frame", path=path)
    chosen = next((f for f in sequence.frames if f.index == index), None)
    if chosen is None:
        first, last = sequence.frames[0].index, sequence.frames[-1].index
        raise InputError(f"--init: no frame {index} in the poses file (frames {first}..{last})", path=path)
    missing = [name for name in limb_names if name not in chosen.limb2fixed]
    if missing:
        raise InputError(f"--init: frame {index} has no pose for limb(s) {missing} of the body model", path=path)
    return InitPose(
        path=str(path),
        frame=index,
        frame_id=sequence.frame_id,
        limb2fixed={name: chosen.limb2fixed[name] for name in limb_names},
    )


def _limb_names(body: Any, body_json: dict[str, Any]) -> list[str]:
    names = getattr(body, "limb_names", None)
    if names is not None:
        return list(names)
    return [limb["name"] for limb in body_json.get("limbs", [])]


def resolve(options: TrackOptions) -> ResolvedRun:
    """Read and validate the body model, the settings and the init pose (ConfigError / InputError)."""
    from voodoo_cli.model import load_body_model
    from voodoo_cli.sensors import load_sensor_settings
    from voodoo_cli.tracking import load_settings
    from voodoo_cli.tracking.calibrate import load_calibration_settings
    from voodoo_cli.tracking.settings import FIXED_SIZES

    if options.fixed_sizes and options.calibrate:
        raise ConfigError("--fixed-sizes and --calibrate exclude each other: one keeps the body model's sizes, "
                          "the other fits them to the log")
    sections = _section_overrides(options)
    if options.fixed_sizes:
        sections["tracker"] = deep_merge(deep_merge({}, FIXED_SIZES), sections["tracker"])
    if options.ensemble:
        sections["tracker"] = deep_merge({"ensemble": {"enabled": True}}, sections["tracker"])
    body = load_body_model(options.body)
    body_json = to_jsonable(body.to_json())
    try:
        tracker_settings = load_settings(None, overrides=sections["tracker"] or None)
    except ConfigError as error:
        raise _prefix(error, options, "tracker") from None
    try:
        sensor_settings = load_sensor_settings(None, overrides=sections["sensors"] or None)
    except ConfigError as error:
        raise _prefix(error, options, "sensors") from None
    try:
        calibration_settings = load_calibration_settings(sections["calibration"] or None)
    except ConfigError as error:
        raise _prefix(error, options, "calibration") from None
    if sections["calibration"] and not options.calibrate:
        warnings = ["calibration settings are given but --calibrate is not: they are not used"]
    else:
        warnings = []
    init = None if options.init is None else _load_init(options.init, _limb_names(body, body_json))
    return ResolvedRun(
        options=options,
        body=body,
        body_json=body_json,
        tracker_settings=tracker_settings,
        tracker_json=to_jsonable(tracker_settings),
        sensor_settings=sensor_settings,
        sensor_json=to_jsonable(sensor_settings),
        init=init,
        warnings=tuple(warnings),
        calibration_settings=calibration_settings,
        calibration_json=to_jsonable(calibration_settings),
    )
