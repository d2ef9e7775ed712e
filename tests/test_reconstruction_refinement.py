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


#: The trimming settings of these tests (a 1.5 mm first trimming annealed to 0.02 mm).
MATCH_KW = dict(max_distance_mm=1.5, trim_sigma=3.0, min_trim_mm=0.02, offset=0.0, min_points=10)


def test_trimming_anneals_and_drops_outliers():
    V, F, P = _sphere_scan(4000, outliers=100, seed=0)
    kw = MATCH_KW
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


def test_same_faces_refresh_keeps_each_point_on_its_face():
    V, F, P = _sphere_scan(3000, outliers=0, seed=2)
    kw = dict(MATCH_KW, iteration=6)
    face, bary, _, used, med = trimmed_matches(V, F, P, None, **kw)
    X = V * 1.001  # a model moved by a small fraction of a triangle (0.01 mm)
    f2, b2, n2, u2, m2 = trimmed_matches(X, F, P, face, same_faces=True, **kw)
    f3, b3, _, _, m3 = trimmed_matches(X, F, P, face, **kw)
    np.testing.assert_array_equal(f2, face)
    # the exact search and the same-face refresh agree where the closest face is kept
    keep = f3 == face
    assert keep.mean() > 0.9
    np.testing.assert_allclose(b2[keep], b3[keep], atol=1e-9)
    assert abs(m2 - m3) < 1e-3


def test_same_faces_refresh_searches_again_where_the_projection_left_its_face():
    from blade_cam.geometry.closest_point import MeshQuery

    V, F, P = _sphere_scan(2000, outliers=0, seed=3)
    kw = dict(MATCH_KW, iteration=6)
    face, bary, _, _, _ = trimmed_matches(V, F, P, None, **kw)
    wrong = (face + 7) % len(F)  # other faces: the projection is clamped to their edges
    clamped = np.any(MeshQuery(V, F).closest_on_faces(P, wrong).barycentric <= 0.0, axis=1)
    assert clamped.mean() > 0.9
    f2, b2, _, _, _ = trimmed_matches(V, F, P, wrong, same_faces=True, **kw)
    np.testing.assert_array_equal(f2[clamped], face[clamped])  # the exact search's answer
    np.testing.assert_allclose(b2[clamped], bary[clamped], atol=1e-12)
