"""Deformation kinds beyond the untwist/bend/camber family (blade_cam.synth.deformation_kinds)."""

from __future__ import annotations

import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.regions import Region
from blade_cam.synth.case import _nominal_geometry, make_case, read_case, write_case
from blade_cam.synth.deformation_kinds import (
    COMBINATIONS,
    KINDS,
    ChordwiseBending,
    CornerCurl,
    DeformationSpec,
    PlateDent,
    SpanMode,
    beam_mode,
    section_frames,
)


@pytest.fixture(scope="module")
def tiny_nominal():
    mesh, span, _ = _nominal_geometry("tiny", None, root=None, platform="fused")
    return mesh, span


def _twisted_plate(n_span=30, n_chord=40, span=50.0, chord=20.0, twist_deg=20.0):
    """A hand-built cambered, twisted thin section stack (not our mesher's): LE at s = 0."""
    s = np.linspace(0.0, 1.0, n_chord)
    half_t = 0.06 * chord * np.sqrt(s) * (1 - s) + 0.002 * chord  # blunt LE, thin TE
    camber = 0.05 * chord * 4 * s * (1 - s)
    pts = []
    for z in np.linspace(0.5, span, n_span):
        a = np.radians(30.0 + twist_deg * z / span)
        u, n = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
        for sign in (1.0, -1.0):
            xy = (s - 0.4)[:, None] * chord * u + (camber + sign * half_t)[:, None] * n
            pts.append(np.column_stack([xy, np.full(n_chord, z)]))
    return np.vstack(pts), span, chord


def test_frames_find_le_te_and_suction_side_of_our_mesh(tiny_nominal):
    mesh, span = tiny_nominal
    v = mesh.vertices
    s, t = section_frames(v, span_mm=span).chord_coordinates(v)
    up = v[:, 2] > 1.0
    le = up & (mesh.labels == int(Region.LEADING_EDGE))
    te = up & (mesh.labels == int(Region.TRAILING_EDGE))
    assert np.mean(s[le]) < 0.05 and np.mean(s[te]) > 0.95
    assert np.all(t[up & (mesh.labels == int(Region.SUCTION))] > -0.05)
    assert np.mean(t[up & (mesh.labels == int(Region.PRESSURE))]) < 0.0


def test_frames_of_a_hand_built_twisted_plate():
    pts, span, chord = _twisted_plate()
    frames = section_frames(pts, span_mm=span)
    z = np.array([10.0, 40.0])
    le, u, n, c = frames.at(z)
    a = np.radians(30.0 + 20.0 * z / span)
    np.testing.assert_allclose(c, chord, rtol=0.01)
    np.testing.assert_allclose(u, np.column_stack([np.cos(a), np.sin(a)]), atol=0.01)
    np.testing.assert_allclose(le, -0.4 * chord * u, atol=0.1)
    assert frames.suction_sign * np.sum(n * np.column_stack([-np.sin(a), np.cos(a)])) > 0


