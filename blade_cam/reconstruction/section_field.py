"""Section-rigid deformation field: the global motion of the refined reconstruction.

Why this field. A general polynomial field (the removed ``refine_field``) lets the
in-plane displacement be any polynomial in the section's chord *and thickness*
coordinates. The blade
is thin, so the term ``u = a t chord`` (and ``a t c chord``, ...) moves the suction and
pressure faces in opposite chord directions: tangential on both flanks, zero at the edges
(where ``t ~ 0``), i.e. invisible to point-to-plane data. Those near-null modes are what
gives the 0.14 mm vertex (correspondence) error on the flanks at mid span while the surface
deviation is 0.05 mm. Blade deformations (untwist, bending, camber change) move a section
in its own plane as a nearly rigid body plus a bow along the camber direction that does
not depend on the thickness coordinate. This module fits exactly that:

    u(v) = sum_k B_k(s) [ a_k e_c + b_k e_t + theta_k (c e_t - t e_c)
                          + gamma_k c^2 e_t + eta_k c^3 e_t ]
           + (small rigid motion) ,

``B_k`` cubic B-splines along the span that vanish with value, slope and curvature at the
root (platform exact), ``(c, t)`` chord / thickness coordinates (scaled) and ``e_c, e_t``
the chord and thickness axes **of the section itself** (its chord line at that span,
read from the nominal mesh: :mod:`~blade_cam.geometry.section_chords`); plus one scanner
offset along the normal.

Why each section's own axes. A blade's sections turn by 20-30 degrees about the stacking
axis from root to tip. A bow or a tip-corner curl along the section's normal, written in
the blade frame's fixed axes, is a bow along ``e_t`` *plus* a chord stretch ``c^2 e_c``
of size ``sin(twist)``: with fixed axes only the stretch modes could follow it (and they
fit the missing nose of a coarse nominal, below). In the section's own axes the bow is
one mode (small case, seed 1, mixed kind: intact / rebuilt 0.032 / 0.040 -> 0.017 /
0.023 mm; fir-tree + separate platform 0.032 / 0.041 -> 0.017 / 0.023 mm).

The turn is exact. ``theta (c e_t - t e_c)`` is the infinitesimal turn; a section turned by
``theta`` moves by ``R(theta) r - r``, ``-theta^2 / 2 r`` apart: left linear, the hard
preset's 3.7-degree untwist lengthens the tip section by 0.026 mm and the rebuilt edges land
outside the blade. Each solve subtracts the nonlinear remainder of the last solve's turn
from the data (Gauss-Newton; the first solve of a fit is repeated once), and the model
turns its sections exactly (hard preset, small, family kind: intact / rebuilt 0.027 /
0.048 -> 0.009 / 0.022 mm). No term changes
the thickness (both flanks move together), so a biased noise mean is taken for the offset,
not for a thicker blade, and the damaged tip follows the smooth span-wise continuation.

No term stretches a section along its chord (``c e_c``, ``c^2 e_c``): service deformation
does not strain the chord measurably, and only the points on the LE/TE noses (normals
along the chord) see such a term, so it fits whatever is wrong there: edge outliers, and
on a nominal whose facets cut the thin nose off (a 0.6-1 mm remesh or gmsh mesh misses the
0.1 mm-radius nose by 0.2-0.38 mm) the missing nose itself. The section was stretched to
reach the scanned nose and the rebuilt LE tip landed 0.2 mm outside the blade (tiny case,
``benchmarks/diag_foreign_reconstruction.py``: rebuilt vertex error on the gmsh nominal
0.23 -> 0.02 mm, on the remeshed capless nominal 0.21 -> 0.04 mm, on our own nominal
0.051 -> 0.035 mm without the two terms).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from threadpoolctl import ThreadpoolController

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.blade_frame import BladeFrame
from blade_cam.geometry.curved_facets import facet_sag
from blade_cam.geometry.section_chords import SectionChords, section_chords
from blade_cam.io.validation import as_mesh, as_points
from blade_cam.reconstruction.fit_loop import Matches, TrimmedFitConfig, trimmed_fit
from blade_cam.reconstruction.refinement import deformation_basis
from blade_cam.tolerances import SECTION_SHAPE

_BLAS: ThreadpoolController | None = None


def _one_blas_thread():
    """Context with one OpenBLAS thread (the controller scans the libraries once)."""
    global _BLAS
    if _BLAS is None:
        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


@dataclass(frozen=True)
class SectionFieldConfig:
    """Options of :func:`fit_section_field`.

    Attributes
    ----------
    span_segments : int
        Cubic B-spline segments along the span (root to tip).
    iterations : int
        Most closest-point refreshes (one small dense least-squares solve each) of a fit
        from the nominal; it stops earlier once converged (``search_converged_mm``).
    final_iterations : int
        Most refreshes of the final fit (started from the first, on all points; stops
        once converged, ``converged_mm``).
    points : int
        Scan points used (a uniform random subset of larger scans): all of a usual scan,
        since the noise of the extrapolated tip falls with the number of points on the
        flanks.
    search_points : int
        Points of the fits that only locate the deposit (every round but the last).
    roughness : float
        Weight of the finite differences of the spline coefficients along the span,
        relative to the mean data weight per coefficient.
    roughness_order : int
        Order of those differences (2: the extrapolation into the tip is linear in the
        coefficients, 3: quadratic).
    trim_sigma : float
        Points whose residual exceeds this many robust standard deviations get weight 0.
    min_trim_mm, max_distance_mm : float
        Floor of the trimming distance; points farther than ``max_distance_mm`` from the
        current model are ignored (also the first iteration's trimming distance, shrunk
        by 0.35 per iteration).
    converged_mm : float
        A fit stops once an iteration moved no vertex by more than this (mm), once the
        trimming has annealed to its floor (2 µm: a tenth of the scan noise; on the
        default case the final fit's second refresh moves the extrapolated tip by 1 µm,
        its third by 0.2 µm).
    search_converged_mm : float
        The same for the fits that only locate the deposit.
    same_faces_mm : float
        After an iteration that moved no vertex by more than this (mm, a small fraction of
        a triangle), the next refresh keeps each point on its face (exact closest point on
        that triangle) instead of searching the whole mesh again.
    deposit_margin_mm : float
        Scan points within this distance of the detected deposit are not fitted.
    edge_weight : float
        Extra weight of points whose normal lies along the chord (LE/TE), 0 for none.
    chord_stretch : bool
        Add the two chord-stretch modes ``c e_c``, ``c^2 e_c`` (see the module docstring).
    curved_facets : bool
        Fit the curved surface the nominal's facets approximate (Phong patches,
        :mod:`~blade_cam.geometry.curved_facets`), not the flat facets.
    crease_deg : float
        Faces whose normals differ by more than this meet at a crease (not rounded).
    frozen_translation : (3,) float or None
        Unit axis along which the small rigid correction does not translate (None: free).
        The pipeline sets the span axis for a nominal without a platform: its slide along
        the span is fixed by the taper only, confounded with the scanner offset (the root
        pose, :mod:`~blade_cam.reconstruction.root_pose`, fixes it).
    exact_turn : bool
        Turn the sections by the fitted angle exactly (rotation, not its linearisation;
        Gauss-Newton on the nonlinear remainder).
    sag_weight_mm : float
        With ``heights``: a match on a facet whose curved patch stands ``sag`` off it (a
        nose the facets do not resolve) weighs ``1 / (1 + (sag / sag_weight_mm)^2)``; 0:
        every match weighs 1.
    local_sections : bool
        Section modes in each section's own chord / thickness axes (read from the mesh,
        :mod:`~blade_cam.geometry.section_chords`), not the frame's fixed axes.
    seed : int
    """

    span_segments: int = 12
    iterations: int = 8
    final_iterations: int = 3
    points: int = 200000
    search_points: int = 40000
    roughness: float = 1e-2
    roughness_order: int = 3
    trim_sigma: float = 3.0
    min_trim_mm: float = 0.02
    max_distance_mm: float = 1.5
    converged_mm: float = 2e-3
    search_converged_mm: float = 1e-2
    same_faces_mm: float = 0.05
    deposit_margin_mm: float = 1.0
    edge_weight: float = 0.0
    chord_stretch: bool = False
    curved_facets: bool = False
    crease_deg: float = SECTION_SHAPE.crease_deg
    local_sections: bool = True
    sag_weight_mm: float = 0.0
    exact_turn: bool = True
    frozen_translation: tuple[float, float, float] | None = None
    seed: int = 0


@dataclass(frozen=True)
class _BasisScales:
    """Normalisations of the basis, taken from the rest mesh.

    With them the same basis can be evaluated at any point of the nominal surface.
    """

    span_top: float
    chord_scale: float
    centre: np.ndarray
    size: float
    chords: SectionChords | None = None

    @classmethod
    def of(
        cls,
        V: np.ndarray,
        frame: BladeFrame,
        F: np.ndarray | None = None,
        chords: SectionChords | None = None,
    ) -> _BasisScales:
        """Scales of the rest vertices ``V`` in ``frame``; with ``F`` the section chords."""
        if F is not None and chords is None:
            try:
                chords = section_chords(V, F, frame)
            except BladeCamInputError:  # no blade sections to read: the frame's own axes
                chords = None
        rel = V - np.asarray(frame.origin, dtype=np.float64)
        es = np.asarray(frame.span_axis, dtype=np.float64)
        ec = np.asarray(frame.chord_axis, dtype=np.float64)
        r = V - V.mean(axis=0)
        return cls(
            span_top=float((rel @ (es / np.linalg.norm(es))).max()),
            chord_scale=max(float(np.abs(rel @ (ec / np.linalg.norm(ec))).max()), 1e-9),
            centre=V.mean(axis=0),
            size=max(float(np.abs(r).max()), 1e-9),
            chords=chords,
        )


def _section_coordinates(
    V: np.ndarray, frame: BladeFrame, *, span_segments: int, scales: _BasisScales
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Span splines, scaled chord / thickness coordinates and the two section axes.

    Returns
    -------
    splines : (n, k) float
        Cubic B-splines along the span, zero with two derivatives at the root.
    c, t : (n,) float
        Chord and thickness coordinates over the chord scale (from the section's chord
        mid-point with ``scales.chords``, else from the frame origin).
    ec, et : (n, 3) float
        Unit chord and thickness axes at each point (its section's, or the frame's).
    """
    o = np.asarray(frame.origin, dtype=np.float64)
    es, ec, et = (
        np.asarray(getattr(frame, a), dtype=np.float64)
        for a in ("span_axis", "chord_axis", "thickness_axis")
    )
    es, ec, et = es / np.linalg.norm(es), ec / np.linalg.norm(ec), et / np.linalg.norm(et)
    splines = deformation_basis(
        V,
        origin=o,
        span_axis=es,
        chord_axis=ec,
        thickness_axis=et,
        span_segments=span_segments,
        section_degree=0,
        root_level=frame.root_level,
        span_top=scales.span_top,
        chord_scale=scales.chord_scale,
    )
    if scales.chords is None:
        rel = V - o
        c, t = rel @ ec / scales.chord_scale, rel @ et / scales.chord_scale
        return splines, c, t, np.broadcast_to(ec, V.shape), np.broadcast_to(et, V.shape)
    # each section's own chord line (its twist): a bow along the section's normal is a
    # bow, not a bow plus a chord stretch of the frame's fixed axes
    ecl, etl, ctr = scales.chords.axes_at(
        frame, ((V - o) @ es - frame.root_level) / frame.span_length_mm
    )
    rel = V - ctr
    c = np.einsum("kd,kd->k", rel, ecl) / scales.chord_scale
    t = np.einsum("kd,kd->k", rel, etl) / scales.chord_scale
    return splines, c, t, ecl, etl


