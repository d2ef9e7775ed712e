"""Issue 13: every output checked before any work, outputs as one set, no traceback."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from blade_cam.cli.main import main

REPO = Path(__file__).resolve().parents[1]


def _run(argv, capsys):
    """Exit code and stderr lines of an in-process run (argparse exits are caught)."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    return code, err


def _listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


# (argv with {t} for tmp_path, expected text in the one-line message)
OUTPUT_CASES = [
    (["reconstruct", "n.ply", "s.ply", "-o", "/proc/x.ply"], "cannot write in folder /proc"),
    (["reconstruct", "n.ply", "s.ply", "-o", "{t}/isdir.ply"], "is an existing folder"),
    (["reconstruct", "n.ply", "s.ply", "-o", "{t}/out.txt"], "unknown output format '.txt'"),
    (
        ["reconstruct", "n.ply", "s.ply", "-o", "{t}/out.ply", "--report", "{t}/nodir/r.json"],
        "output folder",
    ),
    (["reconstruct", "n.ply", "s.ply", "-o", "{t}/out.ply", "--report", "{t}/r.txt"], "'.txt'"),
    (["make-case", "/proc/mc"], "cannot write in folder /proc"),
    (["make-case", "{t}/afile"], "exists and is not a folder"),
    (["demo", "{t}/afile"], "exists and is not a folder"),
    (["demo", "{t}"], "holds files that are not demo outputs (afile, isdir.ply)"),
    (["toolpaths", "n.ply", "-o", "/proc/p.npz"], "cannot write in folder /proc"),
    (["toolpaths", "n.ply", "-o", "{t}/p.npz", "--cldata", "{t}/nodir/x.cl"], "output folder"),
    (["toolpaths", "n.ply", "-o", "{t}/p.txt"], "expected .npz"),
    (["compare", "m.ply", "r.ply", "--png", "/proc/x.png"], "cannot write in folder /proc"),
    (["compare", "m.ply", "r.ply", "--json", "{t}/nodir/x.json"], "output folder"),
    (["repair", "n.ply", "s.ply", "-o", "/proc/rep"], "cannot write in folder /proc"),
    (["repair", "n.ply", "s.ply", "-o", "{t}/afile"], "exists and is not a folder"),
    (["transfer", "p.npz", "d.ply", "-o", "/proc/x.cl"], "cannot write in folder /proc"),
    (["transfer", "p.npz", "d.ply", "-o", "{t}/x.txt"], "unknown output format"),
    (["reconstruct", "{t}/n.ply", "s.ply", "-o", "{t}/n.ply"], "is also NOMINAL"),
    (
        ["compare", "m.ply", "r.ply", "--labels", "{t}/c.json", "--json", "{t}/c.json"],
        "is also --labels",
    ),
    (["transfer", "{t}/p.cl", "d.ply", "-o", "{t}/p.cl"], "is also PATHS.npz"),
    (["convert", "points", "s.xyz", "-o", "/proc/x.npz"], "cannot write in folder /proc"),
    (["convert", "mesh", "n.ply", "-o", "{t}/isdir.ply"], "expected .npz"),
    (["batch", "n.ply", "s.xyz", "-o", "/proc/b"], "cannot write in folder /proc"),
    (["batch", "n.ply", "s.xyz", "-o", "{t}/afile"], "exists and is not a folder"),
]


@pytest.mark.parametrize(("argv", "expected"), OUTPUT_CASES)
def test_unwritable_outputs_fail_first_with_one_line(argv, expected, tmp_path, capsys):
    (tmp_path / "isdir.ply").mkdir()
    (tmp_path / "afile").write_text("keep")
    before = _listing(tmp_path)
    code, err = _run([a.replace("{t}", str(tmp_path)) for a in argv], capsys)
    assert code == 2
    assert len(err) == 1 and err[0].startswith("blade-cam: error: "), err
    assert expected in err[0]
    assert "file not found" not in err[0]  # the output is checked before the inputs
    assert _listing(tmp_path) == before
    assert (tmp_path / "afile").read_text() == "keep"


OPTION_CASES = [
    (["reconstruct", "n", "s", "-o", "o.ply", "--seed", "-1"], "--seed: expected a non-negative"),
    (["reconstruct", "n", "s", "-o", "o.ply", "--seed", "1.5"], "--seed: expected a non-negative"),
    (["reconstruct", "n", "s", "-o", "o.ply", "--seed", "abc"], "--seed"),
    (["make-case", "c", "--seed", "-3"], "--seed"),
    (["reconstruct", "n", "s", "-o", "o.ply", "--step-tolerance", "1e-6"], "[0.001, 1] mm"),
    (["reconstruct", "n", "s", "-o", "o.ply", "--step-tolerance", "nan"], "--step-tolerance"),
    (["reconstruct", "n", "s", "-o", "o.ply", "--match-points", "5"], "--match-points"),
    (["toolpaths", "n", "-o", "p.npz", "--tool-diameter", "1000"], "--tool-diameter"),
    (["toolpaths", "n", "-o", "p.npz", "--tool-diameter", "0.01"], "--tool-diameter"),
    (["toolpaths", "n", "-o", "p.npz", "--scallop", "5"], "--scallop"),
    (["toolpaths", "n", "-o", "p.npz", "--feed", "-5"], "--feed"),
    (["toolpaths", "n", "-o", "p.npz", "--tool-number", "1.5"], "--tool-number"),
    (["repair", "n", "s", "-o", "R", "--spindle-rpm", "inf"], "--spindle-rpm"),
    (["make-case", "c", "--preset", "foo"], "argument --preset: invalid choice"),
]


