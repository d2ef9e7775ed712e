"""Tests of the nominal variants of the synthetic cases: fir-tree root, separate platform."""

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.blade_frame import estimate_blade_frame
from blade_cam.geometry.mesh_ops import (
    is_closed,
    is_consistently_oriented,
    signed_volume,
    vertex_adjacency,
)
from blade_cam.geometry.rigid import apply_transform, random_rigid_transform
from blade_cam.regions import Region
from blade_cam.segmentation.nominal_regions import segment_nominal
from blade_cam.synth import make_case
from blade_cam.synth.blade_cad import BladeDesign, blade_mesh, blade_solid
from blade_cam.synth.case import SIZE_SPECS
from blade_cam.synth.fir_tree import FirTreeDesign, fir_tree_mesh

VARIANTS = {
    "root": ({"root": "fir_tree"}, 2),
    "separate": ({"platform": "separate"}, 2),
    "both": ({"root": "fir_tree", "platform": "separate"}, 3),
}
PLATFORM_BOTTOM_Z = -BladeDesign().platform_height_mm


@pytest.fixture(scope="module", params=sorted(VARIANTS))
def variant(request):
    kw, shells = VARIANTS[request.param]
    return make_case("paper", seed=1, size="tiny", **kw), kw, shells


def _shells(V, F):
    count, comp = connected_components(vertex_adjacency(F, len(V)), directed=False)
    return [F[comp[F[:, 0]] == i] for i in range(count)]


def test_variants_have_closed_outward_shells(variant):
    case, _, shells = variant
    parts = _shells(case.nominal_vertices, case.nominal_faces)
    assert len(parts) == shells
    for f in parts:
        assert is_closed(f) and is_consistently_oriented(f)
        assert signed_volume(case.nominal_vertices, f) > 1000.0  # outward, mm^3


def test_fir_tree_shell_volume_is_the_profile_area_times_length():
    d = FirTreeDesign(lobes=2)
    V, F = fir_tree_mesh(d, underside_z_mm=-8.0, step_mm=1.0)
    key = d.key_points()
    # area of the symmetric profile: twice the integral of the half-width over the depth
    area = 2.0 * np.trapezoid(key[:, 1], key[:, 0])
    assert np.isclose(signed_volume(V, F), area * d.length_mm, rtol=1e-9)
    assert np.isclose(V[:, 2].max(), -8.0 + d.overlap_mm)
    assert np.isclose(V[:, 2].min(), -8.0 - d.depth_mm)


def test_root_is_not_scanned_nor_deformed_and_is_platform(variant):
    case, kw, _ = variant
    nominal = case.nominal_vertices
    ref = apply_transform(case.scan_to_blade, case.reference_vertices)
    below = nominal[:, 2] <= 0.0
    assert np.allclose(ref[below], nominal[below], atol=1e-9)  # zero deformation (round-off)
    assert np.all(case.labels[below] == int(Region.PLATFORM))
    assert not case.damaged[below].any()
    scan = apply_transform(case.scan_to_blade, case.scan_points)
    outliers = np.zeros(len(scan), dtype=bool)
    outliers[case.parameters["scan_outlier_indices"]] = True
    s = scan[~outliers]
    assert s[:, 2].min() > PLATFORM_BOTTOM_Z - 0.2  # nothing under the platform
    # below the platform top only the platform side walls are seen (nothing inside it)
    low = s[s[:, 2] < -0.2]
    wall = np.maximum(np.abs(low[:, 0]) / 25.0, np.abs(low[:, 1]) / 17.5)
    assert len(low) > 100 and np.all(np.abs(wall - 1.0) < 0.01)
    if "root" in kw:
        assert nominal[:, 2].min() < PLATFORM_BOTTOM_Z - 10.0
        assert kw["root"] == case.parameters["root"]["kind"]


