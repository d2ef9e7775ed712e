"""Shared test set-up: the CI switch that turns skips into failures, and shared fixtures.

``BLADECAM_REQUIRE_SYSTEM=1`` (set by ``.ci/run``) means "this machine must run every test":
a missing FreeCAD (``freecadcmd``), LinuxCNC (``rs274``), ``Xvfb`` or a ``blade-cam`` CLI
that does not start is then a failure at session start, and any test that still skips is
reported as failed (with its skip reason), so that CI cannot go green without the system
tests. Without the switch, skips stay skips (a developer machine without FreeCAD).

The tests folder is on ``sys.path`` (pytest's rootdir conftest), so the helper modules
``tests/_*_fixtures.py`` import as plain modules.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

#: Environment switch of CI: missing system tools and skipped tests fail.
REQUIRE_SYSTEM_ENV = "BLADECAM_REQUIRE_SYSTEM"
#: Executables the system tests need.
SYSTEM_TOOLS = ("freecadcmd", "rs274", "Xvfb")

REPO = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
# One place for the import paths of the test helpers: tests/ (the _*_fixtures modules; pytest
# inserts it too), tests/freecad (FreeCAD harness scripts) and the workbench's sources.
for _folder in (HERE, HERE / "freecad", REPO / "freecad_workbench"):
    if _folder.is_dir() and str(_folder) not in sys.path:
        sys.path.append(str(_folder))


def require_system() -> bool:
    """Whether the CI switch is on."""
    return os.environ.get(REQUIRE_SYSTEM_ENV, "").strip() not in ("", "0")


def missing_system_parts() -> list[str]:
    """What the system tests need and this machine lacks (empty when complete)."""
    missing = [f"{tool} (not on PATH)" for tool in SYSTEM_TOOLS if shutil.which(tool) is None]
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "blade_cam", "--help"],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=REPO,
        )
        if proc.returncode != 0 or "reconstruct" not in proc.stdout:
            last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
            missing.append(f"a working blade-cam CLI ({last})")
    except (OSError, subprocess.TimeoutExpired) as exc:
        missing.append(f"a working blade-cam CLI ({exc})")
    return missing


def pytest_report_header(config):
    state = "on: skips fail" if require_system() else "off: system tests may skip"
    return f"{REQUIRE_SYSTEM_ENV}: {state}"


def pytest_sessionstart(session):
    if not require_system():
        return
    missing = missing_system_parts()
    if missing:
        pytest.exit(
            f"{REQUIRE_SYSTEM_ENV}=1 but this machine lacks: {'; '.join(missing)} "
            "(run `make system-deps` as root)",
            returncode=3,
        )


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if not (require_system() and report.skipped) or hasattr(report, "wasxfail"):
        return
    reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
    reason = reason.removeprefix("Skipped: ")
    report.outcome = "failed"
    report.longrepr = f"skipped under {REQUIRE_SYSTEM_ENV}=1 (CI must run it): {reason}"


@pytest.fixture(scope="session")
def tiny_case_dir(tmp_path_factory) -> Path:
    """The project's tiny paper case (seed 4) written once per session by the API."""
    from blade_cam.synth.case import make_case, write_case

    return write_case(
        make_case("paper", seed=4, size="tiny"), tmp_path_factory.mktemp("tiny") / "case"
    )
