"""Tests of Algorithm 1 region growing."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from blade_cam.errors import BladeCamInputError
from blade_cam.segmentation import region_grow, smoothness


def _chain(n):
    idx = np.arange(n)
    return np.stack([np.maximum(idx - 1, 0), np.minimum(idx + 1, n - 1)], axis=1)


def test_region_grow_splits_at_rejected_points_and_orders_like_algorithm_1():
    # a chain 0-1-...-9; point 4 has high curvature, point 7 is rough
    c = np.zeros(10)
    c[4] = 1.0
    s = np.full(10, 1e-6)
    s[7] = 1.0
    s[8] = 1e-9  # lowest smoothness -> region 0 is grown first from here
    labels = region_grow(c, s, _chain(10), curvature_threshold=0.1, smoothness_threshold=1e-3)
    np.testing.assert_array_equal(labels, [1, 1, 1, 1, -1, 2, 2, -1, 0, 0])


def test_region_grow_min_size_seeds_and_signed_curvature():
    c = np.zeros(10)
    c[4] = -1.0  # |C| is tested: a concave edge is rejected too
    s = np.zeros(10)
    nb = _chain(10)
    kw = dict(curvature_threshold=0.5, smoothness_threshold=1.0)
    np.testing.assert_array_equal(
        region_grow(c, s, nb, min_region_size=5, **kw), [-1] * 5 + [0] * 5
    )
    np.testing.assert_array_equal(region_grow(c, s, nb, seeds=[1], **kw), [0] * 4 + [-1] * 6)
    mask = np.zeros(10, bool)
    mask[[4, 9]] = True  # seed 4 is rejected: grows nothing
    np.testing.assert_array_equal(region_grow(c, s, nb, seeds=mask, **kw), [-1] * 5 + [0] * 5)
    assert (region_grow(c + 2.0, s, nb, **kw) == -1).all()


def test_region_grow_asymmetric_knn_is_symmetrised():
    # 1 lists 0 but 0 lists only a rejected point: still one region
    c = np.array([0.0, 0.0, 5.0])
    nb = np.array([[2], [0], [0]])
    labels = region_grow(c, np.zeros(3), nb, curvature_threshold=1.0, smoothness_threshold=1.0)
    np.testing.assert_array_equal(labels, [0, 0, -1])


def test_region_grow_plate_kept_bump_rejected():
    # flat 1 mm grid with a Gaussian bump: curvature is the analytic mean curvature of the
    # height field (small-slope approximation 0.5 * laplacian(h))
    x, y = np.meshgrid(np.linspace(-20, 20, 121), np.linspace(-20, 20, 121))
    h = 0.8 * np.exp(-(x**2 + y**2) / (2 * 2.0**2))
    lap = h * ((x**2 + y**2) / 2.0**4 - 2 / 2.0**2)
    c = 0.5 * lap.ravel()
    pts = np.column_stack([x.ravel(), y.ravel(), h.ravel()])
    _, nb = cKDTree(pts).query(pts, 9)
    s = smoothness(c, nb)
    labels = region_grow(
        c, s, nb, curvature_threshold=0.015, smoothness_threshold=1.2e-4, min_region_size=50
    )
    r = np.hypot(x, y).ravel()
    assert (labels[r > 8] == 0).all()
    assert (labels[r < 2.5] == -1).all()
    assert set(np.unique(labels)) == {-1, 0}


def test_region_grow_handles_200k_points():
    # Timing lives in benchmarks/bench_segmentation.py.
    rng = np.random.default_rng(3)
    pts = rng.random((200_000, 3)) * [100, 100, 0.1]
    _, nb = cKDTree(pts).query(pts, 12, workers=2)
    c = rng.normal(scale=0.005, size=len(pts))
    s = smoothness(c, nb)
    labels = region_grow(c, s, nb, curvature_threshold=0.015, smoothness_threshold=1e-3)
    assert (labels >= 0).mean() > 0.9


def test_region_grow_bad_inputs():
    nb = _chain(4)
    z = np.zeros(4)
    kw = dict(curvature_threshold=1.0, smoothness_threshold=1.0)
    with pytest.raises(BladeCamInputError, match="smoothness: expected shape"):
        region_grow(z, np.zeros(3), nb, **kw)
    with pytest.raises(BladeCamInputError, match="curvature: NaN"):
        region_grow(np.array([np.nan, 0, 0, 0]), z, nb, **kw)
    with pytest.raises(BladeCamInputError, match="smoothness: NaN"):
        region_grow(z, np.array([np.nan, 0, 0, 0]), nb, **kw)
    with pytest.raises(BladeCamInputError, match="curvature_threshold: expected"):
        region_grow(z, z, nb, curvature_threshold=0.0, smoothness_threshold=1.0)
    with pytest.raises(BladeCamInputError, match="smoothness_threshold: expected"):
        region_grow(z, z, nb, curvature_threshold=1.0, smoothness_threshold=np.inf)
    with pytest.raises(BladeCamInputError, match="min_region_size"):
        region_grow(z, z, nb, min_region_size=0, **kw)
    with pytest.raises(BladeCamInputError, match="seeds: index out of range"):
        region_grow(z, z, nb, seeds=[4], **kw)
    with pytest.raises(BladeCamInputError, match="seeds: a boolean mask"):
        region_grow(z, z, nb, seeds=np.ones(3, bool), **kw)
    with pytest.raises(BladeCamInputError, match="seeds: expected point indices"):
        region_grow(z, z, nb, seeds=[0.5], **kw)
