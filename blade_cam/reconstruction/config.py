"""Options of the deformed-blade reconstruction pipeline."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Literal

from blade_cam.reconstruction.refinement import FieldFitConfig, RefinementConfig
from blade_cam.reconstruction.section_field import SectionFieldConfig
from blade_cam.reconstruction.separation import SeparationConfig
from blade_cam.tolerances import RECONSTRUCTION

#: Reconstruction methods: ``"paper"`` (Su et al.: undamaged vertices pinned to the scan by
#: Eq. 9, the rest stitched by ARAP, Eq. 10) and ``"refined"`` (the paper's result refined by
#: a noise-averaging least-squares fit, :mod:`~blade_cam.reconstruction.refinement`).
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
        Segmented scan points used by the non-rigid matching (voxel subsample).
    refine_points : int
        Segmented scan points used by the refinement.
    stitch_iterations : int
        ARAP iterations of the stitching (0: Laplacian starting guess only).
    arap_matching : bool
        Run the local-rigidity step of the matching (Sec. 3.3.3); False gives plain
        non-rigid ICP.
    root_fraction : float
        Fraction of the span, from the root, whose scan points seed the rigid ICP.
    separation : SeparationConfig
    refinement : RefinementConfig
    refine_model : {"section", "field", "arap"}
        Refinement (``method="refined"``): ``"section"`` (default) fits a section-rigid
        field — each span section moves rigidly in its own plane plus a camber bow, no
        thickness change, plus one scanner offset
        (:func:`~blade_cam.reconstruction.section_field.fit_section_field`); ``"field"``
        fits a smooth deformation field
        (span B-splines x section polynomials, :func:`~blade_cam.reconstruction.refinement.
        refine_field`); ``"arap"`` fits the vertices with an ARAP prior
        (:func:`~blade_cam.reconstruction.refinement.refine`) and continues the field into
        the unsupported tip.
    field_fit : FieldFitConfig
        Options of the field fit.
    section_fit : SectionFieldConfig
        Options of the section-field fit.
    deposit_rounds : int
        Times the deposit is re-detected against the fitted field and the field refitted.
    refine_from : {"nominal", "stitched"}
        Start of the refinement: the rigidly aligned nominal (default; free of the
        matching's tangential drift) or the paper's stitched model.
    support_erosion : int
        Rings of vertices removed from the rim of the scan-supported region before the
        unsupported vertices are extrapolated (refined method).
    band_mm : float
        Span-wise band of supported vertices whose displacement field is continued into
        the unsupported (damaged) region (refined method, mm).
    residual_check : bool
        Raise :class:`~blade_cam.errors.RegistrationError` when the result does not fit
        the kept scan points.
    seed : int
        Seed of every random subsample.
    """

    method: Literal["refined", "paper"] = "refined"
    span_axis: Literal["x", "y", "z"] | None = None
    match_points: int = 12000
    refine_points: int = 30000
    stitch_iterations: int = 10
    arap_matching: bool = True
    root_fraction: float = 0.15
    separation: SeparationConfig = field(default_factory=SeparationConfig)
    refinement: RefinementConfig = field(default_factory=RefinementConfig)
    refine_model: Literal["section", "field", "arap"] = "section"
    field_fit: FieldFitConfig = field(default_factory=FieldFitConfig)
    section_fit: SectionFieldConfig = field(default_factory=SectionFieldConfig)
    deposit_rounds: int = 1
    refine_from: Literal["nominal", "stitched"] = "nominal"
    support_erosion: int = 2
    band_mm: float = 15.0
    residual_check: bool = True
    residual_noise_factor: float = RECONSTRUCTION.residual_noise_factor
    seed: int = 0
