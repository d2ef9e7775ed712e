import numpy as np
import pytest
import scipy.sparse as sp
from _registration_fixtures import plate_mesh, twisted_blade
from scipy.spatial import cKDTree

from blade_cam.errors import BladeCamInputError, RegistrationError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.registration import (
    NonrigidIcpConfig,
    factor_spd,
    factor_spd_low_rank,
    knn_edges,
    nonrigid_icp,
    spanwise_fit,
    subsample_points,
)

BEND_MM = 1.5


def _bend(X):
    return BEND_MM * ((X[:, 0] - 20.0) / 20.0) ** 2 + 0.3 * np.sin(X[:, 1] / 20.0 * np.pi)


@pytest.fixture(scope="module")
def bent_plate():
    V, F = plate_mesh(81, 41, 40.0, 20.0)
    V[:, 2] = _bend(V)
    return V, F, MeshQuery(V, F)


def _flat_points(n, seed):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(2, 38, n), rng.uniform(2, 18, n), np.zeros(n)])


def test_flat_template_matches_bent_plate(bent_plate):
    V, F, q = bent_plate
    P = _flat_points(2500, 0)
    E = knn_edges(P, k=8)
    res = nonrigid_icp(P, E, q)
    # Before: up to BEND_MM + 0.3 mm away; after: far below the bending.
    assert res.history[0] > 0.5
    assert res.residual_mm < 0.02 * BEND_MM
    assert np.abs(res.points[:, 2] - _bend(res.points)).max() < 0.1
    assert not res.rejected.any()
    assert res.points.shape == P.shape and res.affine.shape == (len(P), 3, 4)
    # The affine field reproduces the matched points and is smooth over the graph.
    recon = np.einsum("kij,kj->ki", res.affine[:, :, :3], P) + res.affine[:, :, 3]
    assert np.abs(recon - res.points).max() < 1e-9
    jump = np.linalg.norm(res.affine[E[:, 0], :, :3] - res.affine[E[:, 1], :, :3], axis=(1, 2))
    assert jump.max() < 0.02
    # Points move mostly along the bending direction (z), not across the plate.
    assert np.median(np.abs(res.points[:, :2] - P[:, :2])) < 0.1


def test_deformation_graph_nodes_match_too(bent_plate):
    V, F, q = bent_plate
    P = _flat_points(2500, 0)
    E = knn_edges(P, k=8)
    res = nonrigid_icp(P, E, q, config=NonrigidIcpConfig(nodes=300))
    assert res.residual_mm < 0.03 * BEND_MM
    recon = np.einsum("kij,kj->ki", res.affine[:, :, :3], P) + res.affine[:, :, 3]
    assert np.abs(recon - res.points).max() < 1e-9
    # Fewer nodes than needed for a point each falls back to the per-point formulation.
    same = nonrigid_icp(P[:50], knn_edges(P[:50], k=4), q, config=NonrigidIcpConfig(nodes=1))
    ref = nonrigid_icp(P[:50], knn_edges(P[:50], k=4), q)
    assert np.allclose(same.points, ref.points)


def test_template_on_the_target_stays_put():
    V, F = plate_mesh(21, 11, 40.0, 20.0)
    q = MeshQuery(V, F)
    P = _flat_points(500, 1)
    res = nonrigid_icp(P, knn_edges(P, k=6), q)
    assert np.abs(res.points - P).max() < 1e-9
    # Columns acting on x and y are the identity (z is unconstrained on a planar template).
    assert np.abs(res.affine[:, :, :2] - np.eye(3)[:, :2]).max() < 1e-9
    assert res.residual_mm < 1e-9


def test_far_points_are_rejected_and_do_not_drag(bent_plate):
    V, F, q = bent_plate
    P = _flat_points(2500, 2)
    P[:, 2] = _bend(P)
    blob = np.hypot(P[:, 0] - 30.0, P[:, 1] - 10.0) < 3.0
    P[blob, 2] += 5.0  # a deposit-like bump far above the surface
    cfg = NonrigidIcpConfig(max_distance_mm=2.0)
    res = nonrigid_icp(P, knn_edges(P, k=8), q, config=cfg)
    assert res.rejected[blob].all()
    assert not res.rejected[~blob].any()
    far = np.hypot(P[:, 0] - 30.0, P[:, 1] - 10.0) > 6.0
    assert np.abs(res.points[far] - P[far]).max() < 0.05


