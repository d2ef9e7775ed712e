"""Tests of the ball-end mill and of toolpaths bound to a mesh (bind, evaluate, files)."""

import numpy as np
import pytest

from blade_cam.cam.program import Motion
from blade_cam.cam.toolpath import (
    BoundToolpath,
    MeshFingerprint,
    bind,
    bind_tips,
    evaluate,
    face_frames,
    load_toolpath,
    save_toolpath,
)
from blade_cam.cam.tools import BallEndMill, default_tool
from blade_cam.errors import BladeCamInputError


def plate(nx=21, ny=11, lx=20.0, ly=10.0):
    """Flat plate z = 0 on [0, lx] x [0, ly], normals +z."""
    x, y = np.linspace(0, lx, nx), np.linspace(0, ly, ny)
    X, Y = np.meshgrid(x, y, indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return V, np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])


def sphere(radius=10.0):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=3, radius=radius)
    return np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)


# ---- tools --------------------------------------------------------------------------------


def test_default_tool_is_a_6mm_ball():
    t = default_tool()
    assert t.diameter_mm == 6.0 and t.radius_mm == 3.0 and t.shank_radius_mm == 3.0
    assert t.spindle_rpm == 12000.0 and t.feed_mm_per_min == 1200.0 and t.tool_number == 1
    assert BallEndMill.from_dict(t.to_dict()) == t


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"diameter_mm": 0.0}, r"diameter_mm: expected a finite value > 0"),
        ({"diameter_mm": float("nan")}, r"diameter_mm: expected a finite value > 0"),
        ({"diameter_mm": "six"}, r"diameter_mm: expected a number"),
        ({"flute_length_mm": 2.0}, r"flute_length_mm: expected at least the radius"),
        ({"overall_length_mm": 10.0}, r"overall_length_mm: expected more than the flute"),
        ({"feed_mm_per_min": -1.0}, r"feed_mm_per_min: expected a finite value > 0"),
        ({"tool_number": 0}, r"tool_number: expected >= 1"),
        ({"tool_number": 1.5}, r"tool_number: expected an integer"),
    ],
)
def test_ball_end_mill_rejects_bad_values(kwargs, match):
    base = {"diameter_mm": 6.0, "flute_length_mm": 12.0, "shank_diameter_mm": 6.0}
    base.update(kwargs)
    with pytest.raises(BladeCamInputError, match=match):
        BallEndMill(**base)


def test_tool_from_dict_rejects_unknown_keys():
    with pytest.raises(BladeCamInputError, match="unknown field"):
        BallEndMill.from_dict({**default_tool().to_dict(), "colour": "red"})


# ---- frames, bind, evaluate ---------------------------------------------------------------


def test_face_frames_are_orthonormal_and_right_handed():
    V, F = sphere()
    fr = face_frames(V, F)
    np.testing.assert_allclose(
        np.einsum("kij,klj->kil", fr, fr), np.tile(np.eye(3), (len(F), 1, 1)), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(fr), 1.0, atol=1e-12)
    e1 = V[F[:, 1]] - V[F[:, 0]]
    np.testing.assert_allclose(fr[:, 0], e1 / np.linalg.norm(e1, axis=1)[:, None], atol=1e-12)


def test_face_frames_refuse_degenerate_faces():
    V = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]])
    with pytest.raises(BladeCamInputError, match="face 0 is degenerate"):
        face_frames(V, np.array([[0, 1, 2]]))


def test_bind_and_evaluate_on_a_plate_give_back_the_points():
    V, F = plate()
    tool = default_tool()
    rng = np.random.default_rng(0)
    P = np.column_stack([rng.uniform(1, 19, 50), rng.uniform(1, 9, 50), np.zeros(50)])
    axes = np.column_stack([rng.normal(0, 0.2, 50), rng.normal(0, 0.2, 50), np.ones(50)])
    path = bind(P + [0, 0, 0.3], axes, V, F, tool=tool, name="p")
    assert path.topology == MeshFingerprint.of(len(V), F)
    g = evaluate(path, V, F)
    np.testing.assert_allclose(g.contact, P, atol=1e-12)
    np.testing.assert_allclose(g.normal, np.tile([0, 0, 1.0], (50, 1)), atol=1e-12)
    unit = axes / np.linalg.norm(axes, axis=1)[:, None]
    np.testing.assert_allclose(g.axis, unit, atol=1e-12)
    np.testing.assert_allclose(g.centre, P + [0, 0, 3.0], atol=1e-12)
    np.testing.assert_allclose(g.tip, g.centre - 3.0 * unit, atol=1e-12)
    assert len(g) == 50 and path.n_points == 50 and path.n_passes == 1
    assert np.all(path.motion == Motion.FEED)
    np.testing.assert_allclose(path.feed_mm_per_min, tool.feed_mm_per_min)


