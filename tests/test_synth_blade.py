"""Tests of the parametric blade: airfoil sections, structured mesh, CadQuery solid."""

import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.mesh_ops import (
    edges,
    face_normals,
    is_closed,
    is_consistently_oriented,
    signed_volume,
)
from blade_cam.regions import Region
from blade_cam.synth.airfoil import (
    LoopLayout,
    airfoil_section,
    circular_arc_camber,
    naca4_thickness,
    polygon_area,
)
from blade_cam.synth.blade_cad import (
    PART_CAP,
    PART_PLATFORM,
    PART_PLATFORM_BOTTOM,
    BladeDesign,
    MeshResolution,
    blade_mesh,
    ring_levels,
)
from blade_cam.synth.case import SIZE_SPECS

TINY = SIZE_SPECS["tiny"][0]


@pytest.fixture(scope="module")
def tiny_mesh():
    return blade_mesh(BladeDesign(), resolution=TINY)


def test_naca4_thickness_matches_the_classical_polynomial():
    x = np.linspace(0, 1, 11)
    t = naca4_thickness(x, 0.12, te_half_thickness=0.6 * 0.0021)  # the classical TE value
    classical = 0.6 * (
        0.2969 * np.sqrt(x) - 0.1260 * x - 0.3516 * x**2 + 0.2843 * x**3 - 0.1015 * x**4
    )
    assert np.allclose(t, classical, atol=2e-4)
    assert np.isclose(naca4_thickness(np.array([1.0]), 0.1, te_half_thickness=0.01)[0], 0.01)


def test_circular_arc_camber_has_the_requested_angles():
    x = np.array([0.0, 0.5, 1.0])
    y, slope = circular_arc_camber(x, 30.0)
    assert np.allclose(y[[0, 2]], 0.0, atol=1e-12) and y[1] > 0
    assert np.allclose(np.degrees(np.arctan(slope[[0, 2]])), [15.0, -15.0])


def test_airfoil_section_is_a_ccw_loop_with_requested_thickness():
    layout = LoopLayout(60, 5)
    sec = airfoil_section(32.0, 0.1, 0.0, layout=layout, te_radius_mm=0.3)
    assert sec.points.shape == (layout.n_points, 2)
    assert polygon_area(sec.points) > 0
    thickness = sec.points[layout.upper, 1] - sec.points[layout.lower, 1]
    assert np.isclose(thickness.max(), 3.2, rtol=0.01)
    assert np.isclose(thickness[-1], 0.6, rtol=1e-9)  # TE diameter
    assert np.all(sec.chord_fraction[layout.te_arc] == 1.0)


def test_airfoil_bad_inputs():
    layout = LoopLayout(10, 1)
    with pytest.raises(BladeCamInputError, match="chord_mm"):
        airfoil_section(-1.0, 0.1, 10, layout=layout, te_radius_mm=0.1)
    with pytest.raises(BladeCamInputError, match="te_radius_mm"):
        airfoil_section(30.0, 0.1, 10, layout=layout, te_radius_mm=2.0)
    with pytest.raises(BladeCamInputError, match="camber_line"):
        airfoil_section(30.0, 0.1, 10, layout=layout, te_radius_mm=0.1, camber_line="x")
    with pytest.raises(BladeCamInputError, match="n_side"):
        LoopLayout(2, 1)


def test_nominal_mesh_is_closed_and_outward(tiny_mesh):
    v, f = tiny_mesh.vertices, tiny_mesh.faces
    assert is_closed(f)
    assert is_consistently_oriented(f)
    # every undirected edge is used by exactly two faces in opposite directions
    directed = np.vstack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    assert len(np.unique(directed, axis=0)) == len(directed)
    assert len(edges(f)) * 2 == len(directed)
    assert signed_volume(v, f) > 0
    # volume = platform box + blade (between the root and tip section areas times the span)
    box = 50 * 35 * 8
    assert 14000 + 25 * 60 < signed_volume(v, f) < box + 85 * 60
    # no degenerate triangles
    assert np.all(np.linalg.norm(face_normals(v, f), axis=1) > 0.5)


