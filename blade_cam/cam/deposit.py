"""The weld deposit on a reconstructed blade: where the scan stands above the model.

Su et al. (Section 4.3): "the deposited region was determined and extracted for tool path
generation". :func:`deposit_excess` measures the scan's height above the model at every
vertex; :func:`deposit_mask` takes the vertices whose excess stands above the scanner's
noise (patches large enough to be weld, not glints) and grows the region by a blend margin
into the sound surface (:func:`geodesic_distance` along the mesh edges).
:func:`deposited_surface` gives the part as it is before machining, the as-welded surface
on the model's topology: the region's vertices fitted to the scanned weld (closest points,
point-to-plane, a sparse solve per round), so that a bead's crest, the weld's corner over
the tip rim and its toe are where the scan says, not a mean of the heights around a vertex.
:func:`deposit_estimate` does both with one projection of the scan.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import ClosestPoints, MeshQuery
from blade_cam.geometry.mesh_ops import edges, face_areas, face_normals, vertex_normals
from blade_cam.io.validation import as_mesh, as_points
from blade_cam.registration.nonrigid_icp import factor_spd
from blade_cam.tolerances import DEPOSIT_SURFACE, TOOLPATH

__all__ = [
    "DepositEstimate",
    "DepositedSurface",
    "deposit_estimate",
    "deposit_excess",
    "deposit_mask",
    "deposited_surface",
    "geodesic_distance",
    "scanner_offset",
]


def deposit_excess(
    scan_points: np.ndarray,
    V: np.ndarray,
    F: np.ndarray,
    *,
    max_distance_mm: float = TOOLPATH.deposit_search_mm,
    outlier_mm: float = TOOLPATH.deposit_outlier_mm,
    query: MeshQuery | None = None,
) -> np.ndarray:
    """Height of the scan above the model at each vertex.

    Each scan point is projected onto the model (signed distance, positive outside). Points
    whose height differs from the median height of their nearest scan neighbours by more
    than ``outlier_mm`` are isolated scanner outliers and are dropped. A vertex's excess is
    the barycentric-weighted mean height of the remaining points whose closest point lies on
    one of its faces (0 where none does).

    Parameters
    ----------
    scan_points : (k, 3) float
        Scan of the deposited blade, in the model's frame.
    V : (n, 3) float
        Model vertices.
    F : (m, 3) int
        Its faces.
    max_distance_mm : float
        Scan points farther than this from the model are ignored.
    outlier_mm : float
        Largest height difference from the neighbourhood median (``inf`` keeps all).
    query : MeshQuery, optional
        Precomputed query of ``(V, F)``.

    Returns
    -------
    (n,) float
        Signed mean height (mm); negative where the scan lies inside the model.
    """
    return _projected_heights(
        scan_points, V, F, query, max_distance_mm=max_distance_mm, outlier_mm=outlier_mm
    )[2]


def _projected_heights(P, V, F, query, *, max_distance_mm: float, outlier_mm: float):
    """The scan projected onto the model once: closest points, points kept, vertex heights.

    Returns
    -------
    cp : ClosestPoints
    keep : (k,) bool
        Points within ``max_distance_mm`` that are not height outliers.
    excess : (n,) float
        Barycentric-weighted mean height of the kept points at each vertex.
    """
    q = MeshQuery(V, F) if query is None else query
    cp, keep = _scan_heights(P, q, max_distance_mm=max_distance_mm, outlier_mm=outlier_mm)
    return cp, keep, _vertex_mean_height(cp, keep, F, len(V))


def _scan_heights(
    scan_points: np.ndarray, query: MeshQuery, *, max_distance_mm: float, outlier_mm: float
) -> tuple[ClosestPoints, np.ndarray]:
    """Closest points of the scan on the model (signed) and the points that count.

    Points farther than ``max_distance_mm`` are dropped, and those whose height differs
    from the median of their nearest scan neighbours' by more than ``outlier_mm``.
    """
    P = np.asarray(scan_points, dtype=np.float64)
    cp = query.closest(P, signed=True)
    keep = np.abs(cp.distance) <= max_distance_mm
    if np.isfinite(outlier_mm) and keep.sum() > TOOLPATH.deposit_outlier_neighbours:
        idx = np.flatnonzero(keep)
        k = TOOLPATH.deposit_outlier_neighbours + 1
        _, nbr = cKDTree(P[idx]).query(P[idx], k=k)
        local = np.median(cp.distance[idx][nbr], axis=1)
        keep[idx] = np.abs(cp.distance[idx] - local) <= outlier_mm
    return cp, keep


def _vertex_mean_height(cp: ClosestPoints, keep: np.ndarray, F: np.ndarray, n: int) -> np.ndarray:
    """Barycentric-weighted mean height of the kept points on each vertex's faces."""
    corners = F[cp.face[keep]].ravel()
    w = cp.barycentric[keep].ravel()
    h = np.repeat(cp.distance[keep], 3)
    sum_w = np.bincount(corners, weights=w, minlength=n)
    sum_h = np.bincount(corners, weights=w * h, minlength=n)
    return np.where(sum_w > 0, sum_h / np.where(sum_w > 0, sum_w, 1.0), 0.0)


