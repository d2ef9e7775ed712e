"""Tests of the G-code post (blade_cam.cam.posts.gcode) and the CLDATA writer."""

import math
import re
from dataclasses import replace

import numpy as np
import pytest

from blade_cam.cam.import_paths import read_cldata
from blade_cam.cam.machines import Setup, get_machine
from blade_cam.cam.posts.cldata import write_cldata, write_cldata_file
from blade_cam.cam.posts.gcode import post_gcode, post_gcode_detailed, write_gcode
from blade_cam.cam.program import ClProgram, Motion
from blade_cam.cam.rs274 import check_rs274, find_rs274, run_rs274
from blade_cam.cam.tools import default_tool
from blade_cam.errors import BladeCamInputError, MachineLimitError


def ring_program(k=100, *, radius=20.0, tilt_deg=30.0, z=40.0, feed=800.0, rapid_at=(0, 50)):
    """Tips on a circle about the C axis with the tool tilted radially outwards."""
    phi = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    tilt = math.radians(tilt_deg)
    tip = np.column_stack([radius * np.cos(phi), radius * np.sin(phi), np.full(k, z)])
    axis = np.column_stack(
        [math.sin(tilt) * np.cos(phi), math.sin(tilt) * np.sin(phi), np.full(k, math.cos(tilt))]
    )
    motion = np.ones(k, np.int8)
    motion[list(rapid_at)] = Motion.RAPID
    feeds = np.where(motion == Motion.FEED, feed, 0.0)
    return ClProgram(tip, axis, motion, feeds, default_tool(), name="ring (test)")


def flat_program(k=20):
    """3-axis zig-zag with the axis +Z."""
    x = np.linspace(-30, 30, k)
    tip = np.column_stack([x, 10 * (np.arange(k) % 2), np.full(k, 5.0)])
    motion = np.ones(k, np.int8)
    motion[0] = Motion.RAPID
    return ClProgram(
        tip, np.tile([0, 0, 1.0], (k, 1)), motion, np.where(motion, 1000.0, 0), default_tool()
    )


def verify_with_rs274(path, posted, program):
    """Run a written .ngc file through rs274 when LinuxCNC is installed."""
    if find_rs274() is None:
        return None
    check = check_rs274(run_rs274(path), posted, program)
    assert check.ok, check.message
    return check


@pytest.mark.parametrize("name", ["generic-3axis", "generic-4axis-a", "generic-5axis-ac-trt"])
def test_post_structure_linuxcnc(tmp_path, name):
    machine = get_machine(name)
    if machine.kind == "xyz":
        program = flat_program()
    elif machine.kind == "xyza":
        prog = ring_program()
        axis = prog.axis.copy()
        axis[:, 0] = 0.0
        axis /= np.linalg.norm(axis, axis=1)[:, None]
        program = replace(prog, axis=axis)
    else:
        program = ring_program()
    posted = write_gcode(tmp_path / "p.ngc", program, machine, coolant=True)
    text = (tmp_path / "p.ngc").read_text()
    assert text == posted.text
    lines = text.splitlines()
    assert lines[0] == "%" and lines[-1] == "%"
    assert "G17 G21 G40 G49 G80 G90 G94" in text
    assert re.search(r"^T1 M6$", text, re.M) and re.search(r"^G43 H1$", text, re.M)
    assert "S12000 M3" in text and "M8" in text and "M9" in text
    assert lines[-2] == "M30"
    # Retract to the safe Z before the tool change and at the end.
    safe = f"Z{machine.safe_z_mm:.4f}"
    idx_t = next(i for i, s in enumerate(lines) if s.startswith("T1"))
    assert lines[idx_t - 1] == f"G0 {safe}"
    last_motion = [s for s in lines if s.startswith(("G0", "G1"))][-1]
    assert last_motion == f"G0 {safe}"
    # One motion line per program move (plus inserted ones), program moves all posted.
    assert posted.move_line.shape == (len(program),)
    assert np.all(posted.source_move[posted.move_line] == np.arange(len(program)))
    if machine.n_joints > 3:
        assert "G93" in text and text.rfind("G94") > text.rfind("G93")
    verify_with_rs274(tmp_path / "p.ngc", posted, program)


def test_post_fanuc_structure(tmp_path):
    program = ring_program()
    posted = post_gcode_detailed(
        program, "generic-5axis-ac-trt", dialect="fanuc", program_number=42
    )
    lines = posted.text.splitlines()
    assert lines[0] == "%" and lines[-1] == "%"
    assert lines[1] == "O0042 (RING TEST)"
    body = [s for s in lines[2:-1] if not s.startswith("(")]
    numbers = [int(re.match(r"N(\d+) ", s).group(1)) for s in body]
    assert numbers == list(range(10, 10 * len(body) + 1, 10))
    assert any(s.endswith("T1 M06") for s in body) and any(s.endswith("M30") for s in body)
    # Every number has a decimal point (Fanuc reads "X1" as 1 µm).
    code = re.sub(r"\([^)]*\)", "", posted.text)
    assert not re.search(r"[XYZACF]-?\d+(?![.\d])", code)
    (tmp_path / "f.ngc").write_text(posted.text)
    verify_with_rs274(tmp_path / "f.ngc", posted, program)


