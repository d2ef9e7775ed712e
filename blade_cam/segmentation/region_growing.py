"""Region growing constrained by curvature and smoothness (Su et al., Algorithm 1)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from blade_cam.errors import BladeCamInputError
from blade_cam.segmentation._neighbours import neighbour_pairs


def region_grow(
    curvature,
    smoothness,
    neighbours,
    *,
    curvature_threshold: float,
    smoothness_threshold: float,
    seeds=None,
    min_region_size: int = 1,
) -> np.ndarray:
    """Grow regions of smooth, low-curvature points (Su et al., Algorithm 1).

    Algorithm 1 takes the available point of lowest smoothness as a seed, grows a region
    from it through the neighbour lists, adding every neighbour that passes both tests
    ``|C_j| < curvature_threshold`` and ``S_j < smoothness_threshold`` (each added point
    becomes a seed in turn), and repeats until no point is left; points that fail a test
    belong to no region. The regions it produces are exactly the connected components of
    the graph restricted to the accepted points, with the neighbour relation made
    symmetric (``i ~ j`` when ``j`` lists ``i`` or ``i`` lists ``j``, which makes the result
    independent of the visiting order). This function computes them in one pass with
    :func:`scipy.sparse.csgraph.connected_components` instead of a Python BFS, and numbers
    them as Algorithm 1 creates them: region ``0`` holds the accepted point of lowest
    smoothness, region ``1`` the lowest one not in region 0, and so on (ties broken by
    point index).

    Parameters
    ----------
    curvature : (k,) float
        Mean curvature per point (1/mm); the test uses its absolute value.
    smoothness : (k,) float
        Smoothness per point, Eq. 1 (1/mm²); ``inf`` fails every threshold.
    neighbours : (k, K) int array_like or (k, k) scipy sparse matrix
        Neighbour lists or adjacency, as for
        :func:`blade_cam.segmentation.smoothness.smoothness`.
    curvature_threshold : float
        Largest accepted ``|C|`` (1/mm, exclusive), > 0.
    smoothness_threshold : float
        Largest accepted ``S`` (1/mm², exclusive), > 0.
    seeds : (s,) int array_like or (k,) bool array_like, optional
        Grow only from these points: regions that contain no accepted seed are rejected.
        A seed that fails a threshold grows nothing. Default: every accepted point is a
        possible seed (Algorithm 1).
    min_region_size : int
        Regions with fewer points are discarded (their points get ``-1``), >= 1.

    Returns
    -------
    (k,) int64
        Region id per point, ``0 .. r-1`` in Algorithm 1's creation order; ``-1`` for
        rejected points.

    Raises
    ------
    BladeCamInputError
        Arrays of mismatched length, NaN values, non-positive thresholds, bad seeds.
    """
    c = np.asarray(curvature, dtype=np.float64)
    if c.ndim != 1:
        raise BladeCamInputError(f"curvature: expected a (k,) array, got shape {c.shape}")
    s = np.asarray(smoothness, dtype=np.float64)
    if s.shape != c.shape:
        raise BladeCamInputError(
            f"smoothness: expected shape {c.shape} like curvature, got {s.shape}"
        )
    if np.isnan(c).any():
        raise BladeCamInputError("curvature: NaN value")
    if np.isnan(s).any():
        raise BladeCamInputError("smoothness: NaN value")
    for label, value in (
        ("curvature_threshold", curvature_threshold),
        ("smoothness_threshold", smoothness_threshold),
    ):
        if not np.isfinite(value) or value <= 0:
            raise BladeCamInputError(f"{label}: expected a finite value > 0, got {value}")
    if int(min_region_size) != min_region_size or min_region_size < 1:
        raise BladeCamInputError(
            f"min_region_size: expected an integer >= 1, got {min_region_size}"
        )
    k = len(c)
    rows, cols = neighbour_pairs(neighbours, k)

    accepted = (np.abs(c) < curvature_threshold) & (s < smoothness_threshold)
    keep_index = np.flatnonzero(accepted)
    labels = np.full(k, -1, dtype=np.int64)
    if len(keep_index) == 0:
        return labels
    # the graph of accepted points with the edges between them; directed=False makes
    # i ~ j when either lists the other
    sub_id = np.full(k, -1, dtype=np.int64)
    sub_id[keep_index] = np.arange(len(keep_index))
    both = accepted[rows] & accepted[cols]
    m = len(keep_index)
    sub = sp.csr_matrix(
        (np.ones(int(both.sum()), dtype=np.int8), (sub_id[rows[both]], sub_id[cols[both]])),
        shape=(m, m),
    )
    _, component = connected_components(sub, directed=False)

    if seeds is not None:
        seed_mask = _seed_mask(seeds, k)
        seeded = np.unique(component[seed_mask[keep_index]])
        alive = np.zeros(component.max() + 1, dtype=bool)
        alive[seeded] = True
    else:
        alive = np.ones(component.max() + 1, dtype=bool)
    sizes = np.bincount(component)
    alive &= sizes >= min_region_size
    if not alive.any():
        return labels

    # Algorithm 1's order: a region is created when its lowest-smoothness point is the
    # lowest remaining seed, i.e. regions are ordered by their minimum (S, index).
    order = np.lexsort((keep_index, s[keep_index]))
    first_seen = np.full(len(alive), -1, dtype=np.int64)
    comp_in_order = component[order]
    uniq, first = np.unique(comp_in_order, return_index=True)
    first_seen[uniq] = first
    alive_ids = np.flatnonzero(alive)
    ranked = alive_ids[np.argsort(first_seen[alive_ids], kind="stable")]
    new_id = np.full(len(alive), -1, dtype=np.int64)
    new_id[ranked] = np.arange(len(ranked))
    labels[keep_index] = new_id[component]
    return labels


def _seed_mask(seeds, count: int) -> np.ndarray:
    """Boolean mask of seed points from indices or a mask."""
    arr = np.asarray(seeds)
    if arr.dtype == bool:
        if arr.shape != (count,):
            raise BladeCamInputError(
                f"seeds: a boolean mask must have shape ({count},), got {arr.shape}"
            )
        return arr
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise BladeCamInputError(f"seeds: expected point indices or a bool mask, got {arr.dtype}")
    arr = arr.reshape(-1).astype(np.int64)
    if arr.size and (arr.min() < 0 or arr.max() >= count):
        raise BladeCamInputError(
            f"seeds: index out of range [0, {count - 1}] (found {arr.min()}..{arr.max()})"
        )
    mask = np.zeros(count, dtype=bool)
    mask[arr] = True
    return mask