def scanner_offset(excess: np.ndarray) -> tuple[float, float]:
    """The scanner's offset and the spread of the per-vertex heights.

    A scanner reads the whole surface a little high or low (the paper's noise has a
    0.02 mm mean): heights count from the median height of the scanned vertices (mostly
    sound surface). The spread is the heights' robust standard deviation.

    Parameters
    ----------
    excess : (n,) float
        Per-vertex heights (:func:`deposit_excess`), 0 where no point was seen.

    Returns
    -------
    offset_mm, spread_mm : float
        Both 0 with fewer than 10 scanned vertices.
    """
    h = np.asarray(excess, dtype=np.float64)
    scanned = h != 0.0
    if scanned.sum() < 10:
        return 0.0, 0.0
    offset = float(np.median(h[scanned]))
    return offset, 1.4826 * float(np.median(np.abs(h[scanned] - offset)))


def deposit_mask(
    scan_points: np.ndarray,
    V: np.ndarray,
    F: np.ndarray,
    *,
    excess_tolerance_mm: float = TOOLPATH.excess_tolerance_mm,
    blend_margin_mm: float = TOOLPATH.blend_margin_mm,
    max_distance_mm: float = TOOLPATH.deposit_search_mm,
    min_area_mm2: float = TOOLPATH.deposit_min_area_mm2,
    query: MeshQuery | None = None,
) -> np.ndarray:
    """Vertices of the model covered by deposit, grown by a blend margin.

    Each scan point is projected onto the model (signed distance, positive outside); a
    vertex's excess is the barycentric-weighted mean height of the scan points whose closest
    point lies on one of its faces (:func:`deposit_excess`), counted from the median height
    of all scanned vertices (the scanner's offset). Vertices whose excess exceeds
    ``excess_tolerance_mm`` (and four robust standard deviations of the heights) seed the
    region, which then grows by ``blend_margin_mm`` of geodesic distance along the
    mesh edges (Dijkstra).

    Parameters
    ----------
    scan_points : (k, 3) float
        Scan of the deposited blade, in the model's frame.
    V : (n, 3) float
        Reconstructed (deformed) model.
    F : (m, 3) int
        Its faces.
    excess_tolerance_mm : float
        Height above the model that counts as deposit (above the scan noise).
    blend_margin_mm : float
        Growth of the region into the undamaged surface, >= 0.
    max_distance_mm : float
        Scan points farther than this from the model (fixtures, outliers) are ignored.
    min_area_mm2 : float
        Connected patches of seed vertices with less area are dropped (glint clusters).
    query : MeshQuery, optional
        Precomputed query of ``(V, F)``.

    Returns
    -------
    (n,) bool
        True where the model is to be machined.
    """
    V, F = as_mesh(V, F, name="model")
    P = as_points(scan_points, name="scan_points")
    _check_lengths(excess_tolerance_mm, max_distance_mm, blend_margin_mm)
    excess = deposit_excess(P, V, F, max_distance_mm=max_distance_mm, query=query)
    return _mask_from_excess(
        V,
        F,
        excess,
        excess_tolerance_mm,
        blend_margin_mm=blend_margin_mm,
        min_area_mm2=min_area_mm2,
    )


