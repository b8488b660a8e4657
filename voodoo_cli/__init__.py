"""voodoo: articulated 3D human pose tracking in recorded robot sensor logs."""

__version__ = "0.1.0"
__all__ = ["__version__"]
