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
    #: Seam copies of a vertex merge within this many float32 steps at the mesh's largest
    #: coordinate (1.3e-4 mm at 70 mm): copies computed apart differ in their last bits.
    seam_float32_ulps: float = 16.0
    #: A connected piece of a nominal with less than this share of its area is debris,
    #: left out of the blade frame (a tip shroud or a separate platform holds 10-40 %).
    debris_area_fraction: float = 0.002


@dataclass(frozen=True)
class IoTolerances:
    """Limits of the input layer."""

    #: Fewest scan points any reconstruction accepts.
    min_scan_points: int = 200
    #: Absolute chordal tolerance of STEP tessellation (mm): the synthetic blade's STEP then
    #: lies within 0.005 mm of its exact mesh (0.036 mm at 0.01: BRepMesh checks the
    #: deflection at samples only).
    step_tolerance_mm: float = 0.005
    #: Angular tolerance of STEP tessellation (radians).
    step_angular_tolerance: float = 0.1
    #: A mesh read as a scan is "coarse" when its median edge is longer than this fraction
    #: of its bounding-box diagonal (0.47 mm on a 70 mm blade); it is then sampled.
    scan_mesh_coarse_edge_fraction: float = 1.0 / 150.0
    #: Area-weighted samples (seeded) added to the vertices of a coarse scan mesh.
    scan_mesh_samples: int = 50_000


GEOMETRY = GeometryTolerances()
IO = IoTolerances()

# ---- blade sections and curved facets (geometry.section_chords, geometry.curved_facets) ----


@dataclass(frozen=True)
class SectionShapeTolerances:
    """Thresholds of the section chord lines and of the curved-facet patches."""

    #: A plane cut whose chord is shorter than this fraction of the median cut's is not a
    #: whole section (it cuts a slanted tip cap or a fillet only) and is not used.
    short_chord_fraction: float = 0.8
    #: Faces whose normals differ by more than this meet at a crease, which the curved
    #: patch keeps sharp (a tip cap rim, a platform edge: 90 degrees) (degrees).
    crease_deg: float = 60.0


SECTION_SHAPE = SectionShapeTolerances()

# ---- synth (owned by the synth module) ----


@dataclass(frozen=True)
class SynthTolerances:
    """Bands and limits of the synthetic repair cases."""

    #: Chordwise distance from the leading edge within which a vertex is labelled LE (mm).
    le_band_mm: float = 1.5
    #: Chordwise distance from the trailing edge within which a vertex is labelled TE (mm).
    te_band_mm: float = 1.5
    #: Width of the platform-top mesh collar marched normal to the blade root (mm).
    platform_collar_mm: float = 3.0
    #: Half height of the slab of nominal points taken as one section when finding the
    #: sections' LE/TE for the deformation kinds, as a fraction of the span (widened until
    #: it holds a section).
    section_band_fraction: float = 0.01
    #: FEM deformation: tetrahedra nodes up to this height above the platform top are
    #: clamped (mm).
    fem_clamp_mm: float = 1e-6
    #: FEM deformation: most surface nodes of the gmsh mesh before the volume is meshed (the
    #: parametric blade has ~900 at 2.5 mm; Rotor 37's lofted faces give 84k).
    fem_max_surface_nodes: int = 20_000
    #: Degree of the span polynomial of a truth's span-wise stretch (``synth.span_stretch``;
    #: at the small FEM case's tip, degrees 4 / 6 / 8 give 0.0111 / 0.0112 / 0.0113 mm).
    stretch_degree: int = 6
    #: Span motion below this is none (the rounding of the scan-to-blade transform) (mm).
    stretch_zero_mm: float = 1e-9


SYNTH = SynthTolerances()

# ---- inspection ----


@dataclass(frozen=True)
class InspectionTolerances:
    """Thresholds of the deviation report."""

    #: Surface deviations below this are round-off of an exact zero (mm).
    zero_deviation_mm: float = 1e-9


INSPECTION = InspectionTolerances()

# ---- segmentation ----


