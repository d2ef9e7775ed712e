"""Neighbour lists of the segmentation layer as one sparse structure.

Both :func:`~blade_cam.segmentation.smoothness.smoothness` and
:func:`~blade_cam.segmentation.region_growing.region_grow` accept neighbours in either of
the two forms that come out of the rest of the code base:

* a ``(k, K)`` integer array, row ``i`` listing the neighbours of point ``i`` — what
  ``scipy.spatial.cKDTree.query(points, K)`` returns. Entries ``< 0`` or ``>= k`` mean
  "no neighbour" (``cKDTree`` pads with ``k`` when ``distance_upper_bound`` is hit);
* a ``(k, k)`` scipy sparse matrix whose stored non-zero entries ``(i, j)`` make ``j`` a
  neighbour of ``i`` (e.g. :func:`blade_cam.geometry.mesh_ops.vertex_adjacency`).

In both forms a point is never its own neighbour (self entries are dropped) and repeated
entries count once.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from blade_cam.errors import BladeCamInputError


def neighbour_graph(neighbours, count: int, *, name: str = "neighbours") -> sp.csr_matrix:
    """Directed neighbour graph as a binary CSR matrix without self loops.

    Parameters
    ----------
    neighbours : (k, K) int array_like or (k, k) scipy sparse matrix
        Neighbour index lists or adjacency (see the module docstring).
    count : int
        Number of points ``k``.
    name : str
        Parameter name used in error messages.

    Returns
    -------
    (k, k) scipy.sparse.csr_matrix of int8
        ``A[i, j] = 1`` when ``j`` is a neighbour of ``i`` (sorted indices, no duplicates).

    Raises
    ------
    BladeCamInputError
        Wrong shape, non-integer indices.
    """
    if sp.issparse(neighbours):
        if neighbours.shape != (count, count):
            raise BladeCamInputError(
                f"{name}: expected a ({count}, {count}) sparse adjacency, "
                f"got shape {neighbours.shape}"
            )
        coo = sp.coo_matrix(neighbours)
        stored = coo.data != 0
        rows = coo.row[stored].astype(np.int64)
        cols = coo.col[stored].astype(np.int64)
    else:
        arr = np.asarray(neighbours)
        if arr.ndim != 2 or arr.shape[0] != count:
            raise BladeCamInputError(
                f"{name}: expected ({count}, K) neighbour indices or a sparse adjacency, "
                f"got shape {arr.shape}"
            )
        if arr.size and not np.issubdtype(arr.dtype, np.integer):
            raise BladeCamInputError(f"{name}: neighbour indices must be integers, got {arr.dtype}")
        rows = np.repeat(np.arange(count, dtype=np.int64), arr.shape[1])
        cols = arr.reshape(-1).astype(np.int64)
        valid = (cols >= 0) & (cols < count)
        rows, cols = rows[valid], cols[valid]
    off_diagonal = rows != cols
    rows, cols = rows[off_diagonal], cols[off_diagonal]
    graph = sp.csr_matrix((np.ones(len(rows), dtype=np.int32), (rows, cols)), shape=(count, count))
    graph.sum_duplicates()
    graph.sort_indices()
    graph.data = np.ones(len(graph.data), dtype=np.int8)
    return graph
