import numpy as np
import pytest
from _registration_fixtures import (
    blade_like_mesh,
    plate_mesh,
    random_rotation,
    rigid,
    twisted_blade,
)

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.rigid import apply_transform
from blade_cam.registration import (
    ArapSolver,
    MatchConfig,
    arap_energy,
    knn_edges,
    laplacian_initial_guess,
    match_with_rigidity,
    nonrigid_icp,
    rigidity_keeping,
)


@pytest.fixture(scope="module")
def blade():
    return blade_like_mesh(3)


def _chain(n=21, length=20.0):
    P = np.column_stack([np.linspace(0, length, n), np.zeros(n), np.zeros(n)])
    E = np.column_stack([np.arange(n - 1), np.arange(1, n)])
    return P, E


def test_rigid_motion_has_zero_energy_and_is_kept(blade):
    V, F = blade
    rng = np.random.default_rng(0)
    T = rigid(random_rotation(rng), [3.0, -2.0, 7.0])
    moved = apply_transform(T, V)
    assert arap_energy(V, moved, faces=F) < 1e-18
    E = knn_edges(V, k=6)
    assert arap_energy(V, moved, edges=E) < 1e-18
    solver = ArapSolver(V, faces=F, fixed=[0, 5, 17])
    res = solver.solve(moved, iterations=5)
    assert np.abs(res.vertices - moved).max() < 1e-9
    assert max(res.energy_history) < 1e-18


def test_energy_never_increases(blade):
    V, F = blade
    rng = np.random.default_rng(1)
    fixed = np.flatnonzero(V[:, 0] < -25.0)
    solver = ArapSolver(V, faces=F, fixed=fixed)
    start = V + rng.normal(scale=0.5, size=V.shape)
    start[fixed] = V[fixed]
    res = solver.solve(start, iterations=15)
    h = np.array(res.energy_history)
    assert len(h) == 16
    assert np.all(np.diff(h) <= 1e-9 * h[0])
    assert h[-1] < 0.2 * h[0]
    # With soft targets as well.
    res2 = solver.solve(start, iterations=10, soft_targets=V, soft_weight=0.1)
    h2 = np.array(res2.energy_history)
    assert np.all(np.diff(h2) <= 1e-9 * h2[0])


def test_all_vertices_fixed_returns_them_exactly(blade):
    V, F = blade
    solver = ArapSolver(V, faces=F, fixed=np.arange(len(V)))
    target = V * 1.1 + 2.0
    res = solver.solve(V, fixed_positions=target, iterations=3)
    assert np.array_equal(res.vertices, target)


def test_stretched_chain_spaces_uniformly():
    P, E = _chain()
    solver = ArapSolver(P, edges=E, fixed=[0, 20])
    ends = np.array([[0.0, 0.0, 0.0], [26.0, 0.0, 0.0]])
    res = solver.solve(P, fixed_positions=ends, iterations=5)
    assert np.allclose(res.vertices[:, 0], np.linspace(0, 26.0, 21), atol=1e-9)
    assert np.allclose(res.vertices[:, 1:], 0.0, atol=1e-12)


def test_handles_moved_rigidly_pull_the_shape_rigidly(blade):
    V, F = blade
    handles = np.flatnonzero((V[:, 0] < -25.0) | (V[:, 0] > 25.0))
    rng = np.random.default_rng(2)
    T = rigid(random_rotation(rng), [5.0, 1.0, -3.0])
    solver = ArapSolver(V, faces=F, fixed=handles)
    start = apply_transform(T, V) + rng.normal(scale=0.05, size=V.shape)
    res = solver.solve(start, fixed_positions=apply_transform(T, V[handles]), iterations=30)
    err0 = np.abs(start - apply_transform(T, V)).max()
    assert np.abs(res.vertices - apply_transform(T, V)).max() < 0.15 * err0
    assert res.energy_history[-1] < 1e-3 * res.energy_history[0]


def test_bar_pulled_at_one_handle_stretches_evenly():
    V, F = plate_mesh(41, 5, 40.0, 4.0)
    handles = np.flatnonzero((V[:, 0] < 1.5) | (V[:, 0] > 38.5))
    solver = ArapSolver(V, faces=F, fixed=handles)
    pulled = V[handles].copy()
    pulled[V[handles, 0] > 38.5, 0] += 4.0
    res = solver.solve(V, fixed_positions=pulled, iterations=3)
    # Free part x in [1, 39] maps evenly onto [1, 43]: every gap is 42/38 of the rest gap.
    x = res.vertices[V[:, 1] == 0.0, 0]
    assert np.allclose(np.diff(x)[1:-1], 42.0 / 38.0, atol=1e-6)
    assert np.abs(res.vertices[:, 1:] - V[:, 1:]).max() < 1e-5
    assert np.array_equal(res.vertices[handles], pulled)


