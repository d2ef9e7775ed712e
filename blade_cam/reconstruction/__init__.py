"""Deformed-blade reconstruction: separation (Eq. 8-9), stitching (Eq. 10), pipeline."""

from blade_cam.reconstruction.config import (
    METHODS,
    ReconstructionConfig,
    ReconstructionLabel,
)
from blade_cam.reconstruction.pipeline import Reconstruction, reconstruct
from blade_cam.reconstruction.refinement import RefinementConfig, RefinementResult, refine
from blade_cam.reconstruction.separation import (
    Separation,
    SeparationConfig,
    separate,
    triangulate_flanks,
)
from blade_cam.reconstruction.stitching import StitchResult, stitch

__all__ = [
    "METHODS",
    "Reconstruction",
    "ReconstructionConfig",
    "ReconstructionLabel",
    "RefinementConfig",
    "RefinementResult",
    "Separation",
    "SeparationConfig",
    "StitchResult",
    "reconstruct",
    "refine",
    "separate",
    "stitch",
    "triangulate_flanks",
]
