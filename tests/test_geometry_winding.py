"""Signed distances on meshes whose triangles are not all wound the same way.

A triangle turned over used to flip the pseudo-normal sign around it (and cancel the
normals of its edges): points just outside a sphere read as inside near each turned face.
"""

from __future__ import annotations

import numpy as np
import trimesh

from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import consistent_winding, is_consistently_oriented


def _sphere():
    m = trimesh.creation.icosphere(subdivisions=3, radius=10.0)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def _turn(F, fraction, seed=0):
    rng = np.random.default_rng(seed)
    k = rng.random(len(F)) < fraction
    out = F.copy()
    out[k] = out[k][:, ::-1]
    return out, k


def _probe(V, F, radius):
    """Points at ``radius`` above the centroid of every face, on its outward ray."""
    c = V[F].mean(axis=1)
    return c / np.linalg.norm(c, axis=1, keepdims=True) * radius


def test_turned_triangles_keep_the_sign_of_the_sphere():
    V, F = _sphere()
    Ft, turned = _turn(F, 0.1)
    assert turned.sum() > 50 and not is_consistently_oriented(Ft)
    q, ref = MeshQuery(V, Ft), MeshQuery(V, F)
    for r, sign in ((9.9, -1.0), (10.1, 1.0)):
        P = _probe(V, F, r)
        d = q.closest(P, signed=True).distance
        np.testing.assert_array_equal(np.sign(d), sign)
        np.testing.assert_allclose(d, ref.closest(P, signed=True).distance, atol=1e-12)
        bounded = q.signed_distance(P, upper_bound=1.0)
        np.testing.assert_array_equal(np.sign(bounded), sign)


def test_points_at_vertices_and_edges_of_turned_triangles_too():
    V, F = _sphere()
    Ft, _ = _turn(F, 0.3, seed=1)
    q = MeshQuery(V, Ft)
    u = V / np.linalg.norm(V, axis=1, keepdims=True)
    mid = V[F[:, 0]] + V[F[:, 1]]
    mid /= np.linalg.norm(mid, axis=1, keepdims=True)
    for P in (u * 10.05, mid * 10.05):  # above vertices (vertex normal), above edges
        assert np.all(q.closest(P, signed=True).distance > 0)
    for P in (u * 9.95, mid * 9.8):
        assert np.all(q.closest(P, signed=True).distance < 0)


def test_an_open_plate_keeps_the_side_most_of_its_faces_face():
    g = np.linspace(0.0, 10.0, 11)
    X, Y = np.meshgrid(g, g)
    V = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    corners = [
        (i * 11 + j, i * 11 + j + 1, (i + 1) * 11 + j + 1, (i + 1) * 11 + j)
        for i in range(10)
        for j in range(10)
    ]
    F = np.array([t for a, b, c, d in corners for t in ((a, b, c), (a, c, d))], np.int64)
    up = V[F].mean(axis=1) + [0.0, 0.0, 0.5]  # above every face
    for fraction, sign in ((0.3, 1.0), (0.7, -1.0)):  # +z normals, then mostly -z
        Ft, _ = _turn(F, fraction, seed=2)
        W = consistent_winding(V, Ft)
        assert is_consistently_oriented(W)
        d = MeshQuery(V, Ft).closest(up, signed=True).distance
        np.testing.assert_array_equal(np.sign(d), sign)


def test_a_consistent_mesh_is_left_as_it_is_even_inside_out():
    V, F = _sphere()
    np.testing.assert_array_equal(consistent_winding(V, F), F)
    inward = F[:, ::-1]
    np.testing.assert_array_equal(consistent_winding(V, inward), inward)
    d = MeshQuery(V, inward).closest(_probe(V, F, 10.1), signed=True).distance
    assert np.all(d < 0)  # the caller's winding says outside is in: kept (cam turns it)