def test_topology_and_inputs_unchanged(blade):
    V, F = blade
    V0, F0 = V.copy(), F.copy()
    solver = ArapSolver(V, faces=F)
    res = solver.solve(V + 0.01, iterations=2)
    assert res.vertices.shape == V.shape
    assert np.array_equal(V, V0) and np.array_equal(F, F0)


def test_free_translation_is_kept_without_constraints():
    P, E = _chain()
    solver = ArapSolver(P, edges=E)
    bent = P.copy()
    bent[:, 1] = 0.02 * (P[:, 0] - 10.0) ** 2
    res = solver.solve(bent, iterations=50)
    assert np.allclose(res.vertices.mean(axis=0), bent.mean(axis=0), atol=1e-9)
    h = res.energy_history
    assert h[-1] < 0.5 * h[0] and np.all(np.diff(h) <= 1e-12)


def test_laplacian_initial_guess(blade):
    V, F = blade
    fixed = np.flatnonzero(V[:, 0] > 20.0)
    same = laplacian_initial_guess(V, faces=F, fixed=fixed, fixed_positions=V[fixed])
    assert np.abs(same - V).max() < 1e-9
    shift = np.array([1.0, -2.0, 0.5])
    moved = laplacian_initial_guess(V, faces=F, fixed=fixed, fixed_positions=V[fixed] + shift)
    assert np.abs(moved - (V + shift)).max() < 1e-8
    # Free rows only: exact Laplacian coordinates at every free vertex, same invariances.
    fr = laplacian_initial_guess(
        V, faces=F, fixed=fixed, fixed_positions=V[fixed] + shift, rows="free"
    )
    assert np.abs(fr - (V + shift)).max() < 1e-8
    solver = ArapSolver(V, faces=F, fixed=fixed)
    pulled = V[fixed] + np.array([0.0, 0.0, 1.0]) * (V[fixed, 0:1] - 20.0) / 10.0
    fr = solver.initial_guess(pulled, rows="free")
    free = np.setdiff1d(np.arange(len(V)), fixed)
    assert np.abs((solver.laplacian @ fr)[free] - (solver.laplacian @ V)[free]).max() < 1e-9
    # All rows: the least-squares optimum, so no worse than the free-rows answer.
    al = solver.initial_guess(pulled)
    lsq = lambda X: float(np.sum((solver.laplacian @ (X - V)) ** 2))  # noqa: E731
    assert lsq(al) <= lsq(fr) + 1e-12
    with pytest.raises(BladeCamInputError, match="needs fixed vertices"):
        ArapSolver(V, faces=F).initial_guess(V[:0])
    with pytest.raises(BladeCamInputError, match="rows: expected"):
        solver.initial_guess(pulled, rows="some")


def test_rigidity_keeping_undoes_shrinking():
    V, F = plate_mesh(21, 11, 20.0, 10.0)
    E = knn_edges(V, k=8)
    shrunk = (V - V.mean(axis=0)) * 0.95 + V.mean(axis=0)
    res = rigidity_keeping(V, shrunk, E, soft_weight=0.01, iterations=10)
    l0 = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    l_before = np.linalg.norm(shrunk[E[:, 0]] - shrunk[E[:, 1]], axis=1)
    l_after = np.linalg.norm(res.vertices[E[:, 0]] - res.vertices[E[:, 1]], axis=1)
    assert np.mean(np.abs(l_after / l0 - 1)) < 0.4 * np.mean(np.abs(l_before / l0 - 1))
    res_f = rigidity_keeping(V, shrunk, F, soft_weight=0.01, iterations=10)
    assert res_f.energy_history[-1] < res_f.energy_history[0]