def test_boundary_and_normal_rejection():
    V, F = plate_mesh(21, 11, 40.0, 20.0)
    q = MeshQuery(V, F)
    rng = np.random.default_rng(4)
    P = np.column_stack([rng.uniform(-5, 45, 800), rng.uniform(2, 18, 800), np.full(800, 0.2)])
    res = nonrigid_icp(P, knn_edges(P, k=8), q)
    outside = (P[:, 0] < 0) | (P[:, 0] > 40)
    assert res.rejected[outside].mean() > 0.9
    assert not res.rejected[~outside & (np.abs(P[:, 0] - 20) < 15)].any()
    # Template normals perpendicular to the plate: every correspondence is incompatible.
    normals = np.tile([1.0, 0.0, 0.0], (len(P), 1))
    with pytest.raises(RegistrationError, match="every correspondence was rejected"):
        nonrigid_icp(P, knn_edges(P, k=8), q, normals=normals)


def test_subsample_points_is_spread_and_seeded():
    rng = np.random.default_rng(0)
    P = rng.random((20000, 3)) * [40, 20, 1]
    idx = subsample_points(P, 2000, seed=3)
    assert idx.shape == (2000,) and len(np.unique(idx)) == 2000
    assert np.array_equal(idx, subsample_points(P, 2000, seed=3))
    # Better spread than a random subset: the largest gap to the subsample is smaller.
    gap = cKDTree(P[idx]).query(P)[0].max()
    rand = rng.choice(len(P), 2000, replace=False)
    assert gap < cKDTree(P[rand]).query(P)[0].max()
    assert np.array_equal(subsample_points(P[:10], 50), np.arange(10))
    with pytest.raises(BladeCamInputError, match="n: expected >= 1"):
        subsample_points(P, 0)


def test_knn_edges_are_unique_and_sorted():
    P = np.random.default_rng(1).random((300, 3))
    E = knn_edges(P, k=5)
    assert (E[:, 0] < E[:, 1]).all()
    assert len(np.unique(E, axis=0)) == len(E)
    assert len(E) >= 300 * 5 / 2
    with pytest.raises(BladeCamInputError, match="k: expected"):
        knn_edges(P, k=0)


@pytest.mark.parametrize("backend", ["auto", "cholespy", "superlu"])
def test_factor_spd(backend):
    rng = np.random.default_rng(2)
    A = sp.random(200, 200, density=0.02, random_state=3)
    A = (A @ A.T + sp.eye(200)).tocsr()
    b = rng.normal(size=(200, 3))
    x = factor_spd(A, backend=backend)(b)
    assert np.abs(A @ x - b).max() < 1e-9
    with pytest.raises(BladeCamInputError, match="backend"):
        factor_spd(A, backend="mkl")


def _spd_and_rows(n=120, p=6, seed=4):
    """A sparse SPD matrix and a few sparse rows of 15-25 entries (patch sums)."""
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, density=0.03, random_state=seed)
    A = (A @ A.T + 0.5 * sp.eye(n)).tocsr()
    rows, cols = [], []
    for k in range(p):
        c = rng.choice(n, size=int(rng.integers(15, 26)), replace=False)
        rows += [k] * len(c)
        cols += list(c)
    R = sp.csr_matrix((30.0 * rng.normal(size=len(rows)), (rows, cols)), shape=(p, n))
    return A, R


