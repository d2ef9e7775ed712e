"""Seams of a nominal mesh: coincident boundary vertices merged for the fit.

CAD exporters often tessellate a B-rep face by face and write each face's boundary
vertices again (a seam of duplicated vertices along every face edge), and some write a
triangle soup (three vertices of its own per triangle). The file's vertex order is the
output's contract (vertex ``i`` of a reconstruction is vertex ``i`` of the file), so the
readers keep it; but a fit that uses the mesh's connectivity (winding, regions, thickness
pairs, the residual field's Laplacian) sees every seam as a cut. :func:`weld_seams` merges
only *boundary* vertices that coincide (a closed shell, or separate closed shells that
merely touch, are left as they are) and returns the map back to the file's vertices.
Triangles written twice (either winding) and triangles with a repeated corner (an STL or
mesher artefact) are dropped from the fit's faces too: they make an edge look shared by
three or four triangles, so no consistent winding exists.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blade_cam.geometry.mesh_ops import boundary_edges
from blade_cam.tolerances import GEOMETRY

__all__ = ["SeamWeld", "weld_seams"]


@dataclass(frozen=True, eq=False)
class SeamWeld:
    """A mesh with its seams merged, and the way back to the given vertices.

    Parameters
    ----------
    vertices : (p, 3) float
        Merged vertices (the first of each coincident group, in order of appearance).
    faces : (q, 3) int
        The given faces on the merged vertices, in order; those that collapse (a repeated
        corner) and repeats of an earlier triangle (either winding) dropped.
    to_welded : (n,) int
        Merged vertex of each given vertex: ``values_given = values_merged[to_welded]``.
    merged : int
        Given vertices merged into another one (0: nothing to do).
    """

    vertices: np.ndarray
    faces: np.ndarray
    to_welded: np.ndarray
    merged: int


def weld_seams(V: np.ndarray, F: np.ndarray, *, tolerance_mm: float | None = None) -> SeamWeld:
    """Merge coincident boundary vertices (seams, triangle soups).

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
    tolerance_mm : float, optional
        Boundary vertices closer than this are coincident (default: the larger of
        ``GEOMETRY.coincident_mm`` and ``GEOMETRY.seam_float32_ulps`` single-precision
        steps at the mesh's largest coordinate: the copies of a seam vertex computed
        apart, e.g. a face-by-face export moved in float32, differ in their last bits).
        Two vertices joined by an edge, or closer to each other than a tenth of their
        shortest edge is not, never merge: a fine mesh keeps its short edges.

    Returns
    -------
    SeamWeld
    """
    V = np.asarray(V, dtype=np.float64)
    F = _distinct_faces(np.asarray(F, dtype=np.int64))
    n = len(V)
    identity = SeamWeld(V, F, np.arange(n), 0)
    rim = np.unique(boundary_edges(F))
    if len(rim) < 2:
        return identity
    target = _first_of_groups(V, F, rim, _tolerance(V, F, tolerance_mm))
    if np.all(target == np.arange(n)):
        return identity
    keep_vertex = target == np.arange(n)
    rank = np.cumsum(keep_vertex) - 1
    to_welded = rank[target]
    Fw = _distinct_faces(to_welded[F])
    return SeamWeld(V[keep_vertex], Fw, to_welded, int(n - keep_vertex.sum()))


def _tolerance(V: np.ndarray, F: np.ndarray, tolerance_mm: float | None) -> float:
    if tolerance_mm is not None:
        return float(tolerance_mm)
    scale = float(np.abs(V[np.unique(F)]).max()) if len(F) else 0.0
    ulp = GEOMETRY.seam_float32_ulps * float(np.finfo(np.float32).eps) * scale
    return max(GEOMETRY.coincident_mm, ulp)


def _first_of_groups(V: np.ndarray, F: np.ndarray, rim: np.ndarray, tol: float) -> np.ndarray:
    """Each vertex's target: the first rim vertex of its group of coincident ones.

    Pairs of rim vertices within ``tol`` (a k-d tree; an exact grid would split a jittered
    pair straddling a cell boundary), not joined by an edge and closer than a tenth of
    their shortest edge, are joined; groups are their connected components.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = len(V)
    target = np.arange(n)
    pairs = cKDTree(V[rim]).query_pairs(tol, output_type="ndarray")
    if len(pairs) == 0:
        return target
    a, b = rim[pairs[:, 0]], rim[pairs[:, 1]]
    E = np.sort(np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    length = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    shortest = np.full(n, np.inf)
    np.minimum.at(shortest, E[:, 0], length)
    np.minimum.at(shortest, E[:, 1], length)
    gap = np.linalg.norm(V[a] - V[b], axis=1)
    joined = np.isin(a * n + b, E[:, 0] * n + E[:, 1])  # a < b: query_pairs sorts them
    ok = ~joined & (gap < 0.1 * np.minimum(shortest[a], shortest[b]))
    if not ok.any():
        return target
    a, b = a[ok], b[ok]
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    first = np.full(comp.max() + 1, n)
    np.minimum.at(first, comp, np.arange(n))
    return first[comp]


def _distinct_faces(F: np.ndarray) -> np.ndarray:
    """``F`` without rows that repeat a corner or an earlier row's triangle (any winding)."""
    ok = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])
    _, first = np.unique(np.sort(F, axis=1), axis=0, return_index=True)
    keep = np.zeros(len(F), dtype=bool)
    keep[first] = True
    keep &= ok
    return F if keep.all() else F[keep]
