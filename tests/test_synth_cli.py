"""Tests of ``blade-cam make-case``."""

import argparse
import json

import pytest

from blade_cam.cli import cmd_make_case


def _parser():
    parser = argparse.ArgumentParser(prog="blade-cam")
    sub = parser.add_subparsers(dest="command")
    cmd_make_case.register(sub)
    return parser


def test_make_case_command_writes_a_case(tmp_path, capsys):
    args = _parser().parse_args(["make-case", str(tmp_path / "c"), "--size", "tiny", "--seed", "2"])
    assert args.run(args) == 0
    out = capsys.readouterr().out
    assert "wrote case" in out and "nominal vs deformed" in out
    doc = json.loads((tmp_path / "c" / "case.json").read_text())
    assert doc["parameters"]["seed"] == 2 and doc["parameters"]["preset"] == "paper"


def test_make_case_rejects_bad_choices(capsys):
    with pytest.raises(SystemExit):
        _parser().parse_args(["make-case", "x", "--preset", "wild"])
    assert "invalid choice" in capsys.readouterr().err
