"""The FreeCAD workbench's pure-Python parts: CLDATA → Path commands, colours, preferences.

These modules run inside FreeCAD's own interpreter but import no FreeCAD module, so they are
tested here in the project environment; the FreeCAD side is in test_freecad_headless.py.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "freecad_workbench"))

from BladeCAM import cldata, colours, preferences  # noqa: E402

PROGRAM = """PARTNO/BLADE REPAIR (tip)
$$ generated for the test
UNITS/MM
MULTAX
CUTTER/6.0,3.0
LOADTL/2
SPINDL/12000,CLW
COOLNT/FLOOD
RAPID
GOTO/10.0,0.0,50.0,0.0,0.0,1.0
FEDRAT/600.0,MMPM
GOTO/10.0,0.0,5.0,0.0,0.0,1.0
GOTO/11.0,1.0,5.0,$
0.0,0.6,0.8
GOTO/12.0,1.0,5.0,0.6,0.0,0.8
FEDRAT/MMPM,1200
GOTO/13.0,1.0,5.0,0.6,0.0,0.8
RAPID
GOTO/13.0,1.0,50.0
COOLNT/OFF
SPINDL/OFF
FINI
GOTO/99,99,99
"""


def test_parse_moves_feeds_and_setup():
    program = cldata.parse_cldata(PROGRAM, source="t.cl")
    assert program.partno == "BLADE REPAIR (tip)"
    assert program.cutter == (6.0, 3.0)
    assert [m.kind for m in program.moves] == ["rapid", "feed", "feed", "feed", "feed", "rapid"]
    # FINI ends the program: the GOTO after it is not read.
    assert program.moves[-1].tip == (13.0, 1.0, 50.0)
    assert program.moves[1].feed_mm_per_min == 600.0
    assert program.moves[4].feed_mm_per_min == 1200.0
    # The continuation line joins the axis onto the GOTO and keeps its first line number.
    assert program.moves[2].axis == pytest.approx((0.0, 0.6, 0.8))
    assert program.moves[2].line == 13
    kinds = [(k, v) for _, k, v in program.events]
    assert ("tool", 2) in kinds and ("spindle", 12000.0) in kinds
    assert ("coolant", "flood") in kinds and ("coolant", "off") in kinds
    assert ("spindle", 0.0) in kinds and ("comment", "generated for the test") in kinds


def test_commands_feed_in_mm_per_s_and_tilt_angles():
    commands = cldata.to_commands(cldata.parse_cldata(PROGRAM))
    moves = [(n, p) for n, p in commands if n in ("G0", "G1")]
    assert [n for n, _ in moves] == ["G0", "G1", "G1", "G1", "G1", "G0"]
    assert moves[1][1]["F"] == pytest.approx(10.0)  # 600 mm/min = 10 mm/s (FreeCAD units)
    assert moves[4][1]["F"] == pytest.approx(20.0)
    assert "F" not in moves[0][1]
    # Tilted axes: A, B reproduce the axis through Rx(A) Ry(B) z.
    for (_, params), move in zip(moves, cldata.parse_cldata(PROGRAM).moves, strict=True):
        a, b = math.radians(params["A"]), math.radians(params["B"])
        axis = (math.sin(b), -math.sin(a) * math.cos(b), math.cos(a) * math.cos(b))
        assert axis == pytest.approx(move.axis, abs=1e-12)
    names = [n for n, _ in commands]
    assert names[:2] == ["(BLADE REPAIR [tip])", "(CUTTER 6, 3 mm)"]
    assert ("M6", {"T": 2.0}) in commands and ("M3", {"S": 12000.0}) in commands
    assert names.index("M8") < names.index("G0") and names.index("M9") > names.index("G1")
    assert names[-1] == "M5"


def test_vertical_program_has_no_rotary_words():
    text = "FEDRAT/300,MMPM\nGOTO/0,0,0\nGOTO/1,0,0,0,0,1\n"
    commands = cldata.to_commands(cldata.parse_cldata(text))
    assert commands == [
        ("G1", {"X": 0.0, "Y": 0.0, "Z": 0.0, "F": 5.0}),
        ("G1", {"X": 1.0, "Y": 0.0, "Z": 0.0, "F": 5.0}),
    ]
    forced = cldata.to_commands(cldata.parse_cldata(text), rotary="ab")
    assert forced[0][1]["A"] == 0.0 and forced[0][1]["B"] == 0.0


def test_inches_are_converted():
    program = cldata.parse_cldata("UNITS/INCHES\nFEDRAT/10,IPM\nGOTO/1,2,3\n")
    assert program.moves[0].tip == pytest.approx((25.4, 50.8, 76.2))
    assert program.moves[0].feed_mm_per_min == pytest.approx(254.0)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("FEDRAT/100,MMPM\nGOTO/1,2\n", r"t\.cl: line 2: expected GOTO/x,y,z or GOTO/x,y,z,i,j,k"),
        ("FEDRAT/100,MMPM\nGOTO/1,2,3,0,0,2\n", r"line 2: tool axis i,j,k must be a unit vector"),
        ("GOTO/1,2,3\n", r"line 1: feed move before any FEDRAT"),
        ("FEDRAT/0,MMPM\n", r"line 1: expected FEDRAT/f,MMPM with f > 0"),
        ("FEDRAT/0.1,MMPR\n", r"feed per revolution is not supported"),
        ("FEDRAT/100,MMPM\nGOTO/a,b,c\n", r"line 2: expected numbers"),
        ("UNITS/FEET\n", r"line 1: unknown unit"),
        ("PARTNO/X\nFINI\n", r"t\.cl: no GOTO move found"),
        ("FEDRAT/100,MMPM\nGOTO/1,2,nan\n", r"line 2: non-finite number"),
    ],
)
def test_bad_cldata_is_refused(text, match):
    with pytest.raises(cldata.ClDataError, match=match):
        cldata.parse_cldata(text, source="t.cl")


def test_rotary_none_refuses_tilted_axis_and_unknown_option():
    program = cldata.parse_cldata(PROGRAM)
    with pytest.raises(ValueError, match=r"rotary='none': move at line 13 has tool axis"):
        cldata.to_commands(program, rotary="none")
    with pytest.raises(ValueError, match=r"rotary: expected 'auto', 'none' or 'ab', got 'xyz'"):
        cldata.to_commands(program, rotary="xyz")


def test_read_cldata_missing_file(tmp_path):
    with pytest.raises(cldata.ClDataError, match=r"missing\.cl: cannot read CLDATA file"):
        cldata.read_cldata(str(tmp_path / "missing.cl"))


def test_unknown_statements_are_reported_not_dropped_silently():
    program = cldata.parse_cldata("FEDRAT/100,MMPM\nCYCLE/DRILL,5\nGOTO/0,0,0\n")
    assert program.ignored == [(2, "CYCLE/DRILL,5")]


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
