"""pytest-side helpers: run a script in freecadcmd / freecad (Xvfb) with the addon installed.

The addon is installed the way a user does it, as a symlink in a temporary FreeCAD user
folder (``$HOME/.local/share/FreeCAD/Mod/BladeCAM``), so FreeCAD itself runs its
``Init.py`` / ``InitGui.py``; ``HOME`` points there so the user's own FreeCAD settings are
neither read nor changed.
"""

from __future__ import annotations

import functools
import json
import os
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent.parent
ADDON = REPO / "freecad_workbench"
SCRIPTS = Path(__file__).resolve().parent
CLI = REPO / ".venv" / "bin" / "blade-cam"
#: Command that runs FreeCAD's console instead of ``freecadcmd`` on PATH, e.g.
#: ``tests/freecad/trixie_chroot.sh run freecadcmd`` (FreeCAD 1.0 in a chroot: make
#: test-freecad1).
FREECADCMD = os.environ.get("BLADECAM_FREECADCMD", "")
#: The same for the GUI ``freecad`` (run under the host's ``xvfb-run``; the chroot sees its
#: X socket and Xauthority through the bind-mounted /tmp).
FREECAD_GUI = os.environ.get("BLADECAM_FREECAD", "")


def require(tool: str) -> str:
    """Path of an executable, or skip the test naming what is missing."""
    if tool == "freecadcmd" and FREECADCMD:
        return FREECADCMD
    if tool == "freecad" and FREECAD_GUI:
        return FREECAD_GUI
    found = shutil.which(tool)
    if found is None:
        pytest.skip(f"{tool} not installed (FreeCAD tests need FreeCAD 0.20+ and its tools)")
    return found


def freecad_home(root: Path) -> Path:
    """A HOME with the addon linked into FreeCAD's user Mod folder (0.20 and later)."""
    home = root / "home"
    for mod in (home / ".local" / "share" / "FreeCAD" / "Mod", home / ".FreeCAD" / "Mod"):
        mod.mkdir(parents=True, exist_ok=True)
        link = mod / "BladeCAM"
        if not link.exists():
            link.symlink_to(ADDON, target_is_directory=True)
    return home


def run_script(
    script: str,
    root: Path,
    env: dict[str, str],
    *,
    gui: bool = False,
    timeout: float = 600,
) -> tuple[dict, subprocess.CompletedProcess]:
    """Run ``tests/freecad/<script>`` in FreeCAD; return its JSON results and the process.

    Parameters
    ----------
    script : str
        File name in tests/freecad.
    root : Path
        Scratch folder (HOME, results).
    env : dict
        Extra environment (BLADECAM_*).
    gui : bool
        Run the full GUI ``freecad`` under ``xvfb-run`` instead of ``freecadcmd``.
    timeout : float
        Seconds before the run is killed (the test then fails).
    """
    result_file = root / f"{Path(script).stem}.json"
    result_file.unlink(missing_ok=True)
    full_env = dict(os.environ)
    full_env.update(
        {
            "HOME": str(freecad_home(root)),
            "BLADECAM_RESULT": str(result_file),
            "BLADECAM_ADDON": str(ADDON),
            "QTWEBENGINE_DISABLE_SANDBOX": "1",
            "MPLBACKEND": "Agg",
        }
    )
    for key in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV"):
        full_env.pop(key, None)
    full_env.update(env)
    if gui:
        argv = [
            require("xvfb-run"),
            "-a",
            "-s",
            "-screen 0 1280x800x24",
            *shlex.split(require("freecad")),
            str(SCRIPTS / script),
        ]
    elif FREECADCMD:
        argv = [*shlex.split(FREECADCMD), str(SCRIPTS / script)]
    else:
        argv = [require("freecadcmd"), str(SCRIPTS / script)]
    proc = subprocess.run(
        argv,
        env=full_env,
        cwd=str(root),
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )
    if not result_file.is_file():
        raise AssertionError(
            f"{script} wrote no results (exit {proc.returncode}):\n"
            f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
        )
    return json.loads(result_file.read_text(encoding="utf-8")), proc


