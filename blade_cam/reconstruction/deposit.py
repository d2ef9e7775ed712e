"""Scan points on the weld deposit, and the scan noise level.

Both are measured against the current model during the reconstruction: the deposit is a
large connected excess of material outside the model, the noise the spread of points about
local planes.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["deposit_mask", "local_noise_mm"]


def deposit_mask(
    points: np.ndarray, signed_distance: np.ndarray, *, noise_mm: float, margin_mm: float = 2.5
) -> np.ndarray:
    """Scan points on or next to the weld deposit (material outside the model).

    Points more than ``max(0.1 mm, 5 noise)`` outside the model that have many such
    neighbours (a deposit is a large connected excess, outliers are isolated) are the
    deposit core; every point within ``margin_mm`` of the core is excluded, which removes
    the blend zone where the deposit thins out to nothing.

    Parameters
    ----------
    points : (k, 3) float
    signed_distance : (k,) float
        Signed distance to the current model (positive outside).
    noise_mm : float
        Scan noise estimate.
    margin_mm : float
        Exclusion distance around the deposit core (mm).

    Returns
    -------
    (k,) bool
    """
    out = np.zeros(len(points), dtype=bool)
    outward = np.flatnonzero(signed_distance > max(0.1, 5.0 * noise_mm))
    if len(outward) < 10:
        return out
    tree = cKDTree(points[outward])
    counts = np.asarray(tree.query_ball_point(points[outward], r=1.0, return_length=True))
    core = outward[counts >= 10]
    if len(core) == 0:
        return out
    d, _ = cKDTree(points[core]).query(points, distance_upper_bound=margin_mm)
    return np.isfinite(d)


def local_noise_mm(points: np.ndarray, *, samples: int = 2000, k: int = 24, seed: int = 0) -> float:
    """Scan noise estimated from local plane fits (median RMS off-plane distance).

    Parameters
    ----------
    points : (p, 3) float
        Scan points of smooth surfaces.
    samples : int
        Points at which a plane is fitted to the ``k`` nearest neighbours.
    k : int
        Neighbours per fit.
    seed : int

    Returns
    -------
    float
        Noise standard deviation along the normal (mm).
    """
    P = np.asarray(points, dtype=np.float64)
    if len(P) <= k:
        return 0.0
    rng = np.random.default_rng(seed)
    at = P[rng.choice(len(P), size=min(samples, len(P)), replace=False)]
    _, nb = cKDTree(P).query(at, k=k)
    X = P[nb] - P[nb].mean(axis=1, keepdims=True)
    lam = np.linalg.eigvalsh(np.einsum("kni,knj->kij", X, X) / k)[:, 0]
    return float(np.sqrt(np.median(np.maximum(lam, 0.0)) * k / (k - 3)))