@dataclass(frozen=True)
class SegmentationTolerances:
    """Defaults of the segmentation layer (Su et al., Section 3.2)."""

    #: Cuts across the airfoil (fractions of root -> tip) that count its airfoils: a mesh
    #: with more than one in every cut (a blisk sector) is refused.
    airfoil_count_levels: tuple = (0.3, 0.5, 0.7)

    #: Paper's curvature threshold of Algorithm 1 (1/mm), valid at ``paper_blade_size_mm``.
    paper_curvature_threshold_per_mm: float = 0.015
    #: Paper's smoothness threshold of Algorithm 1 (1/mm²), valid at ``paper_blade_size_mm``.
    paper_smoothness_threshold_per_mm2: float = 1.2e-4
    #: Blade size (largest extent of the scan, mm) at which the paper's values apply;
    #: curvature thresholds scale as 1/size, smoothness thresholds as 1/size².
    paper_blade_size_mm: float = 60.0
    #: Noise floor of the curvature threshold, in robust standard deviations of the
    #: scan's curvature (median + n · 1.4826 · MAD).
    curvature_noise_sigmas: float = 4.0
    #: Noise floor of the smoothness threshold, as a multiple of the median smoothness.
    smoothness_noise_factor: float = 6.0
    #: Neighbours of the PCA normal estimate.
    normal_neighbours: int = 16
    #: Radius of the scan's quadric mean-curvature fit (mm); field notes: under 0.02 mm
    #: noise a fit needs 100-300 points, i.e. about 1 mm at 50 points/mm².
    curvature_radius_mm: float = 1.0
    #: Bounds of the quadric fit's neighbour count derived from the radius.
    min_curvature_neighbours: int = 20
    max_curvature_neighbours: int = 200
    #: Neighbours of Eq. 1 and of the region-growing graph.
    smoothness_neighbours: int = 16
    #: Neighbours of the statistical outlier test (mean neighbour distance).
    outlier_neighbours: int = 16
    #: Outlier if the mean neighbour distance exceeds median + n · 1.4826 · MAD.
    outlier_sigmas: float = 4.0
    #: Outlier if the offset along the normal from the neighbours' centroid exceeds
    #: median + n · 1.4826 · MAD of that offset.
    residual_sigmas: float = 5.0
    #: Scan points kept are at least this far from a point that failed the curvature test
    #: (mm): with the curvature neighbourhood this rejects about the 1.5 mm LE/TE band.
    edge_margin_mm: float = 0.8
    #: Regions smaller than this fraction of the scan points are discarded.
    min_region_fraction: float = 0.01
    #: A scan flank region reaches along at least this fraction of the scan's span extent
    #: (a platform side face does not).
    min_span_fraction: float = 0.4
    #: A scan flank region's mean |normal · span| is below this (the platform top and the
    #: tip face along the span).
    max_span_normal_cos: float = 0.7
    #: Nominal mesh: a vertex is LE/TE where |H| exceeds this multiple of the section's
    #: flank |H| level (median over the section) ...
    nominal_edge_curvature_ratio: float = 8.0
    #: ... and at least ``nominal_edge_min_curvature_chord`` / chord (1/mm), so a flat-flank
    #: section does not turn into one edge.
    nominal_edge_min_curvature_chord: float = 2.0
    #: Margin added to each LE/TE band beyond its last high-curvature vertex, as a fraction
    #: of the local chord (a band too narrow leaves noisy edge points in the fit).
    nominal_edge_margin_chord: float = 0.01
    #: Narrowest LE/TE band, as a fraction of the local chord (5 % ≈ 1.5 mm on a 30 mm
    #: chord): the scan noise and outliers gather on the edges over about that width.
    nominal_edge_min_band_chord: float = 0.05
    #: Vertices whose normal makes less than this angle (degrees) with the span axis, at
    #: either end of the airfoil, belong to the platform / tip cap.
    nominal_cap_angle_deg: float = 30.0
    #: Number of span sections used to find the LE/TE of each section on the nominal.
    nominal_sections: int = 40


SEGMENTATION = SegmentationTolerances()

# ---- registration ----


