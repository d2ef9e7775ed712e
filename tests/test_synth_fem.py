"""FEM deformation of the blade solid (blade_cam.synth.fem): gmsh tetrahedra, scikit-fem."""

from __future__ import annotations

import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.regions import Region
from blade_cam.synth.blade_cad import BladeDesign, blade_solid
from blade_cam.synth.case import _nominal_geometry, make_case
from blade_cam.synth.deformation_kinds import DeformationSpec, FemLoad
from blade_cam.synth.fem import (
    TetMesh,
    fem_deformation,
    locate,
    solve_elasticity,
    tet_mesh_of_solid,
)

L_MM, B_MM, H_MM = 40.0, 4.0, 4.0


@pytest.fixture(scope="module")
def beam_mesh():
    import cadquery as cq

    solid = cq.Workplane("XY").box(B_MM, H_MM, L_MM, centered=(True, True, False)).val()
    return tet_mesh_of_solid(solid, mesh_size_mm=2.0, cut_z=None)


def _timoshenko_tip(q_per_mm: float, young: float, nu: float) -> float:
    """Tip deflection of a clamped square beam under a uniform line load q."""
    inertia = B_MM * H_MM**3 / 12.0
    kappa = 10 * (1 + nu) / (12 + 11 * nu)
    shear = young / (2 * (1 + nu))
    return q_per_mm * L_MM**4 / (8 * young * inertia) + q_per_mm * L_MM**2 / (
        2 * kappa * shear * B_MM * H_MM
    )


def test_cantilever_matches_the_analytic_deflection(beam_mesh):
    young, nu, f = 1000.0, 0.3, 1e-3
    u_body, u_face = solve_elasticity(
        beam_mesh,
        fixed=lambda x: x[2] < 1e-9,
        body_force=lambda x: np.stack([0 * x[0], f + 0 * x[0], 0 * x[0]]),
        traction=lambda x, n: np.stack([0 * x[0], -f * H_MM * (n[1] > 0.9), 0 * x[0]]),
        young_mpa=young,
        poisson=nu,
    )
    tip = beam_mesh.nodes[:, 2] > L_MM - 1e-9
    expect = _timoshenko_tip(f * B_MM * H_MM, young, nu)
    assert np.mean(u_body[tip, 1]) == pytest.approx(expect, rel=0.03)
    assert -np.mean(u_face[tip, 1]) == pytest.approx(expect, rel=0.03)
    assert np.all(u_body[beam_mesh.nodes[:, 2] < 1e-9] == 0.0)
    # linear tetrahedra lock in bending: why the default order is 2
    (u_p1,) = solve_elasticity(
        beam_mesh,
        fixed=lambda x: x[2] < 1e-9,
        body_force=lambda x: np.stack([0 * x[0], f + 0 * x[0], 0 * x[0]]),
        young_mpa=young,
        poisson=nu,
        order=1,
    )
    assert np.mean(u_p1[tip, 1]) < 0.8 * expect


def test_locate_interpolates_linear_fields_exactly(beam_mesh):
    rng = np.random.default_rng(0)
    inside = rng.uniform([-1.9, -1.9, 0.1], [1.9, 1.9, 39.9], size=(500, 3))
    tet, bary = locate(beam_mesh, inside)
    assert bary.min() >= 0.0
    lin = beam_mesh.nodes @ np.array([0.3, -1.0, 2.0]) + 0.5
    np.testing.assert_allclose(
        np.sum(bary * lin[beam_mesh.tets[tet]], axis=1),
        inside @ np.array([0.3, -1.0, 2.0]) + 0.5,
        atol=1e-9,
    )
    # outside: the value at a point of the nearest tetrahedron (clipped barycentrics)
    _, b_out = locate(beam_mesh, np.array([[2.5, 0.0, 20.0]]))
    assert b_out.min() >= 0.0 and b_out.sum() == pytest.approx(1.0)


@pytest.fixture(scope="module")
def tiny_blade():
    mesh, span, _ = _nominal_geometry("tiny", None, root=None, platform="fused")
    return blade_solid(BladeDesign()), mesh, span


def test_blade_fem_clamped_scaled_and_reproducible(tiny_blade):
    solid, mesh, span = tiny_blade
    load = FemLoad(tip_displacement_mm=0.4, mesh_size_mm=4.0, seed=3)
    field = fem_deformation(solid, load, nominal_vertices=mesh.vertices, span_mm=span)
    d = field.displacement(mesh.vertices)
    tip = mesh.vertices[:, 2] >= 0.95 * span
    assert np.linalg.norm(d[tip], axis=1).max() == pytest.approx(0.4, rel=0.02)
    assert np.all(d[mesh.vertices[:, 2] <= 0.0] == 0.0)
    assert np.all(field.nodal_mm[field.mesh.nodes[:, 2] <= 1e-6] == 0.0)
    # smooth: nearly zero just above the clamp, growing with span
    nodes = field.mesh.nodes
    low = nodes[(nodes[:, 2] > 0) & (nodes[:, 2] < 3.0)]
    assert len(low) and np.linalg.norm(field.displacement(low), axis=1).max() < 0.01
    # both faces of the plate move together (bending, not thickening)
    ss = tip & (mesh.labels == int(Region.SUCTION))
    ps = tip & (mesh.labels == int(Region.PRESSURE))
    assert abs(np.mean(d[ss], axis=0) - np.mean(d[ps], axis=0)).max() < 0.1
    again = fem_deformation(solid, load, nominal_vertices=mesh.vertices, span_mm=span)
    np.testing.assert_array_equal(again.nodal_mm, field.nodal_mm)
    other = fem_deformation(
        solid,
        FemLoad(tip_displacement_mm=0.4, mesh_size_mm=4.0, seed=4),
        nominal_vertices=mesh.vertices,
        span_mm=span,
    )
    assert np.abs(other.nodal_mm - field.nodal_mm).max() > 1e-3


def test_make_case_paper_fem_is_the_fem_field_alone():
    spec = DeformationSpec((FemLoad(mesh_size_mm=4.0),), family=False)  # as "paper_fem"
    case = make_case(size="tiny", seed=0, deformation=spec, preset="clean")
    from blade_cam.geometry.rigid import apply_transform

    ref = apply_transform(case.scan_to_blade, case.reference_vertices)
    d = np.linalg.norm(ref - case.nominal_vertices, axis=1)
    assert 0.3 <= d.max() <= 0.6
    assert np.all(d[case.labels == int(Region.PLATFORM)] < 1e-12)
    info = case.parameters["deformation_kinds"]
    assert info["family"] is False and info["fem"]["tip_displacement_mm"] == pytest.approx(0.45)
    assert DeformationSpec.parse("paper_fem") == DeformationSpec((FemLoad(),), family=False)


def test_bad_mesh_inputs():
    with pytest.raises(BladeCamInputError, match="mesh_size_mm: expected a positive value"):
        FemLoad(mesh_size_mm=0.0)
    with pytest.raises(BladeCamInputError, match="fixed: no boundary face is clamped"):
        solve_elasticity(TetMesh(np.eye(4, 3), np.array([[0, 1, 2, 3]])), fixed=lambda x: x[2] < -1)


def test_a_solid_that_does_not_mesh_coarsely_is_refused():
    import cadquery as cq

    solid = cq.Workplane("XY").box(B_MM, H_MM, L_MM, centered=(True, True, False)).val()
    with pytest.raises(BladeCamInputError, match="fem: gmsh made [0-9]+ surface nodes"):
        tet_mesh_of_solid(solid, mesh_size_mm=2.0, cut_z=None, max_surface_nodes=10)