def _mask_from_excess(V, F, excess, excess_tolerance_mm, *, blend_margin_mm, min_area_mm2):
    """Seed vertices standing above the noise, in large patches, grown by the blend margin."""
    offset, spread = scanner_offset(excess)
    seeds = _large_patches(
        V, F, excess - offset > max(excess_tolerance_mm, 4.0 * spread), min_area_mm2
    )
    mask = np.zeros(len(V), dtype=bool)
    if seeds.size == 0:
        return mask
    mask[seeds] = True
    if blend_margin_mm > 0:
        dist = geodesic_distance(V, F, seeds, limit_mm=blend_margin_mm)
        mask |= dist <= blend_margin_mm
    return mask


def _large_patches(V: np.ndarray, F: np.ndarray, seed: np.ndarray, min_area_mm2: float):
    """Indices of the seed vertices in connected patches of at least ``min_area_mm2``."""
    if not seed.any():
        return np.flatnonzero(seed)
    inside = seed[F].all(axis=1)
    faces = F[inside]
    n = len(V)
    pair = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    graph = csr_matrix((np.ones(len(pair)), (pair[:, 0], pair[:, 1])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    comp_area = np.bincount(comp[faces[:, 0]], weights=face_areas(V, faces), minlength=n)
    return np.flatnonzero(seed & (comp_area[comp] >= min_area_mm2))


def geodesic_distance(
    V: np.ndarray, F: np.ndarray, sources: np.ndarray, *, limit_mm: float = np.inf
) -> np.ndarray:
    """Shortest distance along the mesh edges from a set of source vertices.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
    sources : (s,) int
        Source vertices.
    limit_mm : float
        Stop growing beyond this distance (``inf`` beyond).

    Returns
    -------
    (n,) float
    """
    E = edges(F)
    length = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    n = len(V)
    # Dijkstra needs positive weights; coincident vertices get a tiny one.
    length = np.maximum(length, 1e-12)
    G = csr_matrix(
        (np.concatenate([length, length]), (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])),
        shape=(n, n),
    )
    return dijkstra(G, directed=False, indices=np.asarray(sources), min_only=True, limit=limit_mm)


@dataclass(frozen=True, eq=False)
class DepositedSurface:
    """The as-welded surface on the model's topology (:func:`deposited_surface`).

    Attributes
    ----------
    vertices : (n, 3) float
        The part before machining: the model's vertices, those of the region fitted to the
        scanned weld; the model's faces.
    height : (n,) float
        Displacement of each vertex along the model's vertex normal (mm; 0 outside the
        region, negative where the scan lies under the model).
    scanner_offset_mm : float
        The scanner's offset taken off the scan points (:func:`scanner_offset`).
    n_points : int
        Scan points matched in the last round.
    rms_mm : float
        RMS point-to-plane residual of those points after the fit.
    iterations : int
        Rounds run.
    """

    vertices: np.ndarray
    height: np.ndarray
    scanner_offset_mm: float
    n_points: int
    rms_mm: float
    iterations: int

    def to_dict(self) -> dict:
        """Scalar figures as a plain dict."""
        return {
            "scanner_offset_mm": self.scanner_offset_mm,
            "n_points": self.n_points,
            "rms_mm": self.rms_mm,
            "iterations": self.iterations,
            "max_height_mm": float(self.height.max()) if len(self.height) else 0.0,
        }


@dataclass(frozen=True, eq=False)
class DepositEstimate:
    """The deposit of a model from one projection of the scan (:func:`deposit_estimate`).

    Attributes
    ----------
    mask : (n,) bool
        Vertices to machine (:func:`deposit_mask`).
    surface : DepositedSurface
        The as-welded surface over that region (:func:`deposited_surface`).
    """

    mask: np.ndarray
    surface: DepositedSurface


def deposited_surface(
    scan_points: np.ndarray,
    V: np.ndarray,
    F: np.ndarray,
    mask: np.ndarray,
    *,
    scanner_offset_mm: float | None = None,
    max_distance_mm: float = TOOLPATH.deposit_search_mm,
    query: MeshQuery | None = None,
) -> DepositedSurface:
    """The as-welded surface: the region's vertices fitted to the scanned weld.

    The vertices of ``mask`` move, the others stay on the model. Each scan point near the
    region is projected onto the model once (:class:`~blade_cam.geometry.MeshQuery`); one
    sparse least-squares problem gives the vertex displacements ``d``:

    ``Σ_k (g_k · Σ_c b_kc d_c − (h_k − o))² + λ Σ_ij |d_i − d_j|²``

    (``b_k`` the barycentric coordinates of the point's projection, ``h_k`` its height over
    the model along ``g_k``, ``o`` the scanner offset; a membrane over the mesh edges fills
    vertices no point sees). A point over the inside of a face measures that face's height
    (``g_k`` its normal), so every vertex takes the height of the points on its own faces
    and the neighbourhood follows the local edge length: a bead's crest is not averaged
    with its flanks, nor its toe with the sound surface beyond. A vertex moves along its
    normal, a vertex on a crease (the tip rim, a corner: face normals spreading by more
    than ``DEPOSIT_SURFACE.crease_deg``) in the span of its faces' normals. A point in the
    wedge over a crease lies over no face; it is given to the face of its nearest corner
    it stands farthest out of on the current surface (the as-welded solid there is the
    meeting of the sheets' own offsets), so the weld's corner over the rim stays a corner.
    Rounds re-give those points and trim matches beyond ``trim_sigma`` robust sigmas of
    the fitted surface, up to ``DEPOSIT_SURFACE.iterations``. The start is the mean height
    of the points on each vertex's faces (:func:`deposit_excess`).

    Parameters
    ----------
    scan_points : (k, 3) float
        Scan of the deposited blade, in the model's frame.
    V : (n, 3) float
        Model (the deformed blade before the deposit), outward oriented.
    F : (m, 3) int
    mask : (n,) bool
        Region to fit (:func:`deposit_mask`).
    scanner_offset_mm : float, optional
        Taken off every scan point along its face's normal; default :func:`scanner_offset`
        of the scan's per-vertex heights.
    max_distance_mm : float
        Scan points farther than this from the model are ignored.
    query : MeshQuery, optional
        Precomputed query of ``(V, F)``.

    Returns
    -------
    DepositedSurface
    """
    V, F = as_mesh(V, F, name="model")
    P = as_points(scan_points, name="scan_points")
    m = np.asarray(mask)
    if m.shape != (len(V),) or m.dtype != bool:
        raise BladeCamInputError(
            f"mask: expected ({len(V)},) booleans, one per model vertex, got {m.shape} {m.dtype}"
        )
    cp, keep, excess = _projected_heights(
        P, V, F, query, max_distance_mm=max_distance_mm, outlier_mm=TOOLPATH.deposit_outlier_mm
    )
    near = _not_isolated(P, np.abs(cp.distance) <= max_distance_mm)
    return _fit_surface(P, V, F, m, cp, near, excess, scanner_offset_mm, robust=keep)


def deposit_estimate(
    scan_points: np.ndarray,
    V: np.ndarray,
    F: np.ndarray,
    *,
    excess_tolerance_mm: float = TOOLPATH.excess_tolerance_mm,
    blend_margin_mm: float = TOOLPATH.blend_margin_mm,
    max_distance_mm: float = TOOLPATH.deposit_search_mm,
    min_area_mm2: float = TOOLPATH.deposit_min_area_mm2,
    query: MeshQuery | None = None,
) -> DepositEstimate:
    """The deposit region and the as-welded surface over it, from one projection of the scan.

    :func:`deposit_mask` then :func:`deposited_surface` (same parameters); the scan is
    projected onto the model once.

    Returns
    -------
    DepositEstimate
    """
    V, F = as_mesh(V, F, name="model")
    P = as_points(scan_points, name="scan_points")
    _check_lengths(excess_tolerance_mm, max_distance_mm, blend_margin_mm)
    cp, keep, excess = _projected_heights(
        P, V, F, query, max_distance_mm=max_distance_mm, outlier_mm=TOOLPATH.deposit_outlier_mm
    )
    mask = _mask_from_excess(
        V,
        F,
        excess,
        excess_tolerance_mm,
        blend_margin_mm=blend_margin_mm,
        min_area_mm2=min_area_mm2,
    )
    near = _not_isolated(P, np.abs(cp.distance) <= max_distance_mm)
    surface = _fit_surface(P, V, F, mask, cp, near, excess, None, robust=keep)
    return DepositEstimate(mask, surface)


def _not_isolated(P, near) -> np.ndarray:
    """``near`` without the points that stand apart from the scan (glints, outliers).

    A scanner outlier lies off the surface, far from every other point; a point on a weld's
    steep toe or over a corner has neighbours on the surface around it (which a height
    test against its neighbours' median would drop). A point is isolated when its
    ``DEPOSIT_SURFACE.isolation_neighbours``-th neighbour is farther than
    ``isolation_factor`` times the median such distance.
    """
    idx = np.flatnonzero(near)
    k = DEPOSIT_SURFACE.isolation_neighbours
    if idx.size <= 4 * k:
        return near
    dist, _ = cKDTree(P[idx]).query(P[idx], k=k + 1)
    spread = dist[:, -1]
    out = near.copy()
    out[idx[spread > DEPOSIT_SURFACE.isolation_factor * np.median(spread)]] = False
    return out


def _check_lengths(excess_tolerance_mm, max_distance_mm, blend_margin_mm) -> None:
    for name, value in (
        ("excess_tolerance_mm", excess_tolerance_mm),
        ("max_distance_mm", max_distance_mm),
    ):
        if not (np.isfinite(value) and value > 0):
            raise BladeCamInputError(f"{name}: expected a positive length, got {value}")
    if not (np.isfinite(blend_margin_mm) and blend_margin_mm >= 0):
        raise BladeCamInputError(f"blend_margin_mm: expected a length >= 0, got {blend_margin_mm}")


def _fit_surface(P, V, F, mask, cp, near, excess, offset, *, robust) -> DepositedSurface:
    """:func:`deposited_surface` from the scan's projection ``cp`` onto the model.

    ``excess`` (the start) is the mean height of the points that pass the neighbourhood
    outlier test (``robust``), and so is the first round (no scanner glint in it); the
    later rounds take every point ``near`` the model and trim by their residuals from the
    surface so far: a weld's step toe or a corner has neighbours a millimetre higher or
    lower, which that test drops as outliers, and comes back.
    """
    n = len(V)
    normals = vertex_normals(V, F)
    offset = scanner_offset(excess)[0] if offset is None else float(offset)
    if not mask.any():
        return DepositedSurface(V.copy(), np.zeros(n), offset, 0, 0.0, 0)
    free = np.flatnonzero(mask)
    index = np.full(n, -1, dtype=np.int64)
    index[free] = np.arange(free.size)
    directions, crease = _principal_normals(V, F)
    on_region = near & (index[F[cp.face]] >= 0).any(axis=1)
    sheet, g, wedge = _matches(P, V, F, cp, on_region, crease.any(axis=1))
    A_sheet = _rows(F, cp.face[sheet], cp.barycentric[sheet], g, index)
    r_sheet = cp.distance[sheet] - offset
    P_wedge = P[wedge]
    B = _displacement_basis(free, normals[free], directions[free], crease[free])
    # data weight of each free vertex (its points' squared barycentric coordinates)
    weight = np.asarray(A_sheet.multiply(A_sheet).sum(axis=0)).reshape(-1, 3).sum(axis=1)
    R = B.T @ (_membrane(V, F, index, weight) + _sliding(normals[free], weight)) @ B
    cfg = DEPOSIT_SURFACE
    D = np.zeros((n, 3))
    D[free] = (excess[free] - offset)[:, None] * normals[free]
    rounds, rms, n_used = 0, 0.0, 0
    for it in range(1, cfg.iterations + 1):
        rounds = it
        # the sheets first from the points over their faces; then the wedge points, each
        # on its closest point of that surface
        A_w, r_w = _wedge_rows(P_wedge if it > 1 else P_wedge[:0], V, F, D, offset, index)
        A3 = sp.vstack([A_sheet, A_w]).tocsr()
        r = np.r_[r_sheet, r_w]
        res = A3 @ D[free].ravel() - r
        # trimmed from the current surface: wide while the wedge points still move it (the
        # first rounds), down to ``trim_sigma`` robust sigmas
        sigma = 1.4826 * float(np.median(np.abs(res))) if res.size else 0.0
        wide = cfg.max_distance_mm * cfg.trim_anneal ** (it - 1)
        used = np.abs(res) <= max(cfg.trim_sigma * sigma, cfg.min_trim_mm, wide)
        if it == 1:
            used[: len(r_sheet)] &= robust[sheet]
        A = (A3[used] @ B).tocsr()
        h = factor_spd((A.T @ A + R).tocsc())(A.T @ r[used])
        d = (B @ h).reshape(-1, 3)
        step = float(np.abs(d - D[free]).max())
        D[free] = d
        res = A @ h - r[used]
        rms, n_used = (float(np.sqrt(np.mean(res**2))) if res.size else 0.0), int(used.sum())
        if step < cfg.converged_mm:
            break
    D[free] = _within_envelope(D[free], _envelope(F, cp, near, n)[free])
    D = _unfolded(V, F, D)
    height = np.einsum("ij,ij->i", D, normals)
    return DepositedSurface(V + D, height, offset, n_used, rms, rounds)


def _envelope(F, cp, near, n) -> np.ndarray:
    """Largest scan height over each vertex's faces and those of its one ring (mm).

    ``inf`` where no point lies on them (nothing to bound the vertex by).
    """
    h = np.full(n, -np.inf)
    np.maximum.at(h, F[cp.face[near]].ravel(), np.repeat(np.abs(cp.distance[near]), 3))
    ring = h.copy()
    for c in range(3):
        np.maximum.at(ring, F[:, c], h[F].max(axis=1))
    return np.where(np.isfinite(ring), ring, np.inf)


def _within_envelope(d, bound) -> np.ndarray:
    """Displacements no longer than the scan heights around the vertex.

    Round a curved crease of long faces a vertex can slide along the surface further than
    any point stands: no part of the weld is farther from the model than its scan.
    """
    length = np.linalg.norm(d, axis=1)
    over = length > bound
    d = d.copy()
    d[over] *= (bound[over] / length[over])[:, None]
    return d


#: Rounds of :func:`_unfolded` halving a folding vertex's displacement before it is dropped.
_UNFOLD_ROUNDS = 6


def _unfolded(V, F, D) -> np.ndarray:
    """Displacements ``D`` (n, 3) with those that turn a face of the surface over taken back.

    Where the fit pulls a vertex across its neighbours (long thin crease triangles of a
    foreign nominal's rim), a face of ``V + D`` faces away from the model's face: the
    part's surface folds over itself, and a signed distance to it (pseudo-normal sign)
    then reads points millimetres outside the part as inside it (measured: rapid links
    refused round a capless nominal's tip). The displacements of every vertex of such a
    face are halved, round after round, then dropped (the model's position there): the
    part before machining is never a folded surface.
    """
    n0 = face_normals(V, F)
    D = D.copy()
    k = 0
    while True:  # ends: a dropping round zeroes at least one displaced vertex
        flipped = np.einsum("ij,ij->i", n0, face_normals(V + D, F)) < 0.0
        if not np.any(flipped):
            return D
        verts = np.unique(F[flipped])
        D[verts] *= 0.5 if k < _UNFOLD_ROUNDS else 0.0
        k += 1


def _matches(P, V, F, cp, cand, crease):
    """Scan points that measure one sheet's height, their directions, and the wedge points.

    A point over the inside of a model face measures that face's height along its normal.
    A point closest to an edge or a vertex lies over no face: on a smooth surface it
    measures the height along its closest-point direction; over a crease (the tip rim) it
    lies in the wedge between two sheets (``wedge``): averaged with both it would round the
    weld's corner, so :func:`_wedge_rows` matches it to the current surface. So does a
    point over a face within ``DEPOSIT_SURFACE.crease_band_mm`` of a crease edge: the
    scanner's noise puts points of the other sheet (a deposit flush with the face across
    the crease) on either side of the edge.
    """
    idx = np.flatnonzero(cand)
    bary = cp.barycentric[idx]
    tol = TOOLPATH.barycentric_tolerance
    on_edge = (bary <= tol).any(axis=1)
    corners = F[cp.face[idx]]
    over_crease = on_edge & (crease[corners] & (bary > tol)).any(axis=1)
    # distance of the projection to each edge (edge k faces corner k), crease edges only
    tri = V[corners]
    twice_area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        length = np.linalg.norm(tri[:, j] - tri[:, i], axis=1)
        gap = bary[:, k] * twice_area / np.maximum(length, 1e-300)
        edge_crease = crease[corners[:, i]] & crease[corners[:, j]]
        over_crease |= edge_crease & (gap < DEPOSIT_SURFACE.crease_band_mm)
    wedge = np.zeros(len(P), dtype=bool)
    wedge[idx[over_crease]] = True
    idx, on_edge = idx[~over_crease], on_edge[~over_crease]
    g = face_normals(V, F)[cp.face[idx]]
    u = P[idx] - cp.points[idx]
    length = np.linalg.norm(u, axis=1)
    bend = on_edge & (length > tol)
    g[bend] = u[bend] / (np.sign(cp.distance[idx][bend]) * length[bend])[:, None]
    sheet = np.zeros(len(P), dtype=bool)
    sheet[idx] = True
    return sheet, g, wedge


def _wedge_rows(P, V, F, D, offset, index):
    """Rows of the wedge points: each on its closest point of the current surface.

    Over a crease the as-welded surface may be a sharp corner (the meeting of the sheets'
    own heights) or a rounded one (a bead round a nose): a wedge point pulls the part of
    the current surface closest to it, the corner vertex itself or one of the faces, along
    the direction to it, so the vertex settles on the scanned corner either way.
    """
    nf = int((index >= 0).sum())
    if len(P) == 0:
        return sp.csr_matrix((0, 3 * nf)), np.zeros(0)
    X = V + D
    cp = MeshQuery(X, F).closest(P, signed=True)
    g = P - cp.points
    length = np.linalg.norm(g, axis=1)
    g = g / np.where(length > 0, length * np.sign(cp.distance + (cp.distance == 0)), 1.0)[:, None]
    flat = length <= TOOLPATH.barycentric_tolerance
    g[flat] = face_normals(X, F)[cp.face[flat]]
    x = np.einsum("kc,kcd->kd", cp.barycentric, V[F[cp.face]])
    return _rows(F, cp.face, cp.barycentric, g, index), np.einsum("kd,kd->k", g, P - x) - offset


def _principal_normals(V, F) -> tuple[np.ndarray, np.ndarray]:
    """Principal directions of each vertex's face normals and whether it is on a crease.

    Returns the ``(n, 3, 3)`` eigenvectors (columns, ascending) of the scatter ``Σ n_f
    n_fᵀ`` of the normals of the vertex's faces (each face counts once: a sliver of the
    tip cap at a trailing edge's corner is as much a crease as a large one), and ``(n,
    2)`` booleans: some face's normal leans by more than half of ``crease_deg`` along
    the two smaller directions.
    """
    fn = face_normals(V, F)
    C = np.zeros((len(V), 3, 3))
    outer = fn[:, :, None] * fn[:, None, :]
    for c in range(3):
        np.add.at(C, F[:, c], outer)
    _, U = np.linalg.eigh(C)  # ascending
    lean = np.zeros((len(V), 2))
    for c in range(3):
        np.maximum.at(lean, F[:, c], np.abs(np.einsum("fd,fde->fe", fn, U[F[:, c], :, :2])))
    return U, lean > np.sin(np.radians(DEPOSIT_SURFACE.crease_deg) / 2)


def _displacement_basis(free, normals_free, directions, crease) -> sp.csr_matrix:
    """Directions each free vertex may move in, ``(3 · free, Σ k_i)``.

    A vertex on a smooth sheet moves along its normal only (a deposit is a height over the
    surface; a free 3-D vertex would slide along it to fit the noise). On a crease (the
    tip rim, a corner) it also moves in the other principal directions of its faces'
    normals: the weld's corner over a crease is the meeting point of the sheets' heights.
    """
    nf = free.size
    rows, cols, vals = [np.arange(3 * nf)], [np.repeat(np.arange(nf), 3)], [normals_free.ravel()]
    k = nf
    for e in range(2):
        sel = np.flatnonzero(crease[:, e])
        if sel.size:
            rows.append((3 * sel[:, None] + np.arange(3)).ravel())
            cols.append(np.repeat(k + np.arange(sel.size), 3))
            vals.append(directions[sel, :, e].ravel())
            k += sel.size
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * nf, k)
    )


