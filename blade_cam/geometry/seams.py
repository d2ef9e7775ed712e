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
        Vertices are coincident when they fall on the same point of a grid of this size
        (default ``GEOMETRY.coincident_mm``; the copies of a seam vertex are written from
        the same number, so they are equal, not merely close).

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
    tol = GEOMETRY.coincident_mm if tolerance_mm is None else float(tolerance_mm)
    key = np.round(V[rim] / tol).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    target = np.arange(n)
    target[rim] = rim[first[inverse.reshape(-1)]]  # each rim vertex -> first of its group
    if np.all(target == np.arange(n)):
        return identity
    keep_vertex = target == np.arange(n)
    rank = np.cumsum(keep_vertex) - 1
    to_welded = rank[target]
    Fw = _distinct_faces(to_welded[F])
    return SeamWeld(V[keep_vertex], Fw, to_welded, int(n - keep_vertex.sum()))


def _distinct_faces(F: np.ndarray) -> np.ndarray:
    """``F`` without rows that repeat a corner or an earlier row's triangle (any winding)."""
    ok = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])
    _, first = np.unique(np.sort(F, axis=1), axis=0, return_index=True)
    keep = np.zeros(len(F), dtype=bool)
    keep[first] = True
    keep &= ok
    return F if keep.all() else F[keep]
