"""Cotangent Laplacian and mass matrices of a triangle mesh (sparse, vectorised)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.mesh_ops import _mesh
from blade_cam.tolerances import GEOMETRY


def _corner_cotangents(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Cotangent of the angle at each corner of each triangle, ``(m, 3)``.

    Column ``k`` is the angle at corner ``k``, opposite the edge ``(k+1, k+2)``.
    """
    tri = V[F]
    cot = np.empty((len(F), 3))
    for k in range(3):
        a = tri[:, (k + 1) % 3] - tri[:, k]
        b = tri[:, (k + 2) % 3] - tri[:, k]
        dot = np.einsum("ij,ij->i", a, b)
        cross = np.linalg.norm(np.cross(a, b), axis=1)
        cot[:, k] = dot / np.maximum(cross, GEOMETRY.degenerate_area_mm2)
    return cot


def cotangent_weights(
    V: np.ndarray, F: np.ndarray, *, clamp_negative: bool = False
) -> sp.csr_matrix:
    """Symmetric cotangent weights ``w_ij = ½ (cot α_ij + cot β_ij)``.

    Parameters
    ----------
    V : (n, 3) float
        Vertices.
    F : (m, 3) int
        Triangles.
    clamp_negative : bool, optional
        Replace negative weights (edges opposite obtuse angles) by 0, which makes every
        weight usable as an ARAP edge weight.

    Returns
    -------
    (n, n) scipy.sparse.csr_matrix
        Zero diagonal; a boundary edge has the single term ``½ cot α``.
    """
    V, F = _mesh(V, F)
    n = len(V)
    cot = _corner_cotangents(V, F)
    rows, cols, vals = [], [], []
    for k in range(3):
        i = F[:, (k + 1) % 3]
        j = F[:, (k + 2) % 3]
        rows += [i, j]
        cols += [j, i]
        vals += [0.5 * cot[:, k], 0.5 * cot[:, k]]
    W = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    )
    W.sum_duplicates()
    if clamp_negative:
        W.data = np.maximum(W.data, 0.0)
        W.eliminate_zeros()
    return W


def cotangent_laplacian(
    V: np.ndarray, F: np.ndarray, *, clamp_negative: bool = False
) -> sp.csr_matrix:
    """Cotangent Laplacian ``L = D - W`` (symmetric positive semidefinite).

    Parameters
    ----------
    V : (n, 3) float
        Vertices.
    F : (m, 3) int
        Triangles.
    clamp_negative : bool, optional
        Passed to :func:`cotangent_weights`.

    Returns
    -------
    (n, n) scipy.sparse.csr_matrix
        ``(L x)_i = Σ_j w_ij (x_i - x_j)``; ``M⁻¹ L x = -Δx = 2 H n``.
    """
    W = cotangent_weights(V, F, clamp_negative=clamp_negative)
    D = sp.diags(np.asarray(W.sum(axis=1)).ravel())
    return (D - W).tocsr()


def mass_matrix(V: np.ndarray, F: np.ndarray, *, kind: str = "voronoi") -> sp.dia_matrix:
    """Lumped (diagonal) mass matrix: the area around each vertex.

    Parameters
    ----------
    V : (n, 3) float
        Vertices.
    F : (m, 3) int
        Triangles.
    kind : {"voronoi", "barycentric"}
        ``"voronoi"`` is Meyer et al.'s mixed Voronoi area (Voronoi cells in non-obtuse
        triangles, half / quarter of the area in obtuse ones); ``"barycentric"`` gives a
        third of each adjacent triangle's area.

    Returns
    -------
    (n, n) scipy.sparse.dia_matrix
        Diagonal of areas in mm²; rows sum to the total area.
    """
    if kind not in ("voronoi", "barycentric"):
        raise BladeCamInputError(f"kind: expected 'voronoi' or 'barycentric', got {kind!r}")
    V, F = _mesh(V, F)
    n = len(V)
    tri = V[F]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if kind == "barycentric":
        corner_area = np.repeat(area[:, None] / 3.0, 3, axis=1)
    else:
        cot = _corner_cotangents(V, F)
        # Squared length of the edge opposite each corner.
        sq = np.stack(
            [np.sum((tri[:, (k + 2) % 3] - tri[:, (k + 1) % 3]) ** 2, axis=1) for k in range(3)],
            axis=1,
        )
        corner_area = np.empty((len(F), 3))
        for k in range(3):
            # Voronoi area at corner k: 1/8 (|e_j|² cot θ_j + |e_jj|² cot θ_jj) over the two
            # edges incident to k (opposite the other two corners).
            j, jj = (k + 1) % 3, (k + 2) % 3
            corner_area[:, k] = (sq[:, j] * cot[:, j] + sq[:, jj] * cot[:, jj]) / 8.0
        obtuse = cot < 0.0
        any_obtuse = obtuse.any(axis=1)
        corner_area[any_obtuse] = np.where(
            obtuse[any_obtuse], area[any_obtuse, None] / 2.0, area[any_obtuse, None] / 4.0
        )
    diag = np.bincount(F.ravel(), weights=corner_area.ravel(), minlength=n)
    return sp.dia_matrix((diag[None, :], [0]), shape=(n, n))
