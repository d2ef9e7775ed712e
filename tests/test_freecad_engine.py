"""The workbench's engine runner (pure Python, runs here without FreeCAD).

Child processes are small Python programs standing in for the CLI's process behaviour
(output, exit status, the ``blade-cam: error:`` line); the real CLI is used where it exists.
"""

from __future__ import annotations

import functools
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "freecad_workbench"))

from BladeCAM import engine  # noqa: E402


def _child(code: str) -> engine.Engine:
    return engine.Engine("subprocess", (sys.executable, "-c", code), "test child")


def test_success_collects_lines_progress_and_pumps():
    child = _child(
        "import sys, time\n"
        "print('start', sys.argv[1:])\n"
        "for i in range(1, 4):\n"
        "    print(f'[{i}/3] step', flush=True); time.sleep(0.05)\n"
    )
    lines, fractions, pumps = [], [], []
    result = engine.run_engine(
        child,
        ["repair", "a b.ply"],
        on_line=lines.append,
        on_progress=fractions.append,
        pump=lambda: pumps.append(1),
        poll_s=0.01,
    )
    assert result.returncode == 0
    assert lines[0] == "start ['repair', 'a b.ply']"
    assert fractions == pytest.approx([1 / 3, 2 / 3, 1.0])
    assert len(pumps) >= 3  # the caller's event loop ran while waiting


def test_cli_error_line_becomes_the_message():
    child = _child(
        "import sys\nprint('reading')\n"
        "print('blade-cam: error: scan.ply: expected (n, 3) points, got (n, 2)', file=sys.stderr)\n"
        "sys.exit(2)\n"
    )
    with pytest.raises(engine.EngineError, match=r"^blade-cam: error: scan\.ply: expected") as err:
        engine.run_engine(child, ["reconstruct"])
    assert err.value.returncode == 2
    assert "reading" in err.value.output


def test_crash_without_error_line_names_exit_code_and_tail():
    child = _child("import sys\nprint('Traceback: boom')\nsys.exit(3)\n")
    with pytest.raises(engine.EngineError, match=r"'compare' failed with exit code 3: Traceback"):
        engine.run_engine(child, ["compare"])


def test_cancel_and_timeout_stop_the_child():
    sleeper = _child("import time\ntime.sleep(30)\n")
    with pytest.raises(engine.EngineError, match=r"repair cancelled by the user"):
        engine.run_engine(sleeper, ["repair"], cancelled=lambda: True, poll_s=0.01)
    with pytest.raises(engine.EngineError, match=r"repair timed out after 0\.2 s"):
        engine.run_engine(sleeper, ["repair"], timeout_s=0.2, poll_s=0.01)


def test_missing_executable():
    missing = engine.Engine("subprocess", ("/nonexistent/blade-cam",))
    with pytest.raises(
        engine.EngineError, match=r"cannot start the engine '/nonexistent/blade-cam'"
    ):
        engine.run_engine(missing, ["repair"])


def test_find_engine_from_preference_paths(tmp_path):
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    python = venv / "bin" / "python"
    python.write_text("")
    found = engine.find_engine(path=str(venv))
    assert found.mode == "subprocess" and found.argv[:2] == (str(python), "-c")
    script = venv / "bin" / "blade-cam"
    script.write_text("")
    assert engine.find_engine(path=str(venv)).argv == (str(script),)
    assert engine.find_engine(path=str(python)).argv[0] == str(python)
    assert engine.find_engine(mode="subprocess", path=str(script)).argv == (str(script),)
    with pytest.raises(engine.EngineError, match=r"engine path '.*nowhere': expected a virtual"):
        engine.find_engine(path=str(tmp_path / "nowhere"))
    with pytest.raises(engine.EngineError, match=r"engine mode: expected 'auto', 'subprocess'"):
        engine.find_engine(mode="remote")


def test_auto_detects_the_project_venv():
    found = engine.find_engine()
    if not (ROOT / ".venv" / "bin").is_dir():
        pytest.skip("no .venv in the project")
    assert found.mode == "subprocess"
    assert found.argv[0].startswith(str(ROOT / ".venv"))


def test_parse_progress():
    assert engine.parse_progress("[2/8] registration") == 0.25
    assert engine.parse_progress("stitching 40 %") == pytest.approx(0.4)
    assert engine.parse_progress("no numbers here") is None
    assert engine.parse_progress("[9/8] bogus") is None


CLI = ROOT / ".venv" / "bin" / "blade-cam"


@functools.lru_cache(maxsize=1)
def _cli_help() -> str:
    """``blade-cam --help`` of the project's CLI, "" when it is not usable yet."""
    if not CLI.is_file() or shutil.which(str(CLI)) is None:
        return ""
    try:
        result = engine.run_engine(engine.find_engine(path=str(CLI)), ["--help"], timeout_s=120)
    except engine.EngineError:
        return ""
    return "\n".join(result.lines)


def test_inprocess_runs_the_cli_in_this_interpreter():
    assert engine.inprocess_available() and "reconstruct" in _cli_help(), "blade-cam CLI broken"
    found = engine.find_engine(mode="inprocess")
    result = engine.run_engine(found, ["--version"])  # argparse exits 0 inside the CLI
    assert any("blade-cam" in line for line in result.lines)
    with pytest.raises(engine.EngineError, match=r"^blade-cam: error: .*nothing\.ply"):
        engine.run_engine(found, ["reconstruct", "nothing.ply", "nothing.ply", "-o", "o.ply"])


def test_real_cli_error_message_reaches_the_workbench(tmp_path):
    assert "reconstruct" in _cli_help(), "blade-cam reconstruct does not run"
    found = engine.find_engine(path=str(CLI))
    with pytest.raises(engine.EngineError, match=r"^blade-cam: error: .*missing\.ply") as err:
        engine.run_engine(
            found,
            [
                "reconstruct",
                str(tmp_path / "missing.ply"),
                str(tmp_path / "missing.ply"),
                "-o",
                str(tmp_path / "out.ply"),
            ],
            timeout_s=120,
        )
    assert err.value.returncode == 2