def test_mesh_parts_face_the_right_way(tiny_mesh):
    n = face_normals(tiny_mesh.vertices, tiny_mesh.faces)
    assert np.all(n[tiny_mesh.face_part == PART_CAP, 2] > 0.99)
    assert np.all(n[tiny_mesh.face_part == PART_PLATFORM_BOTTOM, 2] < -0.99)
    v, f = tiny_mesh.vertices, tiny_mesh.faces
    top = (tiny_mesh.face_part == PART_PLATFORM) & np.all(v[f][:, :, 2] == 0.0, axis=1)
    assert top.sum() > 100 and np.all(n[top, 2] > 0.99)


def test_mesh_sizes_are_as_advertised():
    counts = {
        name: len(blade_mesh(BladeDesign(), resolution=res).vertices)
        for name, (res, _) in SIZE_SPECS.items()
    }
    assert 2000 <= counts["tiny"] <= 4000
    assert 8000 <= counts["small"] <= 10000
    assert 25000 <= counts["default"] <= 35000


def test_labels_cover_every_region(tiny_mesh):
    lab, v = tiny_mesh.labels, tiny_mesh.vertices
    assert set(np.unique(lab)) == {int(r) for r in Region}
    assert np.all(lab[v[:, 2] <= 0] == Region.PLATFORM)
    assert np.all(lab[v[:, 2] > 0] != Region.PLATFORM)
    le = lab == Region.LEADING_EDGE
    assert np.all(tiny_mesh.chord_fraction[le] * tiny_mesh.chord_mm[le] <= 1.5 + 1e-9)
    tip = lab == Region.TIP
    assert np.allclose(v[tip, 2], 60.0)


def test_ring_levels_are_fine_in_the_tip_band():
    res = MeshResolution(ring_coarse_mm=2.0, ring_fine_mm=0.5, fine_band_mm=8.0)
    z = ring_levels(60.0, res)
    assert z[0] == 0.0 and z[-1] == 60.0 and np.all(np.diff(z) > 0)
    dz = np.diff(z)
    assert dz[z[1:] > 52.5].max() <= 0.51
    assert dz[z[1:] < 40].min() >= 1.9


def test_design_and_resolution_bad_inputs():
    with pytest.raises(BladeCamInputError, match="span_mm"):
        BladeDesign(span_mm=0.0)
    with pytest.raises(BladeCamInputError, match="thickness_root"):
        BladeDesign(thickness_root=0.6)
    with pytest.raises(BladeCamInputError, match="cap_rows"):
        MeshResolution(cap_rows=3)
    with pytest.raises(BladeCamInputError, match="ring_fine_mm"):
        MeshResolution(ring_fine_mm=2.0, ring_coarse_mm=1.0)
    with pytest.raises(BladeCamInputError, match="platform"):
        blade_mesh(BladeDesign(platform_length_mm=20.0), resolution=TINY)


def test_cad_solid_is_valid_and_matches_the_mesh(tiny_mesh, tmp_path):
    cq = pytest.importorskip("cadquery")
    from blade_cam.synth.blade_cad import blade_solid, export_step, tessellate

    solid = blade_solid(BladeDesign())
    assert solid.isValid()
    v, f = tessellate(solid, tolerance_mm=0.02, angular_tolerance=0.3)
    assert is_closed(f) and is_consistently_oriented(f) and signed_volume(v, f) > 0
    assert np.isclose(
        signed_volume(v, f), signed_volume(tiny_mesh.vertices, tiny_mesh.faces), rtol=0.01
    )
    rng = np.random.default_rng(0)
    wall = np.flatnonzero(tiny_mesh.ring > 0)
    for i in rng.choice(wall, size=5, replace=False):
        d = solid.distance(cq.Vertex.makeVertex(*tiny_mesh.vertices[i]))
        assert d < 0.01
    path = export_step(solid, tmp_path / "blade.step")
    assert path.stat().st_size > 1000
    assert [p.name for p in tmp_path.iterdir()] == ["blade.step"]
    with pytest.raises(BladeCamInputError, match="step"):
        export_step(solid, tmp_path / "blade.stl")


def test_tessellate_bad_tolerance():
    from blade_cam.synth.blade_cad import tessellate

    with pytest.raises(BladeCamInputError, match="tolerance_mm"):
        tessellate(None, tolerance_mm=0.0, angular_tolerance=0.5)
