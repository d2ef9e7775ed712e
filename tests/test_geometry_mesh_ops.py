import numpy as np
import pytest
import trimesh

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry import (
    boundary_edges,
    edges,
    face_areas,
    face_normals,
    is_closed,
    is_consistently_oriented,
    mesh_components,
    signed_volume,
    vertex_adjacency,
    vertex_normals,
)


def _cube():
    m = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    return np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=np.int64)


def _tetra():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return V, F


def test_cube_normals_areas_volume():
    V, F = _cube()
    n = face_normals(V, F)
    centroids = V[F].mean(axis=1)
    # Each face normal is the axis of its face's centroid, pointing outwards.
    expected = np.round(centroids * 2)
    np.testing.assert_allclose(n, expected, atol=1e-12)
    np.testing.assert_allclose(face_areas(V, F), 0.5, atol=1e-12)
    assert signed_volume(V, F) == pytest.approx(1.0)
    assert signed_volume(V, F[:, ::-1]) == pytest.approx(-1.0)
    vn = vertex_normals(V, F)
    np.testing.assert_allclose(np.linalg.norm(vn, axis=1), 1.0)
    assert np.all(np.sign(vn) == np.sign(V))


def test_octahedron_vertex_normals_are_radial():
    V = np.vstack([np.eye(3), -np.eye(3)])
    F = np.array(
        [[0, 1, 2], [1, 3, 2], [3, 4, 2], [4, 0, 2], [1, 0, 5], [3, 1, 5], [4, 3, 5], [0, 4, 5]]
    )
    np.testing.assert_allclose(vertex_normals(V, F), V, atol=1e-12)
    assert signed_volume(V, F) == pytest.approx(4.0 / 3.0)


def test_tetrahedron():
    V, F = _tetra()
    assert signed_volume(V, F) == pytest.approx(1.0 / 6.0)
    np.testing.assert_allclose(face_normals(V, F)[3], np.ones(3) / np.sqrt(3))
    np.testing.assert_allclose(face_areas(V, F), [0.5, 0.5, 0.5, np.sqrt(3) / 2])
    assert is_closed(F)
    assert is_consistently_oriented(F)
    E = edges(F)
    assert E.shape == (6, 2)
    assert np.all(E[:, 0] < E[:, 1])
    A = vertex_adjacency(F, 4)
    assert A.shape == (4, 4)
    np.testing.assert_array_equal(A.toarray(), 1 - np.eye(4))
    assert len(boundary_edges(F)) == 0


def test_open_and_flipped():
    V, F = _tetra()
    assert not is_closed(F[:3])
    np.testing.assert_array_equal(boundary_edges(F[:3]), [[1, 2], [1, 3], [2, 3]])
    bad = F.copy()
    bad[0] = bad[0, ::-1]
    assert not is_consistently_oriented(bad)


def test_degenerate_face_gets_zero_normal():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    F = np.array([[0, 1, 2]])
    np.testing.assert_array_equal(face_normals(V, F), np.zeros((1, 3)))
    assert face_areas(V, F)[0] == 0.0


def test_components():
    V, F = _tetra()
    F2 = np.vstack([F, F + 4])
    labels = mesh_components(F2, 9)
    np.testing.assert_array_equal(labels, [0, 0, 0, 0, 1, 1, 1, 1, 2])


def test_bad_inputs():
    V, F = _tetra()
    with pytest.raises(BladeCamInputError, match="faces: expected"):
        face_normals(V, F[:, :2])
    with pytest.raises(BladeCamInputError, match="vertices: expected"):
        face_areas(V[:, :2], F)
    with pytest.raises(BladeCamInputError, match=r"indices must lie in \[0, 4\)"):
        vertex_normals(V, F + 1)
    with pytest.raises(BladeCamInputError, match="integer"):
        edges(F.astype(float))
    with pytest.raises(BladeCamInputError, match="n: faces refer"):
        vertex_adjacency(F, 3)
