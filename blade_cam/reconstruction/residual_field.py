"""Local residual deformation: a thin-plate field on the nominal surface, thickness kept.

The section field (:mod:`~blade_cam.reconstruction.section_field`) carries the global
motion of the blade (bending, untwist, camber). What it cannot represent — a plate dent of
a few millimetres, a curled edge corner, higher span modes — is left in the point-to-plane
residuals. This module fits that residual as a displacement ``u_i = w_i d_i`` of the
current model ``X`` along the blade's local plate normal ``d`` (the direction across the
thickness, the same on both faces; the motion a thin plate makes — dents, curl, flap and
torsion modes — and, at the edges, tangential to the surface, so the edges follow the
flanks):

    min_{w, delta}  sum_j (n_j . B_j (w d) + delta - r_j)^2              data (trimmed)
                  + sum_i lam_i ((L w)_i)^2 / m_i                      thin plate (Δ²)
                  + kappa sum_P (sum_(i, i') in P n_i . (u_i - u_i'))^2 / |P|  thickness kept
                  + f kappa sum_(i, i') (n_i . (u_i - u_i'))^2

A scalar field (one unknown per vertex, not three): its factorisation costs about a tenth
of a vector field's (measured 6.9 s against 78 s wall for 35k vertices on the loaded
machine), and the residual of a thin blade is along its plate normal.

``r_j = n_j . (p_j - q_j)`` the residual of scan point ``p_j`` at its closest point ``q_j``
(barycentric ``B_j``) on ``X``, ``delta`` the scanner offset (joined to the section field's),
``L`` the cotangent Laplacian of the nominal corrected to vanish on linear fields where
the surface folds (:func:`linear_precision_laplacian`: a plate's tilt costs nothing at the
noses and the tip cap either) and ``m`` its Voronoi areas, ``(i, i')`` a vertex
and the point of the opposite face across the blade, along the plate direction ``d`` (so a
plate motion ``w d`` changes no pair's thickness, whatever the faces' wedge or camber),
``P`` patches of a few edge lengths and ``f`` small (:func:`thickness_penalty`: a pair's
linear interpolation across misses part of a feature the mesh barely resolves, and a strong
penalty on every pair would smooth it away).

Choice of the smoothness from the data. With point density ``rho`` (points / mm²) and noise
``sigma`` (the scanner's, with the facets' own sag, ``kappa |e|^2 / 8`` of the Phong
patches of :mod:`~blade_cam.geometry.curved_facets` (creases stay flat), added in
quadrature: the misfit of a flat facet to the curved surface a scan samples, which no field
of the vertices can resolve; it smooths the tight LE/TE noses of a coarse nominal), the
thin-plate smoother with weight ``lam`` has the cut-off length ``l = (lam / rho)^(1/4)`` and
leaves a noise of standard deviation ``sigma / (4 l sqrt(rho))`` in the field (its transfer
function ``1 / (1 + (l k)^4)`` integrated over the plane). The weight is set per vertex so
that this residual noise equals a local target ``tau_i``:
``lam_i = sigma^4 / (256 tau_i^4 rho_i)``. The target is read from the data before the
solve: the residuals around each vertex (a few rings, data-weighted) give the local
least-squares value of the field and its noise; where that value stands significantly
above its noise (a dent, a curled corner, a higher mode) the target is a fraction
(``relative_noise``) of it — the field resolves sharply, with little bias — elsewhere it is
the small ``target_noise_mm``: dense, quiet data resolve small features, sparse or noisy data
are smoothed more, and nothing is tuned to a feature size. The test pools both faces of
the plate (each paired vertex with its opposite point: one plate motion, seen on both) and
shares the target across each pair; and the cut-off length is not set below a quarter of
the radius over which the rings' means agree within their noise (a field the data show
flat over rings is not resolved finer than that, so a fine nominal does not fit the noise
of its few points per vertex). Where there is no data (the
damaged tip, hidden faces) the density is floored, so the field there is the biharmonic
continuation of its surroundings, value and slope: C1 across the damage line, and a tilt
carried on to the tip cap (with the plain Laplacian the cap's fold charged the tilt and the
continuation flattened towards it: le_curl small seed 0 rebuilt 0.021 -> 0.016 mm). The thickness
term makes both faces of the blade move together (a dent moves a thin plate, it does not
thin it); a biased scanner therefore cannot thicken the blade and goes into ``delta``.

One sparse factorisation for the whole fit: the bordered system of the field and the offset
is solved through its Schur complement, and a refresh of the closest points only changes the
right-hand side. The patch sums of the thickness term are kept as rows ``R`` (their Gram
matrix would be a dense block per patch) and the system ``H + R'R`` is factored as the
quasi-definite ``[[H, R'], [R, -I]]`` (``factor_spd_low_rank``): the default case's
factorisation 1.2 -> 0.6 s CPU, its assembly 0.8 -> 0.1 s, the same solution to 1e-10.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.curved_facets import (
    corner_normals,
    facet_sag,
    phong_height_coefficients,
)
from blade_cam.geometry.laplacian import cotangent_laplacian, mass_matrix
from blade_cam.geometry.mesh_ops import vertex_adjacency, vertex_normals
from blade_cam.io.validation import as_mesh, as_points
from blade_cam.reconstruction.fit_loop import Matches, TrimmedFitConfig, trimmed_fit
from blade_cam.registration.nonrigid_icp import factor_spd, factor_spd_low_rank
from blade_cam.tolerances import RECONSTRUCTION, SECTION_SHAPE

__all__ = [
    "ResidualFieldConfig",
    "ThicknessPairs",
    "ThicknessPenalty",
    "coarse_basis",
    "fit_residual_field",
    "linear_precision_laplacian",
    "pairs_along_directions",
    "plate_directions",
    "thickness_pairs",
    "thickness_penalty",
]


@dataclass(frozen=True)
class ResidualFieldConfig:
    """Options of :func:`fit_residual_field`.

    Attributes
    ----------
    target_noise_mm : float
        Standard deviation of the scan noise left in the field; sets the local
        thin-plate weight from the point density and the noise.
    thickness_weight : float
        Weight of the thickness-change penalty relative to the mean data weight of a
        vertex, on the thickness change averaged over patches of the blade ...
    thickness_patch_edges : float
        ... of this many median edge lengths (cubic cells of the nominal's vertices) ...
    pair_thickness_fraction : float
        ... and this fraction of it on each pair's own thickness change (see
        :func:`thickness_penalty`).
    density_floor : float
        Fraction of the median point density below which the density is floored (regions
        without data get the smoothness of sparse data, not an infinite one).
    relative_noise : float
        Local resolution from the data: where the residuals around a vertex show a field
        beyond their noise, its noise target is this fraction of that field (within
        ``[target_noise_mm, max_noise_mm]``). 0 disables it (uniform target).
    max_noise_mm : float
        Largest local noise target.
    rings : int
        Rings of neighbours over which the residuals are averaged for that test ...
    test_radius_mm : float
        ... at most about this radius: fewer rings on a coarse mesh (Rotor 37's 1.2 mm
        edges: 2 rings), so a 3 mm dent is not averaged away by the test itself.
    significance : float
        Noise deviations the local residual mean must exceed to count as a field.
    flat_length_fraction : float
        Floor of the local cut-off length, as a fraction of the radius beyond the first
        ring over which the data show the field flat (:func:`_local_targets`): a field
        the data show constant over rings is not resolved below them (on a fine nominal
        the 0.008 mm noise target alone resolved a dent at 0.11 mm, 5x finer than its
        edges, and its noise stood 0.022 mm off). 0: no floor.
    plain_bending_fraction : float
        Fraction of the thin-plate energy also taken on the plain cotangent Laplacian,
        on the vertices with data (:func:`linear_precision_laplacian` frees a tilt at a
        fold, and with it a bump of a fold's few close vertices). 0: none.
    coarsen : bool
        Solve for one unknown per vertex only where the data show a field (and
        ``fine_rings`` rings around it); elsewhere on ``coarse_levels`` levels of maximal
        independent sets of the vertices (:func:`coarse_basis`).
    coarse_levels : int
    fine_rings : int
        Rings around the vertices with a field that keep their own unknown too.
    iterations : int
        Most closest-point matchings (one factorisation for all).
    refresh_fraction : float
        A further matching only while the last step moved a vertex by more than this
        fraction of the first matching's (wide) trimming width.
    trim_sigma, min_trim_mm, max_distance_mm : float
        Trimming of the matches. The floor is wide (0.12 mm, 6 sigmas of the paper's
        noise): the points of a dent the current field has not yet followed must stay
        in; outliers (0.5 mm and more) and the deposit (masked) do not.
    """

    target_noise_mm: float = RECONSTRUCTION.residual_target_noise_mm
    thickness_weight: float = 100.0
    thickness_patch_edges: float = 6.0
    pair_thickness_fraction: float = 0.01
    density_floor: float = 0.25
    relative_noise: float = 0.3
    max_noise_mm: float = 0.008
    iterations: int = 2
    refresh_fraction: float = 0.5
    rings: int = 3
    test_radius_mm: float = 2.6
    significance: float = 3.0
    flat_length_fraction: float = 0.25
    plain_bending_fraction: float = 0.01
    coarsen: bool = True
    coarse_levels: int = 1
    fine_rings: int = 1
    trim_sigma: float = 3.0
    min_trim_mm: float = 0.12
    max_distance_mm: float = 1.5


@dataclass(frozen=True)
class ThicknessPairs:
    """Each vertex and the point across the blade's thickness from it.

    Attributes
    ----------
    vertex : (p,) int
    face : (p,) int
        Face of the opposite point.
    barycentric : (p, 3) float
    normal : (p, 3) float
        Unit outward normal at the vertex.
    thickness_mm : (p,) float
    """

    vertex: np.ndarray
    face: np.ndarray
    barycentric: np.ndarray
    normal: np.ndarray
    thickness_mm: np.ndarray


def thickness_pairs(
    V: np.ndarray, F: np.ndarray, *, max_thickness_mm: float, query: MeshQuery | None = None
) -> ThicknessPairs:
    """Pair every vertex with the opposite face point along its inward normal.

    Only the geometry is used (no rings or section structure of the mesher): a ray from
    each vertex along ``-normal`` to the first face whose normal opposes it, within
    ``max_thickness_mm`` (at the leading/trailing edges the ray runs along the chord and
    finds nothing that close, so edge vertices are not paired).

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
        Outward-oriented closed (or nearly closed) surface.
    max_thickness_mm : float
    query : MeshQuery, optional
        Query of ``(V, F)``, reused if given.

    Returns
    -------
    ThicknessPairs
    """
    V, F = as_mesh(V, F, name="mesh")
    if not max_thickness_mm > 0:
        raise BladeCamInputError(f"max_thickness_mm: expected > 0, got {max_thickness_mm}")
    q = query or MeshQuery(V, F)
    nrm = vertex_normals(V, F)
    good = np.linalg.norm(nrm, axis=1) > 0.5
    idx = np.flatnonzero(good)
    eps = RECONSTRUCTION.thickness_ray_start_mm
    hits = q.ray_hits(V[idx] - eps * nrm[idx], -nrm[idx], max_distance=max_thickness_mm)
    ok = hits.hit
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    face = np.where(ok, hits.face, 0)
    opposed = np.einsum("kd,kd->k", fn[face], nrm[idx]) < -0.5
    # a hit on a face touching the vertex itself is not the other side
    touches = (F[face] == idx[:, None]).any(axis=1)
    ok &= opposed & ~touches
    return ThicknessPairs(
        vertex=idx[ok],
        face=hits.face[ok],
        barycentric=hits.barycentric[ok],
        normal=nrm[idx[ok]],
        thickness_mm=hits.t[ok] + eps,
    )


def plate_directions(
    V: np.ndarray, F: np.ndarray, pairs: ThicknessPairs, *, thickness_axis: np.ndarray
) -> np.ndarray:
    """Unit plate normal at every vertex, the same direction on both faces of the blade.

    Paired vertices: ``n_i - n_i'`` (own normal minus the opposite face's), oriented along
    ``thickness_axis``; the others (edges, caps, platform) take the harmonic continuation
    of their neighbours' directions (pulled weakly towards their own oriented normal where
    no paired vertex is near).

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
    pairs : ThicknessPairs
    thickness_axis : (3,) float
        Rough thickness direction of the blade, for the orientation only.

    Returns
    -------
    (n, 3) float
    """
    n = len(V)
    et = np.asarray(thickness_axis, dtype=np.float64)
    et = et / np.linalg.norm(et)
    nrm = vertex_normals(V, F)
    own = nrm * np.where(nrm @ et < 0, -1.0, 1.0)[:, None]
    if len(pairs.vertex) == 0:
        return own
    opp = np.einsum("kc,kcd->kd", pairs.barycentric, nrm[F[pairs.face]])
    m = pairs.normal - opp
    m /= np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-12)
    m *= np.where(m @ et < 0, -1.0, 1.0)[:, None]
    d = own.copy()
    d[pairs.vertex] = m
    free = np.ones(n, dtype=bool)
    free[pairs.vertex] = False
    if free.any():
        L = cotangent_laplacian(V, F, clamp_negative=True)
        area = mass_matrix(V, F).diagonal()
        eps = 1e-3 * float(np.median(np.asarray(L.diagonal())[free]) / np.median(area))
        Lff = L[free][:, free] + sp.diags(eps * area[free])
        rhs = -(L[free][:, ~free] @ d[~free]) + eps * area[free, None] * own[free]
        d[free] = factor_spd(Lff.tocsr())(rhs)
    return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)


def pairs_along_directions(
    V: np.ndarray,
    F: np.ndarray,
    pairs: ThicknessPairs,
    directions: np.ndarray,
    *,
    query: MeshQuery | None = None,
) -> ThicknessPairs:
    """Pair the paired vertices again, across the blade along the plate direction.

    :func:`thickness_pairs` casts along each vertex's own normal; where the faces are not
    parallel (camber, wedge) that ray lands beside the point the plate direction ``d``
    meets, so a plate motion ``w d`` with a slope (a dent's flank) reads as a thickness
    change across the pair and a strong thickness penalty flattens the dent (measured on
    the small dent case: 0.031 mm against 0.018 mm max). Cast along ``-/+ d`` (inwards),
    a plate motion changes no pair's thickness to first order.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
    pairs : ThicknessPairs
        The pairs of :func:`thickness_pairs` (their vertices are cast again).
    directions : (n, 3) float
        Unit plate directions (:func:`plate_directions`).
    query : MeshQuery, optional
        Query of ``(V, F)``.

    Returns
    -------
    ThicknessPairs
    """
    if len(pairs.vertex) == 0:
        return pairs
    q = query or MeshQuery(V, F)
    idx = pairs.vertex
    nrm = pairs.normal
    inward = -np.where(np.einsum("kd,kd->k", nrm, directions[idx]) >= 0, 1.0, -1.0)
    ray = inward[:, None] * directions[idx]
    eps = RECONSTRUCTION.thickness_ray_start_mm
    reach = 1.5 * float(pairs.thickness_mm.max()) + eps
    hits = q.ray_hits(V[idx] + eps * ray, ray, max_distance=reach)
    face = np.where(hits.hit, hits.face, 0)
    ok = hits.hit & ~(F[face] == idx[:, None]).any(axis=1)
    return ThicknessPairs(
        vertex=idx[ok],
        face=hits.face[ok],
        barycentric=hits.barycentric[ok],
        normal=nrm[ok],
        thickness_mm=hits.t[ok] + eps,
    )


def _ring_gradients(V: np.ndarray, F: np.ndarray):
    """1-ring edges and the pseudo-inverse of each ring's scatter (3D gradients).

    Returns ``i, j`` (k,) the directed edges, ``e`` (k, 3) their vectors, ``Sp`` (n, 3, 3)
    the pseudo-inverses on the well-spanned directions.
    """
    A = vertex_adjacency(F, len(V)).tocoo()
    i, j = A.row, A.col
    e = V[j] - V[i]
    S = np.zeros((len(V), 3, 3))
    np.add.at(S, i, e[:, :, None] * e[:, None, :])
    lam, Q = np.linalg.eigh(S)
    keep = lam > RECONSTRUCTION.gradient_rank_ratio * lam[:, -1:]
    inv = np.where(keep, 1.0 / np.where(keep, lam, 1.0), 0.0)
    return i, j, e, np.einsum("nab,nb,ncb->nac", Q, inv, Q)


def linear_precision_laplacian(
    V: np.ndarray, F: np.ndarray, directions: np.ndarray | None = None
) -> sp.csr_matrix:
    """Cotangent Laplacian corrected to vanish on every linear function of the position.

    ``(L w)_i`` of a linear function ``w = a + b . x`` is ``b . (L X)_i``: zero on a flat
    interior but not where the surface folds (a plate's rim, a blade's tip cap, the
    leading/trailing-edge noses), so a thin-plate energy ``|L w|^2`` charges a plate's
    tilt there and its continuation into a region without data flattens towards the fold
    instead of carrying on the slope. Here

        (L_p w)_i = (L w)_i - (L X)_i . g_i(w),

    ``g_i`` the least-squares gradient of ``w`` over the 1-ring of ``i`` in 3D, on the
    ring's well-spanned directions only (eigenvalues of its scatter above
    ``RECONSTRUCTION.gradient_rank_ratio`` of the largest): exact for linear functions, so
    ``L_p`` of any linear field is zero to round-off at folds too, while on a smooth flank
    (``L X`` along the normal, the ring flat) ``L_p = L``.

    With ``directions`` (the field's displacement direction per vertex) only rings whose
    directions agree within ``RECONSTRUCTION.plate_ring_cos`` are corrected: there ``w d``
    is one plate's motion and its tilt is free; where they turn (the corners of a
    platform, no plate) the plain row stays, so a tilt of a few sparsely scanned vertices
    is not free (measured: a platform corner 0.013 mm off without this).

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
    directions : (n, 3) float, optional

    Returns
    -------
    (n, n) scipy.sparse.csr_matrix
        Same sparsity as the cotangent Laplacian; not symmetric.
    """
    L = cotangent_laplacian(V, F).tocsr()
    n = len(V)
    i, j, e, Sp = _ring_gradients(V, F)
    LX = np.asarray(L @ V)
    coef = np.einsum("kd,kde,ke->k", LX[i], Sp[i], e)  # (L X)_i . g_ij
    if directions is not None:
        d = np.asarray(directions, dtype=np.float64)
        turn = np.einsum("kd,kd->k", d[i], d[j]) < RECONSTRUCTION.plate_ring_cos
        bent = np.bincount(i[turn], minlength=n) > 0
        coef = np.where(bent[i], 0.0, coef)
    K = sp.csr_matrix((coef, (i, j)), shape=(n, n))
    K = K - sp.diags(np.asarray(K.sum(axis=1)).ravel())
    return (L - K).tocsr()


def _data_matrix(F, n, face, bary, normal, direction) -> sp.csr_matrix:
    """Point-to-plane rows ``D[j, v] = b_jv (n_j . d_v)``: (k, n)."""
    k = len(face)
    rows = np.repeat(np.arange(k), 3)
    cols = F[face].reshape(-1)
    vals = (bary * np.einsum("kd,kcd->kc", normal, direction[F[face]])).reshape(-1)
    return sp.csr_matrix((vals, (rows, cols)), shape=(k, n))


def _thickness_matrix(F, n, pairs: ThicknessPairs, direction) -> sp.csr_matrix:
    """Rows ``n_i . d_i (w_i - sum_c beta_c w_c)`` of the thickness change: (p, n).

    Both points of a pair move along the vertex's own plate direction ``d_i``: where the
    directions turn (towards a rim, a nose) the opposite corners' own ``d_c`` would make a
    plate motion (``w`` equal across) read as a thickness change, and the strong penalty
    would then hold a tilted field back there (a linear field continued into a region
    without data on a 2 mm plate: 0.07 mm off at its far rim, 0.011 without the term).
    """
    p = len(pairs.vertex)
    verts = np.column_stack([pairs.vertex, F[pairs.face]])  # (p, 4)
    coef = np.column_stack([np.ones(p), -pairs.barycentric])  # (p, 4)
    along = np.einsum("kd,kd->k", pairs.normal, direction[pairs.vertex])
    vals = coef * along[:, None]
    rows = np.repeat(np.arange(p), 4)
    return sp.csr_matrix((vals.reshape(-1), (rows, verts.reshape(-1))), shape=(p, n))


@dataclass(frozen=True)
class ThicknessPenalty:
    """The thickness-change penalty ``w' (G + R' R) w`` as a sparse part and patch rows.

    ``R' R`` is never formed: each patch row puts a dense block into it (721 patches of
    ~65 vertices on the default case: 5.7M nonzeros, against 0.25M of ``G``), and the
    solver takes the rows as they are (:func:`~blade_cam.registration.factor_spd_low_rank`).

    Attributes
    ----------
    pairs_gram : (n, n) scipy.sparse.csr_matrix
        ``f T' T``: each pair's thickness change, weakly.
    patch_rows : (P, n) scipy.sparse.csr_matrix
        ``C T``: the thickness change summed over each patch, over the square root of
        its count (no rows without patches).
    pairs : ThicknessPairs, optional
        The pairs of ``T`` (the local targets are tested on both faces with them).
    """

    pairs_gram: sp.csr_matrix
    patch_rows: sp.csr_matrix
    pairs: ThicknessPairs | None = None

    def gram(self) -> sp.csr_matrix:
        """The penalty's matrix ``G + R' R``, formed: (n, n) (for checks; dense blocks)."""
        return (self.pairs_gram + self.patch_rows.T @ self.patch_rows).tocsr()


def thickness_penalty(
    V: np.ndarray, pairs: ThicknessPairs, T: sp.csr_matrix, adjacency, cfg: ResidualFieldConfig
) -> ThicknessPenalty:
    """The thickness-change penalty: patch means, and each pair weakly.

    A pair's thickness change ``(T w)_k`` compares the field at a vertex with its linear
    interpolation on the opposite face. For a plate motion resolved by few vertices (a
    3 mm dent on Rotor 37's 1.3 mm edges) that interpolation misses a tenth of the peak,
    and a strong penalty on every pair then demands ``w`` equal its own interpolation
    across and back -- a low-pass filter: the dent was held to half its depth (0.034 mm
    left of 0.077 on the clean case). The interpolation error is ``~ h^2 w'' / 8``, whose
    integral over a feature vanishes, while a thickening (a biased scanner read as a
    thicker blade) does not average out. So the strong penalty acts on the thickness
    change summed over patches of ``thickness_patch_edges`` median edge lengths (cubic
    cells of the pairs' vertices), each sum divided by the square root of its count (a
    uniform thickening costs what it cost on every pair), and ``pair_thickness_fraction``
    of it on each pair (both faces still move together at the mesh's scale).

    Parameters
    ----------
    V : (n, 3) float
        Nominal vertices.
    pairs : ThicknessPairs
    T : (p, n) scipy.sparse matrix
        Thickness-change rows of the pairs (:func:`_thickness_matrix`).
    adjacency : (n, n) scipy.sparse matrix
    cfg : ResidualFieldConfig

    Returns
    -------
    ThicknessPenalty
        ``f T'T`` and ``C T``, ``C`` the scaled patch sums; without patches
        (``thickness_patch_edges <= 0``) ``T'T`` and no rows.
    """
    T = sp.csr_matrix(T)
    pairs_gram = (T.T @ T).tocsr()
    if cfg.thickness_patch_edges <= 0:
        return ThicknessPenalty(pairs_gram, sp.csr_matrix((0, T.shape[1])), pairs)
    cell = cfg.thickness_patch_edges * float(np.median(_edge_lengths(V, adjacency)))
    key = np.floor(V[pairs.vertex] / max(cell, 1e-12)).astype(np.int64)
    _, patch, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    patch = patch.ravel()
    C = sp.csr_matrix(
        (1.0 / np.sqrt(count[patch]), (patch, np.arange(len(patch)))),
        shape=(len(count), len(patch)),
    )
    return ThicknessPenalty(cfg.pair_thickness_fraction * pairs_gram, (C @ T).tocsr(), pairs)


def _density(F, n, face, bary, area, adjacency, floor_fraction) -> np.ndarray:
    """Points per mm² around each vertex, smoothed over two rings and floored."""
    count = np.bincount(F[face].ravel(), weights=bary.ravel(), minlength=n)
    A = adjacency + sp.identity(n, format="csr")
    c, a = count, area
    for _ in range(2):
        c, a = A @ c, A @ a
    rho = c / np.maximum(a, 1e-300)
    seen = rho[count > 0]
    floor = floor_fraction * float(np.median(seen)) if len(seen) else 1.0
    return np.maximum(rho, max(floor, 1e-12))


def _vertex_sag(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Largest sag of the facets around each vertex: (n,).

    :func:`~blade_cam.geometry.curved_facets.facet_sag`, the one estimate of it.

    How far the curved surface the facets approximate stands off them (Phong patches on
    corner normals averaged within ``SECTION_SHAPE.crease_deg``): 0.2 mm on a coarse sharp
    trailing edge, microns on a fine flank, a misfit no field of the nominal's vertices can
    resolve, so it is smoothed like scanner noise. A crease (the tip cap rim, a platform
    corner) is flat facets on both sides, no sag: the former per-edge estimate
    ``|(n_j - n_i) . e| / 8`` on smooth vertex normals read 0.04 mm on Rotor 37's whole
    tip cap and 1.2 mm at its platform corners (against a 4x finer mesh of the same
    surface: true nose sag up to 0.06 mm, flank 0.013 mm; see
    ``benchmarks/results_rotor37_diag.md``).
    """
    K = phong_height_coefficients(V, F, corner_normals(V, F, crease_deg=SECTION_SHAPE.crease_deg))
    out = np.zeros(len(V))
    np.maximum.at(out, F.ravel(), np.repeat(facet_sag(K), 3))
    return out


def _edge_lengths(V: np.ndarray, adjacency) -> np.ndarray:
    """Mean length of the edges at each vertex: (n,)."""
    A = sp.coo_matrix(adjacency)
    length = np.linalg.norm(V[A.row] - V[A.col], axis=1)
    count = np.maximum(np.bincount(A.row, minlength=len(V)), 1)
    return np.bincount(A.row, weights=length, minlength=len(V)) / count


def _density_seen(F, n, face, bary) -> np.ndarray:
    """Barycentric weight of the matched points at each vertex: (n,)."""
    return np.bincount(F[face].ravel(), weights=bary.ravel(), minlength=n)


def _smooth_log(lam: np.ndarray, adjacency, passes: int = 3) -> np.ndarray:
    """``lam`` averaged in the log over ``passes`` rings.

    A weight that jumps (at the damage line, where the data stop) would put a kink into
    the field: the Euler-Lagrange equation there is ``L (lam L w) = 0``, C1 only for a
    smooth ``lam``.
    """
    A = adjacency + sp.identity(len(lam), format="csr")
    deg = np.asarray(A.sum(axis=1)).ravel()
    g = np.log(lam)
    for _ in range(passes):
        g = (A @ g) / deg
    return np.exp(g)


def _local_targets(
    D: sp.csr_matrix,
    e: np.ndarray,
    sigma: float,
    adjacency,
    cfg: ResidualFieldConfig,
    rings: int,
    across: tuple[ThicknessPairs, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-vertex noise target from the data before any solve (local resolution).

    The residuals ``e`` (offset removed) averaged around each vertex over ``rings``
    rings with the data weights — the local least-squares value of the field, its noise
    ``sigma / sqrt(weight)`` — minus ``significance`` such deviations: the field the data
    show there beyond their noise. The target is ``relative_noise`` times it: where the
    data show a dent or a curled corner the field may keep more noise and is resolved
    sharply (less bias); where they show nothing the strong averaging stays.

    With ``across`` (the thickness pairs and the faces) the test is on both faces of
    the plate: a plate motion ``w d`` is one feature on both, so each paired vertex's
    sums take those of its opposite point (interpolated; the same sign along ``d``), and
    the target is shared across the pair (:func:`_shared_across`). A dent on a coarse
    nominal (Rotor 37, 1.2 mm edges, ~2.5 points a vertex) was detected on one face and
    not on the other by the noise alone, and the weak face kept half of it (seed 2: 0.041
    mm left of 0.076); the facets' own misfit (sag: outward on both faces, opposite signs
    along ``d``) cancels in the pooled mean instead of adding.

    Returns the targets (n,) and, per vertex, the rings (0..``rings``) over which the
    field is flat within its noise: the pooled means of the rings 0..r whose intervals
    ``mean +/- significance * deviation`` all intersect (the scale a change of the field
    is first seen at; :attr:`ResidualFieldConfig.flat_length_fraction`).
    """
    n = D.shape[1]
    A = adjacency + sp.identity(n, format="csr")
    num = np.asarray(D.T @ e).ravel()
    den = np.asarray(D.multiply(D).sum(axis=0)).ravel()
    lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
    flat = np.zeros(n)
    for r in range(rings + 1):
        if r:
            num, den = A @ num, A @ den
        pnum, pden = _pooled(num, den, across)
        safe = np.maximum(pden, 1e-12)
        mean, dev = pnum / safe, cfg.significance * sigma / np.sqrt(safe)
        lo, hi = np.maximum(lo, mean - dev), np.minimum(hi, mean + dev)
        flat = np.where((lo <= hi) & (flat == r - 1) & (pden > 0), r, flat)
    num, den = pnum, pden
    mag = np.abs(num) / safe - cfg.significance * sigma / np.sqrt(safe)
    # too little data across the plate direction (a rim, an edge seen side-on) shows no
    # field, only its noise amplified
    seen = den[den > 0]
    floor = cfg.density_floor * float(np.median(seen)) if len(seen) else np.inf
    mag = np.where(den >= floor, mag, 0.0)
    tau = np.clip(cfg.relative_noise * mag, cfg.target_noise_mm, cfg.max_noise_mm)
    return (tau if across is None else _shared_across(tau, *across)), flat


def _pooled(num: np.ndarray, den: np.ndarray, across) -> tuple[np.ndarray, np.ndarray]:
    """Data sums of each paired vertex with its opposite point's added: (n,), (n,)."""
    if across is None:
        return num, den
    pairs, F = across
    num, den = num.copy(), den.copy()
    num[pairs.vertex] += _opposite(pairs, F, num)
    den[pairs.vertex] += _opposite(pairs, F, den)
    return num, den


def _opposite(pairs: ThicknessPairs, F: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` (n,) at each pair's opposite point, interpolated: (p,)."""
    return np.einsum("kc,kc->k", pairs.barycentric, values[F[pairs.face]])


def _shared_across(tau: np.ndarray, pairs: ThicknessPairs, F: np.ndarray) -> np.ndarray:
    """The larger target of each pair on both its ends: (n,).

    The paired vertex takes its opposite point's (interpolated) target if larger, and the
    opposite face's nearest corner (largest barycentric weight) the vertex's.
    """
    out = tau.copy()
    np.maximum.at(out, pairs.vertex, _opposite(pairs, F, tau))
    nearest = F[pairs.face, np.argmax(pairs.barycentric, axis=1)]
    np.maximum.at(out, nearest, tau[pairs.vertex])
    return out


def _dilate(mask: np.ndarray, adjacency, rings: int) -> np.ndarray:
    """``mask`` grown by ``rings`` rings of neighbours."""
    m = mask.astype(np.float64)
    for _ in range(rings):
        m = m + adjacency @ m
    return m > 0


def _linear_weights(X, N, rows, cands, counts) -> np.ndarray:
    """Least-norm weights of candidate vertices reproducing constants and linear functions.

    ``rows`` (k,) the interpolated vertices, ``cands`` (k, c) their candidates (padded
    with -1), ``counts`` (k,). Weights ``b`` with ``sum b = 1`` and ``sum b (x_j - x_i) = 0``
    in the tangent plane of ``x_i``; rows whose candidates do not span the plane (or give
    large weights) take the plain mean.
    """
    valid = cands >= 0
    rel = X[np.where(valid, cands, 0)] - X[rows][:, None, :]
    n = N[rows]
    e1 = np.cross(n, np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    e1 /= np.maximum(np.linalg.norm(e1, axis=1, keepdims=True), 1e-12)
    e2 = np.cross(n, e1)
    scale = np.maximum(np.linalg.norm(rel, axis=2).max(axis=1), 1e-12)[:, None]
    M = (
        np.stack(
            [
                valid.astype(float),
                (rel @ e1[:, :, None])[..., 0] / scale,
                (rel @ e2[:, :, None])[..., 0] / scale,
            ],
            axis=1,
        )
        * valid[:, None, :]
    )
    G = M @ M.transpose(0, 2, 1) + 1e-12 * np.eye(3)
    ok = (counts >= 3) & (np.linalg.cond(G) < 1e8)
    wts = np.where(valid, 1.0, 0.0) / np.maximum(counts, 1)[:, None]
    if ok.any():
        lam = np.linalg.solve(G[ok], np.tile([1.0, 0.0, 0.0], (int(ok.sum()), 1))[..., None])
        lin = (M[ok].transpose(0, 2, 1) @ lam)[..., 0]
        good = np.abs(lin).max(axis=1) <= 3.0
        idx = np.flatnonzero(ok)[good]
        wts[idx] = lin[good]
    return wts


def _padded(C: sp.csr_matrix, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Column indices of each row of ``C`` (the first ``width``), padded with -1."""
    counts = np.minimum(np.diff(C.indptr), width)
    out = np.full((C.shape[0], width), -1, dtype=np.int64)
    pos = np.arange(width)[None, :]
    take = pos < counts[:, None]
    src = C.indptr[:-1, None] + pos
    out[take] = C.indices[src[take]]
    return out, counts


def _nearest(X, rows, cands, counts, *, cfg_keep: int):
    """The ``cfg_keep`` candidates nearest each row's vertex (sparser prolongation)."""
    valid = cands >= 0
    dist = np.linalg.norm(X[np.where(valid, cands, 0)] - X[rows][:, None, :], axis=2)
    order = np.argsort(np.where(valid, dist, np.inf), axis=1)[:, :cfg_keep]
    picked = np.take_along_axis(cands, order, axis=1)
    return picked, np.minimum(counts, cfg_keep)


def _independent_set(A: sp.csr_matrix, fine: np.ndarray, X, N, seed: int):
    """One level of :func:`coarse_basis`: (n, m) prolongation, the subset's (m,) indices."""
    n = A.shape[0]
    prio = np.random.default_rng(seed).random(n) + 1.0
    state = np.where(fine, 1, 0).astype(np.int8)  # 1 in, -1 out, 0 undecided
    state[(A @ (state == 1).astype(np.float64) > 0) & (state == 0)] = -1
    while (state == 0).any():
        und = state == 0
        best = (A @ sp.diags(np.where(und, prio, 0.0))).max(axis=1).toarray().ravel()
        join = und & (prio > best)
        state[join] = 1
        state[(A @ join.astype(np.float64) > 0) & (state == 0)] = -1
    coarse = np.flatnonzero(state == 1)
    out = np.flatnonzero(state == -1)
    col = np.full(n, -1)
    col[coarse] = np.arange(len(coarse))
    # candidates: the neighbours in the set, or those within more rings (up to 4) while
    # fewer than 3 (the linear reproduction needs a triangle around the vertex)
    in_set = sp.diags((state == 1).astype(np.float64))
    R = A[out].tocsr()
    todo = np.ones(len(out), dtype=bool)
    parts, rows = [], []
    for ring in range(4):
        C = (R @ in_set).tocsr()
        C.eliminate_zeros()
        done = todo & ((np.diff(C.indptr) >= 3) | (ring == 3))
        parts.append(C[done])
        rows.append(out[done])
        todo &= ~done
        if not todo.any():
            break
        R = (R + R @ A).tocsr()
    C = sp.vstack(parts).tocsr()
    rows = np.concatenate(rows)
    cands, counts = _padded(C, 12)
    cands, counts = _nearest(X, rows, cands, counts, cfg_keep=6)
    wts = _linear_weights(X, N, rows, cands, counts)
    keep = cands >= 0
    r = np.concatenate([coarse, np.repeat(rows, keep.sum(axis=1))])
    c = np.concatenate([np.arange(len(coarse)), col[cands[keep]]])
    v = np.concatenate([np.ones(len(coarse)), wts[keep]])
    return sp.csr_matrix((v, (r, c)), shape=(n, len(coarse))), coarse


def coarse_basis(
    adjacency,
    fine: np.ndarray,
    *,
    levels: int,
    vertices: np.ndarray,
    normals: np.ndarray,
    seed: int = 0,
) -> sp.csr_matrix:
    """Prolongation ``w = P c`` onto a vertex subset chosen from where the field varies.

    Every ``fine`` vertex keeps its own unknown; elsewhere, per level, a maximal
    independent set of the remaining vertices (Luby's rounds, seeded priorities) does, and
    every other vertex takes the least-norm weights of its neighbours in the set that
    reproduce constant and linear fields (the thin plate's null space: a plain mean would
    make a tilted field cost bending energy, and the continuation into a region without
    data would not be C1). The next level works on the graph of the set (two of its
    vertices adjacent when they share a neighbour).

    Parameters
    ----------
    adjacency : (n, n) scipy.sparse matrix
        Vertex adjacency (symmetric, no diagonal).
    fine : (n,) bool
        Vertices that keep their own unknown.
    levels : int
        Levels of independent sets (0: the identity).
    vertices, normals : (n, 3) float
        Positions and unit normals (the tangent planes of the linear reproduction).
    seed : int

    Returns
    -------
    (n, m) scipy.sparse.csr_matrix
        Rows sum to one.
    """
    A = sp.csr_matrix(adjacency, dtype=np.float64)
    basis = sp.identity(A.shape[0], format="csr")
    keep = np.asarray(fine, dtype=bool)
    X, N = np.asarray(vertices, float), np.asarray(normals, float)
    for level in range(levels):
        Pl, chosen = _independent_set(A, keep, X, N, seed + level)
        basis = (basis @ Pl).tocsr()
        pattern = (Pl.T @ (A + sp.identity(A.shape[0])) @ Pl).tocsr()
        pattern.setdiag(0.0)
        pattern.eliminate_zeros()
        A = (pattern != 0).astype(np.float64).tocsr()
        keep, X, N = keep[chosen], X[chosen], N[chosen]
    return basis


def _reduced_inverse(H, R, a, k: int, basis: sp.csr_matrix | None):
    """Inverse of the bordered system of ``H + R' R``, on ``w = basis c`` if given.

    ``H`` sparse, ``R`` the few rows of the patch penalty (never multiplied out: see
    :func:`~blade_cam.registration.factor_spd_low_rank`), ``a`` the offset's column, ``k``
    its diagonal.
    """
    n = H.shape[0]
    if basis is None:
        return _bordered_inverse(factor_spd_low_rank(H, R), a, k, n)
    Hc = (basis.T @ H @ basis).tocsr()
    m = Hc.shape[0]
    inner = _bordered_inverse(factor_spd_low_rank(Hc, R @ basis), basis.T @ a, k, m)

    def inv(b):
        x = inner(np.append(basis.T @ b[:n], b[n]))
        return np.append(basis @ x[:m], x[m])

    return inv


def _bordered_inverse(solve, a: np.ndarray, k: int, n: int):
    """Exact inverse of ``[[H, a], [a', k]]`` from a solve of ``H`` (Schur complement)."""
    z = solve(a)
    schur = max(k - a @ z, 1e-12)

    def inv(b):
        b = np.ravel(b)
        y = solve(b[:n])
        step = (b[n] - a @ y) / schur
        return np.append(y - z * step, step)

    return inv


def _factor(D, e, fu, bu, V0, n0, F, L, area, adj, thick, sigma, cfg, details) -> dict:
    """The system of the first matches, factored once.

    The local targets are read from the first residuals ``e``; later refreshes only change
    the right-hand side (the matches move by a fraction of the residual, the matrix hardly
    changes). Returns ``solve``, ``penalty`` (``w -> Wm w``, the smoothness and thickness
    terms' gradient), ``lam`` and ``rho``.
    """
    n = len(V0)
    rho = _density(F, n, fu, bu, area, adj, cfg.density_floor)
    per_vertex = len(fu) / max(int((np.bincount(F[fu].ravel(), minlength=n) > 0).sum()), 1)
    tau, flat_mm = np.full(n, cfg.target_noise_mm), np.zeros(n)
    if cfg.relative_noise > 0:
        edges = _edge_lengths(V0, adj)
        rings = int(np.clip(round(cfg.test_radius_mm / max(np.median(edges), 1e-12)), 1, cfg.rings))
        across = None if thick is None or thick.pairs is None else (thick.pairs, F)
        tau, flat = _local_targets(D, e - np.median(e), sigma, adj, cfg, rings, across)
        flat_mm = np.maximum(flat - 1.0, 0.0) * edges
    # the noise of the data as the field sees them: the scanner's and the facets' own misfit
    sig = np.sqrt(sigma**2 + _vertex_sag(V0, F) ** 2)
    lam = sig**4 / (256.0 * tau**4 * rho)
    # no finer than the data show a change: cut-off length >= a fraction of the radius
    # over which the field is flat within its noise (beyond the first ring)
    lam = np.maximum(lam, rho * (cfg.flat_length_fraction * flat_mm) ** 4)
    lam = _smooth_log(lam, adj)
    Wm = (L.T @ sp.diags(lam / area) @ L).tocsr()
    if cfg.plain_bending_fraction > 0:
        # L's linear-precision rows free a tilt at a fold, and with it a bump of a fold's
        # few close vertices (gmsh's trailing-edge nose, 0.25 mm apart: 1/17 of its plain
        # energy; three vertices stood 0.02 mm out). A little plain energy where there are
        # data charges the bump; none where there are none (a ring off them), so the
        # continuation into the damaged tip keeps its free tilt.
        seen = ~_dilate(_density_seen(F, n, fu, bu) == 0, adj, 1)
        L0 = cotangent_laplacian(V0, F).tocsr()
        plain = cfg.plain_bending_fraction * np.where(seen, lam, 0.0) / area
        Wm = Wm + (L0.T @ sp.diags(plain) @ L0).tocsr()
    R = sp.csr_matrix((0, n))
    if thick is not None:  # the patch rows stay rows (their product would be dense blocks)
        kappa = cfg.thickness_weight * per_vertex
        Wm = Wm + kappa * thick.pairs_gram
        R = np.sqrt(kappa) * thick.patch_rows
    H = (D.T @ D + Wm + 1e-9 * per_vertex * sp.identity(n, format="csr")).tocsr()
    a = np.asarray(D.T @ np.ones(len(fu))).ravel()
    basis = None
    if cfg.coarsen:
        # the unknowns: every vertex where the data show a field, every other vertex
        # elsewhere (the smooth part needs no more; a third of the size, a sixth of the
        # factorisation), and where there is no data: the continuation (C1 into the
        # rebuilt tip) is the thin plate's own, on every vertex
        bare = _density_seen(F, n, fu, bu) == 0
        feature = _dilate((tau > cfg.target_noise_mm * (1.0 + 1e-9)) | bare, adj, cfg.fine_rings)
        basis = coarse_basis(adj, feature, levels=cfg.coarse_levels, vertices=V0, normals=n0)
        details["unknowns"] = int(basis.shape[1])
    return {
        "solve": _reduced_inverse(H, R, a, len(fu), basis),
        "penalty": lambda w: Wm @ w + R.T @ (R @ w),
        "lam": lam,
        "rho": rho,
    }


def fit_residual_field(
    rest_V: np.ndarray,
    F: np.ndarray,
    model_V: np.ndarray,
    points: np.ndarray,
    *,
    noise_mm: float,
    directions: np.ndarray | None = None,
    pairs: ThicknessPairs | None = None,
    config: ResidualFieldConfig | None = None,
    start_faces: np.ndarray | None = None,
) -> tuple[np.ndarray, dict]:
    """Fit a local thin-plate displacement of ``model_V`` to the scan (see module doc).

    Parameters
    ----------
    rest_V : (n, 3) float
        Nominal vertices (the smoothness and the areas are taken on it).
    F : (m, 3) int
    model_V : (n, 3) float
        Current model (e.g. the section field fit), same frame as ``points``.
    points : (k, 3) float
        Scan points without the deposit.
    noise_mm : float
        Scan noise (standard deviation along the normal), at least
        ``RECONSTRUCTION.noise_floor_mm``.
    directions : (n, 3) float, optional
        Unit displacement direction per vertex (:func:`plate_directions`); default the
        vertex normals of ``rest_V``.
    pairs : ThicknessPairs, optional
        Vertices paired across the thickness (:func:`thickness_pairs`); with
        ``directions`` they are paired again along them (:func:`pairs_along_directions`).
        None: no thickness term (a single-sided surface).
    config : ResidualFieldConfig, optional
    start_faces : (k,) int, optional
        Closest faces of ``points`` on (a model close to) ``model_V``, e.g. the last
        matches of the fit that made it: the first matching keeps each point on its face
        where its projection stays inside, instead of searching the whole mesh.

    Returns
    -------
    vertices : (n, 3) float
        ``model_V + w d``.
    details : dict
        ``offset_mm`` (the scanner offset: residuals are taken to ``model_V`` itself),
        ``residual_history_mm``, ``used_points`` ((k,) bool), ``smoothing_length_mm``
        (median cut-off length ``l``), ``support`` ((n,) float: used points around
        each vertex, barycentric weights), ``thickness_pairs``, ``unknowns`` (size of
        the solved system with ``coarsen``).
    """
    cfg = config or ResidualFieldConfig()
    if cfg.iterations < 1 or not cfg.target_noise_mm > 0:
        raise BladeCamInputError(
            "config: expected iterations >= 1 and target_noise_mm > 0, got "
            f"{cfg.iterations}, {cfg.target_noise_mm}"
        )
    V0, F = as_mesh(rest_V, F, name="nominal")
    X0 = as_points(model_V, name="model_V")
    if X0.shape != V0.shape:
        raise BladeCamInputError(f"model_V: expected shape {V0.shape}, got {X0.shape}")
    P = as_points(points, name="points", min_count=100)
    n = len(V0)
    n0 = vertex_normals(V0, F)
    d = n0 if directions is None else np.asarray(directions, float)
    if d.shape != V0.shape:
        raise BladeCamInputError(f"directions: expected shape {V0.shape}, got {d.shape}")
    # floored like the pipeline's estimate: with a noise of ~1e-9 mm (points sampled off a
    # CAD surface) the thin-plate weight vanishes and the tip cap's continuation with it
    sigma = max(float(noise_mm), RECONSTRUCTION.noise_floor_mm)
    area = np.maximum(mass_matrix(V0, F).diagonal(), 1e-12)
    L = linear_precision_laplacian(V0, F, d)
    adj = vertex_adjacency(F, n)
    T = None
    if pairs is not None and len(pairs.vertex):
        if directions is not None:
            pairs = pairs_along_directions(V0, F, pairs, d)
        T = _thickness_matrix(F, n, pairs, d)
    thick = None if T is None else thickness_penalty(V0, pairs, T, adj, cfg)
    state: dict = {"w": np.zeros(n), "solve": None}
    details: dict = {}

    def step(m: Matches, X: np.ndarray, offset: float) -> tuple[np.ndarray, float]:
        used = m.used
        fu, bu, nu = m.face[used], m.barycentric[used], m.normal[used]
        w = state["w"]
        # Linearised at X, in the total displacement w: n . B (X0 + w d) + delta = n . p.
        q = np.einsum("kc,kcd->kd", bu, X0[F[fu]])
        r = np.einsum("kd,kd->k", nu, P[used] - q)
        D = _data_matrix(F, n, fu, bu, nu, d)
        e = r - D @ w - offset
        if state["solve"] is None:
            state.update(_factor(D, e, fu, bu, V0, n0, F, L, area, adj, thick, sigma, cfg, details))
        # Newton step from (w, delta) on the energy of these matches (the bordered system
        # of the field and the offset, [[H, a], [a', k]]).
        delta = state["solve"](np.append(D.T @ e - state["penalty"](w), e.sum()))
        state["w"] = w + delta[:n]
        return X0 + state["w"][:, None] * d, offset + float(delta[n])

    # Refresh the matches only when the field moved by a sizeable part of the first
    # (wide) trimming: then points the first matches trimmed may belong to it.
    wide = max(cfg.min_trim_mm, cfg.max_distance_mm * 0.35**2)
    fit = trimmed_fit(
        X0,
        F,
        P,
        step,
        config=TrimmedFitConfig(
            iterations=cfg.iterations,
            max_distance_mm=cfg.max_distance_mm,
            trim_sigma=cfg.trim_sigma,
            min_trim_mm=cfg.min_trim_mm,
            converged_mm=cfg.refresh_fraction * wide,
        ),
        # first a wide trimming (0.18 mm: a dent's own points stay in), then its final
        # width (3 robust sigmas)
        stage=lambda it: 2 if it == 0 else 8,
        start_faces=start_faces,
    )
    m = fit.matches
    fu, bu = m.face[m.used], m.barycentric[m.used]
    lam, rho = state["lam"], state["rho"]
    details["smoothing_length_mm"] = float(np.median((lam / rho) ** 0.25))
    details["min_smoothing_length_mm"] = float(np.min((lam / rho) ** 0.25))
    details["support"] = np.bincount(F[fu].ravel(), weights=bu.ravel(), minlength=n)
    details.update(
        {
            "offset_mm": fit.offset_mm,
            "residual_history_mm": list(fit.residual_history_mm),
            "used_points": m.used,
            "thickness_pairs": 0 if T is None else int(T.shape[0]),
        }
    )
    return fit.vertices, details
