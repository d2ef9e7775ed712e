"""The CI switch (tests/conftest.py, .ci/run, make system-deps) cannot be skipped past."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent


def _pytest(folder: Path, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(folder)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=folder,
        env=env,
    )


def _suite(tmp_path: Path) -> Path:
    folder = tmp_path / "suite"
    folder.mkdir()
    shutil.copy(HERE / "conftest.py", folder / "conftest.py")
    (folder / "test_s.py").write_text(
        "import pytest\n\n\ndef test_ok():\n    pass\n\n\n"
        "def test_needs_tool():\n    pytest.skip('rs274 is not installed')\n"
    )
    return folder


def test_skips_fail_under_the_switch(tmp_path):
    folder = _suite(tmp_path)
    env = {k: v for k, v in os.environ.items() if k != "BLADECAM_REQUIRE_SYSTEM"}
    off = _pytest(folder, env)
    assert off.returncode == 0 and "1 passed, 1 skipped" in off.stdout, off.stdout
    if any(shutil.which(t) is None for t in ("freecadcmd", "rs274", "Xvfb")):
        return  # this machine lacks the tools: the next test covers the switch here
    on = _pytest(folder, {**env, "BLADECAM_REQUIRE_SYSTEM": "1"})
    assert on.returncode == 1, on.stdout
    assert "1 failed, 1 passed" in on.stdout
    assert "skipped under BLADECAM_REQUIRE_SYSTEM=1 (CI must run it): rs274 is not installed" in (
        on.stdout
    )


def test_missing_system_tools_stop_the_session_under_the_switch(tmp_path):
    folder = _suite(tmp_path)
    bin_dir = tmp_path / "bin"  # a PATH with python only: no freecadcmd, rs274, Xvfb
    bin_dir.mkdir()
    (bin_dir / "python").symlink_to(sys.executable)
    env = {**os.environ, "PATH": str(bin_dir), "BLADECAM_REQUIRE_SYSTEM": "1"}
    proc = _pytest(folder, env)
    assert proc.returncode == 3, proc.stdout + proc.stderr
    text = proc.stdout + proc.stderr
    assert "BLADECAM_REQUIRE_SYSTEM=1 but this machine lacks: freecadcmd (not on PATH)" in text
    assert "rs274 (not on PATH)" in text and "Xvfb (not on PATH)" in text


def test_system_deps_fails_loudly_without_root_under_the_switch(tmp_path):
    make = shutil.which("make")
    if make is None:
        return
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "id").write_text("#!/bin/sh\necho 1000\n")  # not root
    (bin_dir / "id").chmod(0o755)
    env = {**os.environ, "PATH": str(bin_dir), "BLADECAM_REQUIRE_SYSTEM": "1"}
    proc = subprocess.run(
        [make, "-s", "-C", str(REPO), "system-deps"],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert proc.returncode != 0
    assert "BLADECAM_REQUIRE_SYSTEM is set" in proc.stderr
    off = subprocess.run(
        [make, "-s", "-C", str(REPO), "system-deps"],
        capture_output=True,
        text=True,
        timeout=60,
        env={k: v for k, v in env.items() if k != "BLADECAM_REQUIRE_SYSTEM"},
    )
    assert off.returncode == 0 and "run as root" in off.stdout


def test_ci_entry_point_sets_the_switch():
    text = (REPO / ".ci" / "run").read_text()
    assert "export BLADECAM_REQUIRE_SYSTEM=1" in text and "make test" in text
