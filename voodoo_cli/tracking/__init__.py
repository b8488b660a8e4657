"""The tracker: articulated ICP with elastic-band joints (paper sections 4.3 and 5). Reads no files
(except its shipped settings), prints nothing, takes a clock to time itself."""

from voodoo_cli.tracking.settings import TrackerSettings, load_settings, settings_from_json
from voodoo_cli.tracking.tracker import Tracker
from voodoo_cli.tracking.types import STAGES, STEP_STAGES, FrameResult, FrameTiming, StepTiming

__all__ = [
    "STAGES",
    "STEP_STAGES",
    "FrameResult",
    "FrameTiming",
    "StepTiming",
    "Tracker",
    "TrackerSettings",
    "load_settings",
    "settings_from_json",
]