@pytest.mark.parametrize("backend", ["auto", "qdldl", "cholesky"])
def test_factor_spd_low_rank_solves_the_formed_system(backend):
    A, R = _spd_and_rows()
    dense = (A + R.T @ R).toarray()
    b = np.random.default_rng(5).normal(size=(A.shape[0], 2))
    solve = factor_spd_low_rank(A, R, backend=backend)
    np.testing.assert_allclose(solve(b), np.linalg.solve(dense, b), rtol=1e-9, atol=1e-12)
    # no residual accepted: refined, then the Cholesky factor of the formed matrix
    strict = factor_spd_low_rank(A, R, backend=backend, residual_limit=0.0)
    np.testing.assert_allclose(strict(b), np.linalg.solve(dense, b), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(solve(b[:, 0]), np.linalg.solve(dense, b[:, 0]), rtol=1e-9)
    # no rows: A alone
    none = factor_spd_low_rank(A, sp.csr_matrix((0, A.shape[0])), backend=backend)
    np.testing.assert_allclose(none(b[:, 0]), np.linalg.solve(A.toarray(), b[:, 0]), rtol=1e-9)


def test_factor_spd_low_rank_where_only_the_rows_make_it_definite():
    # A singular on the last vertices (a zero pivot for the LDL'): the Cholesky decides
    A, R = _spd_and_rows()
    n = A.shape[0]
    keep = sp.diags((np.arange(n) < n - 3).astype(float))
    A0 = (keep @ A @ keep).tocsr()
    R0 = sp.vstack([R, sp.csr_matrix(np.eye(n)[n - 3 :])]).tocsr()
    b = np.random.default_rng(6).normal(size=n)
    x = factor_spd_low_rank(A0, R0)(b)
    np.testing.assert_allclose(x, np.linalg.solve((A0 + R0.T @ R0).toarray(), b), rtol=1e-8)
    with pytest.raises(RegistrationError, match="not positive definite"):
        factor_spd_low_rank(A0, R)
    with pytest.raises(BladeCamInputError, match="backend"):
        factor_spd_low_rank(A, R, backend="mkl")
    with pytest.raises(BladeCamInputError, match="R: expected"):
        factor_spd_low_rank(A, R[:, :-1])


def test_factor_spd_rejects_an_indefinite_matrix():
    A = sp.csr_matrix(np.diag([1.0, -1.0, 2.0]))
    with pytest.raises(RegistrationError, match="not positive definite"):
        factor_spd(A, backend="cholespy")


def test_bad_inputs(bent_plate):
    _, _, q = bent_plate
    P = _flat_points(50, 5)
    E = knn_edges(P, k=4)
    with pytest.raises(BladeCamInputError, match="edges: index out of range"):
        nonrigid_icp(P, np.array([[0, 50]]), q)
    with pytest.raises(BladeCamInputError, match="edges: expected a non-empty"):
        nonrigid_icp(P, np.zeros((0, 2), dtype=int), q)
    with pytest.raises(BladeCamInputError, match="edges: self-loop"):
        nonrigid_icp(P, np.array([[3, 3]]), q)
    with pytest.raises(BladeCamInputError, match="config.stiffness"):
        nonrigid_icp(P, E, q, config=NonrigidIcpConfig(stiffness=()))
    with pytest.raises(BladeCamInputError, match="config.gamma"):
        nonrigid_icp(P, E, q, config=NonrigidIcpConfig(gamma=0.0))
    with pytest.raises(BladeCamInputError, match="config.nodes"):
        nonrigid_icp(P, E, q, config=NonrigidIcpConfig(nodes=0))
    with pytest.raises(BladeCamInputError, match="config.node_neighbours"):
        nonrigid_icp(P, E, q, config=NonrigidIcpConfig(node_neighbours=0))
    with pytest.raises(BladeCamInputError, match="normals: expected shape"):
        nonrigid_icp(P, E, q, normals=np.ones((3, 3)))
    with pytest.raises(BladeCamInputError, match="weights"):
        nonrigid_icp(P, E, q, weights=-np.ones(50))


def test_spanwise_fit_recovers_a_twist_exactly():
    V, F, P, T = twisted_blade(0.05)
    q = MeshQuery(V, F)
    fit = spanwise_fit(T, q, span_axis=(1.0, 0.0, 0.0), degree=2)
    assert np.abs(fit.points - P).max() < 1e-6
    assert np.allclose(fit.coefficients[0], [0.0, 0.0, -0.05], atol=1e-7)
    assert np.abs(fit.translation).max() < 1e-6
    assert fit.residual_mm < 1e-6
    # The point-wise non-rigid ICP alone leaves the tangential part of the twist.
    nr = nonrigid_icp(T, knn_edges(T, k=8), q)
    assert np.sqrt(np.mean(np.sum((nr.points - P) ** 2, axis=1))) > 0.05
    with pytest.raises(BladeCamInputError, match="span_axis"):
        spanwise_fit(T, q, span_axis=(0.0, 0.0, 0.0))
    with pytest.raises(BladeCamInputError, match="degree"):
        spanwise_fit(T, q, degree=0)
    with pytest.raises(RegistrationError, match="span-wise fit: only"):
        spanwise_fit(T + 100.0, q, span_axis=(1.0, 0.0, 0.0))


@pytest.mark.parametrize(
    "kind",
    ["line", "plane", "duplicates"],
)
def test_subsample_points_sizes_on_other_point_sets(kind):
    rng = np.random.default_rng(1)
    if kind == "line":
        P = np.column_stack([rng.random(30000) * 50, np.zeros(30000), np.zeros(30000)])
    elif kind == "plane":
        P = np.column_stack([rng.random((30000, 2)) * 80, np.zeros(30000)])
    else:  # fewer distinct points than asked: one per distinct point, then any others
        P = np.repeat(rng.random((500, 3)), 40, axis=0)
    for n in (300, 5000):
        idx = subsample_points(P, n, seed=0)
        assert idx.shape == (n,) and len(np.unique(idx)) == n
        if kind == "duplicates" and n == 300:
            assert len(np.unique(P[idx], axis=0)) == 300  # one per cell, no repeats
