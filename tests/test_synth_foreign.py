"""Tests of the foreign nominal meshes and of the truth bound to them."""

from __future__ import annotations

import numpy as np
import pytest
from _foreign_fixtures import tiny_case, tiny_foreign_case

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import (
    face_normals,
    is_closed,
    is_consistently_oriented,
    mesh_components,
    signed_volume,
)
from blade_cam.geometry.rigid import apply_transform
from blade_cam.synth.blade_cad import BladeDesign
from blade_cam.synth.case import read_case, write_case
from blade_cam.synth.foreign import (
    ForeignKind,
    capless_mesh,
    foreign_nominal,
    rebind_case,
    scale_case,
)

KINDS = [k.value for k in ForeignKind]


def test_rebind_on_the_structured_mesh_itself_is_exact():
    case = tiny_case()
    same = rebind_case(case, case.nominal_vertices, case.nominal_faces)
    np.testing.assert_allclose(same.reference_vertices, case.reference_vertices, atol=1e-9)
    np.testing.assert_allclose(same.deposited_vertices, case.deposited_vertices, atol=1e-9)
    np.testing.assert_array_equal(same.labels, case.labels)
    np.testing.assert_array_equal(same.damaged, case.damaged)
    np.testing.assert_allclose(same.deposit_excess_mm, case.deposit_excess_mm, atol=1e-12)
    np.testing.assert_array_equal(same.scan_points, case.scan_points)


def test_rebind_of_a_rotated_copy_moves_only_the_frame():
    case = tiny_case()
    rot = tiny_foreign_case("rotated")
    # span along +x now
    span = rot.nominal_vertices @ np.array([1.0, 0, 0])
    assert np.ptp(span) > 0.9 * np.ptp(case.nominal_vertices[:, 2])
    np.testing.assert_allclose(rot.reference_vertices, case.reference_vertices, atol=1e-9)
    # scan -> foreign frame: the deformed blade seen in the rotated frame
    T = np.asarray(rot.parameters["nominal_mesh"]["to_case"])
    in_case = apply_transform(T, apply_transform(rot.scan_to_blade, rot.reference_vertices))
    expected = apply_transform(case.scan_to_blade, case.reference_vertices)
    np.testing.assert_allclose(in_case, expected, atol=1e-9)


@pytest.mark.parametrize("kind", KINDS)
def test_foreign_meshes_are_closed_oriented_and_on_the_blade(kind):
    fc = tiny_foreign_case(kind)
    V, F = fc.nominal_vertices, fc.nominal_faces
    assert is_closed(F) and is_consistently_oriented(F)
    comp = mesh_components(F, len(V))[F[:, 0]]
    for c in np.unique(comp):
        assert signed_volume(V, F[comp == c]) > 0
    shells = len(np.unique(comp))
    assert shells == (2 if kind == "capless" else 1)
    if kind != "rotated":
        assert len(V) != len(tiny_case().nominal_vertices)
    # every visible vertex lies on the physical blade (the structured nominal)
    T = np.asarray(fc.parameters["nominal_mesh"]["to_case"])
    d = (
        MeshQuery(tiny_case().nominal_vertices, tiny_case().nominal_faces)
        .closest(apply_transform(T, V))
        .distance
    )
    above = apply_transform(T, V)[:, 2] > 0.05
    assert np.quantile(d[above], 0.99) < 0.05
    # the truth is consistent: the rebound deformed blade lies on the structured one
    ref = MeshQuery(tiny_case().reference_vertices, tiny_case().nominal_faces)
    assert np.quantile(ref.closest(fc.reference_vertices[above]).distance, 0.99) < 0.05
    assert fc.damaged.any() and (fc.deposit_excess_mm > 0).any()


