"""Tests of the tool-centre-point posts (blade_cam.cam.posts.tcp) and the G-code read-back."""

import math
import re

import numpy as np
import pytest

from blade_cam.cam.kinematics import forward, inverse
from blade_cam.cam.machines import Setup, get_machine
from blade_cam.cam.posts.gcode import post_gcode_detailed
from blade_cam.cam.posts.readback import read_motion
from blade_cam.cam.program import ClProgram, Motion
from blade_cam.cam.rs274 import check_readback, check_rs274, find_rs274, run_rs274
from blade_cam.cam.tools import default_tool
from blade_cam.errors import BladeCamInputError, MachineLimitError
from blade_cam.geometry.rigid import rotation_about_axis

TCP_MACHINES = ("generic-5axis-ac-trt-tcp", "generic-5axis-bc-trt-tcp")
DIALECTS = ("fanuc", "siemens", "heidenhain", "linuxcnc")


def wavy_program(k=120, seed=0):
    """Tips on a wavy band with the tool tilted up to 50 deg, two rapids, two passes."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, k)
    tip = np.column_stack([30 * np.cos(5 * s), 25 * np.sin(4 * s), 20 + 8 * s])
    tilt = np.radians(10 + 40 * s)
    phi = 7.0 * s + rng.normal(scale=0.05, size=k)
    axis = np.column_stack([np.sin(tilt) * np.cos(phi), np.sin(tilt) * np.sin(phi), np.cos(tilt)])
    motion = np.full(k, Motion.FEED, dtype=np.int8)
    motion[[0, k // 2]] = Motion.RAPID
    feed = np.where(motion == Motion.FEED, 900.0, 0.0)
    return ClProgram(tip, axis, motion, feed, default_tool(), name="wavy")


def tilted_setup():
    T = np.eye(4)
    T[:3, :3] = rotation_about_axis(np.array([0.3, -0.2, 0.93]) / 1.0023, 0.7)
    T[:3, 3] = (4.0, -3.0, 12.0)
    return Setup(T)


def _tips_back(posted, rb, letters):
    """Cutter locations (workpiece frame) from the read-back words of each program move."""
    m = posted.machine
    sel = rb.tcp if m.dialect != "linuxcnc" else np.ones(len(rb.rapid), bool)
    W = rb.columns(letters)[sel][posted.move_line]
    T = posted.setup.workpiece_to_machine
    tip = (W[:, :3] - T[:3, 3]) @ T[:3, :3]
    if letters.endswith("IJK"):
        axis_m = W[:, 3:]
    else:
        _, axis_m = forward(m, np.column_stack([np.zeros((len(W), 3)), W[:, 3:5]]))
    return tip, axis_m @ T[:3, :3], sel


@pytest.mark.parametrize("dialect", DIALECTS)
@pytest.mark.parametrize("name", TCP_MACHINES)
def test_tcp_program_end_points_are_the_tool_tips(name, dialect):
    prog = wavy_program()
    m = get_machine(name, dialect=dialect)
    posted = post_gcode_detailed(prog, m, setup=tilted_setup())
    rb = read_motion(posted.text, dialect)
    tip, axis, sel = _tips_back(posted, rb, "".join(m.axis_names))
    assert np.linalg.norm(tip - prog.tip, axis=1).max() < 1e-4  # 4 decimals
    cos = np.clip(np.einsum("ij,ij->i", axis, prog.axis), -1, 1)
    assert np.degrees(np.arccos(cos)).max() < 2e-4
    assert sel.sum() == len(posted.rapid) and np.array_equal(rb.rapid[sel], posted.rapid)
    # The axes the controller will command are the inverse kinematics of the same tips.
    J = posted.joints[posted.move_line]
    t_back, _ = forward(m, J)
    T = posted.setup.workpiece_to_machine
    assert np.abs((t_back - T[:3, 3]) @ T[:3, :3] - prog.tip).max() < 1e-4
    check = check_readback(posted.text, posted, prog)
    assert check.ok, check.message
    text = posted.text
    on, off = {
        "fanuc": ("G43.4 H1", "G49"),
        "siemens": ("TRAORI", "TRAFOOF"),
        "heidenhain": (
            "FUNCTION TCPM F TCP AXIS POS PATHCTRL AXIS REFPNT TIP-TIP",
            "FUNCTION RESET TCPM",
        ),
        "linuxcnc": ("G43 H1", "M30"),
    }[dialect]
    assert on in text and off in text and text.index(on) < text.rindex(off)
    assert "G93" not in text  # the tip feed needs no inverse time


def test_tcp_turns_the_rotaries_at_the_safe_height():
    prog = wavy_program()
    m = get_machine("generic-5axis-ac-trt-tcp", dialect="linuxcnc")
    posted = post_gcode_detailed(prog, m)
    J = posted.joints
    inserted = posted.source_move < 0
    turning = np.zeros(len(J), bool)
    turning[1:] = np.abs(np.diff(J[:, 3:], axis=0)).max(axis=1) > 1e-9
    # Every inserted rotary turn happens with the spindle axis at the safe height, in
    # steps of at most 5 degrees.
    turns = inserted & turning
    assert turns.sum() >= 2
    np.testing.assert_allclose(J[turns, 2], m.safe_z_mm, atol=1e-9)
    steps = np.abs(np.diff(J[:, 3:], axis=0)).max(axis=1)[turns[1:]]
    assert steps.max() <= 5.0 + 1e-9
    # Feed moves never turn more than the program asks: they are the program's own moves.
    assert np.all(posted.source_move[~posted.rapid] >= 0)


def test_fanuc_g43_5_writes_the_tool_axis_vector():
    prog = wavy_program()
    m = get_machine("generic-5axis-bc-trt-tcp", dialect="fanuc")
    posted = post_gcode_detailed(prog, m, setup=tilted_setup(), tcp_vector=True)
    assert "G43.5 H1" in posted.text and "G43.4" not in posted.text
    rb = read_motion(posted.text, "fanuc")
    tip, axis, _ = _tips_back(posted, rb, "XYZIJK")
    assert np.linalg.norm(tip - prog.tip, axis=1).max() < 1e-4
    assert np.abs(axis - prog.axis).max() < 1e-8
    assert check_readback(posted.text, posted, prog).ok
    assert not re.search(r"^N\d+ G[01] .*\bB", posted.text.split("G43.5")[1], re.M)
    with pytest.raises(BladeCamInputError, match="G43.5"):
        post_gcode_detailed(
            prog, get_machine("generic-5axis-bc-trt-tcp", dialect="siemens"), tcp_vector=True
        )


def test_tcp_limits_are_the_axis_travel():
    prog = wavy_program()
    m = get_machine("generic-5axis-ac-trt-tcp", dialect="siemens")
    far = Setup(np.array([[1.0, 0, 0, 390.0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]))
    with pytest.raises(MachineLimitError, match="axis [XY] .* outside the travel"):
        post_gcode_detailed(prog, m, setup=far)
    from dataclasses import replace

    narrow = replace(m, a_limits_deg=(-20.0, 20.0))
    with pytest.raises(MachineLimitError, match="axis A"):
        post_gcode_detailed(prog, narrow)


def test_siemens_and_heidenhain_need_a_tcp_machine():
    prog = wavy_program()
    for dialect in ("siemens", "heidenhain"):
        with pytest.raises(BladeCamInputError, match="tool-centre-point machines"):
            post_gcode_detailed(prog, get_machine("generic-5axis-ac-trt", dialect=dialect))


def test_tcp_rotaries_follow_the_joint_posts_branch_choice():
    prog = wavy_program()
    for name in ("generic-5axis-ac-trt", "generic-5axis-bc-trt"):
        joint = post_gcode_detailed(prog, get_machine(name))
        tcp = post_gcode_detailed(prog, get_machine(name + "-tcp"))
        np.testing.assert_allclose(
            joint.joints[joint.move_line][:, 3:], tcp.programmed[tcp.move_line][:, 3:], atol=1e-9
        )


@pytest.mark.skipif(find_rs274() is None, reason="LinuxCNC rs274 not installed")
@pytest.mark.parametrize("name", TCP_MACHINES)
def test_linuxcnc_tcp_program_is_accepted_by_rs274(tmp_path, name):
    prog = wavy_program()
    m = get_machine(name, dialect="linuxcnc")
    posted = post_gcode_detailed(prog, m, setup=tilted_setup())
    path = tmp_path / "tcp.ngc"
    path.write_text(posted.text)
    result = run_rs274(path)
    assert result.ok, result.stderr
    check = check_rs274(result, posted, prog)
    assert check.ok, check.message
    assert check.max_tip_error_mm < 1e-4


def test_readback_of_each_dialect_keeps_modal_words():
    text = "\n".join(
        [
            "0 BEGIN PGM X MM",
            "1 L Z+50.0000 R0 FMAX M3",
            "2 FUNCTION TCPM F TCP AXIS POS PATHCTRL AXIS REFPNT TIP-TIP",
            "3 L X+1.5 Y-2 Z+3 A+10 C-20 R0 FMAX",
            "4 L X+2.5 R0 F800",
            "5 FUNCTION RESET TCPM",
            "6 END PGM X MM",
        ]
    )
    rb = read_motion(text, "heidenhain")
    np.testing.assert_array_equal(rb.line, [2, 4, 5])
    np.testing.assert_array_equal(rb.tcp, [False, True, True])
    np.testing.assert_array_equal(rb.rapid, [True, True, False])
    np.testing.assert_allclose(rb.columns("XYZAC")[2], [2.5, -2, 3, 10, -20])
    iso = "%\nN10 G0 X1 Y2 (Z9 in a comment)\nN20 G1 Z-3. F100 ; X7\nTRAORI\nN30 X4\n%\n"
    rb = read_motion(iso, "siemens")
    np.testing.assert_allclose(rb.columns("XYZ"), [[1, 2, math.nan], [1, 2, -3], [4, 2, -3]])
    np.testing.assert_array_equal(rb.rapid, [True, False, False])
    np.testing.assert_array_equal(rb.tcp, [False, False, True])


def test_inverse_is_shared_by_the_tcp_post():
    """The TCP post's axis positions are kinematics.inverse's (same branch, same turns)."""
    prog = wavy_program(60)
    m = get_machine("generic-5axis-bc-trt-tcp")
    posted = post_gcode_detailed(prog, m)
    J = inverse(m, prog.tip, prog.axis)
    diff = posted.joints[posted.move_line][:, 3:] - np.round(J[:, 3:], 4)
    # The same angles up to whole turns of the continuous C (unwound at retracts).
    np.testing.assert_allclose(diff[:, 0], 0.0, atol=1e-9)
    np.testing.assert_allclose(diff[:, 1] / 360.0, np.round(diff[:, 1] / 360.0), atol=1e-9)
    assert np.nanmax(np.abs(posted.joints[:, 4])) < np.abs(J[:, 4]).max() + 360.0


def _tilted_raster_over_a_box():
    """A box (top at z = 0) and passes over it, tip 0.02 mm deep, tool tilted 30 deg."""
    import trimesh

    from blade_cam.cam.tools import BallEndMill

    m = trimesh.creation.box(extents=(40.0, 40.0, 10.0))
    m.apply_translation((0.0, 0.0, -5.0))
    for _ in range(3):
        m = m.subdivide()
    tips, motion = [], []
    for y in (-4.0, 0.0, 4.0):
        tips += [(-8.0, y, 20.0), (-8.0, y, -0.02), (8.0, y, -0.02), (8.0, y, 20.0)]
        motion += [Motion.RAPID, Motion.FEED, Motion.FEED, Motion.FEED]
    k = len(tips)
    tilt = np.radians(30.0)
    axis = np.tile([np.sin(tilt) * 0.6, np.sin(tilt) * 0.8, np.cos(tilt)], (k, 1))
    tool = BallEndMill(diameter_mm=6.0, flute_length_mm=12.0, shank_diameter_mm=6.0)
    prog = ClProgram(np.array(tips), axis, np.array(motion, np.int8), np.full(k, 900.0), tool)
    return prog, np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)


@pytest.mark.skipif(find_rs274() is None, reason="LinuxCNC rs274 not installed")
@pytest.mark.parametrize("name", ["generic-5axis-bc-trt", "generic-5axis-bc-trt-tcp"])
def test_the_sweep_of_a_trunnion_program_read_back_by_rs274_is_the_programs(tmp_path, name):
    """sweep_verify of rs274's moves takes this machine's rotary columns (B, not A) and,
    for a tool-centre-point program, reads X Y Z as the tip in the table frame."""
    from blade_cam.cam.sweep import sweep_verify

    prog, V, F = _tilted_raster_over_a_box()
    machine = get_machine(name, dialect="linuxcnc")
    setup = tilted_setup()
    posted = post_gcode_detailed(prog, machine, setup=setup)
    path = tmp_path / "p.ngc"
    path.write_text(posted.text)
    res = run_rs274(path)
    assert res.ok
    want = sweep_verify(prog, V, F)
    got = sweep_verify(res, V, F, tool=prog.tool, machine=machine, setup=setup)
    assert want.gouge_mm > 0.01
    # rs274 prints 4 decimals: the same gouge within a few 0.1 µm.
    assert got.gouge_mm == pytest.approx(want.gouge_mm, abs=2e-4)
    assert got.links_inside == want.links_inside == ()
