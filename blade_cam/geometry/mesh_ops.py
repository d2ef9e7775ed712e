"""Elementary quantities of a triangle mesh: normals, areas, edges, adjacency, orientation.

All functions are pure and vectorised; a mesh is a pair ``(V, F)`` of ``(n, 3) float64``
vertices and ``(m, 3) int64`` faces.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from blade_cam.errors import BladeCamInputError
from blade_cam.tolerances import GEOMETRY


def _faces(F: np.ndarray, *, name: str = "faces") -> np.ndarray:
    F = np.asarray(F)
    if F.ndim != 2 or F.shape[1] != 3:
        raise BladeCamInputError(f"{name}: expected (m, 3) triangle indices, got {F.shape}")
    if F.size and not np.issubdtype(F.dtype, np.integer):
        raise BladeCamInputError(f"{name}: expected integer indices, got {F.dtype}")
    return F.astype(np.int64, copy=False)


def _mesh(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    V = np.asarray(V, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise BladeCamInputError(f"vertices: expected (n, 3) coordinates, got {V.shape}")
    F = _faces(F)
    if F.size and (F.min() < 0 or F.max() >= len(V)):
        raise BladeCamInputError(
            f"faces: indices must lie in [0, {len(V)}), got [{F.min()}, {F.max()}]"
        )
    return V, F


def _unit(v: np.ndarray) -> np.ndarray:
    """Rows of ``v`` scaled to unit length; zero rows stay zero."""
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    out = np.zeros_like(v)
    np.divide(v, norm, out=out, where=norm > GEOMETRY.degenerate_length_mm**2)
    return out


def face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Unit normal of every triangle, by the right-hand rule on its vertex order.

    Parameters
    ----------
    V : (n, 3) float
        Vertices.
    F : (m, 3) int
        Triangles.

    Returns
    -------
    (m, 3) float
        Unit normals; a degenerate triangle gets the zero vector.
    """
    V, F = _mesh(V, F)
    tri = V[F]
    return _unit(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))


def face_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area of every triangle.

    Parameters
    ----------
    V : (n, 3) float
        Vertices.
    F : (m, 3) int
        Triangles.

    Returns
    -------
    (m,) float
        Areas in mm².
    """
    V, F = _mesh(V, F)
    tri = V[F]
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals.

    Parameters
    ----------
    V : (n, 3) float
        Vertices.
    F : (m, 3) int
        Triangles.

    Returns
    -------
    (n, 3) float
        Unit normals; a vertex in no (non-degenerate) triangle gets the zero vector.
    """
    V, F = _mesh(V, F)
    tri = V[F]
    # The un-normalised cross product is the normal times twice the area.
    weighted = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    acc = np.zeros_like(V)
    for corner in range(3):
        np.add.at(acc, F[:, corner], weighted)
    return _unit(acc)


def edges(F: np.ndarray) -> np.ndarray:
    """Unique undirected edges.

    Parameters
    ----------
    F : (m, 3) int
        Triangles.

    Returns
    -------
    (e, 2) int64
        Edges ``(i, j)`` with ``i < j``, sorted lexicographically.
    """
    unique, _ = _edge_face_counts(F)
    return unique


def vertex_adjacency(F: np.ndarray, n: int) -> sp.csr_matrix:
    """Symmetric 0/1 vertex adjacency matrix.

    Parameters
    ----------
    F : (m, 3) int
        Triangles.
    n : int
        Number of vertices.

    Returns
    -------
    (n, n) scipy.sparse.csr_matrix of float64
        ``A[i, j] = 1`` when ``i`` and ``j`` share an edge.
    """
    E = edges(F)
    if E.size and E.max() >= n:
        raise BladeCamInputError(f"n: faces refer to vertex {E.max()} but n is {n}")
    ones = np.ones(2 * len(E))
    rows = np.concatenate([E[:, 0], E[:, 1]])
    cols = np.concatenate([E[:, 1], E[:, 0]])
    return sp.csr_matrix((ones, (rows, cols)), shape=(n, n))


def _pair_keys(pairs: np.ndarray) -> tuple[np.ndarray, int]:
    """Encode (k, 2) non-negative index pairs as int64 keys ``i * base + j``."""
    base = int(pairs.max()) + 1 if pairs.size else 1
    return pairs[:, 0] * base + pairs[:, 1], base


