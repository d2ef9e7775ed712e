"""The weld deposit on a reconstructed blade: where the scan stands above the model.

Su et al. (Section 4.3): "the deposited region was determined and extracted for tool path
generation". :func:`deposit_excess` measures the scan's height above the model at every
vertex; :func:`deposit_mask` takes the vertices whose excess stands above the scanner's
noise (patches large enough to be weld, not glints) and grows the region by a blend margin
into the sound surface (:func:`geodesic_distance` along the mesh edges).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import edges, face_areas
from blade_cam.io.validation import as_mesh, as_points
from blade_cam.tolerances import TOOLPATH

__all__ = ["deposit_excess", "deposit_mask", "geodesic_distance"]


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
    P = np.asarray(scan_points, dtype=np.float64)
    q = MeshQuery(V, F) if query is None else query
    cp = q.closest(P, signed=True)
    keep = np.abs(cp.distance) <= max_distance_mm
    if np.isfinite(outlier_mm) and keep.sum() > TOOLPATH.deposit_outlier_neighbours:
        idx = np.flatnonzero(keep)
        k = TOOLPATH.deposit_outlier_neighbours + 1
        _, nbr = cKDTree(P[idx]).query(P[idx], k=k)
        local = np.median(cp.distance[idx][nbr], axis=1)
        keep[idx] = np.abs(cp.distance[idx] - local) <= outlier_mm
    n = len(V)
    corners = F[cp.face[keep]].ravel()
    w = cp.barycentric[keep].ravel()
    h = np.repeat(cp.distance[keep], 3)
    sum_w = np.bincount(corners, weights=w, minlength=n)
    sum_h = np.bincount(corners, weights=w * h, minlength=n)
    return np.where(sum_w > 0, sum_h / np.where(sum_w > 0, sum_w, 1.0), 0.0)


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
    for name, value in (
        ("excess_tolerance_mm", excess_tolerance_mm),
        ("max_distance_mm", max_distance_mm),
    ):
        if not (np.isfinite(value) and value > 0):
            raise BladeCamInputError(f"{name}: expected a positive length, got {value}")
    if not (np.isfinite(blend_margin_mm) and blend_margin_mm >= 0):
        raise BladeCamInputError(f"blend_margin_mm: expected a length >= 0, got {blend_margin_mm}")
    excess = deposit_excess(P, V, F, max_distance_mm=max_distance_mm, query=query)
    # A scanner reads the whole surface a little high or low (the paper's noise has a
    # 0.02 mm mean): heights count from the median height of the scanned vertices, and the
    # threshold is at least four robust standard deviations of the per-vertex height.
    scanned = excess != 0.0
    offset, spread = 0.0, 0.0
    if scanned.sum() >= 10:
        offset = float(np.median(excess[scanned]))
        spread = 1.4826 * float(np.median(np.abs(excess[scanned] - offset)))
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