def test_dent_peak_is_its_amplitude_and_zero_outside_support(tiny_nominal):
    mesh, span = tiny_nominal
    dent = PlateDent(amplitude_mm=0.08, radius_mm=3.0)
    field = DeformationSpec((dent,)).build(mesh.vertices, span_mm=span)
    f = field.fields[0]
    centre = f.centre[None, :]
    np.testing.assert_allclose(field.displacement(centre)[0], 0.08 * f.axis, atol=1e-15)
    # both faces move together: the point one blade thickness further along the axis too
    np.testing.assert_allclose(field.displacement(centre + 1.5 * f.axis)[0], 0.08 * f.axis)
    side = np.cross(f.axis, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    outside = centre + 3.0001 * side
    assert np.all(field.displacement(outside) == 0.0)
    half = field.displacement(centre + 1.5 * side)[0]
    np.testing.assert_allclose(half, 0.08 * (1 - 0.25) ** 3 * f.axis)


def test_dent_moves_pressure_and_suction_faces_together(tiny_nominal):
    mesh, span = tiny_nominal
    v = mesh.vertices
    field = DeformationSpec((PlateDent(radius_mm=4.0),)).build(v, span_mm=span)
    d = np.linalg.norm(field.displacement(v), axis=1)
    on_ps = d[mesh.labels == int(Region.PRESSURE)].max()
    on_ss = d[mesh.labels == int(Region.SUCTION)].max()
    assert on_ps > 0.05 and on_ss > 0.05
    assert abs(on_ps - on_ss) < 0.25 * on_ps
    # the dent pushes the pressure flank towards the suction side
    suction_normal = field.frames.at(np.array([0.5 * span]))[2][0]
    assert field.fields[0].axis[:2] @ suction_normal > 0.9


def test_corner_curl_at_the_tip_corner_and_zero_before_its_chord():
    pts, span, chord = _twisted_plate()
    frames = section_frames(pts, span_mm=span)
    for edge, s_corner in (("TE", 1.0), ("LE", 0.0)):
        field = DeformationSpec((CornerCurl(amplitude_mm=0.15, edge=edge),)).build(
            pts, span_mm=span
        )
        le, u, n, c = frames.at(np.array([span, span]))
        corner = np.append(le[0] + s_corner * c[0] * u[0], span)
        np.testing.assert_allclose(field.displacement(corner[None])[0, :2], 0.15 * n[0])
        mid = np.append(le[0] + 0.5 * c[0] * u[0], span)  # 50 % chord: outside the last 40 %
        assert np.all(field.displacement(mid[None]) == 0.0)
        le, u, n, c = frames.at(np.array([0.5 * span]))
        half = np.append(le[0] + abs(s_corner - 0.2) * c[0] * u[0], 0.5 * span)
        np.testing.assert_allclose(
            np.linalg.norm(field.displacement(half[None])), 0.15 * 0.125 * 0.25, rtol=1e-9
        )


def test_beam_modes_are_clamped_orthogonal_and_mode2_has_its_node():
    x = np.linspace(0.0, 1.0, 20001)
    m1, m2 = beam_mode(x, 1), beam_mode(x, 2)
    assert m1[0] == 0.0 and m2[-1] == pytest.approx(1.0)
    assert abs((m2[1] - m2[0]) / (x[1] - x[0])) < 1e-3  # zero slope at the clamp
    assert abs(np.trapezoid(m1 * m2, x)) < 1e-6 * np.trapezoid(m2 * m2, x)
    node = x[2:][np.diff(np.sign(m2[1:])) != 0]
    assert node[0] == pytest.approx(0.7834, abs=1e-3)


@pytest.mark.parametrize("name", sorted(k for k in KINDS if k != "fem"))
def test_every_kind_is_zero_below_the_platform_and_c1_across_it(name, tiny_nominal):
    mesh, span = tiny_nominal
    field = DeformationSpec.parse(name).build(mesh.vertices, span_mm=span)
    rng = np.random.default_rng(1)
    below = np.column_stack([rng.uniform(-30, 30, (200, 2)), rng.uniform(-20, 0, 200)])
    assert np.all(field.displacement(below) == 0.0)
    # slope at the platform: the displacement at height h is o(h)
    p = np.column_stack([rng.uniform(-10, 10, (50, 2)), np.zeros(50)])
    d1 = field.displacement(p + [0, 0, 1e-3])
    d2 = field.displacement(p + [0, 0, 2e-3])
    assert np.abs(d1).max() < 1e-5 and np.abs(d2).max() < 1e-5


def test_chordwise_bending_moves_the_edges_by_the_amplitude():
    pts, span, _ = _twisted_plate()
    spec = DeformationSpec((ChordwiseBending(amplitude_mm=0.05),))
    field = spec.build(pts, span_mm=span)
    le, u, n, c = field.frames.at(np.array([span]))
    for s, expect in ((0.0, 0.05), (1.0, 0.05), (0.5, 0.0), (0.25, 0.0125)):
        q = np.append(le[0] + s * c[0] * u[0], span)[None]
        assert np.linalg.norm(field.displacement(q)) == pytest.approx(expect, abs=1e-12)


def test_torsion_mode_rotates_about_the_stacking_line():
    pts, span, chord = _twisted_plate(twist_deg=0.0)
    field = DeformationSpec((SpanMode(mode="torsion", amplitude_mm=0.06),)).build(pts, span_mm=span)
    tip = pts[pts[:, 2] == span]
    d = field.displacement(tip)
    axis = np.asarray(field.fields[0].tip["axis_xy"])
    rel = tip[:, :2] - axis
    # a rigid rotation of the section by theta: |d| = 2 r sin(theta / 2) ~ theta r, at
    # theta / 2 from the tangent
    r = np.linalg.norm(rel, axis=1)
    theta = 0.06 / (0.5 * chord)
    cos_to_radius = np.sum(d[:, :2] * rel, axis=1) / (np.linalg.norm(d, axis=1) * r)
    np.testing.assert_allclose(cos_to_radius, -np.sin(theta / 2), rtol=0.01)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 0.06 / (0.5 * chord) * r, rtol=1e-3)


