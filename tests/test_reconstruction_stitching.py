"""Stitching (Su et al. Eq. 10): ARAP deformation of the nominal with fixed vertices."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.rigid import apply_transform, random_rigid_transform
from blade_cam.reconstruction.stitching import stitch


def _mesh():
    m = trimesh.creation.icosphere(subdivisions=3, radius=5.0)
    V = np.asarray(m.vertices, dtype=np.float64) * np.array([4.0, 1.5, 0.6])
    return V, np.asarray(m.faces, dtype=np.int64)


def test_all_fixed_returns_them_exactly():
    V, F = _mesh()
    rng = np.random.default_rng(0)
    target = V + rng.normal(0, 0.1, V.shape)
    res = stitch(V, F, np.arange(len(V)), target, iterations=5)
    np.testing.assert_array_equal(res.vertices, target)


def test_rigid_motion_is_recovered_from_a_fixed_subset():
    V, F = _mesh()
    T = random_rigid_transform(np.random.default_rng(3), max_translation_mm=5.0, max_angle_deg=20.0)
    moved = apply_transform(T, V)
    fixed = np.flatnonzero(V[:, 0] < 5.0)  # all but one end of the body
    assert 10 < len(fixed) < len(V) - 100
    res = stitch(V, F, fixed, moved[fixed], iterations=200, rel_tolerance=1e-12)
    np.testing.assert_array_equal(res.vertices[fixed], moved[fixed])
    np.testing.assert_allclose(res.vertices, moved, atol=1e-3)
    # ARAP iterations never increase the energy and end near zero.
    e = res.energy_history
    assert np.all(np.diff(e) <= 1e-9 * e[0])
    assert e[-1] < 1e-6 * max(e[0], 1e-12) or e[-1] < 1e-10


def test_arap_beats_the_laplacian_guess_for_a_rotation():
    V, F = _mesh()
    T = random_rigid_transform(np.random.default_rng(5), max_translation_mm=1.0, max_angle_deg=20.0)
    moved = apply_transform(T, V)
    fixed = np.flatnonzero(V[:, 0] < 0.0)
    res = stitch(V, F, fixed, moved[fixed], iterations=50, rel_tolerance=1e-12)
    err_init = np.linalg.norm(res.initial_vertices - moved, axis=1).max()
    err_arap = np.linalg.norm(res.vertices - moved, axis=1).max()
    assert err_arap < 0.5 * err_init
    zero = stitch(V, F, fixed, moved[fixed], iterations=0)
    np.testing.assert_allclose(zero.vertices, res.initial_vertices)


def test_topology_and_mask_input():
    V, F = _mesh()
    mask = V[:, 2] > 0.5
    res = stitch(V, F, mask, V[mask] + [0.0, 0.0, 0.1], iterations=3)
    assert res.vertices.shape == V.shape
    np.testing.assert_allclose(res.vertices[mask], V[mask] + [0.0, 0.0, 0.1])


def test_stitch_bad_inputs():
    V, F = _mesh()
    with pytest.raises(BladeCamInputError, match="at least one fixed vertex"):
        stitch(V, F, np.zeros(0, int), np.zeros((0, 3)))
    with pytest.raises(BladeCamInputError, match="fixed_positions"):
        stitch(V, F, np.arange(3), np.zeros((2, 3)))
    with pytest.raises(BladeCamInputError, match="out of range"):
        stitch(V, F, np.array([len(V)]), np.zeros((1, 3)))
    with pytest.raises(BladeCamInputError, match="repeated"):
        stitch(V, F, np.array([1, 1]), np.zeros((2, 3)))
    with pytest.raises(BladeCamInputError, match="iterations"):
        stitch(V, F, np.arange(3), V[:3], iterations=-1)
    with pytest.raises(BladeCamInputError, match="non-finite"):
        stitch(V, F, np.arange(3), np.full((3, 3), np.nan))
    with pytest.raises(BladeCamInputError, match="no faces"):
        stitch(V, np.zeros((0, 3), int), np.arange(3), V[:3])
