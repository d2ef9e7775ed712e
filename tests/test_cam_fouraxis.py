"""4-axis (XYZA) tool axes: projection into the plane A turns, tilt where the tool touches."""

import math

import numpy as np
import pytest

from blade_cam.cam.fouraxis import (
    a_axis_direction,
    body_clear,
    fourth_axis_geometry,
    plane_axes,
)
from blade_cam.cam.gouge import check_gouge
from blade_cam.cam.kinematics import fit_axes_to_machine, forward, inverse
from blade_cam.cam.machines import Setup, get_machine
from blade_cam.cam.program import ClProgram, Motion
from blade_cam.cam.rs274 import check_rs274, find_rs274, run_rs274
from blade_cam.cam.toolpath import PathGeometry
from blade_cam.cam.tools import default_tool
from blade_cam.errors import BladeCamInputError, ToolpathGougeError

TOOL = default_tool()  # ball radius 3 mm, flutes and shank Ø6
R_CYL = 10.0


def _boxes(*boxes):
    """One mesh of separate closed boxes ``(lo, hi)`` (outward faces)."""
    import trimesh

    Vs, Fs, n = [], [], 0
    for lo, hi in boxes:
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        b = trimesh.creation.box(extents=hi - lo)
        Vs.append(np.asarray(b.vertices) + 0.5 * (lo + hi))
        Fs.append(np.asarray(b.faces, np.int64) + n)
        n += len(b.vertices)
    return np.vstack(Vs), np.vstack(Fs)


def _geometry(contact, normal, axis):
    contact = np.atleast_2d(np.asarray(contact, float))
    normal = np.atleast_2d(np.asarray(normal, float))
    axis = np.atleast_2d(np.asarray(axis, float))
    normal = np.broadcast_to(normal, contact.shape)
    axis = np.broadcast_to(axis / np.linalg.norm(axis, axis=1)[:, None], contact.shape)
    centre = contact + TOOL.radius_mm * normal
    return PathGeometry(contact, normal, axis, centre, centre - TOOL.radius_mm * axis)


def _program(g: PathGeometry) -> ClProgram:
    motion = np.full(len(g), int(Motion.FEED), np.int8)
    motion[0] = Motion.RAPID
    return ClProgram(
        tip=g.tip, axis=g.axis, motion=motion, feed_mm_per_min=np.full(len(g), 600.0), tool=TOOL
    )


@pytest.fixture(scope="module")
def cylinder():
    """Closed cylinder of radius 10 along X (the A axis), a ring of contacts around it."""
    import trimesh

    m = trimesh.creation.cylinder(radius=R_CYL, height=40.0, sections=256)
    rot = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])  # z -> x
    V = np.asarray(m.vertices) @ rot.T
    F = np.asarray(m.faces, np.int64)
    phi = np.radians(np.arange(0.0, 360.0, 7.5))
    n = np.column_stack([np.zeros_like(phi), np.sin(phi), np.cos(phi)])
    # Programmed 5-axis axis: the normal tilted 10 deg towards +X (like the strategies).
    t = math.radians(10.0)
    axis = math.cos(t) * n + math.sin(t) * np.array([1.0, 0.0, 0.0])
    return V, F, _geometry(R_CYL * n + [5.0, 0, 0], n, axis)


def test_projection_on_a_cylinder_along_a_is_the_radial_normal(cylinder):
    V, F, g = cylinder
    setup = Setup.identity()
    np.testing.assert_allclose(a_axis_direction(setup), [1.0, 0.0, 0.0])
    axes, near = plane_axes(g.axis, a_axis_direction(setup))
    np.testing.assert_allclose(axes, g.normal, atol=1e-12)
    assert not near.any()
    fit = fourth_axis_geometry(g, setup, TOOL, V, F)
    assert fit.keep.all() and fit.n_uncut == 0
    np.testing.assert_array_equal(fit.tilt_deg, 0.0)
    np.testing.assert_allclose(fit.geometry.axis, g.normal, atol=1e-12)
    np.testing.assert_allclose(fit.geometry.centre, g.centre)  # the ball does not move
    np.testing.assert_allclose(fit.geometry.tip, g.centre - TOOL.radius_mm * g.normal)
    # A = atan2(y, z) of the radial axis: the posted A turns with the ring.
    J = inverse(get_machine("generic-4axis-a"), fit.geometry.tip, fit.geometry.axis)
    phi = np.degrees(np.arctan2(g.normal[:, 1], g.normal[:, 2]))
    np.testing.assert_allclose(np.mod(J[:, 3] - phi + 180.0, 360.0) - 180.0, 0.0, atol=1e-9)


