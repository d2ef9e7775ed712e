import json

import pytest

from blade_cam.cli.main import COMMAND_MODULES, main


def test_help_lists_every_subcommand(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for name in COMMAND_MODULES:
        assert name.replace("_", "-") in out


def test_usage_errors_are_one_line_with_exit_code_2(capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["make-case", str(tmp_path / "c"), "--preset", "foo"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "argument --preset: invalid choice: 'foo'" in err[0]
    assert not (tmp_path / "c").exists()


def test_input_errors_are_one_line_naming_the_file(capsys, tmp_path):
    code = main(["compare", str(tmp_path / "nope.ply"), str(tmp_path / "ref.ply")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"blade-cam: error: {tmp_path / 'nope.ply'}: file not found"]


def test_no_command_prints_help_and_fails(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


@pytest.mark.slow
def test_demo_runs_the_whole_flow_on_a_tiny_case(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["demo", str(out), "--size", "tiny"]) == 0
    printed = capsys.readouterr().out
    assert "Nominal model" in printed and "Constructed deformed model" in printed
    for name in ("deformed.ply", "repair.cl", "repair.ngc", "simulation.json", "simulation.png"):
        assert (out / "repair" / name).stat().st_size > 0
    dev = json.loads((out / "deviation.json").read_text())
    nominal = dev["Nominal model"]["surface_deviation"]["all"]["mean_mm"]
    rebuilt = dev["Constructed deformed model"]["surface_deviation"]["all"]["mean_mm"]
    assert rebuilt < 0.1 * nominal  # the reconstruction is an order of magnitude better
    cam = json.loads((out / "simulation_truth.json").read_text())
    assert cam["deposit left uncut"] < 0.05
    assert (out / "deviation_deformed.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