def _rows(F, face, bary, g, index) -> sp.csr_matrix:
    """Rows ``g_k · Σ_c b_kc d_c`` over the free corners of each matched point."""
    k = len(face)
    col = index[F[face]]  # (k, 3)
    rows = np.repeat(np.arange(k), 9).reshape(k, 3, 3)
    cols = 3 * col[:, :, None] + np.arange(3)[None, None, :]
    vals = bary[:, :, None] * g[:, None, :]
    ok = np.broadcast_to((col >= 0)[:, :, None], (k, 3, 3))
    return sp.csr_matrix((vals[ok], (rows[ok], cols[ok])), shape=(k, 3 * int((index >= 0).sum())))


def _membrane(V, F, index, weight) -> sp.csr_matrix:
    """``Σ_ij (n_ij · (d_i − d_j))²`` over the edges touching a free vertex, ``(3 · free,)²``.

    ``n_ij`` is the mean normal of the edge's faces: the term smooths the height of the
    deposit within a sheet (fills vertices no point sees) and leaves the displacement
    across a crease free (a rim vertex moves out with the flank and up with the cap). A
    fixed neighbour has displacement 0. Each edge weighs ``smoothing + sparse_smoothing /
    (1 + w)``, ``w`` the data weight (squared barycentric coordinates of the points) of
    its free vertices: where a vertex's faces hold a point or less its height is its
    neighbours', not one noisy point's. A tiny ridge keeps a region no point sees and no
    fixed vertex holds solvable.
    """
    nf = int((index >= 0).sum())
    m = len(F)
    half = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    key, inverse = np.unique(half, axis=0, return_inverse=True)
    normal = np.zeros((len(key), 3))
    np.add.at(normal, inverse.ravel(), np.tile(face_normals(V, F), (3, 1))[: 3 * m])
    normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-300)[:, None]
    col = index[key]  # (e, 2)
    sel = (col >= 0).any(axis=1)
    col, normal = col[sel], normal[sel]
    w = np.where(col >= 0, weight[np.maximum(col, 0)], np.nan)
    cfg = DEPOSIT_SURFACE
    lam = cfg.smoothing + cfg.sparse_smoothing / (1.0 + np.nanmean(w, axis=1))
    normal = normal * np.sqrt(lam)[:, None]
    e = np.arange(len(col))
    rows, cols, vals = [], [], []
    for side, sign in ((0, 1.0), (1, -1.0)):
        ok = col[:, side] >= 0
        rows.append(np.repeat(e[ok], 3))
        cols.append((3 * col[ok, side][:, None] + np.arange(3)).ravel())
        vals.append(sign * normal[ok].ravel())
    G = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(len(col), 3 * nf),
    )
    return G.T @ G + 1e-9 * sp.identity(3 * nf)


def _sliding(normals_free, weight) -> sp.csr_matrix:
    """``Σ_i μ_i |(I − m_i m_iᵀ) d_i|²``: a crease vertex sliding along the surface.

    A crease vertex moves in the span of its faces' normals; round a curved nose of long
    faces the points barely tell how far it slides along it. ``μ_i`` is
    ``DEPOSIT_SURFACE.sliding`` times the vertex's data weight (plus one): sliding costs
    as much as a residual of that share on its own points. A smooth vertex moves along
    ``m_i`` only (no term).
    """
    mu = DEPOSIT_SURFACE.sliding * (1.0 + weight)
    T = np.eye(3)[None] - normals_free[:, :, None] * normals_free[:, None, :]
    return sp.block_diag(list(mu[:, None, None] * T), format="csr")