@dataclass(frozen=True)
class RegistrationTolerances:
    """Defaults and acceptance limits of coarse alignment, ICP and ARAP (registration)."""

    #: Scan/nominal extent ratio outside [1/x, x] is a scale mismatch (coarse alignment).
    coarse_scale_ratio_limit: float = 1.5
    #: A scan up to x times the nominal's extent (not a unit factor) may hold a fixture or
    #: clamp far from the blade: the alignment is tried before a scale mismatch is named.
    coarse_clutter_ratio_limit: float = 8.0
    #: Separate pieces of a scan (coarse alignment): subsample size, the gap that
    #: separates two pieces (times the subsample's median spacing), smallest piece tried
    #: on its own (fraction of the points).
    pieces_sample_points: int = 20000
    pieces_gap_spacings: float = 6.0
    pieces_min_fraction: float = 0.05
    #: A whole-scan coarse pose with fewer inliers than this also tries the partial-overlap
    #: search (clutter touching the blade); the pose with more points on the nominal wins.
    coarse_clutter_inlier_fraction: float = 0.8
    #: Largest accepted coarse-alignment score (trimmed median distance) as a fraction of
    #: the nominal's bounding-box diagonal.
    coarse_max_score_fraction: float = 0.02
    #: Fewest scan points within ``coarse_inlier_fraction_of_diag`` × diagonal after the
    #: coarse alignment (fraction of the points).
    coarse_min_inlier_fraction: float = 0.5
    #: Distance (fraction of the nominal diagonal) that counts as an inlier when scoring.
    coarse_inlier_fraction_of_diag: float = 0.02
    #: Scan points used to try the coarse candidates.
    coarse_sample_points: int = 1000
    #: Trimmed ICP iterations spent on each coarse candidate.
    coarse_refine_iterations: int = 8
    #: Scan points used to screen each coarse candidate against the k-d tree.
    coarse_screen_points: int = 300
    #: Surface samples in the k-d tree that screens the coarse candidates.
    coarse_tree_points: int = 8000
    #: Best orientations retried from starts shifted along the nominal's principal axes.
    coarse_shift_orientations: int = 2
    #: Shifts tried, as fractions of the nominal's extent along each principal axis.
    coarse_shift_fractions: tuple[float, ...] = (0.1, 0.2)
    #: Best screened candidates refined and scored on the exact triangles.
    coarse_exact_candidates: int = 3
    #: At most this many screened candidates refined to find ``coarse_exact_candidates``
    #: distinct poses (candidates converging onto a pose already found do not count).
    coarse_exact_tries: int = 8
    #: Rigid ICP: stop when the update moves no point of the bounding box by more (mm).
    rigid_update_tolerance_mm: float = 1e-6
    #: Rigid ICP: weight of the point-to-point term blended into the point-to-plane step.
    rigid_point_weight: float = 0.0
    #: Rigid ICP: below this update (mm) the kept correspondence set is frozen.
    rigid_freeze_tolerance_mm: float = 1e-3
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
    #: ``factor_spd_low_rank``: a refined LDL' solve of ``A + R'R`` with a relative
    #: residual above this falls back to the Cholesky factor of the formed matrix (the
    #: default case's solves: 6e-11).
    low_rank_solve_residual: float = 1e-8
    #: Negative cotangent weights are clamped to this fraction of the mean weight.
    arap_min_weight_fraction: float = 1e-6
    #: Rigidity loop (paper ε_d): stop when the RMS distance of the rigidity-kept points to
    #: the nominal is below this (mm; about 1.5 × a 0.02 mm scanner noise, which the
    #: rigidity keeping restores from the noisy template) ...
    match_distance_tolerance_mm: float = 0.03
    #: ... and (paper ε_r) the relative rigidity energy Σ w ||e' − R e||² / Σ w ||e||² of
    #: the projected points is below this (noise of 0.02 mm on ~1 mm neighbour spacing
    #: alone gives ~1e-3).
    match_rigidity_tolerance: float = 2e-3


REGISTRATION = RegistrationTolerances()

# ---- reconstruction ----


@dataclass(frozen=True)
class ReconstructionTolerances:
    """Default thresholds of the deformed-blade reconstruction (Su et al. Sec. 3.4)."""

    #: Largest distance between a nominal vertex and the triangulated matched scan, measured
    #: along the nominal normal, for the vertex to count as undamaged (mm).
    separation_distance_mm: float = 0.1
    #: Triangles of the matched scan longer than this many median point spacings are holes.
    triangle_edge_factor: float = 4.0
    #: Fewest fraction of scan points within ``overlap_distance_mm`` of the aligned nominal.
    min_overlap_fraction: float = 0.5
    #: Distance within which a scan point counts as overlapping the aligned nominal (mm).
    overlap_distance_mm: float = 0.5
    #: Final check: the median kept-point distance may exceed the noise by this factor.
    residual_noise_factor: float = 4.0
    #: Floor of the final-check threshold whatever the noise estimate (mm).
    residual_floor_mm: float = 0.03
    #: Floor of the refinement's scan-noise estimate (mm): a 3-decimal point file's
    #: rounding; points sampled off a CAD surface read ~1e-9 mm (owner: helper R).
    noise_floor_mm: float = 1e-3
    #: Noise (standard deviation) the local residual field may keep; sets its thin-plate
    #: weight from the local point density and noise (mm).
    residual_target_noise_mm: float = 0.0015
    #: Thickness rays start this far inside the surface, past the vertex's own faces (mm).
    thickness_ray_start_mm: float = 1e-4
    #: Residual field's 1-ring gradients: directions whose scatter eigenvalue is below
    #: this fraction of the largest are not resolved (a flat ring has no normal extent).
    gradient_rank_ratio: float = 1e-4
    #: Residual field: a vertex's linear-precision correction needs the plate directions
    #: of its ring within this cosine of its own (one plate; not a platform's corner).
    plate_ring_cos: float = 0.87