def test_spec_round_trips_and_rejects_bad_input():
    spec = DeformationSpec.parse(["mixed", "torsion2", PlateDent(radius_mm=2.0)])
    assert [k.kind for k in spec.kinds] == ["dent", "curl", "mode", "mode", "dent"]
    assert DeformationSpec.from_dict(spec.to_dict()) == spec
    assert COMBINATIONS["mixed"] == ("dent", "curl", "mode2")
    with pytest.raises(BladeCamInputError, match="deformation: unknown kind 'bump'"):
        DeformationSpec.parse("bump")
    with pytest.raises(BladeCamInputError, match="radius_mm: expected a positive value"):
        PlateDent(radius_mm=0.0)
    with pytest.raises(BladeCamInputError, match="side: unknown value"):
        PlateDent(side="top")
    with pytest.raises(BladeCamInputError, match="span_exponent: expected >= 2"):
        CornerCurl(span_exponent=1.0)
    with pytest.raises(BladeCamInputError, match="order: expected 1, 2 or 3"):
        SpanMode(order=4)


def test_dent_reaching_the_platform_is_refused(tiny_nominal):
    mesh, span = tiny_nominal
    with pytest.raises(BladeCamInputError, match="dent: its support reaches the platform"):
        DeformationSpec((PlateDent(span_fraction=0.04, radius_mm=3.0),)).build(
            mesh.vertices, span_mm=span
        )


def test_default_case_unchanged_and_kinds_recorded(tmp_path):
    plain = make_case(size="tiny", seed=2)
    again = make_case(size="tiny", seed=2, deformation=())
    assert np.array_equal(plain.reference_vertices, again.reference_vertices)
    assert "deformation_kinds" not in again.parameters
    mixed = make_case(size="tiny", seed=2, deformation="mixed")
    d = np.linalg.norm(mixed.reference_vertices - plain.reference_vertices, axis=1)
    assert d.max() > 0.15 and np.all(d[plain.labels == int(Region.PLATFORM)] == 0.0)
    assert np.array_equal(mixed.scan_to_blade, plain.scan_to_blade)
    back = read_case(write_case(mixed, tmp_path / "c"))
    spec = DeformationSpec.from_dict(back.parameters["deformation_kinds"])
    assert spec == DeformationSpec.parse("mixed")
    np.testing.assert_allclose(back.reference_vertices, mixed.reference_vertices, atol=1e-9)


@pytest.mark.parametrize(
    ("name", "kw"),
    [
        ("dent", {"root": "fir_tree"}),
        ("curl", {"platform": "separate"}),
        ("le_curl", {}),
        ("mode2", {"preset": "hard"}),
        ("torsion2", {"preset": "clean"}),
        ("chordwise", {"root": "fir_tree", "platform": "separate"}),
    ],
)
def test_make_case_with_each_kind(name, kw):
    case = make_case(size="tiny", seed=1, deformation=name, **kw)
    base = make_case(size="tiny", seed=1, **kw)
    d = np.linalg.norm(case.reference_vertices - base.reference_vertices, axis=1)
    assert 0.02 < d.max() < 0.5
    assert np.all(d[base.labels == int(Region.PLATFORM)] == 0.0)
    assert case.parameters["deformation_kinds"]["kinds"][0]["kind"] == KINDS[name].kind


def test_make_case_cli_takes_repeated_deformation_kinds(capsys):
    import argparse

    from blade_cam.cli import cmd_make_case

    parser = argparse.ArgumentParser(prog="blade-cam")
    cmd_make_case.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["make-case", "x", "--deformation", "mixed", "--deformation", "fem"])
    assert args.deformation == ["mixed", "fem"]
    assert DeformationSpec.parse(args.deformation).fem is not None
    with pytest.raises(SystemExit):
        parser.parse_args(["make-case", "x", "--deformation", "bump"])
    assert "invalid choice: 'bump'" in capsys.readouterr().err


def test_frames_from_triangles_when_vertex_rings_are_oblique():
    """Rings not at constant height (as Rotor 37's): the plane cuts of the triangles."""
    n_span, n_chord, span, chord = 30, 40, 50.0, 20.0
    pts, _, _ = _twisted_plate(n_span=n_span, n_chord=n_chord, span=span, chord=chord)
    s = np.tile(np.linspace(0.0, 1.0, n_chord), 2 * n_span)
    pts = pts.copy()
    pts[:, 2] += 4.0 * (s - 0.5)  # each ring rises 4 mm from LE to TE
    faces = []
    for side in range(2):
        for i in range(n_span - 1):
            a = (2 * i + side) * n_chord + np.arange(n_chord - 1)
            b = a + 2 * n_chord
            faces += [np.column_stack([a, a + 1, b + 1]), np.column_stack([a, b + 1, b])]
    frames = section_frames(pts, span_mm=span, faces=np.vstack(faces))
    _, _, _, c = frames.at(np.array([15.0, 35.0]))
    np.testing.assert_allclose(c, chord, rtol=0.01)