def test_axis_along_a_takes_the_previous_axis_and_a_flat_cap_is_clear(cylinder):
    V, F, _ = cylinder
    # Tip-cap-like points on the end face x = 20: programmed axis along A (+X).
    c = np.array([[20.0, 0.0, z] for z in (-4.0, -2.0, 0.0, 2.0, 4.0)])
    g = _geometry(c, [1.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    axes, near = plane_axes(g.axis, [1.0, 0.0, 0.0])
    assert near.all()
    np.testing.assert_allclose(axes, np.tile([0.0, 0.0, 1.0], (5, 1)))  # +Z before any
    fit = fourth_axis_geometry(g, Setup.identity(), TOOL, V, F)
    # The flutes lie flat on the cap (tangent): clear, the ball cuts with its side.
    assert fit.keep.all()
    assert np.all(np.abs(fit.geometry.axis[:, 0]) < 1e-12)


def test_shank_touching_a_wall_is_tilted_within_the_plane_until_clear():
    # A plate (top at z = 0) and a wall beside it (y in [4, 8], 1 mm above the plate).
    V, F = _boxes(((-20, -10, -2), (20, 10, 0)), ((-20, 4, 1), (20, 8, 30)))
    lean = math.radians(40.0)  # programmed axis leans 40 deg towards the wall (+Y)
    g = _geometry([[0.0, 0.0, 0.0]], [0.0, 0.0, 1.0], [0.0, math.sin(lean), math.cos(lean)])
    setup = Setup.identity()
    assert not body_clear(g.centre, g.axis, g.normal, V, F, TOOL)[0]
    fit = fourth_axis_geometry(g, setup, TOOL, V, F)
    # Turned +40 deg about +X (right hand): vertical, the first 10-deg step that clears
    # (the shank at 30, 20, 10 deg still meets the wall 4 mm away).
    assert fit.keep[0]
    assert fit.tilt_deg[0] == pytest.approx(40.0)
    np.testing.assert_allclose(fit.geometry.axis[0], [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(fit.geometry.centre, g.centre)
    assert body_clear(fit.geometry.centre, fit.geometry.axis, g.normal, V, F, TOOL)[0]
    with pytest.raises(ToolpathGougeError, match="tool body"):
        check_gouge(_program(g), V, F, TOOL)


def test_a_pass_along_a_wall_turns_smoothly_gouge_free_and_posts_exactly(tmp_path):
    # The wall stands beside the middle of the pass only.
    V, F = _boxes(((-20, -10, -2), (20, 10, 0)), ((-4, 4, 1), (4, 8, 30)))
    x = np.arange(-15.0, 15.01, 0.25)
    c = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    lean = math.radians(40.0)
    g = _geometry(c, [0.0, 0.0, 1.0], [0.0, math.sin(lean), math.cos(lean)])
    fit = fourth_axis_geometry(g, Setup.identity(), TOOL, V, F, pass_id=np.zeros(len(x), int))
    assert fit.keep.all()
    tilt = fit.tilt_deg
    assert tilt[0] == 0.0 and tilt[-1] == 0.0  # far from the wall: the projected axis
    assert tilt[np.abs(x) < 4.0].min() == pytest.approx(40.0)
    assert np.abs(np.diff(tilt)).max() <= 10.0 + 1e-9  # at most one grid step per point
    assert body_clear(fit.geometry.centre, fit.geometry.axis, g.normal, V, F, TOOL).all()
    machine = get_machine("generic-4axis-a")
    prog = fit_axes_to_machine(_program(fit.geometry), machine)
    np.testing.assert_allclose(prog.tip, fit.geometry.tip, atol=1e-12)
    rep = check_gouge(prog, V, F, TOOL)
    assert rep.min_body_clearance_mm >= 0.0
    tip_m, axis_m = forward(machine, inverse(machine, prog.tip, prog.axis))
    np.testing.assert_allclose(tip_m, prog.tip, atol=1e-9)
    np.testing.assert_allclose(axis_m, prog.axis, atol=1e-12)
    if find_rs274() is None:
        return
    from blade_cam.cam.posts.gcode import write_gcode

    out = tmp_path / "wall.ngc"
    posted = write_gcode(out, prog, machine, setup=Setup.identity())
    check = check_rs274(run_rs274(out), posted, prog)
    assert check.ok, check.message
    assert check.max_tip_error_mm < 1e-3


def test_a_point_no_tilt_clears_is_left_uncut():
    # Walls on both sides 1 mm beyond the tool and a roof above: every axis in the plane
    # the A axis allows meets a wall, the roof or points below the contact's equator.
    V, F = _boxes(
        ((-20, -10, -2), (20, 10, 0)),
        ((-20, 4, 1), (20, 8, 30)),
        ((-20, -8, 1), (20, -4, 30)),
        ((-20, -3.5, 20), (20, 3.5, 25)),
    )
    g = _geometry([[0.0, 0.0, 0.0]], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0])
    fit = fourth_axis_geometry(g, Setup.identity(), TOOL, V, F)
    assert not fit.keep[0] and fit.n_uncut == 1
    d = fit.to_dict(g.contact)
    assert d["n_uncut"] == 1 and d["first_uncut_contacts"] == [[0.0, 0.0, 0.0]]


def test_fourth_axis_geometry_rejects_bad_options(cylinder):
    V, F, g = cylinder
    with pytest.raises(BladeCamInputError, match="tilt_step_deg"):
        fourth_axis_geometry(g, Setup.identity(), TOOL, V, F, tilt_step_deg=7.0)
    with pytest.raises(BladeCamInputError, match="window_points"):
        fourth_axis_geometry(g, Setup.identity(), TOOL, V, F, window_points=-1)
    with pytest.raises(BladeCamInputError, match="candidates, pass_id"):
        fourth_axis_geometry(g, Setup.identity(), TOOL, V, F, candidates=np.ones(3, bool))
    with pytest.raises(BladeCamInputError, match="axis: expected"):
        plane_axes(np.zeros((2, 2)), [1.0, 0.0, 0.0])


def test_a_axis_is_unwound_on_retracts_of_a_spiral():
    """Loops round the A axis linked by rapids that do not turn A: A stays bounded."""
    from blade_cam.cam.kinematics import forward
    from blade_cam.cam.machines import get_machine
    from blade_cam.cam.posts.gcode import post_gcode_detailed
    from blade_cam.cam.program import ClProgram, Motion
    from blade_cam.cam.tools import default_tool

    loops, k = 10, 72
    phi = np.linspace(0.0, 2 * np.pi * loops, loops * k, endpoint=False)
    x = np.linspace(0.0, 40.0, phi.size)
    axis = np.column_stack([np.zeros_like(phi), np.sin(phi), np.cos(phi)])
    tip = np.column_stack([x, 20.0 * axis[:, 1], 20.0 * axis[:, 2]])
    # Each loop starts with a rapid along X: same tool axis as the point before.
    starts = np.arange(0, phi.size, k)[1:]
    tip[starts] = tip[starts - 1] + [0.5, 0.0, 0.0]
    axis[starts] = axis[starts - 1]
    motion = np.full(phi.size, Motion.FEED, np.int8)
    motion[0] = Motion.RAPID
    motion[starts] = Motion.RAPID
    prog = ClProgram(tip, axis, motion, np.where(motion == 1, 800.0, 0.0), default_tool())
    m = get_machine("generic-4axis-a")
    posted = post_gcode_detailed(prog, m)
    a = posted.joints[posted.move_line, 3]
    # Without unwinding A would reach 10 turns; a rapid more than one turn from 0 unwinds.
    assert np.abs(a).max() <= 2 * 360.0 + 1e-6
    assert np.abs(a[starts]).max() <= 360.0 + 5.0 + 1e-6
    t, ax = forward(m, posted.joints[posted.move_line])
    np.testing.assert_allclose(t, prog.tip, atol=1e-4)
    # The unwinding turns happen at the safe height, never during a cut.
    J = posted.joints
    turn = np.zeros(len(J), bool)
    turn[1:] = np.abs(np.diff(J[:, 3])) > 90.0
    assert turn.sum() >= 2 and np.all(posted.rapid[turn])
    np.testing.assert_allclose(J[turn, 2], m.safe_z_mm)


def test_a_axis_spiral_without_rapids_is_unwound_by_a_retract():
    """A 10-turn spiral finish with no rapid at all: the post retracts to unwind."""
    from blade_cam.cam.kinematics import forward
    from blade_cam.cam.machines import get_machine
    from blade_cam.cam.posts.gcode import post_gcode_detailed
    from blade_cam.cam.program import ClProgram, Motion
    from blade_cam.cam.tools import default_tool
    from blade_cam.tolerances import POST

    phi = np.linspace(0.0, 2 * np.pi * 10, 720, endpoint=False)
    axis = np.column_stack([np.zeros_like(phi), np.sin(phi), np.cos(phi)])
    tip = np.column_stack([np.linspace(0.0, 40.0, phi.size), 20.0 * axis[:, 1], 20.0 * axis[:, 2]])
    motion = np.full(phi.size, Motion.FEED, np.int8)
    motion[0] = Motion.RAPID
    prog = ClProgram(tip, axis, motion, np.where(motion == 1, 800.0, 0.0), default_tool())
    m = get_machine("generic-4axis-a")
    posted = post_gcode_detailed(prog, m)
    a = posted.joints[posted.move_line, 3]
    assert np.abs(a).max() <= 180.0 + POST.unwind_feed_after_deg + 5.0 + 1e-6
    np.testing.assert_allclose(forward(m, posted.joints[posted.move_line])[0], tip, atol=1e-4)
    J = posted.joints
    turn = np.zeros(len(J), bool)
    turn[1:] = np.abs(np.diff(J[:, 3])) > 90.0
    assert turn.sum() >= 2 and np.all(posted.rapid[turn])
    np.testing.assert_allclose(J[turn, 2], m.safe_z_mm)
