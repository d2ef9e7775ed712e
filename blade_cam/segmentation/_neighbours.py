"""Neighbour lists of the segmentation layer as one list of (point, neighbour) pairs.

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


def neighbour_pairs(neighbours, count: int, *, name: str = "neighbours"):
    """Directed neighbour pairs ``(i, j)``: ``j`` is a neighbour of ``i``.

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
    rows, cols : (e,) int64 ndarray
        Pairs without self pairs or repeats, grouped by ``rows`` in increasing order.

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
        stored = (coo.data != 0) & (coo.row != coo.col)
        graph = sp.csr_matrix(
            (np.ones(int(stored.sum()), dtype=np.int32), (coo.row[stored], coo.col[stored])),
            shape=(count, count),
        )
        graph.sum_duplicates()
        rows = np.repeat(np.arange(count, dtype=np.int64), np.diff(graph.indptr))
        return rows, graph.indices.astype(np.int64)
    arr = np.asarray(neighbours)
    if arr.ndim != 2 or arr.shape[0] != count:
        raise BladeCamInputError(
            f"{name}: expected ({count}, K) neighbour indices or a sparse adjacency, "
            f"got shape {arr.shape}"
        )
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise BladeCamInputError(f"{name}: neighbour indices must be integers, got {arr.dtype}")
    cols = np.sort(arr.astype(np.int64), axis=1)
    rows = np.broadcast_to(np.arange(count, dtype=np.int64)[:, None], cols.shape)
    valid = (cols >= 0) & (cols < count) & (cols != rows)
    valid[:, 1:] &= cols[:, 1:] != cols[:, :-1]
    return rows[valid], cols[valid]