RECONSTRUCTION = ReconstructionTolerances()


# ---- nominal without a platform (owner: helper G): reconstruction/root_pose.py, deposit ----
@dataclass(frozen=True)
class RootPoseTolerances:
    """Root pose with the scanner offset, and the deposit search of an airfoil-only nominal."""

    #: Matchings of the root-band fit (it stops earlier once converged).
    iterations: int = 20
    #: Points farther from the nominal are ignored; also the first trimming width (mm).
    max_distance_mm: float = 0.5
    #: Robust sigmas of the trimming, and its floor (mm).
    trim_sigma: float = 3.0
    min_trim_mm: float = 0.02
    #: Stop once an iteration moved no vertex by more than this (mm).
    converged_mm: float = 1e-4
    #: Fewest root-band points.
    min_points: int = 100
    #: Above this standard deviation of the span position (noise only; tiny airfoil-only
    #: case: 0.07 mm) the reconstruction warns, and the rebuilt vertices' confidence is
    #: capped at this over it (mm).
    span_sd_warn_mm: float = 0.02


ROOT_POSE = RootPoseTolerances()


@dataclass(frozen=True)
class PartialOverlapTolerances:
    """Coarse alignment of a scan holding more than the nominal (platform, fixture, clamp).

    Tried when the principal-frame search fails (registration.coarse).
    """

    #: Scores and trimming take each pose's distances up to this quantile: the least
    #: fraction of the scan assumed on the nominal.
    quantile: float = 0.25
    #: Accepted when at least this fraction of the scan lies within the inlier distance.
    min_inlier_fraction: float = 0.25
    #: Farthest-point seeds of the scan patches, and a patch's radius as a multiple of the
    #: nominal's RMS radius about its centroid.
    patch_seeds: int = 16
    patch_radius_factor: float = 1.5
    #: Fewest sample points of a patch.
    min_patch_points: int = 20
    #: Scan points of the screening ICP, its iterations, and the poses refined after it.
    screen_points: int = 150
    iterations: int = 10
    refined_candidates: int = 6
    #: Pairs farther than this fraction of the nominal's diagonal are not searched for.
    bound_fraction: float = 0.25
    #: Of the refined poses, the one with most scan points within this fraction of the
    #: diagonal of the nominal wins (0.34 mm on the tiny case).
    close_fraction: float = 0.005
    #: Rigid ICP from the partial pose rejects pairs beyond these fractions of the nominal's
    #: diagonal, one run each (tiny case: 6 / 3 / 1.5 / 0.75 mm) ...
    anneal_fractions: tuple[float, ...] = (0.088, 0.044, 0.022, 0.011)
    #: Candidates are ranked after runs of this many iterations, stopping below an update
    #: of this fraction of the diagonal.
    quick_iterations: int = 10
    quick_tolerance_fraction: float = 1e-4
    #: ... then the scan points within this fraction of the diagonal of the nominal are
    #: kept (5 mm on the tiny case: the deposit, the deformation and outliers stay inside).
    keep_fraction: float = 0.075


PARTIAL_OVERLAP = PartialOverlapTolerances()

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
    #: Joint posts split a feed move whose tip strays more than this from its straight
    #: segment while the rotaries turn (mm).
    linearize_mm: float = 1e-3
    #: A continuous rotary standing this far past ±180° at a rapid is unwound there (deg).
    unwind_after_deg: float = 180.0
    #: ... and at a feed move (retract, unwind, plunge back) this far past ±180° (deg).
    unwind_feed_after_deg: float = 720.0
    #: LinuxCNC path blending tolerance ``G64 P`` (mm): below the 1 µm end-point match.
    linuxcnc_blend_mm: float = 0.0002
    #: Largest rotary step of a tool-centre-point retract turn at the safe height (deg):
    #: the controller interpolates the tip straight between steps, so the tool sags below
    #: the safe height by at most R (1 - cos(step / 2)) at a distance R from the pivot.
    tcp_rotary_step_deg: float = 5.0
    #: Largest distance between a tool tip the LinuxCNC simulator passes through and a
    #: cutter location it must reach (mm).
    sim_endpoint_mm: float = 1e-3
    #: Largest difference between LinuxCNC's axis positions and blade_cam's transcription of
    #: its forward kinematics at the same servo period, on steady motion (mm).
    sim_kinematics_mm: float = 1e-4
    #: Largest ball-centre travel between two feed samples of the LinuxCNC simulator, as a
    #: fraction of the ball radius: the step of ``cam.sweep.sweep_verify``'s default sweep.
    sim_sample_step_fraction: float = 0.05


