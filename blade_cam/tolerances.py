"""Every numeric tolerance and default threshold of blade_cam, in one place.

One frozen dataclass per area; modules import the instance, never re-type a number.
Lengths are in millimetres.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class GeometryTolerances:
    """Tolerances of the geometry layer."""

    #: Length below which a triangle edge or a vector is treated as degenerate (mm).
    degenerate_length_mm: float = 1e-9
    #: Area below which a triangle is degenerate (mm²).
    degenerate_area_mm2: float = 1e-14
    #: Distance within which two points are the same point (mm).
    coincident_mm: float = 1e-7


@dataclass(frozen=True)
class IoTolerances:
    """Limits of the input layer."""

    #: Fewest scan points any reconstruction accepts.
    min_scan_points: int = 200


GEOMETRY = GeometryTolerances()
IO = IoTolerances()

# ---- synth (owned by the synth module) ----

# ---- inspection ----

# ---- segmentation ----

# ---- registration ----


@dataclass(frozen=True)
class RegistrationTolerances:
    """Defaults and acceptance limits of coarse alignment, ICP and ARAP (registration)."""

    #: Scan/nominal extent ratio outside [1/x, x] is a scale mismatch (coarse alignment).
    coarse_scale_ratio_limit: float = 1.5
    #: Largest accepted coarse-alignment score (trimmed median distance) as a fraction of
    #: the nominal's bounding-box diagonal.
    coarse_max_score_fraction: float = 0.02
    #: Fewest scan points within ``coarse_inlier_fraction_of_diag`` × diagonal after the
    #: coarse alignment (fraction of the points).
    coarse_min_inlier_fraction: float = 0.5
    #: Distance (fraction of the nominal diagonal) that counts as an inlier when scoring.
    coarse_inlier_fraction_of_diag: float = 0.02
    #: Scan points used to try the coarse candidates.
    coarse_sample_points: int = 1500
    #: Trimmed ICP iterations spent on each coarse candidate.
    coarse_refine_iterations: int = 8
    #: Rigid ICP: stop when the update moves no point of the bounding box by more (mm).
    rigid_update_tolerance_mm: float = 1e-9
    #: Rigid ICP: fraction of the worst correspondences rejected each iteration.
    rigid_trim_fraction: float = 0.1
    #: Rigid ICP: reject correspondences farther than this multiple of the median distance.
    rigid_reject_median_factor: float = 4.0
    #: Rigid ICP: the multiple-of-median rejection never goes below this distance (mm).
    rigid_reject_floor_mm: float = 0.1
    #: Non-rigid ICP: stage stops when no point moves by more than this between iterations (mm).
    nonrigid_step_tolerance_mm: float = 1e-3
    #: Non-rigid ICP: correspondences farther than this are rejected (mm).
    nonrigid_max_distance_mm: float = 2.0
    #: Non-rigid ICP: correspondences whose normals differ by more are rejected (degrees).
    nonrigid_max_normal_angle_deg: float = 60.0
    #: Regularisation added to the sparse systems to keep them positive definite
    #: (relative to the mean diagonal).
    sparse_regularisation: float = 1e-10
    #: Negative cotangent weights are clamped to this fraction of the mean weight.
    arap_min_weight_fraction: float = 1e-6
    #: Rigidity loop: stop when the mean distance to the nominal is below this (mm) ...
    match_distance_tolerance_mm: float = 0.01
    #: ... and the relative rigidity energy below this (dimensionless).
    match_rigidity_tolerance: float = 1e-4


REGISTRATION = RegistrationTolerances()

# ---- reconstruction ----


@dataclass(frozen=True)
class ReconstructionTolerances:
    """Default thresholds of the deformed-blade reconstruction (Su et al. Sec. 3.4)."""

    #: Fewest scan points a reconstruction accepts.
    min_scan_points: int = 200
    #: Largest distance between a nominal vertex and the triangulated matched scan, measured
    #: along the nominal normal, for the vertex to count as undamaged (mm).
    separation_distance_mm: float = 0.1
    #: Triangles of the matched scan longer than this many median point spacings are holes.
    triangle_edge_factor: float = 4.0
    #: Scan 25.4x smaller than the nominal within this relative band is "in inches".
    inch_scale_band: float = 0.25
    #: Fewest fraction of scan points within ``overlap_distance_mm`` of the aligned nominal.
    min_overlap_fraction: float = 0.5
    #: Distance within which a scan point counts as overlapping the aligned nominal (mm).
    overlap_distance_mm: float = 0.5
    #: Final check: the median kept-point distance may exceed the noise by this factor.
    residual_noise_factor: float = 4.0
    #: Floor of the final-check threshold whatever the noise estimate (mm).
    residual_floor_mm: float = 0.03


RECONSTRUCTION = ReconstructionTolerances()

# ---- cam ----


@dataclass(frozen=True)
class PostTolerances:
    """Tolerances of the machines, kinematics, posts and G-code verification."""

    #: Largest angle between a 3-axis move's tool axis and +Z, and between a 4-axis move's
    #: tool axis and the plane normal to the A axis (degrees).
    axis_alignment_deg: float = 1e-3
    #: Tool tilt below which a table-table machine is at its A = 0 singularity and C keeps
    #: its previous value (degrees); the tool-axis error this leaves is at most twice this.
    singular_tilt_deg: float = 1e-6
    #: Decimals printed for lengths (mm) and angles (degrees) in G-code.
    gcode_decimals: int = 4
    #: Largest distance between a cutter location rebuilt from rs274's canonical moves and
    #: the intended one (mm).
    rs274_match_mm: float = 1e-3
    #: A rapid move turning a rotary axis by more than this first retracts to safe Z (deg).
    rapid_rotary_retract_deg: float = 1e-3
    #: Shortest time of an inverse-time (G93) move (minutes).
    min_move_time_min: float = 1e-6


POST = PostTolerances()
