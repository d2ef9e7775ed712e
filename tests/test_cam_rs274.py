"""Every posted G-code runs through LinuxCNC's rs274 and matches the cutter locations.

rs274 prints the joint values of each canonical move; the post's forward kinematics of
those values must give back the program's tips within 1 µm and its axes within 1e-5 rad.
Skipped when LinuxCNC (package linuxcnc-uspace) is not installed.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

import blade_cam.cam.rs274 as rs274_module
from blade_cam.cam.machines import Setup, get_machine
from blade_cam.cam.posts.gcode import write_gcode
from blade_cam.cam.program import ClProgram, Motion
from blade_cam.cam.rs274 import Rs274Error, check_rs274, find_rs274, run_rs274
from blade_cam.cam.tools import default_tool
from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.rigid import rotation_about_axis

needs_rs274 = [
    pytest.mark.linuxcnc,
    pytest.mark.skipif(find_rs274() is None, reason="LinuxCNC rs274 is not installed"),
]
pytestmark = needs_rs274


def blade_like_program(kind: str, *, k=400, seed=0) -> ClProgram:
    """Passes over a 120 mm tall, 40 mm wide surface with smoothly varying axes."""
    rng = np.random.default_rng(seed)
    n_pass = 4
    s = np.tile(np.linspace(0, 1, k // n_pass), n_pass)
    p = np.repeat(np.arange(n_pass), k // n_pass)
    phi = 2 * np.pi * s + 0.3 * p
    tip = np.column_stack([40 * np.cos(phi), 25 * np.sin(phi), 20 + 30 * p + 5 * s])
    if kind == "xyz":
        axis = np.tile([0.0, 0, 1], (k, 1))
    else:
        n = np.column_stack([np.cos(phi), np.sin(phi), 0.6 + 0.3 * np.sin(3 * phi)])
        if kind == "xyza":
            n[:, 0] = 0.0
            n[:, 2] = np.abs(n[:, 2]) + 0.2 * np.sign(np.sin(phi) + 1e-9)
        axis = n / np.linalg.norm(n, axis=1)[:, None]
    tip = tip + rng.normal(scale=1e-3, size=tip.shape)  # not on the 4-decimal grid
    motion = np.ones(k, np.int8)
    motion[np.flatnonzero(np.r_[True, np.diff(p) != 0])] = Motion.RAPID
    feed = np.where(motion == Motion.FEED, rng.uniform(400, 1500, k), 0.0)
    return ClProgram(tip, axis, motion, feed, default_tool(), name=f"{kind} test")


CASES = [
    ("generic-3axis", "linuxcnc"),
    ("generic-3axis", "fanuc"),
    ("generic-4axis-a", "linuxcnc"),
    ("generic-4axis-a", "fanuc"),
    ("generic-5axis-ac-trt", "linuxcnc"),
    ("generic-5axis-ac-trt", "fanuc"),
]


@pytest.mark.parametrize(("name", "dialect"), CASES)
def test_posted_gcode_matches_cutter_locations_within_1um(tmp_path, name, dialect):
    machine = get_machine(name, dialect=dialect)
    if machine.kind == "xyzac-trt":
        machine = replace(machine, pivot_mm=(15.0, -10.0, 40.0), c_offset_mm=(2.0, 3.0, -80.0))
    program = blade_like_program(machine.kind)
    T = np.eye(4)
    if machine.kind == "xyz":
        T[:3, :3] = rotation_about_axis(np.array([0.0, 0, 1]), 0.4)
    else:
        T[:3, :3] = (
            rotation_about_axis(np.array([0.0, 0, 1]), 0.4) if machine.kind != "xyza" else T[:3, :3]
        )
    T[:3, 3] = [3.0, -2.0, 1.5] if machine.kind != "xyzac-trt" else [15.0, -10.0, -30.0]
    path = tmp_path / f"{name}-{dialect}.ngc"
    posted = write_gcode(path, program, machine, setup=Setup(T))
    result = run_rs274(path)
    assert result.returncode == 0, result.stderr
    assert result.moves.shape == (posted.joints.shape[0], 6)
    assert result.canonical[-1].startswith("ON_RESET") or "PROGRAM_END()" in result.canonical
    check = check_rs274(result, posted, program)
    assert check.ok, check.message
    assert check.max_tip_error_mm < 1e-3
    if dialect == "fanuc":
        assert posted.text.splitlines()[1].startswith("O1000")
        assert all(n != "N....." for n in result.line_numbers)


def test_rs274_parses_canonical_moves(tmp_path):
    path = tmp_path / "a.ngc"
    path.write_text("G21 G90\nT3 M6\nG0 X1 Y2 Z3 A4 C5\nG1 X-1.5 F100\nM30\n")
    r = run_rs274(path)
    assert r.ok
    np.testing.assert_allclose(r.moves, [[1, 2, 3, 4, 0, 5], [-1.5, 2, 3, 4, 0, 5]])
    np.testing.assert_array_equal(r.rapid, [True, False])
    assert "CHANGE_TOOL" in " ".join(r.canonical)


def test_rs274_reports_bad_gcode(tmp_path):
    posted_path = tmp_path / "ok.ngc"
    program = blade_like_program("xyz", k=40)
    posted = write_gcode(posted_path, program, "generic-3axis")
    bad = tmp_path / "bad.ngc"
    bad.write_text(posted.text.replace("G1 ", "G1 X1.2.3 ", 1))
    r = run_rs274(bad)
    assert r.returncode != 0
    check = check_rs274(r, posted, program)
    assert not check.ok and "status" in check.message
    # A program that differs by more than 1 µm is caught.
    shifted = replace(program, tip=program.tip + [0.0, 0.002, 0.0])
    check = check_rs274(run_rs274(posted_path), posted, shifted)
    assert not check.ok and "largest tip error" in check.message


def test_rs274_missing_file_and_missing_program(tmp_path, monkeypatch):
    with pytest.raises(BladeCamInputError, match="G-code file not found"):
        run_rs274(tmp_path / "none.ngc")
    monkeypatch.setattr(rs274_module, "find_rs274", lambda: None)
    with pytest.raises(Rs274Error, match="linuxcnc-uspace"):
        run_rs274(tmp_path / "none.ngc")


def test_large_part_rounding_stays_below_1um(tmp_path):
    """Tips 250 mm from the pivots: 4-decimal angles still reproduce them within 1 µm."""
    machine = get_machine("generic-5axis-ac-trt")
    k = 200
    phi = np.linspace(0, 2 * np.pi, k)
    tip = np.column_stack([200 * np.cos(phi), 150 * np.sin(phi), np.full(k, 60.0)])
    tilt = math.radians(70)
    axis = np.column_stack(
        [math.sin(tilt) * np.cos(phi), math.sin(tilt) * np.sin(phi), np.full(k, math.cos(tilt))]
    )
    motion = np.ones(k, np.int8)
    motion[0] = 0
    program = ClProgram(tip, axis, motion, np.where(motion, 1000.0, 0), default_tool())
    path = tmp_path / "big.ngc"
    posted = write_gcode(path, program, machine)
    check = check_rs274(run_rs274(path), posted, program)
    assert check.ok, check.message


def test_rs274_takes_a_path_relative_to_the_caller(tmp_path, monkeypatch):
    if find_rs274() is None:
        pytest.skip("rs274 (linuxcnc-uspace) is not installed")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.ngc").write_text("G21 G90\nG0 X1 Y2 Z3\nG1 X2 F100\nM30\n")
    monkeypatch.chdir(tmp_path)
    r = run_rs274("sub/b.ngc")
    assert r.ok and len(r.moves) == 2
