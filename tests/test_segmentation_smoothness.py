"""Tests of Eq. 1 smoothness."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.spatial import cKDTree

from blade_cam.errors import BladeCamInputError
from blade_cam.segmentation import smoothness


def test_smoothness_hand_computed_neighbourhood():
    c = np.array([1.0, 2.0, 4.0, 0.0])
    # point 0: neighbours 1, 2 -> ((2-1)^2 + (4-1)^2) / 2 = 5
    # point 1: neighbours 0 (and itself, dropped) -> (1-2)^2 / 1 = 1
    # point 2: neighbours 0, 1, 3 -> (9 + 4 + 16) / 3
    # point 3: padding only (index 4 == k and -1) -> inf
    nb = np.array([[0, 1, 2, 4], [1, 0, 0, -1], [0, 1, 3, 2], [4, 4, -1, 3]])
    s = smoothness(c, nb)
    np.testing.assert_allclose(s[:3], [5.0, 1.0, 29.0 / 3.0])
    assert np.isinf(s[3])


def test_smoothness_sparse_equals_index_lists():
    rng = np.random.default_rng(0)
    pts = rng.random((500, 3))
    c = rng.normal(size=500)
    _, nb = cKDTree(pts).query(pts, 9)
    rows = np.repeat(np.arange(500), 9)
    adj = sp.csr_matrix((np.ones(rows.size), (rows, nb.ravel())), shape=(500, 500))
    np.testing.assert_allclose(smoothness(c, nb), smoothness(c, adj))
    # explicit mean over the 8 true neighbours
    expected = ((c[nb[:, 1:]] - c[:, None]) ** 2).mean(axis=1)
    np.testing.assert_allclose(smoothness(c, nb), expected)


def test_smoothness_constant_field_is_zero():
    c = np.full(50, 0.3)
    nb = np.stack([np.roll(np.arange(50), 1), np.roll(np.arange(50), -1)], axis=1)
    np.testing.assert_array_equal(smoothness(c, nb), 0.0)


def test_smoothness_bad_inputs():
    with pytest.raises(BladeCamInputError, match="curvature: expected a"):
        smoothness(np.zeros((3, 2)), np.zeros((3, 2), dtype=int))
    with pytest.raises(BladeCamInputError, match="curvature: non-finite"):
        smoothness(np.array([0.0, np.nan]), np.zeros((2, 1), dtype=int))
    with pytest.raises(BladeCamInputError, match=r"neighbours: expected \(3, K\)"):
        smoothness(np.zeros(3), np.zeros((4, 2), dtype=int))
    with pytest.raises(BladeCamInputError, match="must be integers"):
        smoothness(np.zeros(3), np.zeros((3, 2)))
    with pytest.raises(BladeCamInputError, match=r"\(3, 3\) sparse adjacency"):
        smoothness(np.zeros(3), sp.eye(4, format="csr"))
