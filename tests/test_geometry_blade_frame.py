import numpy as np
import pytest
from _geometry_fixtures import blade

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry import (
    apply_transform,
    estimate_blade_frame,
    random_rigid_transform,
    section_segments,
)
from blade_cam.geometry.mesh_ops import face_normals


def _angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0)))


@pytest.mark.parametrize("platform", [(50.0, 35.0, 8.0), None])
def test_frame_of_synthetic_blade(platform):
    V, F, chord_dir = blade(platform=platform)
    fr = estimate_blade_frame(V, F)
    assert fr.has_platform == (platform is not None)
    assert _angle_deg(fr.span_axis, np.array([0, 0, 1.0])) < 0.1
    assert _angle_deg(fr.chord_axis, chord_dir) < 1.0
    np.testing.assert_allclose(np.cross(fr.span_axis, fr.chord_axis), fr.thickness_axis)
    assert fr.span_length_mm == pytest.approx(60.0, abs=0.6)
    assert fr.origin[2] + fr.root_level == pytest.approx(0.0, abs=0.6)
    assert fr.origin[2] + fr.tip_level == pytest.approx(60.0, abs=1e-9)
    expected_base = -8.0 if platform else 0.0
    assert fr.origin[2] + fr.base_level == pytest.approx(expected_base, abs=1e-9)
    np.testing.assert_allclose(fr.span_fraction(np.array([[0, 0, 60.0]])), [1.0], atol=1e-9)
    local = fr.to_local(V)
    np.testing.assert_allclose(local[:, 2], fr.span_coordinate(V))


@pytest.mark.parametrize("platform", [(50.0, 35.0, 8.0), None])
def test_frame_is_equivariant_under_rigid_motion(platform):
    V, F, _ = blade(platform=platform)
    ref = estimate_blade_frame(V, F)
    rng = np.random.default_rng(7)
    for _ in range(3):
        T = random_rigid_transform(rng, max_translation_mm=100.0)
        R = T[:3, :3]
        fr = estimate_blade_frame(apply_transform(T, V), F)
        assert _angle_deg(fr.span_axis, R @ ref.span_axis) < 0.1
        assert _angle_deg(fr.chord_axis, R @ ref.chord_axis) < 0.5
        np.testing.assert_allclose(fr.origin, R @ ref.origin + T[:3, 3], atol=1e-6)
        assert fr.root_level == pytest.approx(ref.root_level, abs=1e-6)
        assert fr.span_length_mm == pytest.approx(ref.span_length_mm, abs=1e-6)


def test_root_is_the_longer_chord_end_without_platform():
    # Chord grows towards +z: the root must then be at the top.
    V, F, _ = blade(platform=None, chord=(20.0, 34.0))
    fr = estimate_blade_frame(V, F)
    assert fr.span_axis[2] == pytest.approx(-1.0, abs=1e-6)
    assert fr.origin[2] - fr.root_level == pytest.approx(60.0, abs=1e-6)


def test_section_segments_area():
    V, F, _ = blade(platform=None, twist_deg=(0.0, 0.0), chord=(30.0, 30.0))
    p, q = section_segments(V, F, np.array([0, 0, 1.0]), 20.0, normals=face_normals(V, F))
    o = p.mean(axis=0)
    area = 0.5 * np.sum(np.cross(p - o, q - o)[:, 2])
    # Area of the discrete airfoil loop (shoelace on the section polygon itself).
    from _geometry_fixtures import airfoil_loop

    loop = airfoil_loop(30.0, 0.10, 0.04, 80)
    x, y = loop[:, 0], loop[:, 1]
    expected = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert area == pytest.approx(expected, rel=1e-9)


def test_degenerate_inputs():
    with pytest.raises(BladeCamInputError, match="needs triangles"):
        estimate_blade_frame(np.zeros((3, 3)), np.zeros((0, 3), dtype=np.int64))
    line = np.c_[np.arange(6.0), np.zeros(6), np.zeros(6)]
    with pytest.raises(BladeCamInputError, match="degenerate"):
        estimate_blade_frame(line, np.array([[0, 1, 2], [3, 4, 5]]))
    flat = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    with pytest.raises(BladeCamInputError, match="line or in a plane"):
        estimate_blade_frame(flat, np.array([[0, 1, 2], [1, 3, 2]]))
    V, F, _ = blade(platform=None)
    V[0, 0] = np.nan
    with pytest.raises(BladeCamInputError, match="NaN"):
        estimate_blade_frame(V, F)


def test_frame_of_rotor37():
    from _geometry_fixtures import rotor37_blade

    mesh = rotor37_blade()
    if mesh is None:
        pytest.skip("NASA Rotor 37 sections not available")
    V, F = mesh
    fr = estimate_blade_frame(V, F)
    assert not fr.has_platform
    # z is radial: the stacking axis, root (hub, larger section) at small radius.
    assert _angle_deg(fr.span_axis, np.array([0, 0, 1.0])) < 5.0
    # The mid-span chord lies nearly in the x-y plane (sections on cylinders).
    assert abs(fr.chord_axis[2]) < 0.1
    assert 60.0 < fr.span_length_mm < 80.0


@pytest.mark.parametrize(
    ("kind", "scale"),
    [("capless", 1.0), ("rotated", 1.0), ("decimate", 0.35), ("capless", 5.0)],
)
def test_frame_of_foreign_nominals_any_axis_and_size(kind, scale):
    """Span along another axis, blades of 21-300 mm, separate shells (CAD triangles and
    gmsh meshes are framed in the segmentation tests)."""
    from _foreign_fixtures import tiny_case

    from blade_cam.synth.foreign import foreign_case, scale_case

    case = tiny_case() if scale == 1.0 else scale_case(tiny_case(), scale)
    fc = foreign_case(case, kind)
    T = np.asarray(fc.parameters["nominal_mesh"]["to_case"])
    fr = estimate_blade_frame(fc.nominal_vertices, fc.nominal_faces)
    span = np.linalg.inv(T)[:3, :3] @ np.array([0.0, 0.0, 1.0])  # case z in the mesh frame
    assert _angle_deg(fr.span_axis, span) < 0.5
    assert fr.has_platform
    assert fr.span_length_mm == pytest.approx(60.0 * scale, rel=0.02)
    # the platform top (z = 0 in the case frame) is the root level
    root = apply_transform(T, (fr.origin + fr.root_level * fr.span_axis)[None])[0]
    assert abs(root[2]) < 0.01 * 60.0 * scale


@pytest.mark.parametrize("platform", [(50.0, 35.0, 8.0), None])
def test_loose_debris_triangles_do_not_move_the_frame(platform):
    # Five stray triangles 30-60 mm away (an exporter's leftovers): they stretched the
    # span range and the mid-span cut missed the blade ("no mid-span section found").
    V, F, _ = blade(platform=platform)
    ref = estimate_blade_frame(V, F)
    rng = np.random.default_rng(3)
    direction = rng.normal(size=(5, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    centres = V.mean(0) + direction * rng.uniform(30.0, 60.0, (5, 1))
    debris = (centres[:, None, :] + rng.normal(0.0, 0.5, (5, 3, 3))).reshape(-1, 3)
    Vd = np.vstack([V, debris])
    Fd = np.vstack([F, len(V) + np.arange(15).reshape(5, 3)])
    fr = estimate_blade_frame(Vd, Fd)
    assert _angle_deg(fr.span_axis, ref.span_axis) < 1e-6
    assert fr.span_length_mm == pytest.approx(ref.span_length_mm, abs=1e-9)
    np.testing.assert_allclose(fr.origin, ref.origin, atol=1e-9)
