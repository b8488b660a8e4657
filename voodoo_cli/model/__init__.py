"""Body model: limbs (degenerate cylinders), elastic-band joints, H-Anim names (paper section 4). No I/O
beyond loading the body-model JSON files."""

from voodoo_cli.model.body import BodyModel, PointOnLimb
from voodoo_cli.model.io import DEFAULT_BODY, body_from_json, load_body_model, shipped_body_path
from voodoo_cli.model.joint import BAND_LAYOUTS, JOINT_KINDS, Joint, joint_kind
from voodoo_cli.model.limb import Limb

__all__ = [
    "BAND_LAYOUTS",
    "DEFAULT_BODY",
    "JOINT_KINDS",
    "BodyModel",
    "Joint",
    "Limb",
    "PointOnLimb",
    "body_from_json",
    "joint_kind",
    "load_body_model",
    "shipped_body_path",
]
