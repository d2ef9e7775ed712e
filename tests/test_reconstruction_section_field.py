import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.blade_frame import estimate_blade_frame
from blade_cam.geometry.mesh_ops import vertex_normals
from blade_cam.reconstruction.section_field import (
    SectionFieldConfig,
    fit_section_field,
    section_field_basis,
)
from blade_cam.synth.case import make_case


@pytest.fixture(scope="module")
def blade():
    c = make_case("clean", seed=0, size="tiny")
    return (
        c.nominal_vertices,
        c.nominal_faces,
        estimate_blade_frame(c.nominal_vertices, c.nominal_faces),
    )


def _surface_samples(V, F, n, rng):
    tri = V[F]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    face = rng.choice(len(F), n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    bary = np.column_stack([1 - s, s * (1 - r2), s * r2])
    return np.einsum("kc,kcd->kd", bary, tri[face])


def test_basis_is_zero_on_the_platform(blade):
    V, F, frame = blade
    B = section_field_basis(V, frame, span_segments=6)
    root = (V - frame.origin) @ frame.span_axis <= frame.root_level + 1e-9
    assert root.any()
    np.testing.assert_array_equal(B[root], 0.0)


def test_a_random_field_of_the_model_is_recovered_with_the_scanner_offset(blade):
    V, F, frame = blade
    rng = np.random.default_rng(0)
    B = section_field_basis(V, frame, span_segments=6)
    coef = rng.normal(0, 1, B.shape[2]) * 0.4
    X_true = V + B @ coef
    offset = 0.02
    P = _surface_samples(X_true, F, 40000, rng)
    # A uniform scanner offset along the normal (both flanks outward): not a thicker blade.
    from blade_cam.geometry.closest_point import MeshQuery

    cp = MeshQuery(X_true, F).closest(P)
    n = vertex_normals(X_true, F)[F[cp.face]]
    n = np.einsum("kc,kcd->kd", cp.barycentric, n)
    P = P + offset * n / np.linalg.norm(n, axis=1, keepdims=True)
    cfg = SectionFieldConfig(span_segments=6, roughness=1e-6, iterations=6)
    X, info = fit_section_field(V, F, P, frame=frame, config=cfg)
    assert abs(info["offset_mm"] - offset) < 2e-3
    err = np.linalg.norm(X - X_true, axis=1)
    moved = np.linalg.norm(X_true - V, axis=1).max()
    assert moved > 0.2
    # Random coefficients excite modes that are tangential on the flanks (chord shift and
    # stretch), seen only at the edges: recovered to a few per cent (measured 1.3 % mean,
    # 7 % max of a 0.52 mm motion); physical deformations are recovered far better
    # (test_reconstruction_pipeline).
    assert err.mean() < 0.02 * moved and err.max() < 0.1 * moved
    assert info["used_points"].dtype == bool and info["used_points"].mean() > 0.9


def test_bad_config_is_refused(blade):
    V, F, frame = blade
    with pytest.raises(BladeCamInputError, match="iterations >= 1"):
        fit_section_field(V, F, V, frame=frame, config=SectionFieldConfig(iterations=0))


def test_fit_stops_when_converged(blade):
    V, F, frame = blade
    rng = np.random.default_rng(5)
    B = section_field_basis(V, frame, span_segments=6)
    X_true = V + (B @ (0.05 * rng.normal(size=B.shape[2]))).reshape(len(V), 3)
    P = _surface_samples(X_true, F, 8000, rng)
    cfg = SectionFieldConfig(span_segments=6, roughness=1e-6, iterations=12)
    X, info = fit_section_field(V, F, P, frame=frame, config=cfg)
    assert info["iterations"] < 12 and info["last_move_mm"] <= cfg.converged_mm
    X2, info2 = fit_section_field(V, F, P, frame=frame, config=cfg, tolerance_mm=0.0)
    assert info2["iterations"] == 12  # no early stop: the same model within the tolerance
    assert np.abs(X - X2).max() < 10 * cfg.converged_mm


def test_normal_equations_equal_the_dense_rows(blade):
    from blade_cam.reconstruction.section_field import (
        _BasisScales,
        _normal_equations,
        _rigid_basis,
    )

    V, F, frame = blade
    rng = np.random.default_rng(7)
    q0 = _surface_samples(V, F, 3000, rng)
    nrm = rng.normal(size=q0.shape)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    rhs, w = rng.normal(size=len(q0)), 0.5 + rng.random(len(q0))
    # the frame's fixed axes, and each section's own (chords read from the mesh)
    for scales in (_BasisScales.of(V, frame), _BasisScales.of(V, frame, F)):
        basis = section_field_basis(q0, frame, span_segments=6, scales=scales)
        full = np.concatenate([basis, _rigid_basis(q0, scales)], axis=2)
        A = np.column_stack([np.einsum("kd,kdb->kb", nrm, full), np.ones(len(q0))]) * w[:, None]
        for weights, rows, b in ((None, A / w[:, None], rhs), (w, A, rhs * w)):
            AtA, Atb = _normal_equations(q0, nrm, rhs, weights, frame, 6, scales, chunk=1000)
            np.testing.assert_allclose(AtA, rows.T @ rows, rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(Atb, rows.T @ b, rtol=1e-12, atol=1e-9)
    assert _BasisScales.of(V, frame, F).chords is not None


def test_a_bow_in_each_sections_own_frame_is_one_mode(blade):
    """synth's chordwise bending (along each section's normal, its frames read by synth)."""
    import trimesh

    from blade_cam.geometry.closest_point import MeshQuery
    from blade_cam.synth.deformation_kinds import KINDS, DeformationSpec

    V, F, frame = blade
    spec = DeformationSpec((KINDS["chordwise"],), family=False)
    X_true = V + spec.build(V, span_mm=float(V[:, 2].max()), faces=F).displacement(V)
    mesh = trimesh.Trimesh(X_true, F, process=False)
    P, _ = trimesh.sample.sample_surface(mesh, 15000, seed=1)
    err = {}
    for local in (True, False):
        cfg = SectionFieldConfig(span_segments=8, local_sections=local, curved_facets=False)
        X, _ = fit_section_field(V, F, P, frame=frame, config=cfg)
        err[local] = MeshQuery(X_true, F).closest(X).distance.max()
    # 0.05 mm bow at the tip edges: measured 0.0003 mm in the sections' own axes, 0.0065 mm
    # in the frame's fixed axes (the bow there needs a chord stretch)
    assert err[True] < 0.002 and err[True] < 0.1 * err[False]


def test_a_large_untwist_is_an_exact_turn_of_the_sections(blade):
    import trimesh

    from blade_cam.geometry.closest_point import MeshQuery

    V, F, frame = blade
    z = np.clip(V[:, 2] / V[:, 2].max(), 0.0, None)
    th = np.radians(4.0) * z**3  # 4 degrees of untwist at the tip, about the stacking axis
    X_true = V.copy()
    X_true[:, 0] = np.cos(th) * V[:, 0] - np.sin(th) * V[:, 1]
    X_true[:, 1] = np.sin(th) * V[:, 0] + np.cos(th) * V[:, 1]
    P, _ = trimesh.sample.sample_surface(trimesh.Trimesh(X_true, F, process=False), 15000, seed=2)
    err = {}
    for exact in (True, False):
        cfg = SectionFieldConfig(span_segments=8, roughness=1e-6, exact_turn=exact)
        X, _ = fit_section_field(V, F, P, frame=frame, config=cfg)
        err[exact] = MeshQuery(X_true, F).closest(X).distance.max()
    # measured 0.0006 mm exact; linear 0.050 mm: the sections grow by theta^2 / 2 (their
    # edges land outside the blade)
    assert err[True] < 0.002 and err[True] < 0.05 * err[False]


def test_the_vertex_sd_predicts_the_spread_of_the_extrapolated_tip_over_noise_draws(blade):
    # The top 30 % of the span unscanned (a rebuilt tip): the field extrapolates there and
    # the scan noise reaches the tip amplified. The linearised covariance must predict the
    # vertices' spread over independent noise draws of the same points.
    V, F, frame = blade
    rng = np.random.default_rng(3)
    B = section_field_basis(V, frame, span_segments=6)
    X_true = V + B @ (0.05 * rng.normal(size=B.shape[2]))
    P = _surface_samples(X_true, F, 6000, rng)
    span = (P - frame.origin) @ frame.span_axis
    top = ((V - frame.origin) @ frame.span_axis).max()
    P = P[span < frame.root_level + 0.7 * (top - frame.root_level)]
    from blade_cam.geometry.closest_point import MeshQuery

    cp = MeshQuery(X_true, F).closest(P)
    n = np.einsum("kc,kcd->kd", cp.barycentric, vertex_normals(X_true, F)[F[cp.face]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    cfg = SectionFieldConfig(span_segments=6, iterations=3)
    noise, draws, fits, sds = 0.02, 8, [], []
    for _ in range(draws):
        Pk = P + rng.normal(0.0, noise, (len(P), 1)) * n
        X, info = fit_section_field(V, F, Pk, frame=frame, config=cfg, vertex_sd=True)
        fits.append(X)
        sds.append(noise * info["vertex_sd_per_noise"])
    fits = np.array(fits)
    empirical = np.sqrt(((fits - fits.mean(axis=0)) ** 2).sum(axis=2).sum(axis=0) / (draws - 1))
    predicted = np.mean(sds, axis=0)
    s = (V - frame.origin) @ frame.span_axis
    tip = s > frame.root_level + 0.9 * (top - frame.root_level)
    mid = np.abs(s - (frame.root_level + 0.4 * (top - frame.root_level))) < 2.0
    assert predicted[tip].min() > 3.0 * np.median(predicted[mid])  # grows off the data
    ratio = predicted[tip] / empirical[tip]
    assert 0.6 < np.median(ratio) < 1.6, np.median(ratio)
    assert fit_section_field(V, F, P, frame=frame, config=cfg)[1]["vertex_sd_per_noise"] is None