def test_variants_are_deterministic_and_defaults_unchanged():
    kw = VARIANTS["both"][0]
    a = make_case("paper", seed=5, size="tiny", **kw)
    b = make_case("paper", seed=5, size="tiny", **kw)
    for name in ("nominal_vertices", "reference_vertices", "scan_points", "labels", "damaged"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    plain = make_case("paper", seed=5, size="tiny")
    explicit = make_case("paper", seed=5, size="tiny", root=None, platform="fused")
    assert np.array_equal(plain.scan_points, explicit.scan_points)
    assert "root" not in plain.parameters and "platform_mode" not in plain.parameters
    assert len(_shells(plain.nominal_vertices, plain.nominal_faces)) == 1


def test_bad_variant_values_are_rejected():
    with pytest.raises(BladeCamInputError, match="root: unknown value 'pine'"):
        make_case("paper", size="tiny", root="pine")
    with pytest.raises(BladeCamInputError, match="platform: unknown value 'glued'"):
        make_case("paper", size="tiny", platform="glued")
    with pytest.raises(BladeCamInputError, match="lobes: expected 2 or 3"):
        FirTreeDesign(lobes=5)
    with pytest.raises(BladeCamInputError, match="root: the fir-tree must fit"):
        blade_mesh(BladeDesign(), root=FirTreeDesign(length_mm=80.0))


def test_variant_cad_solids_are_valid():
    fused = blade_solid(BladeDesign(), root=FirTreeDesign(length_mm=46.0))
    assert fused.isValid() and len(fused.Solids()) == 1
    separate = blade_solid(BladeDesign(), root=FirTreeDesign(length_mm=46.0), platform="separate")
    assert len(separate.Solids()) == 3 and all(s.isValid() for s in separate.Solids())


@pytest.mark.parametrize("span_mm", [60.0, 30.0])
@pytest.mark.parametrize("platform", ["fused", "separate"])
def test_frame_and_segmentation_of_deep_roots_in_any_pose(span_mm, platform):
    # a root deeper than a third of the airfoil: the lowest geometry is not the platform
    design = BladeDesign(span_mm=span_mm)
    mesh = blade_mesh(
        design,
        resolution=SIZE_SPECS["tiny"][0],
        platform=platform,
        root=FirTreeDesign(lobe_pitch_mm=8.0),
    )
    T = random_rigid_transform(np.random.default_rng(7), max_translation_mm=40.0)
    V = apply_transform(T, mesh.vertices)
    frame = estimate_blade_frame(V, mesh.faces)
    assert frame.has_platform
    assert frame.span_axis @ (T[:3, :3] @ [0.0, 0.0, 1.0]) > 0.9999
    assert np.isclose(frame.span_length_mm, span_mm, atol=1e-6)
    top = T[:3, 3] @ frame.span_axis  # the platform top passes through the blade origin
    assert np.isclose(frame.root_level + frame.origin @ frame.span_axis, top, atol=1e-6)
    labels = segment_nominal(V, mesh.faces, frame=frame).labels
    assert np.all(labels[mesh.labels == int(Region.PLATFORM)] == int(Region.PLATFORM))
    assert np.mean(labels == mesh.labels) > 0.95


def test_make_case_command_builds_the_variants(tmp_path, capsys):
    import argparse

    from blade_cam.cli import cmd_make_case
    from blade_cam.synth import read_case

    parser = argparse.ArgumentParser(prog="blade-cam")
    cmd_make_case.register(parser.add_subparsers(dest="command"))
    out = tmp_path / "c"
    args = parser.parse_args(
        ["make-case", str(out), "--size", "tiny", "--root", "fir_tree", "--platform", "separate"]
    )
    assert args.run(args) == 0
    assert "wrote case" in capsys.readouterr().out
    case = read_case(out)
    assert case.parameters["platform_mode"] == "separate"
    assert len(_shells(case.nominal_vertices, case.nominal_faces)) == 3
    with pytest.raises(SystemExit):
        parser.parse_args(["make-case", "x", "--root", "dovetail"])
    assert "invalid choice" in capsys.readouterr().err
