"""The one trimmed point-to-plane fit loop (``reconstruction.fit_loop``)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from blade_cam.errors import BladeCamInputError
from blade_cam.reconstruction.fit_loop import TrimmedFitConfig, trimmed_fit

LOOP = TrimmedFitConfig(
    iterations=12, max_distance_mm=1.5, trim_sigma=3.0, min_trim_mm=0.02, converged_mm=1e-4
)


def _box_scan(shift, n=6000, *, outliers=0, seed=0):
    """A box mesh, and points sampled on the box moved by ``shift`` (+ outliers)."""
    m = trimesh.creation.box(extents=(20.0, 12.0, 8.0))
    m = m.subdivide().subdivide()
    V, F = np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)
    P, fi = trimesh.sample.sample_surface(m, n, seed=seed)
    P = P + np.asarray(shift)
    P[:outliers] += m.face_normals[fi[:outliers]] * 0.8
    return V, F, P


def _translation_step(F, P):
    """Step of a pure translation model plus a scanner offset, point-to-plane."""

    def step(m, X, offset):
        u = m.used
        q = np.einsum("kc,kcd->kd", m.barycentric[u], X[F[m.face[u]]])
        n = m.normal[u]
        A = np.column_stack([n, np.ones(len(n))])
        b = np.einsum("kd,kd->k", n, P[u] - q)
        sol = np.linalg.lstsq(A, b, rcond=None)[0]  # the offset is absolute
        return X + sol[:3], float(sol[3])

    return step


def test_a_translation_is_recovered_and_the_outliers_trimmed():
    shift = np.array([0.31, -0.22, 0.17])
    V, F, P = _box_scan(shift, outliers=300)
    fit = trimmed_fit(V, F, P, _translation_step(F, P), config=LOOP)
    np.testing.assert_allclose(fit.vertices - V, np.broadcast_to(shift, V.shape), atol=1e-9)
    assert abs(fit.offset_mm) < 1e-9
    assert not fit.matches.used[:300].any() and fit.matches.used[300:].all()
    assert fit.iterations < LOOP.iterations and fit.last_move_mm <= LOOP.converged_mm
    assert len(fit.residual_history_mm) == fit.iterations
    assert fit.residual_history_mm[-1] < 1e-9 < fit.residual_history_mm[0]


def test_the_loop_does_not_stop_before_the_trimming_has_annealed():
    V, F, P = _box_scan(np.zeros(3))  # already converged at the start
    fit = trimmed_fit(V, F, P, _translation_step(F, P), config=LOOP)
    # 1.5 * 0.35^k > 0.02 up to k = 4: the stop waits for the matching of stage 4
    assert fit.iterations == 5 and fit.last_move_mm < 1e-12
    late = trimmed_fit(V, F, P, _translation_step(F, P), config=LOOP, stage=lambda i: i + 8)
    assert late.iterations == 1


def test_iterations_cap_and_bad_inputs():
    V, F, P = _box_scan(np.array([0.5, 0.0, 0.0]))
    one = TrimmedFitConfig(**{**LOOP.__dict__, "iterations": 1})
    fit = trimmed_fit(V, F, P, _translation_step(F, P), config=one)
    assert fit.iterations == 1
    with pytest.raises(BladeCamInputError, match="iterations >= 1"):
        trimmed_fit(V, F, P, _translation_step(F, P), config=TrimmedFitConfig(0, 1, 3, 0.02, 1e-4))
    with pytest.raises(BladeCamInputError, match="start_faces: expected"):
        trimmed_fit(V, F, P, _translation_step(F, P), config=LOOP, start_faces=np.zeros(3, int))
