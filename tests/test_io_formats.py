"""The one format list and ``blade-cam --capabilities``."""

import json
import subprocess
import sys

import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.io.formats import FORMATS, Kind, format_for, read_suffixes, write_suffixes


def test_suffixes_are_unique_and_lower_case():
    suffixes = [s for f in FORMATS for s in f.suffixes]
    assert len(suffixes) == len(set(suffixes))
    assert all(s.startswith(".") and s == s.lower() for s in suffixes)


def test_kinds_and_units():
    assert format_for("a.E57").units_to_mm == 1000.0
    assert format_for("scan.PLY").kind == "both"
    assert format_for("blade.stp").kind == "solid"
    assert ".e57" in read_suffixes(Kind.POINTS) and ".e57" not in read_suffixes("mesh")
    assert ".step" in write_suffixes("solid") and ".step" not in write_suffixes("mesh")


def test_unknown_and_wrong_kind_named():
    with pytest.raises(BladeCamInputError, match=r"x\.dat: unknown file format '\.dat'"):
        format_for("x.dat")
    with pytest.raises(BladeCamInputError, match=r"unknown mesh format '\.e57' \(expected one of"):
        format_for("scan.e57", reads=Kind.MESH)


def test_capabilities_json_from_the_cli():
    out = subprocess.run(
        [sys.executable, "-m", "blade_cam", "--capabilities"],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    caps = json.loads(out)
    assert caps["read"]["points"] == list(read_suffixes("points"))
    assert {f["name"] for f in caps["formats"]} == {f.name for f in FORMATS}
    assert "generic-3axis" in caps["machines"] and "linuxcnc" in caps["dialects"]
    assert "finishing" in caps["strategies"] and caps["version"]