def value(results: dict, name: str):
    """The value a check in the FreeCAD script returned; fail with its traceback if it raised."""
    if name not in results:
        raise AssertionError(f"check {name!r} did not run; ran: {sorted(results)}")
    entry = results[name]
    if not entry["ok"]:
        raise AssertionError(f"check {name!r} failed in FreeCAD:\n{entry['traceback']}")
    return entry["value"]


@functools.cache
def cli_has(subcommand: str) -> bool:
    """True when the project's ``blade-cam`` has ``subcommand`` (asked once per session)."""
    if not CLI.is_file():
        return False
    try:
        proc = subprocess.run(
            [str(CLI), subcommand, "--help"], capture_output=True, text=True, timeout=120
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return proc.returncode == 0


@functools.cache
def engine_writes_deposit() -> bool:
    """True when ``blade-cam repair`` says it writes deposited.ply (the part as welded)."""
    if not CLI.is_file():
        return False
    proc = subprocess.run(
        [str(CLI), "repair", "--help"], capture_output=True, text=True, timeout=120
    )
    return proc.returncode == 0 and "deposited.ply" in proc.stdout


def check_deposit_stock(stock: dict, deposited: str) -> None:
    """Assert a Job's Stock (``_common.stock_info``) is the solid of the engine's
    ``deposited.ply``: closed, one solid, that mesh's volume and (mapped) box, the finished
    blade inside it."""
    import numpy as np
    import trimesh

    mesh = trimesh.load(deposited, process=False)
    assert stock["source"] == "deposit" and stock["stock_type"] == "Unknown"
    assert stock["type"] == "Part::FeaturePython" and stock["closed"] and stock["solids"] == 1
    assert abs(stock["volume"] - mesh.volume) <= 1e-6 * mesh.volume
    np.testing.assert_allclose(stock["box"], stock["deposit_box"], atol=1e-4)
    assert stock["model_inside"] == stock["model_sampled"] >= 10


#: Scan points kept by :func:`tiny_case` (a random subset, seeded): the engine's cost of
#: reconstruct, deposit, clip and correct grows with the scan; 12000 of the tiny case's 20000
#: points (the engine refuses fewer than ~9300 on this blade: its noise estimate would read
#: the blade's curvature, ``reconstruction.scan_density``).
SCAN_POINTS = 12000


def tiny_case(
    root: Path,
    source: Path,
    subcommands: tuple[str, ...] = ("repair",),
    *,
    scan_points: int | None = SCAN_POINTS,
) -> Path:
    """A copy of the session's tiny paper case (``source``, conftest's ``tiny_case_dir``).

    The case is written once per session by blade_cam (shared with the engine's tests); each
    FreeCAD module gets its own copy in ``root/case``, its scan thinned to ``scan_points``
    (a seeded random subset; None keeps all). Skips the test when the CLI lacks any of
    ``subcommands``.
    """
    for sub in subcommands:
        if not cli_has(sub):
            pytest.skip(f"blade-cam {sub} not available (engine CLI not installed or incomplete)")
    case = root / "case"
    shutil.copytree(source, case)
    if scan_points is not None:
        import numpy as np
        import trimesh

        points = np.asarray(trimesh.load(case / "scan.ply", process=False).vertices)
        if len(points) > scan_points:
            keep = np.random.default_rng(0).choice(len(points), scan_points, replace=False)
            trimesh.PointCloud(points[np.sort(keep)]).export(case / "scan.ply")
    return case


def rs274(path: Path) -> subprocess.CompletedProcess:
    """LinuxCNC's stand-alone interpreter on a G-code file (skip when not installed)."""
    exe = require("rs274")
    return subprocess.run(
        [exe, "-g", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        stdin=subprocess.DEVNULL,
    )
