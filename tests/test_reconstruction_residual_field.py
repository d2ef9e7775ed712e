"""Local residual field: a dent on a plate, a thickness bias, the continuation into a hole."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.laplacian import cotangent_laplacian
from blade_cam.geometry.mesh_ops import vertex_adjacency, vertex_normals
from blade_cam.reconstruction.residual_field import (
    ResidualFieldConfig,
    _reduced_inverse,
    _thickness_matrix,
    coarse_basis,
    fit_residual_field,
    linear_precision_laplacian,
    pairs_along_directions,
    plate_directions,
    thickness_pairs,
    thickness_penalty,
)

_THICK = 2.0


@pytest.fixture(scope="module")
def plate():
    """A closed 40 x 20 x 2 mm plate (both faces and the rim), ~1 mm triangles."""
    m = trimesh.creation.box(extents=[40.0, 20.0, _THICK]).subdivide_to_size(1.0)
    V, F = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
    pairs = thickness_pairs(V, F, max_thickness_mm=5.0)
    dirs = plate_directions(V, F, pairs, thickness_axis=np.array([0.0, 0.0, 1.0]))
    return V, F, pairs, dirs


def _dent(X, *, centre=(0.0, 0.0), depth=0.08, radius=3.0):
    """Both faces pushed down by a Gaussian dent (a thin plate's motion)."""
    r2 = (X[:, 0] - centre[0]) ** 2 + (X[:, 1] - centre[1]) ** 2
    u = np.zeros_like(X)
    u[:, 2] = -depth * np.exp(-r2 / (2.0 * (radius / 2.0) ** 2))
    return u


def _scan(V, F, n, *, mean, std, seed, keep=None):
    m = trimesh.Trimesh(V, F, process=False)
    P, fi = trimesh.sample.sample_surface(m, n, seed=seed)
    rng = np.random.default_rng(seed)
    P = P + m.face_normals[fi] * rng.normal(mean, std, (n, 1))
    return P if keep is None else P[keep(P)]


def test_thickness_pairs_and_directions(plate):
    V, F, pairs, dirs = plate
    faces = np.abs(np.abs(V[:, 2]) - _THICK / 2) < 1e-9
    inner = faces & (np.abs(V[:, 0]) < 19.5) & (np.abs(V[:, 1]) < 9.5)
    paired = np.zeros(len(V), bool)
    paired[pairs.vertex] = True
    assert paired[inner].all()  # every face vertex off the rim finds the other face
    np.testing.assert_allclose(pairs.thickness_mm[inner[pairs.vertex]], _THICK, atol=1e-6)
    # the plate normal is the same (+z) on both faces
    np.testing.assert_allclose(dirs[inner], np.tile([0.0, 0.0, 1.0], (inner.sum(), 1)), atol=1e-6)


def _thickness_change(V, F, pairs, X):
    """Change of each pair's thickness (along the vertex normal) from V to X."""
    opp = np.einsum("kc,kcd->kd", pairs.barycentric, V[F[pairs.face]])
    opp_x = np.einsum("kc,kcd->kd", pairs.barycentric, X[F[pairs.face]])
    gap = (X[pairs.vertex] - opp_x) - (V[pairs.vertex] - opp)
    return np.einsum("kd,kd->k", pairs.normal, gap)


def test_pairs_along_the_plate_direction_see_no_thickness_change_of_a_plate_motion():
    # a wedge plate (faces 4.3 degrees apart each way): each face's own normal ray lands
    # beside the point across the plate, the plate direction (+z, mid-plane) does not
    m = trimesh.creation.box(extents=[20.0, 20.0, 2.0]).subdivide_to_size(1.0)
    V = np.asarray(m.vertices, dtype=np.float64)
    F = np.asarray(m.faces, dtype=np.int64)
    V[:, 2] *= 1.0 + 0.075 * V[:, 1]  # thickness 2 (1 + 0.075 y): 0.5 .. 3.5 mm
    pairs = thickness_pairs(V, F, max_thickness_mm=5.0)
    dirs = plate_directions(V, F, pairs, thickness_axis=np.array([0.0, 0.0, 1.0]))
    along = pairs_along_directions(V, F, pairs, dirs)
    inner = (np.abs(V[:, 0]) < 9.5) & (np.abs(V[:, 1]) < 9.5)
    assert inner[along.vertex].sum() == inner[pairs.vertex].sum()  # every vertex re-paired
    X = V + _dent(V, centre=(1.0, 2.0), depth=0.08, radius=3.0)  # both faces, along +z
    own = np.abs(_thickness_change(V, F, pairs, X)[inner[pairs.vertex]]).max()
    plate = np.abs(_thickness_change(V, F, along, X)[inner[along.vertex]]).max()
    assert own > 2e-3  # the dent's slope read as a thickness change
    assert plate < 1e-6  # exact: the rays meet the vertices across


def test_the_coarse_basis_keeps_fine_vertices_and_reproduces_linear_fields(plate):
    V, F, _, _ = plate
    fine = np.hypot(V[:, 0] - 5.0, V[:, 1]) < 3.0
    P = coarse_basis(
        vertex_adjacency(F, len(V)), fine, levels=1, vertices=V, normals=vertex_normals(V, F)
    )
    assert P.shape[1] < 0.6 * len(V)
    np.testing.assert_allclose(np.asarray(P.sum(axis=1)).ravel(), 1.0, atol=1e-9)
    own = np.diff(P.indptr) == 1
    assert own[fine].all()  # one unknown of their own each
    cols = P.indices[P.indptr[:-1][own]]
    assert len(np.unique(cols)) == P.shape[1]  # and every unknown is some vertex's own
    # a linear field on the faces (off the rim and its sharp corners) is reproduced exactly
    centre = np.empty(P.shape[1])
    centre[cols] = np.flatnonzero(own)
    f = 0.3 * V[:, 0] - 0.2 * V[:, 1] + 0.1
    inner = (np.abs(V[:, 0]) < 19.0) & (np.abs(V[:, 1]) < 9.0)
    err = P @ f[centre.astype(int)] - f
    assert np.abs(err[inner]).max() < 1e-8


def test_a_dent_is_recovered_on_a_plate_with_a_biased_scanner(plate):
    V, F, pairs, dirs = plate
    truth = V + _dent(V)
    P = _scan(truth, F, 30000, mean=0.02, std=0.02, seed=1)
    X, info = fit_residual_field(V, F, V, P, noise_mm=0.02, directions=dirs, pairs=pairs)
    err = np.linalg.norm(X - truth, axis=1)
    # measured: 0.0008 mm mean, 0.022 mm max; the dent is 0.08 mm deep
    assert err.mean() < 0.003 and err.max() < 0.03
    centre = np.flatnonzero((np.hypot(V[:, 0], V[:, 1]) < 0.8) & (np.abs(V[:, 2]) > 0.9))
    assert np.all(truth[centre, 2] - V[centre, 2] < -0.065)
    np.testing.assert_allclose(X[centre], truth[centre], atol=0.02)
    # the strong averaging alone (no local resolution) flattens the dent
    flat, _ = fit_residual_field(
        V,
        F,
        V,
        P,
        noise_mm=0.02,
        directions=dirs,
        pairs=pairs,
        config=ResidualFieldConfig(relative_noise=0.0),
    )
    e_flat = np.linalg.norm(flat[centre] - truth[centre], axis=1).mean()
    assert np.linalg.norm(X[centre] - truth[centre], axis=1).mean() < 0.8 * e_flat
    assert abs(info["offset_mm"] - 0.02) < 0.002
    assert info["used_points"].mean() > 0.95 and info["thickness_pairs"] > 0
    assert 0.2 < info["smoothing_length_mm"] < 5.0


def test_a_pure_thickness_bias_goes_to_the_offset(plate):
    V, F, pairs, dirs = plate
    P = _scan(V, F, 20000, mean=0.03, std=0.005, seed=2)  # every point 0.03 mm outside
    X, info = fit_residual_field(V, F, V, P, noise_mm=0.005, directions=dirs, pairs=pairs)
    assert abs(info["offset_mm"] - 0.03) < 0.002
    assert np.abs(X - V).max() < 0.005  # not a thicker plate
    # started on the points' closest faces (a matching made anyway): the same fit
    faces = MeshQuery(V, F).closest(P).face
    Xs, _ = fit_residual_field(
        V, F, V, P, noise_mm=0.005, directions=dirs, pairs=pairs, start_faces=faces
    )
    np.testing.assert_allclose(Xs, X, atol=1e-9)
    # without the thickness term and the offset... the faces themselves would move out
    Xf, _ = fit_residual_field(V, F, V, P, noise_mm=0.005, directions=dirs, pairs=None)
    top = V[:, 2] > 0.99 * _THICK / 2
    assert np.abs(X[top, 2] - V[top, 2]).max() < np.abs(Xf[top, 2] - V[top, 2]).max() + 1e-9


def test_the_field_continues_c1_into_a_region_without_data(plate):
    V, F, pairs, dirs = plate
    truth = V + _dent(V, centre=(-2.0, 0.0), radius=6.0, depth=0.1)
    P = _scan(truth, F, 30000, mean=0.0, std=0.002, seed=3, keep=lambda P: P[:, 0] < 0.0)
    X, _ = fit_residual_field(V, F, V, P, noise_mm=0.002, directions=dirs, pairs=pairs)
    w = X[:, 2] - V[:, 2]
    line = (V[:, 2] > 0.9) & (np.abs(V[:, 1]) < 0.6)
    x, wl = V[line, 0], w[line]
    left, right = (x > -3.0) & (x <= 0.0), (x >= 0.0) & (x < 3.0)
    pl, pr = np.polyfit(x[left], wl[left], 2), np.polyfit(x[right], wl[right], 2)
    slope = np.abs(np.polyval(np.polyder(pl), x[left])).max()
    assert slope > 5e-3  # the field is not flat at the damage line
    assert abs(np.polyval(pl, 0.0) - np.polyval(pr, 0.0)) < 2e-3  # C0
    assert abs(np.polyval(np.polyder(pl), 0.0) - np.polyval(np.polyder(pr), 0.0)) < 0.2 * slope
    # and it stays bounded beyond (no data for x > 0): a smooth continuation
    assert np.abs(w[V[:, 0] > 0]).max() < 0.15


def test_bad_inputs(plate):
    V, F, pairs, dirs = plate
    P = _scan(V, F, 1000, mean=0.0, std=0.01, seed=4)
    with pytest.raises(BladeCamInputError, match="iterations"):
        fit_residual_field(V, F, V, P, noise_mm=0.01, config=ResidualFieldConfig(iterations=0))
    with pytest.raises(BladeCamInputError, match="model_V"):
        fit_residual_field(V, F, V[:-1], P, noise_mm=0.01)
    with pytest.raises(BladeCamInputError, match="start_faces"):
        fit_residual_field(V, F, V, P, noise_mm=0.01, start_faces=np.zeros(len(P) - 1, int))
    with pytest.raises(BladeCamInputError, match="max_thickness_mm"):
        thickness_pairs(V, F, max_thickness_mm=0.0)


def _linear(X):
    return 0.03 + 0.002 * X[:, 0] - 0.001 * X[:, 1]


def test_the_linear_precision_laplacian_vanishes_on_linear_fields_at_folds(plate):
    V, F, _, _ = plate
    L, Lp = cotangent_laplacian(V, F), linear_precision_laplacian(V, F)
    f = _linear(V)
    assert np.abs(L @ f).max() > 1e-3  # the rims fold: the plain Laplacian charges a tilt
    assert np.abs(Lp @ f).max() < 1e-12  # exact, folds included
    # and on the flat faces away from the rims it is the cotangent Laplacian itself
    inner = (np.abs(V[:, 0]) < 18.0) & (np.abs(V[:, 1]) < 8.0)
    diff = (Lp - L).tocsr()[np.flatnonzero(inner)]
    assert np.abs(diff.data).max(initial=0.0) < 1e-12


def test_a_linear_field_continues_linearly_into_a_region_without_data(plate):
    V, F, _, _ = plate
    dirs = np.tile([0.0, 0.0, 1.0], (len(V), 1))  # the plate's own direction, rim included
    truth = V + np.outer(_linear(V), [0.0, 0.0, 1.0])  # a tilted plate, along +z

    def keep(P):  # both faces, off the rim, x < 0 only (the tip of the plate is damaged)
        on_face = np.abs(np.abs(P[:, 2]) - _THICK / 2) < 0.1
        return on_face & (np.abs(P[:, 0]) < 19.8) & (np.abs(P[:, 1]) < 9.8) & (P[:, 0] < 0.0)

    P = _scan(truth, F, 40000, mean=0.0, std=0.0, seed=5, keep=keep)
    X, _ = fit_residual_field(V, F, V, P, noise_mm=0.02, directions=dirs, pairs=None)
    w = np.einsum("kd,kd->k", X - V, dirs)
    beyond = V[:, 0] > 0.0
    # the field rises 0.04 mm over the part without data (0.047 mm off at its far rim
    # with the plain cotangent Laplacian: flattened towards the fold); measured 0.0030
    assert np.abs(w - _linear(V))[beyond].max() < 0.005
    assert np.abs(w - _linear(V))[~beyond].max() < 0.008  # measured 0.0052 (rim corners)


def test_the_facet_sag_is_the_chordal_sag_of_a_cylinder_and_zero_at_creases():
    from blade_cam.reconstruction.residual_field import _vertex_sag

    R, k, levels = 10.0, 64, 6  # an open cylinder: 64 facets around, 6 rings
    phi = 2.0 * np.pi * np.arange(k) / k
    V = np.array([(R * np.cos(p), R * np.sin(p), z) for z in range(levels) for p in phi])
    F = []
    for z in range(levels - 1):
        for i in range(k):
            a, b = z * k + i, z * k + (i + 1) % k
            F += [[a, b, b + k], [a, b + k, a + k]]
    F = np.asarray(F, dtype=np.int64)
    sag = _vertex_sag(V, F)
    exact = R * (1.0 - np.cos(np.pi / k))  # a facet's midpoint off the circle: 0.012 mm
    np.testing.assert_allclose(sag, exact, rtol=0.01)
    # a box: flat facets meeting at 90-degree creases stand off nothing
    m = trimesh.creation.box(extents=[4.0, 3.0, 2.0]).subdivide_to_size(0.7)
    Vb, Fb = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
    np.testing.assert_array_equal(_vertex_sag(Vb, Fb), 0.0)


@pytest.fixture(scope="module")
def thick_plate():
    """A 6 mm plate of 1.5 mm triangles whose lower face's vertices are staggered.

    Every pair's opposite point falls inside a facet (as on a real blade), so its linear
    interpolation misses part of a feature two or three edges wide.
    """
    m = trimesh.creation.box(extents=[40.0, 20.0, 6.0]).subdivide_to_size(1.5)
    V, F = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
    V[V[:, 2] < 0, :2] += [0.7, 0.4]
    pairs = thickness_pairs(V, F, max_thickness_mm=10.0)
    dirs = plate_directions(V, F, pairs, thickness_axis=np.array([0.0, 0.0, 1.0]))
    return V, F, pairs, dirs


def test_the_thickness_penalty_charges_thickening_fully_and_interpolation_misfit_weakly(
    thick_plate,
):
    V, F, pairs, dirs = thick_plate
    pairs = pairs_along_directions(V, F, pairs, dirs)
    n = len(V)
    T = _thickness_matrix(F, n, pairs, dirs)
    adj = vertex_adjacency(F, n)
    cfg = ResidualFieldConfig()
    G = thickness_penalty(V, pairs, T, adj, cfg).gram()
    # a uniform thickening (the upper face out by 0.01 mm) costs about what it costs on
    # every pair (a patch sum's square over its count equals the sum of the squares when
    # the pairs agree, and is below it by Cauchy-Schwarz otherwise: the rim's pairs)
    w = np.where(V[:, 2] > 0, 0.01, 0.0)
    t = T @ w
    full = (1.0 + cfg.pair_thickness_fraction) * float(t @ t)
    assert 0.9 * full < w @ G @ w <= full * (1 + 1e-12)  # measured 0.96
    # a change that sums to zero in every patch costs only the pairs' small fraction
    no_pairs = ResidualFieldConfig(pair_thickness_fraction=0.0)
    M = thickness_penalty(V, pairs, T, adj, no_pairs).gram()
    r = np.random.default_rng(0).normal(size=n)
    alone = thickness_penalty(V, pairs, T, adj, ResidualFieldConfig(thickness_patch_edges=0.0))
    assert alone.patch_rows.shape == (0, n)
    full = float(r @ alone.gram() @ r)  # the pairs alone
    np.testing.assert_allclose(
        r @ G @ r, cfg.pair_thickness_fraction * full + r @ M @ r, rtol=1e-10
    )


def test_a_dent_few_vertices_resolve_keeps_its_depth_on_a_thick_plate(thick_plate):
    V, F, pairs, dirs = thick_plate
    truth = V + _dent(V, radius=3.0)  # 0.08 mm deep, 1.5 mm sigma: two edges
    P = _scan(truth, F, 30000, mean=0.02, std=0.02, seed=1)
    X, info = fit_residual_field(V, F, V, P, noise_mm=0.02, directions=dirs, pairs=pairs)
    err = np.linalg.norm(X - truth, axis=1)
    assert err.max() < 0.012  # measured 0.0068
    assert abs(info["offset_mm"] - 0.02) < 0.002  # the bias still goes to the offset
    # the strong penalty on every pair (the former model) holds the dent back
    per_pair = ResidualFieldConfig(thickness_patch_edges=0.0, pair_thickness_fraction=1.0)
    Xp, _ = fit_residual_field(
        V, F, V, P, noise_mm=0.02, directions=dirs, pairs=pairs, config=per_pair
    )
    assert np.linalg.norm(Xp - truth, axis=1).max() > 2.0 * err.max()  # measured 0.023


def test_a_pure_thickness_bias_goes_to_the_offset_on_a_thick_staggered_plate(thick_plate):
    V, F, pairs, dirs = thick_plate
    P = _scan(V, F, 20000, mean=0.03, std=0.005, seed=2)
    X, info = fit_residual_field(V, F, V, P, noise_mm=0.005, directions=dirs, pairs=pairs)
    assert abs(info["offset_mm"] - 0.03) < 0.002
    assert np.abs(X - V).max() < 0.005


@pytest.mark.parametrize("coarse", [False, True])
def test_the_bordered_solve_with_patch_rows_equals_the_dense_block_solve(coarse):
    """``H + R'R`` never formed, the offset's border, the coarse unknowns: exact."""
    m = trimesh.creation.box(extents=[20.0, 10.0, 2.0]).subdivide_to_size(1.5)
    V, F = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
    n = len(V)
    rng = np.random.default_rng(7)
    adj = vertex_adjacency(F, n)
    L = cotangent_laplacian(V, F)
    H = (L.T @ L + sp.diags(rng.uniform(0.5, 2.0, n))).tocsr()  # SPD, two rings
    # patch rows: sums over cells of the vertices (dense blocks in R'R), weighted strongly
    cell = np.floor(V / 6.0).astype(np.int64)
    _, patch = np.unique(cell, axis=0, return_inverse=True)
    R = 40.0 * sp.csr_matrix((rng.normal(size=n), (patch.ravel(), np.arange(n))))
    a, k = rng.normal(size=n), 5.0 * n
    basis = None
    if coarse:
        fine = np.zeros(n, dtype=bool)
        fine[: n // 5] = True
        basis = coarse_basis(adj, fine, levels=1, vertices=V, normals=vertex_normals(V, F))
    B = sp.identity(n, format="csr") if basis is None else basis
    Hc = (B.T @ (H + R.T @ R) @ B).toarray()
    ac = B.T @ a
    dense = np.block([[Hc, ac[:, None]], [ac[None, :], np.array([[k]])]])
    b = rng.normal(size=n + 1)
    x = np.linalg.solve(dense, np.append(B.T @ b[:n], b[n]))
    want = np.append(B @ x[:-1], x[-1])
    got = _reduced_inverse(H, R, a, k, basis)(b)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())


def test_a_sparsely_scanned_dent_is_resolved_on_both_faces_of_the_plate(thick_plate):
    """The local resolution is tested on both faces: one feature of one plate.

    ~3 points per mm² on 1.5 mm facets (Rotor 37's small case: ~2.5 points a vertex),
    where the noise alone decides on which face a one-sided test sees the dent; the face
    it missed kept the dent smoothed (worst of the four seeds with the one-sided test:
    0.020 mm; tested on both faces: 0.013).
    """
    V, F, pairs, dirs = thick_plate
    truth = V + _dent(V, radius=3.0)
    worst = 0.0
    for seed in range(4):
        P = _scan(truth, F, 6000, mean=0.02, std=0.02, seed=seed)
        X, info = fit_residual_field(V, F, V, P, noise_mm=0.02, directions=dirs, pairs=pairs)
        worst = max(worst, float(np.linalg.norm(X - truth, axis=1).max()))
        assert abs(info["offset_mm"] - 0.02) < 0.003
    assert worst < 0.016  # measured 0.0128
    # a pure thickness bias reads with opposite signs along the plate direction on the
    # two faces: pooled, it shows no feature, and it still goes to the offset
    P = _scan(V, F, 6000, mean=0.03, std=0.005, seed=5)
    X, info = fit_residual_field(V, F, V, P, noise_mm=0.005, directions=dirs, pairs=pairs)
    assert abs(info["offset_mm"] - 0.03) < 0.002
    assert np.abs(X - V).max() < 0.005


@pytest.fixture(scope="module")
def fine_plate():
    """A 20 x 12 x 2 mm plate of 0.5 mm triangles (a dent of 3 mm spans 12 edges)."""
    m = trimesh.creation.box(extents=[20.0, 12.0, _THICK]).subdivide_to_size(0.5)
    V, F = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
    pairs = thickness_pairs(V, F, max_thickness_mm=5.0)
    dirs = plate_directions(V, F, pairs, thickness_axis=np.array([0.0, 0.0, 1.0]))
    return V, F, pairs, dirs


def test_a_dent_on_a_fine_plate_is_not_resolved_below_what_the_data_show(fine_plate):
    """The cut-off length floored by the radius the data show flat: less noise in a dent.

    At the noise target alone the dent is resolved far below its edges and the noise of
    a few points per vertex stands in the field (measured worst of three seeds 0.0231 mm
    without the floor, 0.0199 with it; the dent is 0.08 mm deep).
    """
    V, F, pairs, dirs = fine_plate
    truth = V + _dent(V, radius=3.0)
    worst = {}
    for fraction in (0.25, 0.0):
        cfg = ResidualFieldConfig(flat_length_fraction=fraction)
        errs = []
        for seed in range(3):
            P = _scan(truth, F, 12000, mean=0.02, std=0.02, seed=seed)
            X, info = fit_residual_field(
                V, F, V, P, noise_mm=0.02, directions=dirs, pairs=pairs, config=cfg
            )
            errs.append(float(np.linalg.norm(X - truth, axis=1).max()))
            assert abs(info["offset_mm"] - 0.02) < 0.002
        worst[fraction] = max(errs)
        assert ResidualFieldConfig().flat_length_fraction == 0.25
    assert worst[0.25] < 0.021 and worst[0.25] < 0.9 * worst[0.0]