def test_offset_lifts_the_contact_along_the_normal():
    V, F = plate()
    P = np.array([[5.0, 5.0, 0.0], [6.0, 5.0, 0.0]])
    path = bind(P, [[0, 0, 1.0]] * 2, V, F, tool=default_tool(), offset_mm=[0.5, 1.0])
    g = evaluate(path, V, F)
    np.testing.assert_allclose(g.contact[:, 2], [0.5, 1.0])
    np.testing.assert_allclose(g.tip[:, 2], [0.5, 1.0])


def test_bind_tips_round_trips_cutter_locations():
    V, F = sphere()
    tool = default_tool()
    rng = np.random.default_rng(1)
    d = rng.normal(size=(40, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    centres = d * (10.0 + 3.0 + rng.uniform(-0.2, 0.5, (40, 1)))
    axes = d + rng.normal(0, 0.1, (40, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    tips = centres - 3.0 * axes
    path = bind_tips(tips, axes, V, F, tool=tool, max_distance_mm=1.0)
    g = evaluate(path, V, F)
    np.testing.assert_allclose(g.tip, tips, atol=1e-9)
    np.testing.assert_allclose(g.axis, axes, atol=1e-9)
    with pytest.raises(BladeCamInputError, match=r"tips: cutter location \d+ is"):
        bind_tips(tips + 5 * d, axes, V, F, tool=tool, max_distance_mm=1.0)


def test_bind_rejects_bad_input():
    V, F = plate()
    tool = default_tool()
    P = np.array([[5.0, 5.0, 0.0]])
    with pytest.raises(BladeCamInputError, match=r"axes: expected \(1, 3\)"):
        bind(P, np.ones((2, 3)), V, F, tool=tool)
    with pytest.raises(BladeCamInputError, match="axes: axis 0 is the zero vector"):
        bind(P, np.zeros((1, 3)), V, F, tool=tool)
    with pytest.raises(BladeCamInputError, match="points_cc: point 0 is 4.0000 mm"):
        bind(P + [0, 0, 4], [[0, 0, 1.0]], V, F, tool=tool, max_distance_mm=1.0)
    with pytest.raises(BladeCamInputError, match="points_cc"):
        bind(np.ones((1, 2)), [[0, 0, 1.0]], V, F, tool=tool)


def _path(**over):
    kw = dict(
        face=[0, 1],
        barycentric=[[1 / 3] * 3, [0.5, 0.5, 0.0]],
        axis_local=[[0, 0, 1.0], [0, 0, 1.0]],
        motion=[0, 1],
        feed_mm_per_min=[0.0, 100.0],
        pass_id=[0, 0],
        tool=default_tool(),
    )
    kw.update(over)
    return BoundToolpath(**kw)


@pytest.mark.parametrize(
    ("over", "match"),
    [
        ({"barycentric": [[0.5, 0.5, 0.5], [1, 0, 0]]}, r"barycentric: point 0 sums to 1.5"),
        ({"axis_local": [[0, 0, 2.0], [0, 0, 1.0]]}, r"axis_local: point 0 has \|axis\| = 2"),
        ({"motion": [0, 2]}, r"motion: point 1 has code 2"),
        ({"feed_mm_per_min": [0.0, 0.0]}, r"feed_mm_per_min: point 1 has feed 0"),
        ({"pass_id": [0]}, r"pass_id: expected 2 entries"),
        ({"face": [-1, 0]}, r"face: face index out of range"),
        ({"barycentric": [[np.nan, 0, 1], [1, 0, 0]]}, r"barycentric: contains NaN"),
        ({"tool": "ball"}, r"tool: expected a BallEndMill"),
        ({"centre_local": [[0, 0, 2.0], [0, 0, 1.0]]}, r"centre_local: expected unit"),
    ],
)
def test_bound_toolpath_validates_its_fields(over, match):
    with pytest.raises(BladeCamInputError, match=match):
        _path(**over)


def test_evaluate_refuses_another_topology():
    V, F = plate()
    path = bind([[5.0, 5.0, 0.0]], [[0, 0, 1.0]], V, F, tool=default_tool(), name="t")
    with pytest.raises(BladeCamInputError, match="was bound on a mesh of 231 vertices"):
        evaluate(path, V[:-1], F[F.max(axis=1) < len(V) - 1])
    with pytest.raises(BladeCamInputError, match="other faces"):
        evaluate(path, V, F[:, [0, 2, 1]])


# ---- files --------------------------------------------------------------------------------


def test_save_and_load_round_trip(tmp_path):
    V, F = plate()
    rng = np.random.default_rng(3)
    P = np.column_stack([rng.uniform(1, 19, 30), rng.uniform(1, 9, 30), np.zeros(30)])
    path = bind(
        P,
        np.tile([0.1, 0.0, 1.0], (30, 1)),
        V,
        F,
        tool=default_tool(),
        pass_id=np.repeat([0, 1, 2], 10),
        motion=np.tile([0] + [1] * 9, 3),
        offset_mm=rng.uniform(0, 1, 30),
        name="round trip",
    )
    out = save_toolpath(path, tmp_path / "p.npz")
    assert out.is_file() and not list(tmp_path.glob(".p.*"))
    back = load_toolpath(out)
    for field in (
        "face",
        "barycentric",
        "axis_local",
        "motion",
        "feed_mm_per_min",
        "pass_id",
        "offset_mm",
    ):
        np.testing.assert_array_equal(getattr(back, field), getattr(path, field))
    assert back.tool == path.tool and back.name == "round trip" and back.topology == path.topology
    assert back.centre_local is None and back.n_passes == 3


def test_load_rejects_bad_files(tmp_path):
    with pytest.raises(BladeCamInputError, match="toolpath file not found"):
        load_toolpath(tmp_path / "missing.npz")
    bad = tmp_path / "bad.npz"
    bad.write_text("not a zip")
    with pytest.raises(BladeCamInputError, match=r"bad.npz: not an .npz toolpath"):
        load_toolpath(bad)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(BladeCamInputError, match="not a blade_cam toolpath, missing"):
        load_toolpath(other)
    with pytest.raises(BladeCamInputError, match="expected a BoundToolpath"):
        save_toolpath("path", tmp_path / "x.npz")


def test_concatenate_keeps_fields_and_renumbers_passes():
    from blade_cam.cam.gouge import settle
    from blade_cam.cam.toolpath import concatenate_toolpaths

    V, F = sphere()
    tool = default_tool()
    d = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [-1.0, 0, 0]])
    a = bind(10 * d[:2], d[:2], V, F, tool=tool, pass_id=[3, 4], name="a")
    b = settle(bind(10 * d[2:], d[2:], V, F, tool=tool, pass_id=[7, 7], name="b"), V, F)
    with pytest.raises(BladeCamInputError, match="pass the binding mesh"):
        concatenate_toolpaths([a, b])
    j = concatenate_toolpaths([a, b], V=V, F=F)
    np.testing.assert_array_equal(j.pass_id, [0, 1, 2, 2])
    assert j.name == "a+b" and j.centre_local is not None
    g = evaluate(j, V, F)
    np.testing.assert_allclose(g.centre[:2], evaluate(a, V, F).centre, atol=1e-12)
    np.testing.assert_allclose(g.centre[2:], evaluate(b, V, F).centre, atol=1e-12)
    other = BallEndMill(diameter_mm=4.0, flute_length_mm=8.0, shank_diameter_mm=4.0)
    with pytest.raises(BladeCamInputError, match=r"paths\[1\]: uses another tool"):
        concatenate_toolpaths([a, bind(10 * d[:1], d[:1], V, F, tool=other)])
    with pytest.raises(BladeCamInputError, match="no toolpath"):
        concatenate_toolpaths([])
