"""The one default-tool rule and the declared blade_cam.cam API."""

import pytest

import blade_cam.cam as cam
from blade_cam.cam.tools import BallEndMill, default_tool, tool_for_diameter
from blade_cam.errors import BladeCamInputError


def test_tool_for_diameter_scales_the_default_tool_below_and_above_6mm():
    assert tool_for_diameter(6.0) == default_tool()
    for d in (2.0, 4.0, 10.0):
        t = tool_for_diameter(d)
        assert t.flute_length_mm == pytest.approx(2 * d)
        assert t.shank_diameter_mm == pytest.approx(d)
        assert t.overall_length_mm == pytest.approx(10 * d)
        assert t.feed_mm_per_min == default_tool().feed_mm_per_min
    t = tool_for_diameter(4.0, flute_length_mm=12.0, tool_number=3)
    assert t.flute_length_mm == 12.0 and t.tool_number == 3
    with pytest.raises(BladeCamInputError, match="unknown field"):
        tool_for_diameter(4.0, corner_radius_mm=1.0)
    with pytest.raises(BladeCamInputError, match="diameter_mm"):
        tool_for_diameter(-1.0)


def test_the_cam_api_is_declared_and_every_name_resolves():
    for name in cam.__all__:
        assert getattr(cam, name) is not None, name
    assert cam.BallEndMill is BallEndMill
    assert {"run_repair", "prepare_nominal", "sweep_verify", "correct_program"} <= set(cam.__all__)
    with pytest.raises(AttributeError):
        cam.no_such_name  # noqa: B018


def test_cli_options_and_cldata_cutter_build_the_same_tool_below_6mm(tmp_path):
    import argparse

    from blade_cam.cam.import_paths import read_cldata
    from blade_cam.cli.cmd_toolpaths import add_tool_arguments, tool_from_args

    parser = argparse.ArgumentParser()
    add_tool_arguments(parser)
    for d in (2.0, 4.0, 8.0):
        from_cli = tool_from_args(parser.parse_args(["--tool-diameter", str(d)]))
        path = tmp_path / f"t{d:g}.cl"
        path.write_text(f"CUTTER/{d:g},{d / 2:g}\nGOTO/0,0,0\nFINI\n")
        assert from_cli == tool_for_diameter(d) == read_cldata(path).tool, d
    cli = tool_from_args(parser.parse_args(["--tool-diameter", "4", "--flute-length", "10"]))
    assert cli == tool_for_diameter(4.0, flute_length_mm=10.0)
