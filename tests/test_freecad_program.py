"""The FreeCAD workbench's pure-Python parts: program arrays → Path commands, colours,
preferences. CLDATA itself is read by the engine (``blade-cam convert``, tested in
test_cli_convert.py): the workbench has no parser of its own."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "freecad_workbench"))

from BladeCAM import colours, preferences, program  # noqa: E402

from blade_cam.cli.main import main  # noqa: E402

CLDATA = """PARTNO/BLADE REPAIR
UNITS/MM
CUTTER/6.0,3.0
LOADTL/2
RAPID
GOTO/10.0,0.0,50.0,0.0,0.0,1.0
FEDRAT/600.0,MMPM
GOTO/10.0,0.0,5.0,0.0,0.0,1.0
GOTO/11.0,1.0,5.0,0.0,0.6,0.8
GOTO/12.0,1.0,5.0,0.6,0.0,0.8
FEDRAT/1200,MMPM
GOTO/13.0,1.0,5.0,0.6,0.0,0.8
FINI
"""


@pytest.fixture
def prog(tmp_path):
    """The CLDATA above through the engine's reader and back through program.load_program."""
    (tmp_path / "p.cl").write_text(CLDATA, encoding="utf-8")
    out = tmp_path / "p.npz"
    assert main(["convert", "cldata", str(tmp_path / "p.cl"), "-o", str(out)]) == 0
    return program.load_program(str(out))


def test_program_arrays_from_the_engine(prog):
    assert prog.moves == 5 and prog.tool_number == 2
    assert prog.diameter_mm == pytest.approx(6.0) and prog.first_feed == pytest.approx(600.0)


def test_commands_tool_change_safe_height_and_feeds(prog):
    commands = program.to_commands(prog, safe_z=60.0)
    names = [n for n, _ in commands if not n.startswith("(")]
    assert names[:4] == ["M6", "M3", "G0", "G0"]  # tool, spindle, up to safe Z, over the start
    assert commands[[n for n, _ in commands].index("G0")][1] == {"Z": 60.0}
    feeds = [p["F"] for n, p in commands if n == "G1"]
    assert feeds == pytest.approx([10.0, 10.0, 10.0, 20.0])  # mm/s
    # The safe height is never below the program's own first point.
    low = program.to_commands(prog, safe_z=1.0)
    assert [p for n, p in low if n == "G0"][0] == {"Z": 50.0}


def test_tilt_angles_reproduce_the_axis():
    for axis in [(0.0, 0.6, 0.8), (0.6, 0.0, 0.8), (0.48, -0.36, 0.8), (0.0, 0.0, 1.0)]:
        a, b = (math.radians(v) for v in program.tilt_angles_deg(axis))
        # Rx(A) Ry(B) z = (sin B, -sin A cos B, cos A cos B)
        back = (math.sin(b), -math.sin(a) * math.cos(b), math.cos(a) * math.cos(b))
        np.testing.assert_allclose(back, axis, atol=1e-12)


def test_rotary_modes(prog):
    auto = program.to_commands(prog)
    # auto: the tips only, even when tilted (FreeCAD would draw A/B as rotary positions)
    assert all("A" not in p and "B" not in p for _, p in auto)
    ab = program.to_commands(prog, rotary="ab")
    assert [p["A"] for n, p in ab if n == "G1"][1] == pytest.approx(-36.8699, abs=1e-4)
    with pytest.raises(program.RotaryRefused, match=r"Rotary 'none': move 3 has tool axis"):
        program.to_commands(prog, rotary="none")
    with pytest.raises(ValueError, match=r"rotary: expected one of"):
        program.to_commands(prog, rotary="xyz")
    vertical = program.ProgramArrays(
        tip=prog.tip,
        axis=np.tile([0.0, 0.0, 1.0], (prog.moves, 1)),
        motion=prog.motion,
        feed_mm_per_min=prog.feed_mm_per_min,
        diameter_mm=6.0,
        spindle_rpm=0.0,
        tool_number=1,
    )
    none = program.to_commands(vertical, rotary="none", tool_change=False)
    assert all("A" not in p for _, p in none) and [n for n, _ in none][1] == "G0"
    assert any("A" in p for _, p in program.to_commands(vertical, rotary="ab"))


def test_not_a_program_npz(tmp_path):
    np.savez(tmp_path / "x.npz", points=np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"x\.npz: not a 'blade-cam convert cldata' file"):
        program.load_program(str(tmp_path / "x.npz"))


def test_colour_ramp_and_vertex_values():
    ramp = colours.colour_ramp([0.0, 0.5, 1.0, -1.0, float("nan")], vmax=1.0)
    assert ramp[0] == (0.0, 0.0, 1.0) and ramp[1] == (0.0, 1.0, 0.0)
    assert ramp[2] == (1.0, 0.0, 0.0) and ramp[3] == ramp[2] and ramp[4] == ramp[0]
    with pytest.raises(ValueError, match=r"vmax: expected a positive value"):
        colours.colour_ramp([1.0], vmax=0.0)
    report = {"overall": {"rmse": 0.1}, "vertices": {"vertex_error_mm": [0.1, 0.2, 0.3]}}
    assert colours.find_vertex_values(report, 3) == [0.1, 0.2, 0.3]
    assert colours.find_vertex_values(report, 4) is None


def test_preferences_defaults_and_unknown_key():
    values = preferences.load()  # outside FreeCAD: the defaults
    assert values["EngineMode"] == "auto" and values["Dialect"] == "linuxcnc"
    with pytest.raises(KeyError, match=r"BladeCAM preference 'Colour'"):
        preferences.save({"Colour": "red"})


def test_axis_segments_follow_the_tool_axis(prog):
    segments = program.axis_segments(prog, length_mm=10.0, most=100)
    feeds = prog.tip[prog.motion == 1]
    assert segments.shape == (len(feeds), 2, 3)
    np.testing.assert_allclose(segments[:, 0], feeds)
    np.testing.assert_allclose(
        np.linalg.norm(segments[:, 1] - segments[:, 0], axis=1), 10.0, rtol=1e-9
    )
    np.testing.assert_allclose(segments[1, 1] - segments[1, 0], [0.0, 6.0, 8.0], atol=1e-9)
    assert program.axis_segments(prog, length_mm=10.0, most=2).shape[0] <= 2