def _mode_weights(
    c: np.ndarray, t: np.ndarray, along_c: np.ndarray, along_t: np.ndarray, stretch: bool = False
):
    """The section modes' components along a direction (k, 5), with ``stretch`` (k, 7).

    ``along_c``, ``along_t``: the direction's components on the chord and thickness axes
    (the unit vectors themselves for the displacement, a normal for point-to-plane rows).
    """
    c2 = c * c
    modes = [
        along_c,
        along_t,
        c * along_t - t * along_c,  # rotation about the span axis
        c2 * along_t,  # camber bow
        c2 * c * along_t,
    ]
    if stretch:  # chord stretch (see the module docstring)
        modes += [c * along_c, c2 * along_c]
    return np.column_stack(modes)


def _section_factors(
    V: np.ndarray,
    frame: BladeFrame,
    *,
    span_segments: int,
    scales: _BasisScales,
    stretch: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """The two factors of the section basis: span splines and in-plane modes.

    Returns
    -------
    splines : (n, k) float
        Cubic B-splines along the span, zero with two derivatives at the root.
    modes : (n, 3, 5) float
        Displacement modes of one section at each point (chord and thickness translation,
        rotation about the span axis, camber bow terms).
    """
    splines, c, t, ec, et = _section_coordinates(
        V, frame, span_segments=span_segments, scales=scales
    )
    one = np.ones(len(V))
    W_c = _mode_weights(c, t, one, np.zeros(len(V)), stretch)  # each mode's chord part
    W_t = _mode_weights(c, t, np.zeros(len(V)), one, stretch)  # and its thickness part
    modes = W_c[:, None, :] * ec[:, :, None] + W_t[:, None, :] * et[:, :, None]
    return splines, modes


def section_field_basis(
    V: np.ndarray,
    frame: BladeFrame,
    *,
    span_segments: int,
    scales: _BasisScales | None = None,
    stretch: bool = False,
) -> np.ndarray:
    """Displacement basis of section-rigid motion plus camber bow.

    Parameters
    ----------
    V : (n, 3) float
        Points of the nominal (frame of ``frame``): its vertices, or any surface points.
    frame : BladeFrame
        Blade frame (``origin``, axes, ``root_level``).
    span_segments : int
    scales : optional
        Normalisations from the rest mesh; default from ``V`` itself.

    Returns
    -------
    (n, 3, b) float
        Displacement of every point per unknown (``u = basis @ coef``); unknown
        ``5 * spline + mode``.
    """
    Bs, M = _section_factors(
        V,
        frame,
        span_segments=span_segments,
        scales=scales or _BasisScales.of(V, frame),
        stretch=stretch,
    )
    return (M[:, :, None, :] * Bs[:, None, :, None]).reshape(len(V), 3, -1)


def _rigid_basis(V: np.ndarray, scales: _BasisScales, frozen=None) -> np.ndarray:
    """Small rigid motion ``t + w x (v - centre)`` as (n, 3, 6); ``t`` normal to ``frozen``."""
    r = (V - scales.centre) / scales.size
    J = np.zeros((len(V), 3, 6))
    J[:, :, :3] = _free_translation(frozen)
    J[:, 0, 4], J[:, 0, 5] = r[:, 2], -r[:, 1]
    J[:, 1, 3], J[:, 1, 5] = -r[:, 2], r[:, 0]
    J[:, 2, 3], J[:, 2, 4] = r[:, 1], -r[:, 0]
    return J


def _free_translation(frozen) -> np.ndarray:
    """Projector of the rigid translation: the identity, or normal to the ``frozen`` axis."""
    if frozen is None:
        return np.eye(3)
    a = np.asarray(frozen, dtype=np.float64)
    a = a / np.linalg.norm(a)
    return np.eye(3) - np.outer(a, a)


def _normal_equations(
    q0: np.ndarray,
    normals: np.ndarray,
    rhs: np.ndarray,
    weights: np.ndarray | None,
    frame: BladeFrame,
    span_segments: int,
    scales: _BasisScales,
    chunk: int = 65536,
    stretch: bool = False,
    coords: tuple | None = None,
    frozen=None,
) -> tuple[np.ndarray, np.ndarray]:
    """``A^T A`` and ``A^T b`` of the point-to-plane rows ``[n . basis(q0), 1]``.

    A point's row is non-zero only on the (at most 4) cubic splines of its span segment,
    times the 5 section modes, plus the 6 rigid and the offset columns: 27 values. Points
    are grouped by their spline window and each group adds a 27 x 27 product to its block
    (6.6x fewer flops than the dense 91-column rows, which took 60 % of the pipeline).

    Parameters
    ----------
    q0 : (k, 3) float
        Nominal surface points of the matches.
    normals : (k, 3) float
    rhs : (k,) float
    weights : (k,) float or None
        Row weights.
    coords : tuple, optional
        ``_section_coordinates(q0, ...)`` when the caller has them.
    frozen : (3,) float, optional
        Axis along which the rigid correction does not translate.

    Returns
    -------
    AtA : (b + 7, b + 7) float
    Atb : (b + 7,) float
    """
    AtA = None
    Atb = None
    # One BLAS thread: OpenBLAS spins its second thread on these thin (k x 35) products
    # (measured for 16k x 35: 0.014 s of CPU with two threads, 0.001 s with one, 0.009 s
    # for einsum; the normal equations of 190k points took 0.28 s, now 0.06 s).
    with _one_blas_thread():
        for s in range(0, len(q0), chunk):
            sl = slice(s, s + chunk)
            w = None if weights is None else weights[sl]
            if coords is None:
                cs = _section_coordinates(q0[sl], frame, span_segments=span_segments, scales=scales)
            else:
                cs = tuple(x[sl] for x in coords)
            AtA, Atb = _add_rows(
                AtA, Atb, q0[sl], normals[sl], rhs[sl], w, scales, stretch, cs, frozen
            )
    return AtA, Atb


def _add_rows(AtA, Atb, q0, normals, rhs, weights, scales, stretch, coords, frozen=None):
    """Add one chunk of rows to ``AtA``, ``Atb`` (allocated on the first chunk)."""
    Bs, c, t, ec, et = coords
    nspl = Bs.shape[1]
    n_c, n_t = np.einsum("kd,kd->k", normals, ec), np.einsum("kd,kd->k", normals, et)
    nM = _mode_weights(c, t, n_c, n_t, stretch)  # n . modes, (k, 5|7)
    nmodes = nM.shape[1]
    nb = nspl * nmodes
    if AtA is None:
        AtA, Atb = np.zeros((nb + 7, nb + 7)), np.zeros(nb + 7)
    width = min(4, nspl)
    k = len(Bs)
    win = np.minimum(np.argmax(Bs != 0, axis=1), nspl - width)
    order = np.argsort(win, kind="stable")
    win = win[order]
    loc = Bs[order[:, None], win[:, None] + np.arange(width)]
    nM, nrm, b = nM[order], normals[order], rhs[order]
    if weights is not None:
        w = weights[order]
        nM, nrm, b = nM * w[:, None], nrm * w[:, None], b * w  # (loc unweighted)
    # subnormal products (points on edges) slow BLAS 50x: no factor below 1e-150
    loc[np.abs(loc) < 1e-150] = 0.0
    nM[np.abs(nM) < 1e-150] = 0.0
    A = np.empty((k, width * nmodes + 7))
    A[:, : width * nmodes] = (loc[:, :, None] * nM[:, None, :]).reshape(k, -1)
    r = (q0[order] - scales.centre) / scales.size
    # n . small rigid motion: [n, r x n] (the translation's column along a frozen axis is
    # zero: the existing 1e-12 ridge holds it)
    A[:, width * nmodes : width * nmodes + 3] = nrm @ _free_translation(frozen)
    A[:, width * nmodes + 3 : width * nmodes + 6] = np.cross(r, nrm)
    A[:, -1] = 1.0 if weights is None else w
    tail = nb + np.arange(7)
    starts = np.flatnonzero(np.r_[True, win[1:] != win[:-1]])
    for lo, hi in zip(starts, np.r_[starts[1:], k], strict=True):
        w0 = int(win[lo])
        Ag = A[lo:hi]
        cols = np.concatenate([np.arange(w0 * nmodes, (w0 + width) * nmodes), tail])
        AtA[np.ix_(cols, cols)] += Ag.T @ Ag
        Atb[cols] += Ag.T @ b[lo:hi]
    return AtA, Atb


def _rotation_remainder(coords, scales, angle_coef) -> np.ndarray:
    """Exact minus linearised section rotation at points, (k, 3).

    The rotation mode is the infinitesimal turn ``theta (c e_t - t e_c)``; a section turned
    by ``theta`` moves by ``R(theta) r - r``, which differs from it by about
    ``-theta^2 / 2 r``: left linear, an untwist of 3.7 degrees (the hard preset's) lengthens
    a 25 mm chord by 0.026 mm, and the rebuilt edges land outside the blade.

    Parameters
    ----------
    coords : tuple
        ``_section_coordinates`` of the (k) nominal points.
    angle_coef : (s,) float
        The rotation mode's span-spline coefficients.
    """
    Bs, c, t, ec, et = coords
    th = Bs @ angle_coef / scales.chord_scale
    cm, tm = c * scales.chord_scale, t * scales.chord_scale
    cs, sn = np.cos(th) - 1.0, np.sin(th) - th
    return (cm * cs - tm * sn)[:, None] * ec + (cm * sn + tm * cs)[:, None] * et


def _solve_step(
    V0, F, P, face, bary, nrm, used, frame, cfg, scales, R, height=None, sag=None, turn=None
):
    """One linear least-squares solve of the field on the current matches.

    The model at a scan point: its nominal surface point q0 (barycentric on the rest mesh)
    moved by the smooth field evaluated there, q0 + G(q0) c; point-to-plane:
    n . G(q0) c + delta = n . (p - q0). The field is evaluated at q0 itself, not
    interpolated from the vertices, so long triangles (CAD tessellations) do not flatten
    the deformation.

    Returns
    -------
    solution : (b + 7,) float
        Field and rigid coefficients, then the scanner offset.
    AtA, H : (b + 7, b + 7) float
        The data's normal matrix and the regularised system solved (``H solution = A^T b``).
    """
    fu, bu, nu, pu = face[used], bary[used], nrm[used], P[used]
    q0 = np.einsum("kc,kcd->kd", bu, V0[F[fu]])
    rhs = np.einsum("kd,kd->k", nu, pu - q0)
    coords = _section_coordinates(q0, frame, span_segments=cfg.span_segments, scales=scales)
    if turn is not None:  # the sections' turn, exact: its nonlinear part at the last solve
        rem = _rotation_remainder(coords, scales, turn)
        rhs = rhs - np.einsum("kd,kd->k", nu, rem)
    if height is not None:
        rhs = rhs - height[used]  # to the curved nominal, not its flat facets
    wgt = None
    if cfg.edge_weight > 0:
        ec = np.asarray(frame.chord_axis, dtype=np.float64)
        wgt = np.sqrt(1.0 + cfg.edge_weight * (nu @ (ec / np.linalg.norm(ec))) ** 2)
    if sag is not None:  # a facet that does not resolve the surface says little about it
        w_sag = 1.0 / np.sqrt(1.0 + (sag[fu] / cfg.sag_weight_mm) ** 2)
        wgt = w_sag if wgt is None else wgt * w_sag
    AtA, Atb = _normal_equations(
        q0,
        nu,
        rhs,
        wgt,
        frame,
        cfg.span_segments,
        scales,
        stretch=cfg.chord_stretch,
        coords=coords,
        frozen=cfg.frozen_translation,
    )
    lam = cfg.roughness * np.trace(AtA) / AtA.shape[0]
    H = AtA + lam * R + 1e-12 * lam * np.eye(len(AtA))
    return np.linalg.solve(H, Atb), AtA, H


def fit_section_field(
    nominal_V: np.ndarray,
    nominal_F: np.ndarray,
    points: np.ndarray,
    *,
    frame: BladeFrame,
    config: SectionFieldConfig | None = None,
    start: np.ndarray | None = None,
    anneal_from: int = 0,
    tolerance_mm: float | None = None,
    start_faces: np.ndarray | None = None,
    heights: np.ndarray | None = None,
    chords: SectionChords | None = None,
    start_turn: np.ndarray | None = None,
    vertex_sd: bool = False,
) -> tuple[np.ndarray, dict]:
    """Fit the section-rigid + camber field of the nominal to scan points (point-to-plane).

    Parameters
    ----------
    nominal_V : (n, 3) float
        Nominal vertices, same frame as ``points``.
    nominal_F : (m, 3) int
    points : (k, 3) float
        Scan points without the deposit (outliers are trimmed).
    frame : BladeFrame
    config : SectionFieldConfig, optional
    start : (n, 3) float, optional
        Model whose closest points start the fit (a previous fit); default the nominal.
    anneal_from : int
        Iteration at which the trimming annealing starts (a close ``start`` needs no wide
        first trimming).
    tolerance_mm : float, optional
        Convergence tolerance (largest vertex move of an iteration); default
        ``config.converged_mm``. At most ``config.iterations`` iterations either way.
    start_faces : (k,) int, optional
        Closest faces of ``points`` on ``start`` (from a query the caller made anyway):
        the first refresh re-projects onto them instead of searching the mesh again.
    heights : (m, 3) float, optional
        Curved-facet height coefficients of the nominal
        (:func:`~blade_cam.geometry.curved_facets.phong_height_coefficients`): the field
        moves the curved surface the facets approximate, so the facet sag of a coarse
        nominal is not read as deformation.
    chords : SectionChords, optional
        The nominal's section chords (``details["chords"]`` of an earlier fit of the same
        nominal); default read from the mesh.
    start_turn : (s,) float, optional
        The sections' turn of an earlier fit (``details["turn"]``): the first solve takes
        its nonlinear part at once.
    vertex_sd : bool
        Also return each vertex's standard deviation from the scan noise
        (:func:`_vertex_sd_per_noise`, ``details["vertex_sd_per_noise"]``).

    Returns
    -------
    vertices : (n, 3) float
        Deformed nominal.
    details : dict
        ``offset_mm`` (scanner offset along the normal), ``residual_history_mm``,
        ``used_points`` ((k,) bool: points used in the last iteration), ``iterations``
        (run), ``last_move_mm`` (largest vertex move of the last iteration), ``chords``,
        ``turn`` (the rotation mode's span coefficients), ``faces`` ((k,) int: the
        points' closest faces in the last matching, on the model before its last step),
        ``vertex_sd_per_noise`` ((n,) float per mm of noise, or None).
    """
    if start is not None and np.shape(start) != np.shape(nominal_V):
        raise BladeCamInputError(
            f"start: expected shape {np.shape(nominal_V)}, got {np.shape(start)}"
        )
    cfg = config or SectionFieldConfig()
    if cfg.iterations < 1 or cfg.span_segments < 1:
        raise BladeCamInputError("config: expected iterations >= 1 and span_segments >= 1")
    V0, F = as_mesh(nominal_V, nominal_F, name="nominal")
    P = as_points(points, name="points", min_count=100)
    scales = _BasisScales.of(V0, frame, F if cfg.local_sections else None, chords)
    # the field from its two factors (never the (n, 3, b) basis: 67 MB on 28.7k vertices)
    Bs, M = _section_factors(
        V0, frame, span_segments=cfg.span_segments, scales=scales, stretch=cfg.chord_stretch
    )
    J = _rigid_basis(V0, scales, cfg.frozen_translation)
    coords0 = _section_coordinates(V0, frame, span_segments=cfg.span_segments, scales=scales)
    nspl, nmodes = Bs.shape[1], M.shape[2]
    nb_field = nspl * nmodes

    def field(sol: np.ndarray) -> np.ndarray:
        C = sol[:nb_field].reshape(nspl, nmodes)
        X = V0 + np.einsum("ndj,nj->nd", M, Bs @ C) + J @ sol[nb_field : nb_field + 6]
        if cfg.exact_turn:
            X += _rotation_remainder(coords0, scales, C[:, 2])
        return X

    D2 = np.diff(np.eye(nspl), n=cfg.roughness_order, axis=0)
    R = np.zeros((nb_field + 7, nb_field + 7))
    R[:nb_field, :nb_field] = np.kron(D2.T @ D2, np.eye(nmodes))
    X = V0.copy() if start is None else np.asarray(start, dtype=np.float64)
    sag = None
    if heights is not None and cfg.sag_weight_mm > 0:
        sag = facet_sag(heights)
    if start_faces is not None and start is None:
        raise BladeCamInputError("start_faces: given without start")

    turn = None if start_turn is None else np.asarray(start_turn, dtype=np.float64)
    system: list = []  # the last solve's (AtA, H): the coefficients' covariance

    def step(m: Matches, _X: np.ndarray, _offset: float) -> tuple[np.ndarray, float]:
        nonlocal turn
        h = m.height if cfg.curved_facets else None
        args = (V0, F, P, m.face, m.barycentric, m.normal, m.used, frame, cfg, scales, R, h, sag)
        sol, AtA, H = _solve_step(*args, turn)
        if cfg.exact_turn and turn is None:  # first solve linear: once more with its turn
            sol, AtA, H = _solve_step(*args, sol[:nb_field].reshape(nspl, nmodes)[:, 2])
        system[:] = [AtA, H]
        if cfg.exact_turn:
            turn = sol[:nb_field].reshape(nspl, nmodes)[:, 2]
        return field(sol), float(sol[-1])

    loop = TrimmedFitConfig(
        iterations=cfg.iterations,
        max_distance_mm=cfg.max_distance_mm,
        trim_sigma=cfg.trim_sigma,
        min_trim_mm=cfg.min_trim_mm,
        converged_mm=cfg.converged_mm if tolerance_mm is None else float(tolerance_mm),
        same_faces_mm=cfg.same_faces_mm,
    )
    with _one_blas_thread():
        fit = trimmed_fit(
            X,
            F,
            P,
            step,
            config=loop,
            stage=lambda it: it + anneal_from,
            start_faces=start_faces,
            heights=heights if cfg.curved_facets else None,
        )
    sd = None
    if vertex_sd and system:
        sd = _vertex_sd_per_noise(Bs, M, J, *system)
    return fit.vertices, {
        "vertex_sd_per_noise": sd,
        "offset_mm": fit.offset_mm,
        "residual_history_mm": list(fit.residual_history_mm),
        "used_points": fit.matches.used,
        "iterations": fit.iterations,
        "last_move_mm": fit.last_move_mm,
        "chords": scales.chords,
        "turn": turn,
        "faces": fit.matches.face,
    }


def _vertex_sd_per_noise(
    Bs: np.ndarray, M: np.ndarray, J: np.ndarray, AtA: np.ndarray, H: np.ndarray
) -> np.ndarray:
    """Each vertex's position standard deviation per unit scan noise (linearised).

    The field's coefficients ``x = H^-1 A^T b`` of the last solve: with independent noise of
    standard deviation 1 along the normal of every used point their covariance is
    ``H^-1 A^T A H^-1`` (the roughness biases the estimate, it does not add variance). A
    vertex moves by ``G x`` (span splines times section modes, plus the rigid part), so
    its variance is ``trace(G C G^T)``: the RMS of the three components' errors. This is
    the noise's share only (the trimming's, matching's and any correlated noise are not in
    it): where the field extrapolates (a rebuilt tip) it grows with the distance from the
    scanned span and with how little of the data holds the top sections' modes.

    Parameters
    ----------
    Bs : (n, k) float
        Span splines at the vertices.
    M : (n, 3, p) float
        Section modes at the vertices.
    J : (n, 3, 6) float
        Rigid basis at the vertices.
    AtA, H : (b + 7, b + 7) float
        Normal matrix and regularised system of the last solve (``b = k p``).

    Returns
    -------
    (n,) float
        Standard deviation (mm per mm of noise).
    """
    nspl, nmodes = Bs.shape[1], M.shape[2]
    nb = nspl * nmodes
    Hi = np.linalg.inv(H)
    C = Hi @ AtA @ Hi
    C = 0.5 * (C + C.T)
    # a vertex sees at most 4 splines (its span window) x the modes + the rigid columns:
    # each window's block of C only (7x fewer flops than the dense rows: 214k vertices
    # took 1.4 s CPU dense)
    width = min(4, nspl)
    win = np.minimum(np.argmax(Bs != 0, axis=1), nspl - width)
    out = np.empty(len(Bs))
    for w0 in np.unique(win):
        idx = np.flatnonzero(win == w0)
        cols = np.r_[np.arange(w0 * nmodes, (w0 + width) * nmodes), nb + np.arange(6)]
        w, U = np.linalg.eigh(C[np.ix_(cols, cols)])
        L = U * np.sqrt(np.maximum(w, 0.0))  # the block = L L^T
        for s in range(0, len(idx), 16384):
            v = idx[s : s + 16384]
            loc = Bs[v, w0 : w0 + width]
            G = (M[v, :, None, :] * loc[:, None, :, None]).reshape(len(v), 3, width * nmodes)
            GL = np.concatenate([G, J[v]], axis=2) @ L
            out[v] = np.sqrt(np.einsum("ndb,ndb->n", GL, GL))
    return out
