"""Refinement (noise-averaging least-squares fit) and field continuation, analytic cases."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.rigid import rotation_about_axis
from blade_cam.reconstruction.refinement import RefinementConfig, face_neighbourhoods, refine
from blade_cam.reconstruction.stitching import extrapolate_field


def _body(subdivisions: int = 3):
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=10.0)
    V = np.asarray(m.vertices, dtype=np.float64) * np.array([3.0, 1.0, 0.4])
    return V, np.asarray(m.faces, dtype=np.int64)


def _scan(V, F, n, *, mean, std, seed):
    mesh = trimesh.Trimesh(V, F, process=False)
    P, fi = trimesh.sample.sample_surface(mesh, n, seed=seed)
    rng = np.random.default_rng(seed)
    return P + mesh.face_normals[fi] * rng.normal(mean, std, size=(n, 1))


def _moved(V):
    R = rotation_about_axis(np.array([0.0, 0.0, 1.0]), 0.01)
    return V @ R.T + np.array([0.05, -0.03, 0.02])


def test_refine_averages_zero_mean_noise():
    V, F = _body()
    truth = _moved(V)
    P = _scan(truth, F, 8000, mean=0.0, std=0.02, seed=1)
    res = refine(V, F, V, P, config=RefinementConfig(estimate_offset=False))
    d = MeshQuery(truth, F).closest(res.vertices).distance
    assert d.mean() < 0.006  # far below the 0.02 mm noise
    assert d.max() < 0.03
    np.testing.assert_allclose(np.linalg.norm(res.vertices - truth, axis=1).mean(), 0, atol=0.02)
    assert res.used_points.mean() > 0.95
    assert res.support.shape == (len(V),) and (res.support > 0).mean() > 0.9
    assert np.all(np.diff(res.residual_history[1:]) <= 1e-3)


def test_refine_recovers_a_scanner_offset():
    V, F = _body()
    truth = _moved(V)
    P = _scan(truth, F, 8000, mean=0.02, std=0.02, seed=2)
    res = refine(V, F, V, P)
    assert abs(res.offset_mm - 0.02) < 0.004
    d = MeshQuery(truth, F).closest(res.vertices).distance
    assert d.mean() < 0.008
    plain = refine(V, F, V, P, config=RefinementConfig(estimate_offset=False))
    d_plain = MeshQuery(truth, F).closest(plain.vertices).distance
    assert d_plain.mean() > 0.015  # without the offset the surface is inflated by it
    assert plain.offset_mm == 0.0


def test_refine_bad_inputs():
    V, F = _body(2)
    P = _scan(V, F, 500, mean=0.0, std=0.0, seed=0)
    with pytest.raises(BladeCamInputError, match="initial_V"):
        refine(V, F, V[:-1], P)
    with pytest.raises(BladeCamInputError, match="point_weights"):
        refine(V, F, V, P, point_weights=np.ones(3))
    with pytest.raises(BladeCamInputError, match="iterations"):
        refine(V, F, V, P, config=RefinementConfig(iterations=0))
    with pytest.raises(BladeCamInputError, match="smoothness"):
        refine(V, F, V, P, config=RefinementConfig(smoothness=0.0))
    with pytest.raises(BladeCamInputError, match="no scan point"):
        refine(V, F, V, P + 100.0)


def test_face_neighbourhoods_share_a_vertex():
    V, F = _body(1)
    nb = face_neighbourhoods(F, len(V))
    assert np.array_equal(nb[:, 0], np.arange(len(F)))
    shares = np.array([np.isin(F[nb[f]], F[f]).any(axis=1).all() for f in range(len(F))])
    assert shares.all()


def test_extrapolate_field_continues_a_quadratic_field_exactly():
    V, F = _body()

    def field(X):
        x, y, z = X.T / 10.0
        return np.column_stack([0.1 * z * x, 0.05 * x**2 - 0.02 * y, 0.03 * x * y + 0.01])

    target = V + field(V)
    supported = V[:, 0] < 12.0  # the far end is "damaged"
    assert (~supported).sum() > 20
    out = extrapolate_field(V, F, supported, target[supported], band_mm=40.0, degree=2)
    np.testing.assert_array_equal(out[supported], target[supported])
    np.testing.assert_allclose(out, target, atol=1e-8)
    # A linear fit cannot follow the quadratic: the error is visible.
    lin = extrapolate_field(V, F, supported, target[supported], band_mm=40.0, degree=1)
    assert np.abs(lin - target).max() > 1e-3
    with pytest.raises(BladeCamInputError, match="supported_positions"):
        extrapolate_field(V, F, supported, target[:3])


def test_refine_field_recovers_bend_and_untwist_with_offset():
    from types import SimpleNamespace

    from blade_cam.reconstruction.refinement import FieldFitConfig, refine_field

    m = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    V = np.asarray(m.vertices) * np.array([12.0, 2.0, 30.0]) + np.array([0.0, 0.0, 30.0])
    F = np.asarray(m.faces, dtype=np.int64)
    w = np.clip(V[:, 2] / 60.0, 0.0, None) ** 2.5  # zero below z = 0 (the "root")
    th = np.deg2rad(0.5) * w
    truth = V.copy()
    truth[:, 0] = np.cos(th) * V[:, 0] - np.sin(th) * V[:, 1] + 0.1 * w
    truth[:, 1] = np.sin(th) * V[:, 0] + np.cos(th) * V[:, 1] + 0.3 * w
    P = _scan(truth, F, 12000, mean=0.02, std=0.02, seed=3)
    frame = SimpleNamespace(
        origin=np.array([0.0, 0.0, 30.0]),
        span_axis=np.array([0.0, 0.0, 1.0]),
        chord_axis=np.array([1.0, 0.0, 0.0]),
        thickness_axis=np.array([0.0, 1.0, 0.0]),
        root_level=-30.0,
    )
    res = refine_field(V, F, P, frame=frame)
    query = MeshQuery(truth, F)
    start = query.closest(V).distance
    d = query.closest(res.vertices).distance
    assert start.max() > 0.3
    # A smooth ellipsoid does not pin tangential sliding (a blade's edges do), so the
    # surface deviation is the measure here.
    assert d.mean() < 0.006 and d.max() < 0.03
    assert abs(res.offset_mm - 0.02) < 0.004
    plain = refine_field(V, F, P, frame=frame, config=FieldFitConfig(estimate_offset=False))
    assert query.closest(plain.vertices).distance.mean() > 0.012
    np.testing.assert_array_equal(res.vertices.shape, V.shape)
    with pytest.raises(BladeCamInputError, match="iterations"):
        refine_field(V, F, P, frame=frame, config=FieldFitConfig(iterations=0))
