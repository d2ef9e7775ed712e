import numpy as np
import pytest
import trimesh

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry import (
    MeshQuery,
    barycentric_coordinates,
    closest_point_on_triangles,
    interpolate,
)


def _brute(P, V, F):
    tri = V[F]
    best = np.full(len(P), np.inf)
    for i, p in enumerate(P):
        pts, _ = closest_point_on_triangles(
            np.repeat(p[None], len(F), 0), tri[:, 0], tri[:, 1], tri[:, 2]
        )
        best[i] = np.linalg.norm(pts - p, axis=1).min()
    return best


def _mixed_mesh():
    """A sphere with small triangles plus a big-triangle box: uneven triangle sizes."""
    s = trimesh.creation.icosphere(subdivisions=3, radius=5.0)
    b = trimesh.creation.box(extents=(30.0, 4.0, 4.0))
    b.apply_translation([20.0, 0, 0])
    m = trimesh.util.concatenate([s, b])
    return np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)


def test_closest_matches_brute_force():
    V, F = _mixed_mesh()
    q = MeshQuery(V, F)
    rng = np.random.default_rng(0)
    P = rng.uniform([-8, -8, -8], [38, 8, 8], size=(400, 3))
    cp = q.closest(P)
    np.testing.assert_allclose(cp.distance, _brute(P, V, F), atol=1e-9)
    # The points are on their faces, at the barycentric coordinates returned.
    np.testing.assert_allclose(interpolate(V, F, cp.face, cp.barycentric), cp.points, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(P - cp.points, axis=1), cp.distance, atol=1e-12)
    assert np.all(cp.barycentric >= -1e-12)
    # Per-vertex scalars interpolate too (here the x coordinate).
    np.testing.assert_allclose(
        interpolate(V[:, 0], F, cp.face, cp.barycentric), cp.points[:, 0], atol=1e-9
    )
    np.testing.assert_allclose(cp.barycentric.sum(axis=1), 1.0)


def test_far_points_and_vertices():
    V, F = _mixed_mesh()
    q = MeshQuery(V, F)
    P = np.array([[0.0, 0, 0], [100.0, 50, -20], [-40, 0, 0]])
    np.testing.assert_allclose(q.closest(P).distance, _brute(P, V, F), atol=1e-9)
    # Vertices are at distance 0.
    assert q.closest(V[::7]).distance.max() < 1e-12


