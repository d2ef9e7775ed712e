"""blade_cam: adaptive repair CAM for aero-engine blades.

Reconstruct the deformed blade from its nominal model and a scan of the deposited blade
(keeping the nominal mesh topology), then transfer nominal toolpaths onto it, clip them to
the deposit, verify and post G-code.

Public API
----------
reconstruct, Reconstruction, ReconstructionConfig
    The deformed blade model (:mod:`blade_cam.reconstruction`).
read_mesh, read_points, write_mesh, write_points
    File input/output (:mod:`blade_cam.io`).
"""

from __future__ import annotations

from typing import Any

from blade_cam.errors import (
    BladeCamError,
    BladeCamInputError,
    MachineLimitError,
    RegistrationError,
    ToolpathFormatError,
    ToolpathGougeError,
)
from blade_cam.io import read_mesh, read_points, write_mesh, write_points

__version__ = "0.1.0"

_LAZY = {
    "reconstruct": "blade_cam.reconstruction",
    "Reconstruction": "blade_cam.reconstruction",
    "ReconstructionConfig": "blade_cam.reconstruction",
}


def __getattr__(name: str) -> Any:
    """Import the heavier layers only when they are first used."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'blade_cam' has no attribute {name!r}")


__all__ = [
    "BladeCamError",
    "BladeCamInputError",
    "MachineLimitError",
    "RegistrationError",
    "Reconstruction",
    "ReconstructionConfig",
    "ToolpathFormatError",
    "ToolpathGougeError",
    "__version__",
    "read_mesh",
    "read_points",
    "reconstruct",
    "write_mesh",
    "write_points",
]
