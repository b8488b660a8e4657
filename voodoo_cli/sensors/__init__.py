"""Sensors: from an ingest `Frame` to the tracker's `Measurements` (paper sections 3.1, 5.1, 6).

Public API::

    settings = load_sensor_settings(path=None, overrides=None)   # shipped defaults + file + overrides
    m = build_measurements(frame, settings, sensors=frozenset({"tof", "camera", "laser"}))
    blobs = detect_skin_blobs(image_rgb, settings)                 # list[SkinBlob], largest first
    blobs = frame_skin_blobs(frame, settings, sensors)             # the same, depth-gated as the tracker gets them
    origins, directions = pixels_to_rays(uv, intrinsics, camera2fixed)

OpenCV is imported inside the functions that need it. See docs/sensors.md.
"""

from voodoo_cli.sensors.measurements import (
    ALL_SENSORS,
    DEFAULT_SENSORS,
    build_measurements,
    frame_skin_blobs,
    parse_sensor_selection,
)
from voodoo_cli.sensors.rays import pixels_to_rays
from voodoo_cli.sensors.settings import SensorSettings, default_settings_document, load_sensor_settings
from voodoo_cli.sensors.skin import SkinBlob, detect_skin_blobs, skin_mask
from voodoo_cli.sensors.types import DEFAULT_WEIGHTS, Measurements

__all__ = [
    "ALL_SENSORS",
    "DEFAULT_SENSORS",
    "DEFAULT_WEIGHTS",
    "Measurements",
    "SensorSettings",
    "SkinBlob",
    "build_measurements",
    "default_settings_document",
    "detect_skin_blobs",
    "frame_skin_blobs",
    "load_sensor_settings",
    "parse_sensor_selection",
    "pixels_to_rays",
    "skin_mask",
]