def test_match_with_rigidity_on_a_developable_bend():
    V, F = plate_mesh(81, 41, 40.0, 20.0)
    V[:, 2] = 3.0 * ((V[:, 0] - 20.0) / 20.0) ** 2
    q = MeshQuery(V, F)
    rng = np.random.default_rng(0)
    P = np.column_stack([rng.uniform(4, 36, 1200), rng.uniform(2, 18, 1200), np.zeros(1200)])
    E = knn_edges(P, k=8)
    only_nr = nonrigid_icp(P, E, q)
    solver = ArapSolver(P, edges=E)
    strict = MatchConfig(max_iterations=3, distance_tolerance_mm=1e-6, rigidity_tolerance=1e-9)
    res = match_with_rigidity(P, E, q, config=strict)
    assert res.iterations == 3 and len(res.distance_history_mm) == 4
    # The matched points stay on the nominal and are more rigid than NRICP's alone.
    assert np.abs(res.points[:, 2] - 3.0 * ((res.points[:, 0] - 20.0) / 20.0) ** 2).max() < 0.02
    assert solver.energy(res.points) < 0.7 * solver.energy(only_nr.points)
    assert res.rigidity_history[-1] < res.rigidity_history[0]
    assert np.isclose(
        res.rigidity_history[0] * 1,
        solver.energy(only_nr.points)
        / (2 * np.sum(solver.weights * np.sum(solver._rest_e**2, axis=1))),
    )
    # The short non-rigid projection variant and the NRICP-only mode.
    alt = match_with_rigidity(P, E, q, config=MatchConfig(max_iterations=1, projection="nonrigid"))
    assert alt.iterations == 1 and solver.energy(alt.points) < solver.energy(only_nr.points)
    none = match_with_rigidity(P, E, q, config=MatchConfig(max_iterations=0))
    assert none.iterations == 0 and np.allclose(none.points, only_nr.points)
    loose = MatchConfig(max_iterations=2, distance_tolerance_mm=1.0, rigidity_tolerance=1.0)
    assert match_with_rigidity(P, E, q, config=loose).converged


def test_bad_inputs(blade):
    V, F = blade
    P, E = _chain()
    with pytest.raises(BladeCamInputError, match="exactly one of faces= or edges="):
        ArapSolver(V)
    with pytest.raises(BladeCamInputError, match="exactly one of faces= or edges="):
        ArapSolver(V, faces=F, edges=E)
    with pytest.raises(BladeCamInputError, match="weights: not used with faces="):
        ArapSolver(V, faces=F, weights=np.ones(3))
    with pytest.raises(BladeCamInputError, match=r"weights: expected shape \(20,\)"):
        ArapSolver(P, edges=E, weights=np.ones(3))
    with pytest.raises(BladeCamInputError, match="weights: expected finite positive"):
        ArapSolver(P, edges=E, weights=-np.ones(20))
    with pytest.raises(BladeCamInputError, match="fixed: index out of range"):
        ArapSolver(P, edges=E, fixed=[25])
    solver = ArapSolver(P, edges=E, fixed=[0])
    with pytest.raises(BladeCamInputError, match="initial: expected shape"):
        solver.solve(P[:5])
    with pytest.raises(BladeCamInputError, match="fixed_positions: expected shape"):
        solver.solve(P, fixed_positions=P[:2])
    with pytest.raises(BladeCamInputError, match="soft_targets: required"):
        solver.solve(P, soft_weight=1.0)
    with pytest.raises(BladeCamInputError, match="soft_weight"):
        solver.solve(P, soft_targets=P, soft_weight=-1.0)
    with pytest.raises(BladeCamInputError, match="config.projection"):
        match_with_rigidity(P, E, None, config=MatchConfig(projection="normal"))
    with pytest.raises(BladeCamInputError, match="edges_or_faces"):
        rigidity_keeping(P, P, np.zeros((3, 4), dtype=int))


def test_match_with_the_spanwise_prefit_recovers_a_twist():
    V, F, P, T = twisted_blade(0.05, n=1500)
    q = MeshQuery(V, F)
    E = knn_edges(T, k=8)
    cfg = MatchConfig(spanwise_degree=2, span_axis=(1.0, 0.0, 0.0), max_iterations=1)
    res = match_with_rigidity(T, E, q, config=cfg)
    assert res.spanwise is not None
    rms = np.sqrt(np.mean(np.sum((res.points - P) ** 2, axis=1)))
    plain = match_with_rigidity(T, E, q, config=MatchConfig(max_iterations=1))
    rms_plain = np.sqrt(np.mean(np.sum((plain.points - P) ** 2, axis=1)))
    assert plain.spanwise is None
    assert rms < 0.01 < 0.05 < rms_plain
    with pytest.raises(BladeCamInputError, match="config.spanwise_degree"):
        match_with_rigidity(T, E, q, config=MatchConfig(spanwise_degree=-1))
