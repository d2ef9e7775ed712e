"""Refinement: a least-squares fit of the whole nominal mesh to the scan (noise averaging).

The paper's Eq. 9 pins each undamaged vertex to a blend of three raw scan points, so the
reconstruction error can never fall below the scan noise. This step instead solves, for the
deformed vertices ``X`` of the nominal mesh (``V`` the nominal),

    min_{X, delta}  sum_j w_j (n_j . (B_j X - p_j) + delta)^2          point-to-plane data
                  + lam * sum_ij w_ij ||(x_i - x_j) - R_ij (v_i - v_j)||^2   ARAP to nominal
                  + mu * sum_i (s . (x_i - v_i))^2                   no span-wise sliding

where ``B_j`` holds the barycentric weights of scan point ``p_j`` in its closest triangle of
the current ``X``, ``n_j`` that triangle's normal, ``w_j`` a trimmed robust weight and
``delta`` one global scanner offset along the normal (a biased noise mean pushes both flanks
outwards; fitted as an offset it is not taken for extra thickness). Every vertex averages the
many scan points around it, so zero-mean noise averages out, and the unsupported (damaged)
tip follows the ARAP continuation of the fitted surface. Closest points are refreshed a few
times (one factorisation of the ``3n x 3n`` SPD matrix each, registration's ``factor_spd``);
the ARAP local/global iterations in between reuse the factorisation.

:func:`refine_field` (the default of ``method="refined"``) fits instead a smooth deformation
*field* of the nominal, ``u(v) = Phi(v) C`` (cubic B-splines along the span, zero on the
platform, times polynomials in the section's chord/thickness coordinates) plus a small rigid
correction and the scanner offset: a few hundred unknowns from tens of thousands of points.
A vertex-wise ARAP prior resists the shear of a growing bend or untwist and lets the mesh
slide along the flanks; the field represents them exactly and continues them into the
damaged tip, where ARAP would freeze the last rotation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import face_normals
from blade_cam.io.validation import as_mesh, as_points
from blade_cam.registration.arap import ArapSolver
from blade_cam.registration.nonrigid_icp import factor_spd


@dataclass(frozen=True)
class RefinementConfig:
    """Options of :func:`refine`.

    Attributes
    ----------
    iterations : int
        Outer iterations: closest points, trimming, one factorisation each.
    inner_iterations : int
        ARAP local/global iterations per outer iteration (same factorisation).
    smoothness : float
        ARAP weight relative to the mean number of scan points per vertex.
    span_weight : float
        Weight (relative to the mean number of points per vertex) of the prior against
        span-wise displacement. The flanks are nearly developable along the span, so the
        scan hardly fixes span-wise sliding; blade sections deform in their own plane
        (untwist, bending, camber), so sliding is held near zero. 0 disables it.
    trim_sigma : float
        Points whose residual exceeds this many robust standard deviations get weight 0.
    min_trim_mm : float
        Floor of the trimming distance (mm).
    max_distance_mm : float
        Points farther than this from the current surface are ignored (mm); also the
        first iteration's trimming distance, shrunk by 0.35 per iteration.
    estimate_offset : bool
        Fit one global scanner offset along the surface normal (a biased noise mean, e.g.
        Su et al.'s 0.02 mm) together with the vertices, so that it is not taken for a
        change of thickness.
    """

    iterations: int = 6
    inner_iterations: int = 8
    smoothness: float = 0.2
    span_weight: float = 0.5
    trim_sigma: float = 3.0
    min_trim_mm: float = 0.02
    max_distance_mm: float = 0.5
    estimate_offset: bool = True


@dataclass(frozen=True)
class RefinementResult:
    """Result of :func:`refine`.

    Attributes
    ----------
    vertices : (n, 3) float
        Refined vertices (same topology as the input).
    residual_history : (k,) float
        Median absolute point-to-plane residual of the used points before each iteration
        and at the end (mm).
    used_points : (p,) bool
        Scan points used in the last iteration.
    residuals : (p,) float
        Signed point-to-plane residual of every scan point to the final surface (mm).
    offset_mm : float
        Estimated scanner offset along the outward normal (0 if not estimated).
    support : (n,) int
        Used scan points whose closest triangle touches each vertex.
    """

    vertices: np.ndarray
    residual_history: np.ndarray
    used_points: np.ndarray
    residuals: np.ndarray
    offset_mm: float = 0.0
    support: np.ndarray | None = None


def face_neighbourhoods(F: np.ndarray, n: int, *, width: int = 16) -> np.ndarray:
    """Faces sharing a vertex with each face (padded with the face itself).

    Parameters
    ----------
    F : (m, 3) int
    n : int
        Number of vertices.
    width : int
        Columns kept per face.

    Returns
    -------
    (m, w) int64
        Candidate faces for a local closest-point update; column 0 is the face itself.
    """
    m = len(F)
    inc = sp.csr_matrix((np.ones(3 * m), (F.ravel(), np.repeat(np.arange(m), 3))), shape=(n, m))
    A = (inc.T @ inc).tocsr()
    A.setdiag(0)
    A.eliminate_zeros()
    counts = np.diff(A.indptr)
    w = int(min(width, counts.max() + 1 if m else 1))
    out = np.repeat(np.arange(m, dtype=np.int64)[:, None], w, axis=1)
    row = np.repeat(np.arange(m), counts)
    pos = np.arange(len(A.indices)) - np.repeat(A.indptr[:-1], counts) + 1
    keep = pos < w
    out[row[keep], pos[keep]] = A.indices[keep]
    return out


def _fitted_result(
    X: np.ndarray,
    F: np.ndarray,
    P: np.ndarray,
    face: np.ndarray,
    used: np.ndarray,
    offset: float,
    history: list[float],
) -> RefinementResult:
    """The result of a fit: final point-to-plane residuals on the fitted model ``X``.

    The closest points are exact (as in :func:`trimmed_matches`), seeded by the last
    iteration's faces.
    """
    q = MeshQuery(X, F).closest(P, hint_faces=face)
    nrm = face_normals(X, F)[q.face]
    r = np.einsum("kd,kd->k", nrm, P - q.points)
    history.append(float(np.median(np.abs(r[used] - offset))))
    return RefinementResult(
        vertices=X,
        residual_history=np.asarray(history),
        used_points=used,
        residuals=r,
        offset_mm=float(offset),
        support=np.bincount(F[q.face[used]].ravel(), minlength=len(X)),
    )


def trimmed_matches(
    X: np.ndarray,
    F: np.ndarray,
    P: np.ndarray,
    face: np.ndarray | None,
    *,
    iteration: int,
    max_distance_mm: float,
    trim_sigma: float,
    min_trim_mm: float,
    offset: float,
    min_points: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Closest points of the scan on the current model, with annealed robust trimming.

    Exact closest points on the whole mesh (libigl's AABB tree; the previous faces seed
    the NumPy fallback). Points farther than ``max_distance_mm`` are ignored;
    the others are kept when their point-to-plane residual is within ``trim`` of the
    median, ``trim = max(trim_sigma · robust sigma, min_trim_mm, max_distance_mm ·
    0.35^iteration)`` — wide while the model is still far (a start at the nominal is up to
    the deformation away), down to ``trim_sigma`` robust sigmas.

    Parameters
    ----------
    X : (n, 3) float
        Current model.
    F : (m, 3) int
    P : (k, 3) float
        Scan points.
    face : (k,) int or None
        Previous closest faces (a hint only; the answer is exact either way).
    iteration : int
        Outer iteration (anneals the trimming).
    max_distance_mm, trim_sigma, min_trim_mm : float
    offset : float
        Current scanner offset (reported residual is ``|r + offset|``).
    min_points : int
        Fewest points within ``max_distance_mm`` accepted.

    Returns
    -------
    face : (k,) int
    barycentric : (k, 3) float
    normal : (k, 3) float
        Normals of the closest faces.
    used : (k,) bool
        Points kept.
    median_residual_mm : float
        Median absolute residual of the kept points.
    """
    q = MeshQuery(X, F).closest(P, hint_faces=face)
    cpts, dist, face, bary = q.points, q.distance, q.face, q.barycentric
    nrm = face_normals(X, F)[face]
    r = np.einsum("kd,kd->k", nrm, cpts - P)
    near = dist <= max_distance_mm
    if near.sum() < min_points:
        raise BladeCamInputError(
            f"points: no scan point within max_distance_mm = {max_distance_mm} mm of the "
            f"model to fit ({int(near.sum())} found, at least {min_points} needed)"
        )
    med = np.median(r[near])
    sigma = 1.4826 * np.median(np.abs(r[near] - med))
    trim = max(trim_sigma * sigma, min_trim_mm, max_distance_mm * 0.35**iteration)
    used = near & (np.abs(r - med) <= trim)
    return face, bary, nrm, used, float(np.median(np.abs(r[used] + offset)))


def refine(
    rest_V: np.ndarray,
    F: np.ndarray,
    initial_V: np.ndarray,
    points: np.ndarray,
    *,
    span_axis: np.ndarray | None = None,
    config: RefinementConfig | None = None,
    point_weights: np.ndarray | None = None,
) -> RefinementResult:
    """Fit the nominal mesh to scan points by point-to-plane least squares with ARAP.

    Parameters
    ----------
    rest_V : (n, 3) float
        Nominal (rest) vertices, same frame as ``points``.
    F : (m, 3) int
        Faces.
    initial_V : (n, 3) float
        Starting deformed vertices (e.g. the stitched model).
    points : (k, 3) float
        Scan points to fit (undamaged, segmented).
    span_axis : (3,) float, optional
        Span axis of the blade, for the span-wise sliding prior (``config.span_weight``).
    config : RefinementConfig, optional
    point_weights : (k,) float, optional
        Prior weight per point (default 1).

    Returns
    -------
    RefinementResult

    Raises
    ------
    BladeCamInputError
        Shapes that do not agree, bad options, no scan point near the mesh.
    """
    cfg = config or RefinementConfig()
    if cfg.iterations < 1 or cfg.inner_iterations < 1:
        raise BladeCamInputError(
            f"config.iterations, config.inner_iterations: expected >= 1, got "
            f"{cfg.iterations}, {cfg.inner_iterations}"
        )
    if not cfg.smoothness > 0:
        raise BladeCamInputError(f"config.smoothness: expected > 0, got {cfg.smoothness}")
    V0, F = as_mesh(rest_V, F, name="rest")
    X = as_points(initial_V, name="initial_V").copy()
    if X.shape != V0.shape:
        raise BladeCamInputError(f"initial_V: expected shape {V0.shape}, got {X.shape}")
    P = as_points(points, name="points", min_count=3)
    n, k = len(V0), len(P)
    prior = np.ones(k) if point_weights is None else np.asarray(point_weights, dtype=float)
    if prior.shape != (k,):
        raise BladeCamInputError(f"point_weights: expected ({k},) weights, got {prior.shape}")
    solver = ArapSolver(V0, faces=F)
    E, we = solver.edges, solver.weights
    # Directed pairs for the ARAP right-hand side b_i = sum_j w_ij/2 (R_i + R_j)(v_i - v_j).
    ei = np.concatenate([E[:, 0], E[:, 1]])
    ej = np.concatenate([E[:, 1], E[:, 0]])
    ew = np.concatenate([we, we])
    rest_e = V0[ei] - V0[ej]
    I3 = sp.identity(3, format="csr")
    density = k / n
    lam = cfg.smoothness * density
    H_smooth = lam * sp.kron(solver.laplacian, I3, format="csr")
    rhs_prior = np.zeros(3 * n)
    # Global unknowns g (Schur complement): the scanner offset along the normal, and an
    # affine span-wise displacement a0 + a . v that the span prior leaves free (it absorbs
    # what the rigid alignment got wrong along the span).
    B_prior = np.zeros((3 * n, 0))
    C_prior = np.zeros((0, 0))
    e_prior = np.zeros(0)
    if span_axis is not None and cfg.span_weight > 0:
        sa = np.asarray(span_axis, dtype=np.float64)
        sa = sa / np.linalg.norm(sa)
        S = np.outer(sa, sa)
        mu = cfg.span_weight * density
        H_smooth = H_smooth + mu * sp.kron(sp.identity(n), S, format="csr")
        rhs_prior = mu * (V0 @ S).ravel()
        centre = V0.mean(axis=0)
        scale = max(float(np.abs(V0 - centre).max()), 1e-9)
        phi = np.column_stack([np.ones(n), (V0 - centre) / scale])  # (n, 4)
        B_prior = -mu * (phi[:, None, :] * sa[None, :, None]).reshape(3 * n, 4)
        C_prior = mu * phi.T @ phi
        e_prior = -mu * phi.T @ (V0 @ sa)
    H_smooth = H_smooth + 1e-9 * lam * sp.identity(3 * n, format="csr")
    history: list[float] = []
    used = np.zeros(k, dtype=bool)
    face = None
    offset = 0.0
    for it in range(cfg.iterations):
        face, bary, nrm, used, residual = trimmed_matches(
            X,
            F,
            P,
            face,
            iteration=it,
            max_distance_mm=cfg.max_distance_mm,
            trim_sigma=cfg.trim_sigma,
            min_trim_mm=cfg.min_trim_mm,
            offset=offset,
            min_points=3,
        )
        history.append(residual)
        w = prior[used]
        fu, bu, nu, pu = face[used], bary[used], nrm[used], P[used]
        # Data rows: D[j, 3 v + d] = b_jv n_jd (point-to-plane).
        rows = np.repeat(np.arange(len(fu)), 9)
        cols = (3 * F[fu][:, :, None] + np.arange(3)[None, None, :]).reshape(-1)
        vals = (bu[:, :, None] * nu[:, None, :]).reshape(-1)
        D = sp.csr_matrix((vals, (rows, cols)), shape=(len(fu), 3 * n))
        dvec = np.einsum("kd,kd->k", nu, pu)
        Dw = sp.csr_matrix(D.multiply(w[:, None]))
        solve = factor_spd((Dw.T @ D).tocsr() + H_smooth)
        rhs_data = Dw.T @ dvec + rhs_prior
        B, C, e = B_prior, C_prior, e_prior
        if cfg.estimate_offset:
            a = np.asarray(Dw.T @ np.ones(len(fu))).ravel()
            B = np.column_stack([a, B])
            C = np.block(
                [[np.array([[w.sum()]]), np.zeros((1, len(e)))], [np.zeros((len(e), 1)), C]]
            )
            e = np.concatenate([[float(w @ dvec)], e])
        Y = solve(B) if B.shape[1] else None
        schur = C - B.T @ Y if Y is not None else None
        # The matrix does not depend on the rotations: ARAP local/global iterations reuse it.
        for _ in range(cfg.inner_iterations):
            R = solver.rotations(X)
            Re = 0.5 * np.einsum("eab,eb->ea", R[ei] + R[ej], rest_e) * ew[:, None]
            b = np.zeros((n, 3))
            np.add.at(b, ei, Re)
            y = solve(rhs_data + lam * b.ravel())
            if Y is not None:
                g = np.linalg.solve(schur, e - B.T @ y)
                y = y - Y @ g
                if cfg.estimate_offset:
                    offset = float(g[0])
            X = y.reshape(n, 3)
    return _fitted_result(X, F, P, face, used, offset, history)


@dataclass(frozen=True)
class FieldFitConfig:
    """Options of :func:`refine_field`.

    Attributes
    ----------
    span_segments : int
        Cubic B-spline segments along the span.
    section_degree : int
        Total degree of the polynomial in the chord/thickness coordinates.
    iterations : int
        Closest-point refreshes.
    roughness : float
        Weight of the second differences of the B-spline coefficients along the span,
        relative to the data weight per coefficient (keeps segments without data smooth).
    span_displacement : bool
        Let the field move vertices along the span (False: span-wise motion is affine,
        which absorbs the rigid alignment's residual error; blade sections deform in their
        own plane and the flanks hardly fix span-wise sliding).
    thickness_ridge : float
        Ridge weight (relative to ``roughness``) on the section terms of degree >= 2 that
        vary through the thickness.
    root_anchored : bool
        The field vanishes on the platform (the root is not deformed) and a rigid motion
        (6 unknowns) absorbs what the rigid alignment got wrong; otherwise the field
        spans the whole part and the span-wise motion is affine.
    trim_sigma, min_trim_mm, max_distance_mm, estimate_offset
        As in :class:`RefinementConfig`.
    """

    span_segments: int = 8
    section_degree: int = 3
    iterations: int = 4
    roughness: float = 1e-3
    span_displacement: bool = False
    root_anchored: bool = True
    thickness_ridge: float = 1000.0
    trim_sigma: float = 3.0
    min_trim_mm: float = 0.02
    max_distance_mm: float = 0.6
    estimate_offset: bool = True


def _bspline_basis(u: np.ndarray, segments: int) -> np.ndarray:
    """Uniform cubic B-spline basis on [0, 1] with ``segments`` spans, (k, segments + 3)."""
    x = np.clip(u, 0.0, 1.0) * segments
    i = np.minimum(np.floor(x).astype(np.int64), segments - 1)
    t = x - i
    w = np.stack(
        [
            (1 - t) ** 3 / 6,
            (3 * t**3 - 6 * t**2 + 4) / 6,
            (-3 * t**3 + 3 * t**2 + 3 * t + 1) / 6,
            t**3 / 6,
        ],
        axis=1,
    )
    out = np.zeros((len(u), segments + 3))
    rows = np.arange(len(u))
    for k in range(4):
        out[rows, i + k] = w[:, k]
    # Linear continuation outside [0, 1] keeps the field smooth beyond the data.
    return out


def deformation_basis(
    V: np.ndarray,
    *,
    origin: np.ndarray,
    span_axis: np.ndarray,
    chord_axis: np.ndarray,
    thickness_axis: np.ndarray,
    span_segments: int,
    section_degree: int,
    root_level: float | None = None,
    span_top: float | None = None,
    chord_scale: float | None = None,
) -> np.ndarray:
    """Smooth deformation basis: B-splines along the span times section polynomials.

    Parameters
    ----------
    V : (n, 3) float
        Rest positions.
    origin, span_axis, chord_axis, thickness_axis : (3,) float
        Blade frame.
    span_segments, section_degree : int
        See :class:`FieldFitConfig`.
    root_level : float, optional
        Span coordinate (from ``origin``) of the blade root: the splines start there with
        zero value, slope and curvature (the three splines that do not vanish at the root
        are dropped), so the field is exactly zero on the platform.
    span_top, chord_scale : float, optional
        Span coordinate of the tip and the chord normalisation; default from ``V`` itself.
        Pass those of the rest mesh to evaluate the same basis at other points.

    Returns
    -------
    (n, b) float
        Basis functions at the points (the displacement is ``basis @ C``, ``C`` (b, 3)).
    """
    rel = V - origin
    s, c, t = rel @ span_axis, rel @ chord_axis, rel @ thickness_axis
    lo, hi = float(s.min()), float(s.max()) if span_top is None else float(span_top)
    if root_level is not None:
        lo = float(root_level)
    bs = _bspline_basis((s - lo) / max(hi - lo, 1e-9), span_segments)
    if root_level is not None:
        bs = bs[:, 3:]
    sc = max(float(np.abs(c).max()), 1e-9) if chord_scale is None else float(chord_scale)
    ct = np.column_stack([c / sc, t / sc])
    poly = [np.ones(len(V))]
    for d in range(1, section_degree + 1):
        for a in range(d + 1):
            poly.append(ct[:, 0] ** (d - a) * ct[:, 1] ** a)
    P = np.column_stack(poly)
    return (bs[:, :, None] * P[:, None, :]).reshape(len(V), -1)


def refine_field(
    rest_V: np.ndarray,
    F: np.ndarray,
    points: np.ndarray,
    *,
    frame,
    config: FieldFitConfig | None = None,
) -> RefinementResult:
    """Fit a smooth deformation field of the nominal to scan points (point-to-plane).

    The displacement of every vertex is ``u(v) = Phi(v) C``: cubic B-splines along the span
    times a polynomial in the section's chord/thickness coordinates (bending, untwist and
    camber change are such fields). ``C`` and one scanner offset along the normal are the
    least-squares solution of the point-to-plane equations of all scan points (hundreds of
    points per coefficient: the noise averages out), refreshed with the closest points a
    few times; regions without data (the damaged tip) continue the field smoothly.

    Parameters
    ----------
    rest_V : (n, 3) float
        Nominal vertices (frame of ``points``).
    F : (m, 3) int
        Faces.
    points : (k, 3) float
        Scan points (deposit excluded).
    frame : BladeFrame
        Blade frame of the nominal (``origin``, ``span_axis``, ``chord_axis``,
        ``thickness_axis``).
    config : FieldFitConfig, optional

    Returns
    -------
    RefinementResult
    """
    cfg = config or FieldFitConfig()
    if cfg.iterations < 1 or cfg.span_segments < 1 or cfg.section_degree < 0:
        raise BladeCamInputError(
            "config: expected iterations >= 1, span_segments >= 1, section_degree >= 0"
        )
    V0, F = as_mesh(rest_V, F, name="rest")
    P = as_points(points, name="points", min_count=3)
    n, k = len(V0), len(P)
    axes = [
        np.asarray(getattr(frame, a), dtype=np.float64)
        for a in ("span_axis", "chord_axis", "thickness_axis")
    ]
    axes = [a / np.linalg.norm(a) for a in axes]
    root = getattr(frame, "root_level", None) if cfg.root_anchored else None
    Phi = deformation_basis(
        V0,
        origin=np.asarray(frame.origin, dtype=np.float64),
        span_axis=axes[0],
        chord_axis=axes[1],
        thickness_axis=axes[2],
        span_segments=cfg.span_segments,
        section_degree=cfg.section_degree,
        root_level=root,
    )
    nb = Phi.shape[1]
    # Unknown directions: chord/thickness always; span either full or affine only.
    span = axes[0]
    in_plane = [axes[1], axes[2]]
    rel = V0 - V0.mean(axis=0)
    scale = max(float(np.abs(rel).max()), 1e-9)
    affine = np.column_stack([np.ones(n), rel / scale])
    blocks = [(Phi, in_plane[0]), (Phi, in_plane[1])]
    if cfg.span_displacement:
        blocks.append((Phi, span))
    elif root is None:
        blocks.append((affine, span))
    rigid_cols = None
    if root is not None:
        # Small rigid motion t + w x (v - c): u = J g with J (n, 3, 6).
        J = np.zeros((n, 3, 6))
        J[:, :, :3] = np.eye(3)
        r_ = rel / scale
        J[:, 0, 4], J[:, 0, 5] = r_[:, 2], -r_[:, 1]
        J[:, 1, 3], J[:, 1, 5] = -r_[:, 2], r_[:, 0]
        J[:, 2, 3], J[:, 2, 4] = r_[:, 1], -r_[:, 0]
        rigid_cols = J
    # Roughness (second differences of the spline coefficients along the span).
    nspl = cfg.span_segments + 3 - (3 if root is not None else 0)
    npoly = nb // nspl
    D2 = np.diff(np.eye(nspl), n=2, axis=0)
    # Section terms of degree >= 2 that vary through the thickness (c t, t^2, ...): a thin
    # blade's displacement varies across its thickness only by the section's rotation.
    t_high = np.array(
        [0.0]
        + [
            1.0 if (a >= 1 and d >= 2) else 0.0
            for d in range(1, cfg.section_degree + 1)
            for a in range(d + 1)
        ]
    )
    R1 = np.kron(D2, np.eye(npoly))
    X = V0.copy()
    face = None
    offset = 0.0
    used = np.zeros(k, dtype=bool)
    history: list[float] = []
    for it in range(cfg.iterations):
        face, bary, nrm, used, residual = trimmed_matches(
            X,
            F,
            P,
            face,
            iteration=it,
            max_distance_mm=cfg.max_distance_mm,
            trim_sigma=cfg.trim_sigma,
            min_trim_mm=cfg.min_trim_mm,
            offset=offset,
            min_points=3,
        )
        history.append(residual)
        fu, bu, nu, pu = face[used], bary[used], nrm[used], P[used]
        # n_j . (B_j V0 + sum_blocks (B_j basis) c * dir) + delta = n_j . p_j
        cols = []
        cache: dict[int, np.ndarray] = {}
        for basis, direction in blocks:
            if id(basis) not in cache:
                cache[id(basis)] = np.einsum("kc,kcb->kb", bu, basis[F[fu]])
            cols.append(cache[id(basis)] * (nu @ direction)[:, None])
        if rigid_cols is not None:
            Jb = np.einsum("kc,kcdg->kdg", bu, rigid_cols[F[fu]])
            cols.append(np.einsum("kd,kdg->kg", nu, Jb))
        if cfg.estimate_offset:
            cols.append(np.ones((len(fu), 1)))
        A = np.hstack(cols)
        rhs = np.einsum("kd,kd->k", nu, pu - np.einsum("kc,kcd->kd", bu, V0[F[fu]]))
        AtA = A.T @ A
        Atb = A.T @ rhs
        lam = cfg.roughness * np.trace(AtA) / max(AtA.shape[0], 1)
        nfull = [b.shape[1] for b, _ in blocks]
        start = 0
        for size, (basis, _) in zip(nfull, blocks, strict=True):
            if basis is Phi:
                sl = slice(start, start + size)
                AtA[sl, sl] += lam * (R1.T @ R1) + 1e-9 * lam * np.eye(size)
                if cfg.thickness_ridge > 0:
                    AtA[sl, sl] += cfg.thickness_ridge * lam * np.diag(np.tile(t_high, nspl))
            start += size
        sol = np.linalg.lstsq(AtA, Atb, rcond=None)[0]
        if cfg.estimate_offset:
            offset = float(sol[-1])
        disp = np.zeros((n, 3))
        start = 0
        for size, (basis, direction) in zip(nfull, blocks, strict=True):
            disp += (basis @ sol[start : start + size])[:, None] * direction[None, :]
            start += size
        if rigid_cols is not None:
            disp += np.einsum("ndg,g->nd", rigid_cols, sol[start : start + 6])
        X = V0 + disp
    return _fitted_result(X, F, P, face, used, offset, history)