POST = PostTolerances()


@dataclass(frozen=True)
class ToolpathTolerances:
    """Defaults of toolpath generation, transfer, clipping, gouge checks and simulation."""

    #: Target scallop height of finishing passes (mm).
    finishing_scallop_mm: float = 0.01
    #: Repair: stock the finishing and tip passes leave on the deformed model (mm), so
    #: that the model's inward error (gouge on the truth) is traded against material left
    #: (``RepairOptions.finish_allowance_mm``, ``--finish-allowance``). With
    #: ``repair_scallop_mm`` chosen from the (allowance, scallop) grid measured on five
    #: foreign nominals' default-size reconstructions (``benchmarks/results_cam_foreign.md``).
    finish_allowance_mm: float = 0.005
    #: Repair: scallop of the finishing and tip passes (mm): the reconstruction's band
    #: (inward + outward error, 0.02-0.025 mm on the rebuilt tip) leaves this little room
    #: under the 0.01 mm gouge / 0.02 mm left target.
    repair_scallop_mm: float = 0.002
    #: Points per mm along a finishing pass (chordal step 1 / this).
    points_per_mm: float = 4.0
    #: Points per mm along a tip pass (short passes over the cap rim need denser points).
    tip_points_per_mm: float = 8.0
    #: Largest sag of a straight move between two finishing or tip ball centres towards
    #: the surface, as a share of the passes' scallop: denser points where the centre
    #: curve bends (edges, the rim); 0.0005 mm at ``repair_scallop_mm``. At 4 points/mm a
    #: fixed-axis ball's chords over a leading edge sagged 0.0025 mm into the finishing
    #: allowance (3-axis gouge 0.012 mm on the decimated nominal; 0.0096 at this share).
    centre_chord_scallop_fraction: float = 0.25
    #: Tilt of the tool axis from the surface normal towards the blade tip (degrees).
    tilt_deg: float = 10.0
    #: Roughing: radial depth between offset layers (mm).
    roughing_depth_of_cut_mm: float = 0.5
    #: Roughing: stock left on the surface for finishing (mm).
    roughing_allowance_mm: float = 0.1
    #: Roughing: deposit height removed, the outermost layer's offset at least this (mm).
    roughing_stock_mm: float = 1.5
    #: Roughing: scallop target of the roughing loops (mm).
    roughing_scallop_mm: float = 0.05
    #: Roughing clip: a lifted (roughing) ball is kept where it comes within this of the
    #: scanned deposit; keep it below the allowance so that sound surface is not re-cut (mm).
    roughing_clip_margin_mm: float = 0.05
    #: A scan point standing this far above the model counts as deposit (mm).
    excess_tolerance_mm: float = 0.05
    #: The deposit region grows by this distance along the mesh into sound surface (mm).
    blend_margin_mm: float = 2.0
    #: Scan points farther than this from the model are not deposit (fixtures, outliers) (mm).
    deposit_search_mm: float = 10.0
    #: A scan point whose height above the model differs from the median height of its
    #: neighbours by more than this is an outlier, not deposit (mm). Weld beads are smooth
    #: over a few neighbours; scanner outliers (LE/TE glints) are isolated.
    deposit_outlier_mm: float = 0.1
    #: Neighbours (scan points) of that median.
    deposit_outlier_neighbours: int = 12
    #: A connected patch of excess smaller than this is a cluster of scanner glints, not a
    #: weld deposit (mm²).
    deposit_min_area_mm2: float = 4.0
    #: Retract distance along the tool axis between clipped pieces (mm).
    clearance_mm: float = 5.0
    #: Length of the lead-in / lead-out lines along the surface normal (mm).
    lead_mm: float = 1.0
    #: A point is inside the machining region where the interpolated vertex mask reaches this.
    mask_threshold: float = 0.5
    #: Allowed penetration of the ball below the target surface (mm).
    gouge_tolerance_mm: float = 0.005
    #: Moves are checked at samples this fraction of the tool radius apart.
    gouge_sample_fraction: float = 0.1
    #: A rapid move must keep the ball this far from the part (mm).
    rapid_clearance_mm: float = 0.5
    #: Simulation: ball centres are sampled this fraction of the tool radius apart.
    simulation_step_fraction: float = 0.02
    #: Barycentric tolerance of a bound cutter-contact point (sum of coordinates = 1).
    barycentric_tolerance: float = 1e-6