@pytest.mark.parametrize(("argv", "expected"), OPTION_CASES)
def test_option_ranges_are_checked_up_front(argv, expected, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, err = _run(argv, capsys)
    assert code == 2
    assert len(err) == 1 and err[0].startswith("blade-cam: error: "), err
    assert expected in err[0]
    assert "--tool-diameter 0.01" not in err[0] and "scallop_mm" not in err[0]
    assert list(tmp_path.iterdir()) == []


def test_tool_options_relative_to_the_tool_and_blade(tmp_path, capsys, tiny_case_dir):
    nominal = tiny_case_dir / "nominal.ply"
    out = tmp_path / "p.npz"
    code, err = _run(["toolpaths", nominal, "-o", out, "--shank-diameter", "100"], capsys)
    assert code == 2 and "--shank-diameter: expected 1.5 to 24 mm" in err[0]
    code, err = _run(["toolpaths", nominal, "-o", out, "--tool-diameter", "40"], capsys)
    assert code == 2 and "--tool-diameter: 40 mm is too large for" in err[0]
    code, err = _run(
        ["toolpaths", nominal, "-o", out, "--tool-diameter", "2", "--scallop", "1"], capsys
    )
    assert code == 2 and "--scallop: expected a height below the tool radius 1 mm" in err[0]
    scan = tiny_case_dir / "scan.ply"
    code, err = _run(
        ["repair", nominal, scan, "-o", tmp_path / "R", "--tool-diameter", "40"], capsys
    )
    assert code == 2 and "--tool-diameter: 40 mm is too large for" in err[0]
    assert list(tmp_path.iterdir()) == []


def test_help_piped_into_head_has_no_traceback():
    proc = subprocess.run(
        f"'{sys.executable}' -m blade_cam reconstruct --help | head -1",
        shell=True,
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )
    assert proc.stdout.startswith("usage: blade-cam reconstruct")
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_reconstruct_leaves_nothing(sig, code, tmp_path, tiny_case_dir):
    out = tmp_path / "out"
    out.mkdir()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "blade_cam",
            "reconstruct",
            str(tiny_case_dir / "nominal.ply"),
            str(tiny_case_dir / "scan.ply"),
            "-o",
            str(out / "deformed.ply"),
            "--report",
            str(out / "r.json"),
        ],
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        cwd=REPO,
    )
    with proc:
        for line in proc.stderr:  # wait until the work is under way
            if "%]" in line:
                break
        time.sleep(0.5)
        proc.send_signal(sig)
        rest = proc.stderr.read()
        assert proc.wait(timeout=120) == code, rest
    assert "Traceback" not in rest
    assert list(out.iterdir()) == []
    assert not os.path.exists(out / "deformed.ply")


def test_plane_scan_is_refused_in_one_line_and_leaves_nothing(tmp_path, capsys, tiny_case_dir):
    import numpy as np

    rng = np.random.default_rng(0)
    plane = np.column_stack([rng.uniform(-30, 30, 4000), rng.uniform(0, 60, 4000), np.zeros(4000)])
    np.savetxt(tmp_path / "plane.xyz", plane)
    out = tmp_path / "out"
    out.mkdir()
    code, err = _run(
        [
            "reconstruct",
            tiny_case_dir / "nominal.ply",
            tmp_path / "plane.xyz",
            "-o",
            out / "d.ply",
            "--report",
            out / "r.json",
            "--quiet",
        ],
        capsys,
    )
    assert code == 2
    assert len(err) == 1 and err[0].startswith("blade-cam: error: "), err
    assert "(expected >= 50%)" not in err[0] or "only 50%" not in err[0]
    assert list(out.iterdir()) == []


def test_interrupted_repair_keeps_the_previous_set_whole(tmp_path, tiny_case_dir):
    out = tmp_path / "R"
    out.mkdir()
    old = {"deformed.ply": "old", "repair.ngc": "old D6", "simulation.json": "{}"}
    for name, text in old.items():
        (out / name).write_text(text)
    argv = [
        sys.executable,
        "-m",
        "blade_cam",
        "repair",
        str(tiny_case_dir / "nominal.ply"),
        str(tiny_case_dir / "scan.ply"),
        "-o",
        str(out),
        "--no-rs274",
    ]
    with subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO
    ) as proc:
        for line in proc.stdout:  # progress lines: interrupt once the work is under way
            if "reconstruct" in line:
                break
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        rest = proc.stderr.read()
        assert proc.wait(timeout=120) == 130, rest
    assert "Traceback" not in rest
    assert sorted(p.name for p in tmp_path.iterdir()) == ["R"]  # no staging folder left
    assert {p.name: p.read_text() for p in out.iterdir()} == old