def _edge_face_counts(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (sorted pairs, lexicographic order) and their face counts."""
    F = _faces(F)
    directed = np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    keys, base = _pair_keys(directed)
    ukeys, counts = np.unique(keys, return_counts=True)
    return np.stack([ukeys // base, ukeys % base], axis=1), counts


def boundary_edges(F: np.ndarray) -> np.ndarray:
    """Edges used by exactly one triangle.

    Parameters
    ----------
    F : (m, 3) int
        Triangles.

    Returns
    -------
    (b, 2) int64
        Boundary edges ``(i, j)`` with ``i < j``.
    """
    unique, counts = _edge_face_counts(F)
    return unique[counts == 1]


def is_closed(F: np.ndarray) -> bool:
    """Whether every edge is shared by exactly two triangles (a closed 2-manifold).

    Parameters
    ----------
    F : (m, 3) int
        Triangles.

    Returns
    -------
    bool
    """
    _, counts = _edge_face_counts(F)
    return bool(len(counts) > 0 and np.all(counts == 2))


def is_consistently_oriented(F: np.ndarray) -> bool:
    """Whether neighbouring triangles traverse their shared edges in opposite directions.

    Parameters
    ----------
    F : (m, 3) int
        Triangles.

    Returns
    -------
    bool
        False when a directed edge occurs twice (two neighbours disagree, or the edge is
        non-manifold).
    """
    F = _faces(F)
    keys, _ = _pair_keys(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2))
    _, counts = np.unique(keys, return_counts=True)
    return bool(np.all(counts == 1))


def consistent_winding(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``F`` with every connected patch wound one way: the way most of its area is wound.

    A few triangles turned over (an exporter's slip, a hand-edited mesh) are turned back;
    which side is outside stays the caller's (a patch whose given winding is mostly inward
    stays inward; an open plate keeps the side its faces mostly face). Rows keep their
    vertex sets; a consistently wound mesh is returned as it is.

    Parameters
    ----------
    V : (n, 3) float
        Vertices.
    F : (m, 3) int
        Triangles.

    Returns
    -------
    (m, 3) int64
        Same rows, some reversed. Where an edge is non-manifold or the patch is not
        orientable (a Möbius strip) no winding is consistent: breadth-first order decides.
    """
    V, F = _mesh(V, F)
    if len(F) == 0 or is_consistently_oriented(F):
        return F
    import igl

    FF, patch = igl.bfs_orient(np.ascontiguousarray(F))
    FF = np.asarray(FF, dtype=np.int64)
    patch = np.asarray(patch, dtype=np.int64).ravel()
    same = np.zeros(len(F), dtype=bool)
    for k in range(3):  # a row is kept when it is a rotation of the given one
        same |= np.all(FF == np.roll(F, k, axis=1), axis=1)
    area = face_areas(V, F)
    reversed_area = np.bincount(patch, weights=area * ~same, minlength=patch.max() + 1)
    total = np.bincount(patch, weights=area, minlength=patch.max() + 1)
    back = (reversed_area > 0.5 * total)[patch]  # the patch's majority was reversed: undo
    FF[back] = FF[back][:, ::-1]
    return FF


def sample_surface(V: np.ndarray, F: np.ndarray, n: int, *, seed: int = 0) -> np.ndarray:
    """``n`` points spread uniformly over the surface (area-weighted faces, seeded).

    Parameters
    ----------
    V : (n, 3) float
        Vertices.
    F : (m, 3) int
        Triangles, of positive total area.
    n : int
        Points wanted.
    seed : int

    Returns
    -------
    (n, 3) float
    """
    V, F = _mesh(V, F)
    w = face_areas(V, F)
    rng = np.random.default_rng(seed)
    f = np.minimum(np.searchsorted(np.cumsum(w) / w.sum(), rng.random(n)), len(F) - 1)
    r = rng.random((n, 2))
    fold = r.sum(axis=1) > 1.0
    r[fold] = 1.0 - r[fold]
    a, b, c = (V[F[f, i]] for i in range(3))
    return a + r[:, :1] * (b - a) + r[:, 1:] * (c - a)


def signed_volume(V: np.ndarray, F: np.ndarray) -> float:
    """Signed enclosed volume; positive for a closed mesh with outward normals.

    Parameters
    ----------
    V : (n, 3) float
        Vertices.
    F : (m, 3) int
        Triangles.

    Returns
    -------
    float
        Volume in mm³ (divergence theorem, centred on the vertex mean for accuracy).
    """
    V, F = _mesh(V, F)
    if len(V) == 0:
        return 0.0
    tri = V[F] - V.mean(axis=0)
    return float(np.einsum("ij,ij->", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0)


def mesh_components(F: np.ndarray, n: int) -> np.ndarray:
    """Connected component of every vertex (through shared edges).

    Parameters
    ----------
    F : (m, 3) int
        Triangles.
    n : int
        Number of vertices; a vertex in no triangle is its own component.

    Returns
    -------
    (n,) int64
        Component index per vertex, numbered from 0 in order of first vertex.
    """
    _, labels = connected_components(vertex_adjacency(F, n), directed=False)
    return labels.astype(np.int64)