TOOLPATH = ToolpathTolerances()


# ---------------------------------------------------------------------------------------------
# Command-line limits (owner: reliability). Ranges of the numeric options that decide the
# work, checked before any work starts.
@dataclass(frozen=True)
class CliLimits:
    """Accepted ranges of the ``blade-cam`` numeric options."""

    #: ``--step-tolerance`` (mm): 1e-6 ran > 300 s without output; 1 mm is coarser than any
    #: blade feature worth machining.
    step_tolerance_mm: tuple[float, float] = (0.001, 1.0)
    #: ``--tool-diameter`` (mm), absolute range.
    tool_diameter_mm: tuple[float, float] = (0.5, 50.0)
    #: ``--tool-diameter`` at most this fraction of the nominal's middle bounding-box extent
    #: (about the chord): a 1000 mm ball on a 60 mm blade ran 67 s and wrote 2.4 M contacts.
    tool_to_blade_fraction: float = 0.5
    #: A nominal shorter than this (largest extent, mm) is named as perhaps in metres or
    #: inches when the tool does not fit it (blades are 20-300 mm).
    smallest_blade_mm: float = 10.0
    #: ``--shank-diameter`` range as multiples of the ball diameter (necked to oversized).
    shank_to_diameter: tuple[float, float] = (0.25, 4.0)
    #: ``--flute-length`` and ``--tool-length`` as multiples of the ball diameter.
    length_to_diameter: tuple[float, float] = (0.5, 100.0)
    #: ``--scallop`` (mm); it must also stay below the tool radius.
    scallop_mm: tuple[float, float] = (1e-4, 1.0)
    #: ``--finish-allowance`` (mm); it must also stay below the deposit's height.
    finish_allowance_mm: tuple[float, float] = (0.0, 1.0)
    #: ``--spindle-rpm``.
    spindle_rpm: tuple[float, float] = (100.0, 100000.0)
    #: ``--feed`` and ``--plunge-feed`` (mm/min).
    feed_mm_per_min: tuple[float, float] = (1.0, 100000.0)
    #: ``--tool-number``.
    tool_number: tuple[int, int] = (0, 9999)
    #: ``--match-points`` (segmented scan points of the non-rigid matching).
    match_points: tuple[int, int] = (100, 1_000_000)


CLI = CliLimits()


# ---------------------------------------------------------------------------------------------
# Reconstruction input trust (owner: reliability): reconstruction/trust.py.
@dataclass(frozen=True)
class ReconstructionTrustTolerances:
    """When a reconstruction's inputs are trusted."""

    #: Fewest covered root-region vertices (fraction) before a warning and a confidence cap:
    #: a complete tiny-case scan covers 1.0, the same scan without its platform 0.4.
    min_root_coverage: float = 0.8
    #: The root region starts this fraction of the span below the airfoil root.
    root_margin_fraction: float = 0.05
    #: Root-region vertices whose normal points away from the tip by more than this cosine
    #: (platform underside, fir-tree root) are not expected in a scan.
    root_normal_cos: float = 0.5
    #: A vertex is covered with a scan point within this many scan spacings ...
    coverage_spacing_factor: float = 4.0
    #: ... or within this distance (mm), whichever is larger.
    coverage_floor_mm: float = 0.5
    #: Weakest relative constraint of the covered root region before a warning (tiny case:
    #: 1.0 complete, 0.72 one flank missing, 0.004 platform missing).
    min_root_constraint: float = 0.25
    #: Ridge added to the complete region's normal matrix (fraction of its trace).
    constraint_ridge: float = 1e-9
    #: After the fit, a flank (suction/pressure) covered by scan inliers on less than this
    #: fraction of its area is refused: nothing holds that face (tiny case: 1.00 complete,
    #: 0.01 pressure / 0.05 suction flank missing).
    min_flank_coverage: float = 0.5
    #: Any flank or edge covered on less than this fraction warns and caps the confidence of
    #: its uncovered vertices (tiny case, 12 holes of 3 mm: lowest region 0.90).
    min_region_coverage: float = 0.7
    #: A scan point counts for the region coverage within this many median distances of the
    #: fitted model ...
    region_inlier_factor: float = 5.0
    #: ... or within this distance (mm), whichever is larger: the weld deposit stands up to a
    #: few mm proud of the fitted (pre-deposit) surface and is scanned (tiny case: with a
    #: 0.5 mm bound the deposit's vertices, 3.5% of the flanks, counted as unscanned).
    region_inlier_floor_mm: float = 3.0
    #: Scan points used for the region coverage (evenly subsampled beyond it).
    region_max_points: int = 60_000