def test_inverse_time_feed_is_one_over_minutes():
    program = ring_program(k=100, rapid_at=(0,))
    posted = post_gcode_detailed(program, "generic-5axis-ac-trt")
    lines = posted.text.splitlines()
    start = lines.index("G93")
    f_values = [float(re.search(r"F([\d.]+)", s).group(1)) for s in lines[start + 1 : start + 20]]
    # Each 3.6 deg C step sweeps a sagitta of 9.9 µm > 1 µm: split into n = 4 moves.
    n = math.ceil(math.sqrt(20.0 * (1 - math.cos(math.pi / 100)) / 1e-3))
    assert n == 4
    chord = 2 * 20.0 * math.sin(math.pi / 100) / n  # tip distance on the part between lines
    np.testing.assert_allclose(f_values, 800.0 / chord, rtol=1e-3)


def test_three_axis_post_uses_g94_only_and_refuses_tilt():
    text = post_gcode(flat_program(), "generic-3axis")
    assert "G93" not in text and " A" not in text
    assert "F1000.0000" in text
    with pytest.raises(MachineLimitError, match=r"move 0: .*tilted 30 deg .* 3-axis"):
        post_gcode(ring_program(), "generic-3axis")


def test_travel_and_feed_limits_name_the_move():
    prog = flat_program()
    tip = prog.tip.copy()
    tip[7, 0] = 450.0
    with pytest.raises(MachineLimitError, match=r"move 7: axis X = 450.0000 mm is outside"):
        post_gcode(replace(prog, tip=tip), "generic-3axis")
    feed = prog.feed_mm_per_min.copy()
    feed[5] = 50000.0
    with pytest.raises(MachineLimitError, match=r"move 5: feed F = 50000.0 mm/min exceeds"):
        post_gcode(replace(prog, feed_mm_per_min=feed), "generic-3axis")
    # The set-up moves the part out of the travel.
    T = np.eye(4)
    T[1, 3] = 295.0
    with pytest.raises(MachineLimitError, match="move 1: axis Y"):
        post_gcode(prog, "generic-3axis", setup=Setup(T))


def test_post_rejects_bad_options():
    with pytest.raises(BladeCamInputError, match="unknown dialect 'haas'"):
        post_gcode(flat_program(), "generic-3axis", dialect="haas")
    with pytest.raises(BladeCamInputError, match="unknown machine 'nope'"):
        post_gcode(flat_program(), "nope")
    with pytest.raises(BladeCamInputError, match="program_number"):
        post_gcode(flat_program(), "generic-3axis", program_number=0)


def test_setup_changes_machine_coordinates_not_the_part():
    program = ring_program()
    T = np.eye(4)
    T[:3, 3] = [5.0, -3.0, 10.0]
    a = post_gcode_detailed(program, "generic-5axis-ac-trt")
    b = post_gcode_detailed(program, "generic-5axis-ac-trt", setup=Setup(T))
    assert a.text != b.text
    np.testing.assert_allclose(a.joints[a.move_line, 3:], b.joints[b.move_line, 3:])


def test_cldata_structure_and_round_trip(tmp_path):
    program = ring_program(k=30, rapid_at=(0, 10, 20))
    text = write_cldata(program)
    lines = text.splitlines()
    assert lines[0] == "PARTNO/ring (test)" and lines[1] == "UNITS/MM"
    assert "CUTTER/6.000000,3.000000" in lines and lines[-1] == "FINI"
    assert sum(s == "RAPID" for s in lines) == 3
    assert sum(s.startswith("GOTO/") for s in lines) == 30
    assert lines[lines.index("RAPID") + 1].startswith("GOTO/")
    assert "FEDRAT/800.000000,MMPM" in lines
    path = write_cldata_file(tmp_path / "p.cl", program)
    back = read_cldata(path)
    np.testing.assert_allclose(back.tip, program.tip, atol=5e-7)
    np.testing.assert_allclose(back.axis, program.axis, atol=5e-9)
    np.testing.assert_array_equal(back.motion, program.motion)
    feed_moves = program.motion == Motion.FEED
    np.testing.assert_allclose(back.feed_mm_per_min[feed_moves], 800.0)
    assert back.tool.diameter_mm == program.tool.diameter_mm
    assert back.name == program.name
    assert write_cldata(back) == text


