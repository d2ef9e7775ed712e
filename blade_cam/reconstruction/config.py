"""Options of the deformed-blade reconstruction pipeline."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Literal

from blade_cam.reconstruction.residual_field import ResidualFieldConfig
from blade_cam.reconstruction.section_field import SectionFieldConfig
from blade_cam.reconstruction.separation import SeparationConfig
from blade_cam.tolerances import RECONSTRUCTION

#: Reconstruction methods: ``"paper"`` (Su et al.: scan segmentation, matching, undamaged
#: vertices pinned to the scan by Eq. 9, the rest stitched by ARAP, Eq. 10) and ``"refined"``
#: (default: the rigidly aligned nominal fitted to all scan points but the deposit by a
#: section field plus a thin-plate residual field, noise averaged; see ``pipeline``).
METHODS = ("paper", "refined")


class ReconstructionLabel(IntEnum):
    """Per-vertex provenance of a reconstructed vertex."""

    #: Suction/pressure-face vertex supported by the scan (separation, Eq. 8-9; refined:
    #: scan points fitted around it).
    UNDAMAGED = 0
    #: Vertex without scan support (damaged/deposited tip), rebuilt by stitching or by the
    #: continuation of the fitted deformation.
    REBUILT = 1
    #: Leading- or trailing-edge vertex away from the damage (paper: follows the flanks by
    #: stitching; refined: fitted to the edge points).
    EDGE = 2
    #: Platform vertex.
    PLATFORM = 3


@dataclass(frozen=True)
class ReconstructionConfig:
    """Options of :func:`~blade_cam.reconstruction.pipeline.reconstruct`.

    Attributes
    ----------
    method : {"refined", "paper"}
        See :data:`METHODS`.
    span_axis : {"x", "y", "z"} or None
        Span (stacking) axis of the nominal; None: estimated from the geometry.
    match_points : int
        Segmented scan points used by the non-rigid matching (voxel subsample; paper).
    stitch_iterations : int
        ARAP iterations of the stitching (0: Laplacian starting guess only; paper).
    arap_matching : bool
        Run the local-rigidity step of the matching (Sec. 3.3.3); False gives plain
        non-rigid ICP (paper).
    root_fraction : float
        Fraction of the span, from the root, whose scan points seed the rigid ICP.
    separation : SeparationConfig
        Paper method.
    section_fit : SectionFieldConfig
        Refined method: the section-rigid + camber field of the global motion
        (:func:`~blade_cam.reconstruction.section_field.fit_section_field`).
    residual_field : bool
        Refined method: fit the local thin-plate residual field on top of the section
        field (:func:`~blade_cam.reconstruction.residual_field.fit_residual_field`).
    residual : ResidualFieldConfig
        Options of that field.
    residual_check : bool
        Raise :class:`~blade_cam.errors.RegistrationError` when the result does not fit
        the kept scan points.
    seed : int
        Seed of every random subsample.
    """

    method: Literal["refined", "paper"] = "refined"
    span_axis: Literal["x", "y", "z"] | None = None
    match_points: int = 12000
    stitch_iterations: int = 10
    arap_matching: bool = True
    root_fraction: float = 0.15
    separation: SeparationConfig = field(default_factory=SeparationConfig)
    section_fit: SectionFieldConfig = field(default_factory=SectionFieldConfig)
    residual_field: bool = True
    residual: ResidualFieldConfig = field(default_factory=ResidualFieldConfig)
    residual_check: bool = True
    residual_noise_factor: float = RECONSTRUCTION.residual_noise_factor
    seed: int = 0