RECONSTRUCTION_TRUST = ReconstructionTrustTolerances()


# ---------------------------------------------------------------------------------------------
# Correct-then-check of repair programs (owner: CAM correction): cam/correction.py, cam/links.py.
@dataclass(frozen=True)
class CorrectionTolerances:
    """How far a gouging move may be corrected before it is refused."""

    #: Largest lift of a ball centre out of the model (mm): beyond it the move is dropped.
    max_lift_mm: float = 1.0
    #: Extra lift above the exact push-out, so that the re-check passes (mm).
    lift_margin_mm: float = 0.001
    #: Largest tilt of the tool axis about the ball centre that clears the tool body (deg).
    max_tilt_deg: float = 30.0
    #: Tilt steps tried up to ``max_tilt_deg`` (deg).
    tilt_step_deg: float = 3.0
    #: Correct-and-measure rounds before what still gouges is dropped.
    rounds: int = 4
    #: A re-routed link tries clearance spheres this many times larger, one after another.
    link_sphere_growth: tuple[float, ...] = (1.0, 1.5, 2.5)
    #: Swept tool-body check (cam/gouge.py): the body's spheres are spaced so that, grown
    #: to cover the cylinder between them, they stand at most this far beyond it (mm).
    body_sliver_mm: float = 0.001
    #: ... and a move is split until no body point travels more than this between two
    #: checked poses where its clearance is not proven (mm).
    body_resolution_mm: float = 0.002


CORRECTION = CorrectionTolerances()


# ---------------------------------------------------------------------------------------------
# Deformed STEP export (owner: reconstruction/step_export.py).
@dataclass(frozen=True)
class StepExportTolerances:
    """Fit of the deformed B-spline faces to the deformation field."""

    #: Largest distance of a refitted face from the deformed positions of its check points
    #: (the nominal face's tessellation nodes and triangle centres) (mm). Two tessellations
    #: of 0.005 mm each on top stay within 0.01 mm of the deformed mesh.
    fit_tolerance_mm: float = 0.002
    #: Rounds of knot insertion (each splits every knot span holding a point off by more
    #: than ``fit_tolerance_mm``) before the export is refused.
    max_refinements: int = 10
    #: Weight of the second-difference smoothing of the pole displacements, relative to the
    #: mean diagonal of the data term (holds poles whose support has no sample).
    smoothing: float = 1e-6
    #: Lowest degree of a refitted face in u and v (planes come as degree 1).
    min_degree: int = 3
    #: Sewing tolerance of the refitted faces (mm): twice ``fit_tolerance_mm`` is the
    #: largest gap between two faces' copies of a shared edge.
    sew_tolerance_mm: float = 0.01
    #: Chordal tolerance of the face tessellation whose nodes check the fit (mm).
    check_tessellation_mm: float = 0.01
    #: Spacing of the grid of check points on each face besides its tessellation (mm).
    check_spacing_mm: float = 0.5
    #: Spacing of the check points along each face's edges (mm): the faces either side of
    #: an edge are both fitted there, which keeps the sewn gap within twice the tolerance.
    check_edge_spacing_mm: float = 0.1
    #: Most points of one face's check grid (the spacing grows beyond it).
    max_check_grid: int = 250_000
    #: A face filling at least this fraction of its (u, v) box is fitted on a tensor grid
    #: over the box (two 1-D solves); a more trimmed one at its check points inside.
    tensor_fill: float = 0.9


STEP_EXPORT = StepExportTolerances()


