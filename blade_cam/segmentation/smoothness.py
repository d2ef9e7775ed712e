"""Smoothness of a curvature field: the local variance of Eq. 1 of Su et al."""

from __future__ import annotations

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.segmentation._neighbours import neighbour_pairs


def smoothness(curvature, neighbours) -> np.ndarray:
    """Variance of the curvature around each point (Su et al., Eq. 1).

    ``S_i = sum_{j in N_i} (C_j - C_i)**2 / n_i`` with ``N_i`` the neighbours of point
    ``i`` and ``n_i = |N_i|``. A weld bead, a rough deposit or an outlier has a curvature
    that changes from point to point and so a large ``S``; an undamaged flank has ``S``
    near the variance of the curvature estimator's noise.

    Parameters
    ----------
    curvature : (k,) float
        Mean curvature ``C`` per point (1/mm).
    neighbours : (k, K) int array_like or (k, k) scipy sparse matrix
        Neighbours of each point: index lists (e.g. ``cKDTree.query(P, K)[1]``, entries
        ``< 0`` or ``>= k`` ignored) or a sparse adjacency whose stored non-zeros are the
        neighbours. The point itself is never counted (a k-NN row that starts with the
        point itself has ``n_i = K - 1``).

    Returns
    -------
    (k,) float64
        ``S_i`` in 1/mm². ``inf`` for a point without any neighbour (it cannot be shown to
        be smooth, so any threshold rejects it).

    Raises
    ------
    BladeCamInputError
        ``curvature`` not a finite 1-D array, or ``neighbours`` of the wrong shape.
    """
    c = np.asarray(curvature, dtype=np.float64)
    if c.ndim != 1:
        raise BladeCamInputError(f"curvature: expected a (k,) array, got shape {c.shape}")
    if not np.isfinite(c).all():
        raise BladeCamInputError("curvature: non-finite value (NaN or inf)")
    rows, cols = neighbour_pairs(neighbours, len(c))
    count = np.bincount(rows, minlength=len(c))
    squared = (c[cols] - c[rows]) ** 2
    total = np.bincount(rows, weights=squared, minlength=len(c))
    out = np.full(len(c), np.inf)
    has = count > 0
    out[has] = total[has] / count[has]
    return out