def test_signed_distance_sphere():
    m = trimesh.creation.icosphere(subdivisions=3, radius=2.0)
    V, F = np.asarray(m.vertices), np.asarray(m.faces)
    q = MeshQuery(V, F)
    rng = np.random.default_rng(1)
    d = rng.normal(size=(500, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = np.r_[np.full(250, 1.5), np.full(250, 2.5)]
    s = q.signed_distance(d * r[:, None])
    assert np.all(s[:250] < 0) and np.all(s[250:] > 0)
    # Query exactly along vertex directions (closest feature = vertex) and edge midpoints.
    assert np.all(q.signed_distance(V * 1.1) > 0) and np.all(q.signed_distance(V * 0.9) < 0)
    mid = V[F[:, [0, 1]]].mean(axis=1)
    assert np.all(q.signed_distance(mid * 1.1) > 0) and np.all(q.signed_distance(mid * 0.9) < 0)


def test_ray_hits():
    m = trimesh.creation.icosphere(subdivisions=3, radius=2.0)
    V, F = np.asarray(m.vertices), np.asarray(m.faces)
    q = MeshQuery(V, F)
    rng = np.random.default_rng(2)
    d = rng.normal(size=(200, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    origins = np.zeros((200, 3))
    h = q.ray_hits(origins, d * 3.0, max_distance=5.0)
    assert h.hit.all()
    np.testing.assert_allclose(np.linalg.norm(h.points, axis=1), 2.0, atol=0.05)
    np.testing.assert_allclose(interpolate(V, F, h.face, h.barycentric), h.points, atol=1e-9)
    np.testing.assert_allclose(h.t, np.linalg.norm(h.points, axis=1), atol=1e-12)
    # Too short: no hit.  Backwards from outside: only with both_directions.
    assert not q.ray_hits(origins, d, max_distance=1.0).hit.any()
    out = d * 3.0
    assert not q.ray_hits(out, d, max_distance=5.0).hit.any()
    back = q.ray_hits(out, d, max_distance=5.0, both_directions=True)
    assert back.hit.all()
    np.testing.assert_allclose(back.t, -1.0, atol=0.05)


def test_barycentric_coordinates():
    tri = np.array([[[0.0, 0, 0], [2, 0, 0], [0, 2, 0]]])
    np.testing.assert_allclose(
        barycentric_coordinates(np.array([[0.5, 1.0, 0.0]]), tri), [[0.25, 0.25, 0.5]]
    )


def test_bad_inputs():
    V, F = _mixed_mesh()
    with pytest.raises(BladeCamInputError, match="at least one triangle"):
        MeshQuery(V, np.zeros((0, 3), dtype=np.int64))
    q = MeshQuery(V, F)
    with pytest.raises(BladeCamInputError, match="points: expected"):
        q.closest(np.zeros((3, 2)))
    with pytest.raises(BladeCamInputError, match="NaN"):
        q.closest(np.array([[np.nan, 0, 0]]))
    with pytest.raises(BladeCamInputError, match="max_distance"):
        q.ray_hits(np.zeros((1, 3)), np.ones((1, 3)), max_distance=0.0)
    with pytest.raises(BladeCamInputError, match="directions: expected finite non-zero"):
        q.ray_hits(np.zeros((1, 3)), np.zeros((1, 3)), max_distance=1.0)
    with pytest.raises(BladeCamInputError, match="triangles: expected"):
        barycentric_coordinates(np.zeros((2, 3)), np.zeros((1, 3, 3)))


def test_ray_hits_match_brute_force_on_uneven_mesh():
    V, F = _mixed_mesh()
    q = MeshQuery(V, F)
    rng = np.random.default_rng(5)
    origins = rng.uniform([-8, -8, -8], [38, 8, 8], size=(300, 3))
    dirs = rng.normal(size=(300, 3))
    h = q.ray_hits(origins, dirs, max_distance=12.0, both_directions=True)
    dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    expected = np.full(300, np.inf)
    for i in range(300):
        f = np.arange(len(F))
        hit, t, _ = q._moller_trumbore(
            np.repeat(origins[i][None], len(F), 0), np.repeat(dirs[i][None], len(F), 0), f
        )
        t = t[hit & (np.abs(t) <= 12.0)]
        if t.size:
            expected[i] = t[np.argmin(np.abs(t))]
    assert np.array_equal(np.isfinite(expected), h.hit)
    assert h.hit.sum() > 50
    np.testing.assert_allclose(h.t[h.hit], expected[h.hit], atol=1e-9)


def test_hint_faces_keep_exact_answer():
    V, F = _mixed_mesh()
    q = MeshQuery(V, F)
    rng = np.random.default_rng(7)
    P = rng.uniform([-8, -8, -8], [38, 8, 8], size=(300, 3))
    exact = _brute(P, V, F)
    plain = q.closest(P)
    # A good hint (the answer itself) and a bad one (random faces) give the same distances.
    for hint in (plain.face, rng.integers(0, len(F), size=len(P))):
        cp = q.closest(P, hint_faces=hint)
        np.testing.assert_allclose(cp.distance, exact, atol=1e-9)
        np.testing.assert_allclose(interpolate(V, F, cp.face, cp.barycentric), cp.points, atol=1e-9)
    with pytest.raises(BladeCamInputError, match="hint_faces: expected"):
        q.closest(P, hint_faces=plain.face[:5])
    with pytest.raises(BladeCamInputError, match="hint_faces: expected"):
        q.closest(P, hint_faces=plain.face.astype(float))
    with pytest.raises(BladeCamInputError, match="hint_faces: indices"):
        q.closest(P, hint_faces=np.full(len(P), len(F)))


def test_many_queries_in_any_order():
    """Above the sorting threshold the queries are reordered internally: results must not."""
    V, F = _mixed_mesh()
    q = MeshQuery(V, F)
    rng = np.random.default_rng(8)
    P = rng.uniform([-8, -8, -8], [38, 8, 8], size=(6000, 3))
    cp = q.closest(P)
    perm = rng.permutation(len(P))
    cp2 = q.closest(P[perm])
    np.testing.assert_array_equal(cp2.distance, cp.distance[perm])
    sub = rng.choice(len(P), 200, replace=False)
    np.testing.assert_allclose(cp.distance[sub], _brute(P[sub], V, F), atol=1e-9)


def test_closest_is_exact_with_degenerate_triangles():
    """libigl's AABB tree with our exact re-evaluation: exact also next to degenerate faces."""
    V, F = _mixed_mesh()
    # Add a collinear (zero-area) and a point-like triangle near the sphere.
    n = len(V)
    V = np.r_[V, [[6.0, 0, 0], [7.0, 0, 0], [8.0, 0, 0], [0, 6.5, 0]]]
    F = np.r_[F, [[n, n + 1, n + 2], [n + 3, n + 3, n + 3]]]
    q = MeshQuery(V, F)
    rng = np.random.default_rng(11)
    P = np.r_[
        rng.uniform([-8, -8, -8], [38, 8, 8], size=(300, 3)),
        V[::9] + rng.normal(scale=1e-3, size=V[::9].shape),
    ]
    cp = q.closest(P, signed=True)
    np.testing.assert_allclose(np.abs(cp.distance), _brute(P, V, F), atol=1e-9)
    np.testing.assert_allclose(interpolate(V, F, cp.face, cp.barycentric), cp.points, atol=1e-9)


def test_bounded_signed_distance_and_clearance_agree_with_closest():
    """One sign rule: the bounded libigl distance equals closest(signed) within the bound."""
    m = trimesh.creation.icosphere(subdivisions=3, radius=10.0)
    V, F = np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)
    q = MeshQuery(V, F)
    rng = np.random.default_rng(5)
    P = rng.normal(size=(3000, 3))
    P *= rng.uniform(0.0, 16.0, size=(3000, 1)) / np.linalg.norm(P, axis=1)[:, None]
    exact = q.closest(P, signed=True).distance
    bounded = q.signed_distance(P, upper_bound=2.0)
    near = np.abs(exact) <= 2.0
    np.testing.assert_allclose(bounded[near], exact[near], atol=1e-9)
    assert np.all(np.abs(bounded[~near]) == 2.0)
    assert np.all(np.sign(bounded[~near]) == np.sign(exact[~near]))
    c = q.clearance(P, 1.5, cap_mm=0.25)
    within = exact >= -1.75  # deeper inside, the clearance is bounded: still negative
    np.testing.assert_allclose(c[within], np.minimum(exact - 1.5, 0.25)[within], atol=1e-9)
    assert np.all(c[~within] <= -1.75 - 1.5 + 1e-9)
    with pytest.raises(BladeCamInputError, match="upper_bound"):
        q.signed_distance(P, upper_bound=0.0)


def test_sign_on_sharp_edge_ignores_rounding_in_barycentrics():
    """A closest point on a sharp ridge, reached from either face, gets the edge normal.

    The ridge is 20° sharp (like a trailing edge), so a query outside, in the edge's region
    but beyond one face's plane, is behind that face's own normal: only the edge
    pseudo-normal gives the right sign, even when rounding leaves ~1e-17 instead of an
    exact zero in the barycentric coordinate of the corner off the edge.
    """
    s, c = np.sin(np.radians(10.0)), np.cos(np.radians(10.0))
    V = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.5, -s, -c], [0.5, s, -c]])
    F = np.array([[0, 2, 1], [0, 1, 3]])  # outward normals away from the wedge's inside
    q = MeshQuery(V, F)
    n = q._normals()
    assert n[0, 1] < 0 < n[1, 1] and n[0, 2] > 0 and n[1, 2] > 0
    d = 0.9 * n[1] + 0.1 * n[0]
    P = np.array([[0.5, 0, 0]]) + 0.1 * d / np.linalg.norm(d)
    assert np.dot(P[0] - [0.5, 0, 0], n[0]) < 0  # behind face 0's plane
    cp = q.closest(P, signed=True)
    assert cp.distance[0] > 0
    np.testing.assert_allclose(cp.points, [[0.5, 0, 0]], atol=1e-12)
    for face, bary in ((0, [0.5, 1e-17, 0.5]), (1, [0.5, 0.5, 1e-17])):
        side = q._side(P, cp.points, np.array([face]), np.array([bary]))
        assert side[0] == 1.0


def test_closest_on_faces_is_exact_on_the_given_face():
    V, F = _mixed_mesh()
    q = MeshQuery(V, F)
    rng = np.random.default_rng(3)
    P = rng.uniform([-8, -8, -8], [38, 8, 8], size=(300, 3))
    best = q.closest(P)
    same = q.closest_on_faces(P, best.face)  # on its own closest face: the same answer
    np.testing.assert_allclose(same.points, best.points, atol=1e-12)
    np.testing.assert_allclose(same.distance, best.distance, atol=1e-12)
    other = rng.integers(0, len(F), len(P))  # on any other face: that face's point, farther
    on = q.closest_on_faces(P, other)
    tri = V[F[other]]
    pts, _ = closest_point_on_triangles(P, tri[:, 0], tri[:, 1], tri[:, 2])
    np.testing.assert_allclose(on.points, pts, atol=1e-12)
    assert np.all(on.distance >= best.distance - 1e-12) and np.all(on.face == other)
    with pytest.raises(BladeCamInputError, match="faces: indices must lie"):
        q.closest_on_faces(P, other + len(F))
    with pytest.raises(BladeCamInputError, match="faces: expected"):
        q.closest_on_faces(P, other[:-1])
