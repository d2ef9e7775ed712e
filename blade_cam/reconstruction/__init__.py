"""Deformed-blade reconstruction: separation (Eq. 8-9), stitching (Eq. 10), pipeline."""

from blade_cam.reconstruction.config import (
    METHODS,
    ReconstructionConfig,
    ReconstructionLabel,
)
from blade_cam.reconstruction.pipeline import Reconstruction, reconstruct
from blade_cam.reconstruction.refinement import (
    FieldFitConfig,
    RefinementConfig,
    RefinementResult,
    refine,
    refine_field,
)
from blade_cam.reconstruction.separation import (
    Separation,
    SeparationConfig,
    separate,
    triangulate_flanks,
)
from blade_cam.reconstruction.stitching import StitchResult, extrapolate_field, stitch

__all__ = [
    "METHODS",
    "FieldFitConfig",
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
    "extrapolate_field",
    "refine_field",
    "separate",
    "stitch",
    "triangulate_flanks",
]
