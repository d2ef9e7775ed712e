"""The one correspondence step of the point-to-plane fits (``trimmed_matches``)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from blade_cam.errors import BladeCamInputError
from blade_cam.reconstruction.refinement import trimmed_matches


def _sphere_scan(n, *, outliers, seed):
    m = trimesh.creation.icosphere(subdivisions=3, radius=10.0)
    V, F = np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)
    rng = np.random.default_rng(seed)
    P, fi = trimesh.sample.sample_surface(m, n, seed=seed)
    P = P + m.face_normals[fi] * rng.normal(0.0, 0.01, (n, 1))
    P[:outliers] += m.face_normals[fi[:outliers]] * 0.4  # far outliers
    return V, F, P


def test_trimming_anneals_and_drops_outliers():
    V, F, P = _sphere_scan(4000, outliers=100, seed=0)
    kw = dict(max_distance_mm=1.5, trim_sigma=3.0, min_trim_mm=0.02, offset=0.0, min_points=10)
    _, _, _, used0, _ = trimmed_matches(V, F, P, None, iteration=0, **kw)
    face, bary, nrm, used, med = trimmed_matches(V, F, P, None, iteration=6, **kw)
    assert used0[:100].all()  # wide first trimming: 1.5 mm
    assert not used[:100].any() and used[100:].mean() > 0.97
    assert med < 0.012 and np.allclose(bary.sum(axis=1), 1.0)
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0)
    assert face.shape == (len(P),)


def test_no_point_near_the_model_is_refused():
    V, F, P = _sphere_scan(500, outliers=0, seed=1)
    with pytest.raises(BladeCamInputError, match="max_distance_mm"):
        trimmed_matches(
            V,
            F,
            P * 2.0,
            None,
            iteration=0,
            max_distance_mm=0.5,
            trim_sigma=3.0,
            min_trim_mm=0.02,
            offset=0.0,
            min_points=10,
        )