def test_capless_tip_has_no_vertex_inside_the_cap():
    V, F = capless_mesh(BladeDesign(), ring_mm=2.0, n_side=30)
    top = np.isclose(V[:, 2], BladeDesign().span_mm)
    up = face_normals(V, F)[:, 2] > 0.99
    cap = np.isin(F, np.flatnonzero(top)).all(axis=1) & up
    assert cap.sum() > 10
    # every vertex of the tip cap also belongs to a wall triangle
    wall = np.abs(face_normals(V, F)[:, 2]) < 0.5
    assert np.all(np.isin(np.unique(F[cap]), np.unique(F[wall])))
    assert len(np.unique(mesh_components(F, len(V)))) == 2


def test_foreign_case_round_trips_through_the_case_folder(tmp_path):
    fc = tiny_foreign_case("remesh")
    back = read_case(write_case(fc, tmp_path / "case"))
    np.testing.assert_allclose(back.nominal_vertices, fc.nominal_vertices)
    np.testing.assert_array_equal(back.nominal_faces, fc.nominal_faces)
    np.testing.assert_allclose(back.reference_vertices, fc.reference_vertices)
    np.testing.assert_array_equal(back.labels, fc.labels)
    np.testing.assert_array_equal(back.damaged, fc.damaged)
    assert back.parameters["nominal_mesh"]["kind"] == "remesh"


def test_scale_case_scales_lengths_and_keeps_the_scan_error():
    case = tiny_case()
    big = scale_case(case, 2.5)
    np.testing.assert_allclose(big.nominal_vertices, 2.5 * case.nominal_vertices)
    d0 = MeshQuery(case.deposited_vertices, case.nominal_faces).closest(case.scan_points)
    d1 = MeshQuery(big.deposited_vertices, big.nominal_faces).closest(big.scan_points)
    inliers = d0.distance < 0.05
    np.testing.assert_allclose(d1.distance[inliers], d0.distance[inliers], atol=1e-6)
    # the scan still maps onto the scaled nominal frame
    P = apply_transform(big.scan_to_blade, big.reference_vertices)
    Q = apply_transform(case.scan_to_blade, case.reference_vertices)
    np.testing.assert_allclose(P, 2.5 * Q, atol=1e-9)
    assert big.parameters["span_mm"] == pytest.approx(2.5 * case.parameters["span_mm"])


def test_foreign_bad_inputs():
    case = tiny_case()
    with pytest.raises(BladeCamInputError, match="unknown 'voxel'"):
        foreign_nominal(case, "voxel")
    with pytest.raises(BladeCamInputError, match="size_mm"):
        foreign_nominal(case, "remesh", size_mm=-1.0)
    with pytest.raises(BladeCamInputError, match="unknown option"):
        foreign_nominal(case, "remesh", fraction=0.5)
    with pytest.raises(BladeCamInputError, match="fraction"):
        foreign_nominal(case, "decimate", fraction=1.5)
    with pytest.raises(BladeCamInputError, match="rotation"):
        foreign_nominal(case, "rotated", rotation=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(BladeCamInputError, match="factor"):
        scale_case(case, 0.0)
    with pytest.raises(BladeCamInputError, match="before rebinding"):
        scale_case(tiny_foreign_case("rotated"), 2.0)


def _make_case_args(*argv):
    import argparse

    from blade_cam.cli import cmd_make_case

    parser = argparse.ArgumentParser(prog="blade-cam")
    cmd_make_case.register(parser.add_subparsers(dest="command"))
    return parser.parse_args(["make-case", *argv])


def test_make_case_cli_writes_a_foreign_nominal(tmp_path):
    args = _make_case_args(str(tmp_path / "c"), "--size", "tiny", "--nominal-mesh", "decimate")
    assert args.run(args) == 0
    back = read_case(tmp_path / "c")
    assert back.parameters["nominal_mesh"]["kind"] == "decimate"
    assert len(back.nominal_vertices) < 0.5 * len(tiny_case().nominal_vertices)
    bad = _make_case_args(str(tmp_path / "d"), "--size", "tiny", "--scale", "0")
    with pytest.raises(BladeCamInputError, match="--scale"):
        bad.run(bad)
    assert not (tmp_path / "d").exists()