def test_cldata_round_trip_random_programs(tmp_path):
    rng = np.random.default_rng(11)
    for trial in range(3):
        k = 200
        axis = rng.normal(size=(k, 3))
        axis /= np.linalg.norm(axis, axis=1)[:, None]
        motion = (rng.random(k) > 0.2).astype(np.int8)
        feed = np.where(motion == 1, rng.uniform(100, 2000, k), 0.0)
        p = ClProgram(rng.normal(size=(k, 3)) * 100, axis, motion, feed, default_tool())
        text = write_cldata(p)
        (tmp_path / f"{trial}.cl").write_text(text)
        back = read_cldata(tmp_path / f"{trial}.cl")
        assert write_cldata(back) == text
        np.testing.assert_allclose(back.tip, p.tip, atol=5e-7)


def test_midpoint_deviation_is_the_sagitta_of_a_c_turn():
    # Tips on a circle about the C axis: only C moves, the tool sweeps the arc, not the chord.
    # The post splits each 3.6 deg move in 4 (sagitta 9.9 µm > 1 µm): a 0.9 deg one is left.
    posted = post_gcode_detailed(ring_program(k=100, rapid_at=(0,)), "generic-5axis-ac-trt")
    sagitta = 20.0 * (1 - math.cos(math.pi / 400))
    assert posted.max_midpoint_deviation_mm == pytest.approx(sagitta, abs=5e-5)  # joints rounded
    assert posted.max_midpoint_deviation_mm < 1e-3
    assert np.count_nonzero(posted.source_move == -1) >= 3 * 98
    assert post_gcode_detailed(flat_program(), "generic-3axis").max_midpoint_deviation_mm == 0.0


def test_continuous_c_is_rewound_at_retracts(tmp_path):
    from blade_cam.cam.program import concatenate

    loops = concatenate([ring_program(k=100, rapid_at=(0,))] * 5)
    posted = post_gcode_detailed(loops, "generic-5axis-ac-trt")
    c = posted.joints[posted.move_line, 4]
    # Without rewinding C would reach 5 turns; each loop restarts within +-180 deg.
    assert c.max() - c.min() < 360.0 + 1e-6
    np.testing.assert_allclose(c[::100], c[0])
    (tmp_path / "loops.ngc").write_text(posted.text)
    verify_with_rs274(tmp_path / "loops.ngc", posted, loops)
    # A limited C axis keeps the continuous solution (no rewinding allowed).
    limited = replace(get_machine("generic-5axis-ac-trt"), c_limits_deg=(-2000.0, 2000.0))
    c_lim = post_gcode_detailed(loops, limited).joints[:, 4]
    assert np.nanmax(c_lim) - np.nanmin(c_lim) > 4 * 360


def test_thick_is_the_design_stock_of_each_pass_not_its_settle_lifts():
    from blade_cam.cam.posts.cldata import pass_allowance

    # a roughing layer 1.5 mm up whose middle ball settle lifted 0.02 mm more, then a
    # finishing pass on the surface with one lifted ball
    offset = [1.5, 1.52, 1.5, 0.0, 0.02, 0.0]
    np.testing.assert_array_equal(pass_allowance(offset, [4, 4, 4, 7, 7, 7]), [1.5] * 3 + [0] * 3)
    assert len(pass_allowance([], [])) == 0


def test_linearized_points_of_a_steep_rotary_move_stay_within_the_a_limits():
    # Two feed poses tilted 118 deg from +Z (A within the 5-axis machine's +-120), C 90
    # deg apart: the chord between the two axes, normalised, tilts 126 deg, but the
    # controller turns A and C linearly between the two (A stays at 118): the inserted
    # cutter locations must take the joints' axes, not the chord's.
    from blade_cam.cam.tools import default_tool

    machine = get_machine("generic-5axis-ac-trt")
    t = np.radians(118.0)
    axes = [(np.sin(t), 0.0, np.cos(t)), (0.0, np.sin(t), np.cos(t))]
    prog = ClProgram(
        tip=np.array([[20.0, 0.0, 10.0], [20.0, 0.5, 10.0]]),
        axis=np.array(axes),
        motion=np.array([Motion.RAPID, Motion.FEED], dtype=np.int8),
        feed_mm_per_min=np.array([0.0, 500.0]),
        tool=default_tool(),
    )
    posted = post_gcode_detailed(prog, machine)
    assert len(posted.joints) > len(prog)  # the move was split
    a = posted.joints[:, 3]
    a = a[np.isfinite(a)]  # the rows before the first move have no joints
    assert len(a) > len(prog) and np.all(np.abs(a) <= 120.0 + 1e-9)
    assert np.ptp(a) < 1e-6  # the tilt holds while C turns