# ---------------------------------------------------------------------------------------------
# The as-welded surface (owner: CAM deposit): cam/deposit.py ``deposited_surface``.
@dataclass(frozen=True)
class DepositSurfaceTolerances:
    """Fit of the deposited (as-welded) surface to the scan, on the model's topology."""

    #: Rounds of the fit (each: the wedge points given to a sheet, trimming, one sparse
    #: solve); it stops earlier when no vertex moved more than ``converged_mm``.
    iterations: int = 12
    converged_mm: float = 1e-3
    #: Matches are kept within this distance of the current surface in the first round,
    #: times ``trim_anneal`` each further round (mm) ...
    max_distance_mm: float = 2.0
    trim_anneal: float = 0.5
    #: ... and at least within this many robust sigmas of the fitted surface ...
    trim_sigma: float = 3.0
    #: ... or within this distance, whichever is larger (mm).
    min_trim_mm: float = 0.05
    #: Weight of the membrane term (n_ij · (d_i - d_j))² per mesh edge on the displacements
    #: (n_ij the edge's normal: heights within a sheet, a crease left free), small enough
    #: not to round a weld's toe ...
    smoothing: float = 0.003
    #: ... plus this over (1 + the data weight of the edge's vertices): a vertex whose faces
    #: hold a point or less takes its neighbours' height, not one noisy point's.
    sparse_smoothing: float = 0.01
    #: A scan point whose this-many-th nearest neighbour is farther than
    #: ``isolation_factor`` times the median such distance is a scanner outlier.
    isolation_neighbours: int = 8
    isolation_factor: float = 3.0
    #: Weight of a crease vertex's displacement along the surface (off its normal),
    #: relative to its data weight.
    sliding: float = 0.03
    #: A vertex whose faces' normals spread by more than this (degrees) is on a crease (the
    #: tip rim, a corner): it moves in the span of those normals, not along its normal only.
    crease_deg: float = 40.0
    #: Points over a face this close to a crease edge count as points of the crease's
    #: wedge (several scanner sigmas: a point's side of the edge is noise) (mm).
    crease_band_mm: float = 0.1


DEPOSIT_SURFACE = DepositSurfaceTolerances()


# ---- scan density before the fit (owner: helper S): reconstruction/scan_density.py ----
@dataclass(frozen=True)
class ScanDensityTolerances:
    """When a scan is too sparse for the noise estimate the fit relies on."""

    #: The noise estimator's reading on a noise-free sample of the airfoil (its bias from
    #: curvature and thickness at the scan's density) may reach this (mm): the deposit
    #: threshold is max(0.1 mm, 5 × noise), so a bias of 0.1 / 5 leaves it at its floor ...
    bias_floor_mm: float = 0.02
    #: ... or this fraction of the noise the scan reads (the reading then overstates the
    #: noise by at most 1 / sqrt(1 - 0.5²) - 1 = 15 %).
    bias_fraction: float = 0.5
    #: The bias is first measured with at most this many samples (it falls with density:
    #: passing here passes any denser scan) ...
    probe_points: int = 50_000
    #: ... and the points needed are searched up to this many.
    max_probe_points: int = 4_000_000
    #: Relative resolution of the points-needed search.
    need_resolution: float = 0.1


SCAN_DENSITY = ScanDensityTolerances()


# ---- one blade per scan (owner: helper S): reconstruction/scan_blades.py ----
@dataclass(frozen=True)
class ScanBladesTolerances:
    """When a separate piece of a scan is shaped like the nominal blade."""

    #: Each principal extent of the piece within this factor of the nominal's (or its
    #: airfoil's): a damaged or welded tip changes the span by a few per cent, a fixture
    #: plane or a bolt differs by far more in one extent.
    extent_ratio: float = 1.5
    #: Percentiles bounding the robust extents (stray points and spikes beyond them).
    percentiles: tuple[float, float] = (2.0, 98.0)
    #: Blade-shaped pieces whose union's extents stay within this factor of the nominal's
    #: are parts of one blade (a one-flank scan split by the missing edges: 1.02-1.05).
    part_extent_ratio: float = 1.15
    #: Area-weighted samples of the nominal measured for its extents (and scan points
    #: tested against a fitted model).
    sample_points: int = 20_000
    #: After the fit, scan points farther than this fraction of the nominal's diagonal
    #: from the model are unexplained (a weld bead stands a few mm: 0.1 x 90 mm = 9 mm) ...
    unexplained_fraction: float = 0.1
    #: ... and are tested for a blade's shape when they are at least this share of the scan.
    unexplained_min_fraction: float = 0.1


SCAN_BLADES = ScanBladesTolerances()


@dataclass(frozen=True)
class ScanHandednessTolerances:
    """When a scan is of the nominal's mirror image (``reconstruction.scan_handedness``)."""

    #: Scan points (a seeded subsample) compared.
    sample_points: int = 1000
    #: Point-to-plane ICP iterations refining the scan and each reflection of it.
    icp_iterations: int = 12
    #: Quantile of the scan points' distances compared (a median reads a wide platform,
    #: which fits either way; the airfoil is where the hand shows).
    quantile: float = 0.75
    #: Refused when the reflected scan's distance to the nominal is below this times the
    #: scan's own (0.015-0.25 on mirrored blades of 20-300 mm, the squat one the most; a
    #: part that is its own mirror image gives 1).
    ratio: float = 0.5


SCAN_HANDEDNESS = ScanHandednessTolerances()
