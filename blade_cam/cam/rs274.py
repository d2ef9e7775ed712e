"""Run LinuxCNC's standalone G-code interpreter (``rs274 -g``) and parse what it prints.

``rs274`` (Debian package ``linuxcnc-uspace``) reads a G-code file and prints the canonical
machining calls it would make, one per line, e.g.
``   18 N..... STRAIGHT_TRAVERSE(1.0000, 2.0000, 3.0000, 10.0000, 0.0000, 20.0000)``.
Positions are in the program's coordinates (work offsets applied, the tool length offset
not), X Y Z A B C with 4 decimals. It needs a tool table for every ``T`` word: unless one
is given, a zero-length table is written for the tools the file uses. Exit status 1 and an
error text on bad G-code. Without ``-g`` it waits for a menu choice, so stdin is
``/dev/null``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from blade_cam.errors import BladeCamError, BladeCamInputError

__all__ = [
    "Rs274Check",
    "Rs274Error",
    "Rs274Result",
    "check_readback",
    "check_rs274",
    "find_rs274",
    "rs274_readable",
    "run_rs274",
    "verify_posted",
]

_CANDIDATES = ("/usr/bin/rs274", "/usr/lib/linuxcnc/rs274", "/usr/local/bin/rs274")
_CANON = re.compile(r"^\s*(\d+)\s+(N\S*)\s+([A-Z_0-9]+)\((.*)\)\s*$")
_TOOL = re.compile(r"T\s*(\d+)", re.IGNORECASE)
_COMMENT = re.compile(r"\([^)]*\)|;.*$")


class Rs274Error(BladeCamError, RuntimeError):
    """rs274 is not installed or could not be run."""


@dataclass(frozen=True, eq=False)
class Rs274Result:
    """What rs274 made of a G-code file.

    Parameters
    ----------
    canonical : list of str
        The canonical calls, ``NAME(args)``, in order.
    moves : (q, 6) float
        End point (X, Y, Z, A, B, C) of every ``STRAIGHT_TRAVERSE`` / ``STRAIGHT_FEED``.
    rapid : (q,) bool
        Whether each move is a traverse.
    line_numbers : list of str
        ``N`` word of each move (``"N....."`` when the file has none).
    returncode : int
        Exit status of rs274 (0 = the whole file was interpreted).
    stderr : str
        Error text rs274 printed.
    """

    canonical: list[str]
    moves: np.ndarray
    rapid: np.ndarray
    line_numbers: list[str]
    returncode: int
    stderr: str

    @property
    def ok(self) -> bool:
        """True when rs274 exited with status 0."""
        return self.returncode == 0


def find_rs274() -> str | None:
    """Path of the rs274 executable, or None when LinuxCNC is not installed."""
    found = shutil.which("rs274")
    if found:
        return found
    for cand in _CANDIDATES:
        if os.access(cand, os.X_OK):
            return cand
    return None


def _tools_used(text: str) -> list[int]:
    tools: set[int] = set()
    for line in text.splitlines():
        code = _COMMENT.sub("", line)
        tools.update(int(m.group(1)) for m in _TOOL.finditer(code))
    return sorted(tools)


def run_rs274(path, *, tool_table=None, ini_file=None, timeout_s: float = 300.0) -> Rs274Result:
    """Interpret a G-code file with ``rs274 -g`` and collect its canonical moves.

    Parameters
    ----------
    path : str or Path
        G-code file (``.ngc``).
    tool_table : str or Path, optional
        LinuxCNC tool table; default a zero-length table for the ``T`` words in the file.
    ini_file : str or Path, optional
        LinuxCNC ``.ini`` file (``-i``); not needed for plain G-code.
    timeout_s : float
        Longest run time allowed.

    Returns
    -------
    Rs274Result
        Read ``returncode`` / ``ok``: a non-zero status means rs274 refused the file.

    Raises
    ------
    Rs274Error
        rs274 is not installed or timed out.
    BladeCamInputError
        The file does not exist.
    """
    exe = find_rs274()
    if exe is None:
        raise Rs274Error(
            "rs274 (LinuxCNC's G-code interpreter) is not installed; install the Debian "
            "package linuxcnc-uspace"
        )
    path = Path(path)
    if not path.is_file():
        raise BladeCamInputError(f"{path}: G-code file not found")
    path = path.resolve()  # rs274 runs in a scratch folder
    with tempfile.TemporaryDirectory(prefix="blade_cam_rs274_") as tmp:
        cmd = [exe]
        if tool_table is None:
            table = Path(tmp) / "tool.tbl"
            text = path.read_text(encoding="utf-8", errors="replace")
            table.write_text(
                "".join(f"T{t} P{t} Z0 D1 ;blade_cam\n" for t in _tools_used(text)) or "\n",
                encoding="ascii",
            )
            tool_table = table
        cmd += ["-t", str(tool_table)]
        if ini_file is not None:
            cmd += ["-i", str(ini_file)]
        cmd += ["-g", str(path)]
        try:
            proc = subprocess.run(
                cmd,
                stdin=subprocess.DEVNULL,
                capture_output=True,
                text=True,
                timeout=timeout_s,
                cwd=tmp,
                check=False,
            )
        except subprocess.TimeoutExpired:
            raise Rs274Error(f"{path}: rs274 did not finish within {timeout_s} s") from None
    canonical: list[str] = []
    moves: list[list[float]] = []
    rapid: list[bool] = []
    nums: list[str] = []
    for line in proc.stdout.splitlines():
        m = _CANON.match(line)
        if not m:
            continue
        name, args = m.group(3), m.group(4)
        canonical.append(f"{name}({args})")
        if name in ("STRAIGHT_TRAVERSE", "STRAIGHT_FEED"):
            vals = [float(v) for v in args.split(",")]
            moves.append(vals[:6])
            rapid.append(name == "STRAIGHT_TRAVERSE")
            nums.append(m.group(2))
    return Rs274Result(
        canonical=canonical,
        moves=np.asarray(moves, dtype=np.float64).reshape(-1, 6),
        rapid=np.asarray(rapid, dtype=bool),
        line_numbers=nums,
        returncode=int(proc.returncode),
        stderr=(proc.stderr or "").strip(),
    )


@dataclass(frozen=True)
class Rs274Check:
    """Comparison of rs274's canonical moves with the intended cutter locations.

    Parameters
    ----------
    ok : bool
        rs274 exited 0, the move counts agree, the rapid/feed kinds agree and every cutter
        location is within ``tolerance_mm`` (and the axes within ``tolerance_mm`` / 100 mm
        of tool length, i.e. 1e-5 rad for 1 µm).
    returncode : int
    n_moves : int
        Canonical moves rs274 produced.
    n_expected : int
        Motion lines the post wrote.
    max_tip_error_mm : float
        Largest distance between a rebuilt and an intended tip (workpiece frame).
    max_axis_error_rad : float
        Largest angle between a rebuilt and an intended tool axis.
    tolerance_mm : float
    message : str
        Why the check failed (empty when ``ok``).
    """

    ok: bool
    returncode: int
    n_moves: int
    n_expected: int
    max_tip_error_mm: float
    max_axis_error_rad: float
    tolerance_mm: float
    message: str = ""

    def to_dict(self) -> dict:
        """Plain dict for reports."""
        return dict(self.__dict__)


def check_rs274(result: Rs274Result, posted, program, *, tolerance_mm: float | None = None):
    """Rebuild the cutter locations from rs274's joint values and compare with the program.

    Programs rs274 cannot read (:func:`rs274_readable` false: Fanuc ``G43.4``, Siemens,
    Heidenhain) are checked by :func:`check_readback` instead.

    Parameters
    ----------
    result : Rs274Result
        :func:`run_rs274` of the posted file.
    posted : blade_cam.cam.posts.gcode.PostedProgram
        What the post wrote (joint values and the line of every program move).
    program : ClProgram
        The program that was posted (workpiece frame).
    tolerance_mm : float, optional
        Default :data:`blade_cam.tolerances.POST.rs274_match_mm` (1 µm).

    Returns
    -------
    Rs274Check
    """
    from blade_cam.tolerances import POST

    if not rs274_readable(posted.machine):
        # rs274 cannot read G43.4 / TRAORI / Klartext: check the program's own lines.
        return check_readback(posted.text, posted, program, tolerance_mm=tolerance_mm)
    tol = POST.rs274_match_mm if tolerance_mm is None else float(tolerance_mm)
    machine = posted.machine
    n_exp = int(posted.joints.shape[0])
    n_got = int(result.moves.shape[0])

    def fail(msg: str, tip_err=float("nan"), ax_err=float("nan")) -> Rs274Check:
        return Rs274Check(False, result.returncode, n_got, n_exp, tip_err, ax_err, tol, msg)

    if result.returncode != 0:
        return fail(f"rs274 exited with status {result.returncode}: {result.stderr[-300:]}")
    if n_got != n_exp:
        return fail(f"rs274 produced {n_got} moves, the post wrote {n_exp} motion lines")
    if not np.array_equal(result.rapid, posted.rapid):
        i = int(np.flatnonzero(result.rapid != posted.rapid)[0])
        return fail(f"motion line {i}: rapid/feed kind differs")
    J = result.moves[posted.move_line][:, machine.rs274_columns]
    return _compare(J, posted, program, tol, result.returncode, n_got, n_exp)


def _compare(J, posted, program, tol, returncode, n_got, n_exp) -> Rs274Check:
    """Cutter locations rebuilt from the printed words ``J`` of each program move."""
    from blade_cam.cam.kinematics import forward

    machine = posted.machine
    if machine.is_tcp:
        # Tool-centre-point words: X Y Z are the tip in the table frame; the axis follows
        # from the rotary angles (or is the printed I J K).
        if J.shape[1] == 6:
            tip_m, axis_m = J[:, :3], J[:, 3:6]
        else:
            tip_m = J[:, :3]
            zero = np.zeros((len(J), 3))
            _, axis_m = forward(machine, np.column_stack([zero, J[:, 3:5]]))
    else:
        tip_m, axis_m = forward(machine, J)
    T = posted.setup.workpiece_to_machine
    R, t = T[:3, :3], T[:3, 3]
    tip = (tip_m - t) @ R  # back to the workpiece frame
    axis = axis_m @ R
    tip_err = float(np.linalg.norm(tip - program.tip, axis=1).max()) if len(tip) else 0.0
    # Angle by atan2(|a x b|, a . b): exact near 0 even for printed, not quite unit, axes.
    sin_ang = np.linalg.norm(np.cross(axis, program.axis), axis=1)
    cos_ang = np.einsum("ij,ij->i", axis, program.axis)
    ax_err = float(np.arctan2(sin_ang, cos_ang).max()) if len(axis) else 0.0
    ax_tol = tol / 100.0
    if tip_err > tol or ax_err > ax_tol:
        return Rs274Check(
            False,
            returncode,
            n_got,
            n_exp,
            tip_err,
            ax_err,
            tol,
            f"largest tip error {tip_err:.3g} mm (tolerance {tol}), largest axis error "
            f"{ax_err:.3g} rad (tolerance {ax_tol})",
        )
    return Rs274Check(True, returncode, n_got, n_exp, tip_err, ax_err, tol)


def rs274_readable(machine) -> bool:
    """Whether LinuxCNC's rs274 reads this machine's programs (LinuxCNC, or Fanuc joint)."""
    from blade_cam.cam.machines import GcodeDialect

    return machine.dialect == GcodeDialect.LINUXCNC or (
        machine.dialect == GcodeDialect.FANUC and not machine.is_tcp
    )


def check_readback(text: str, posted, program, *, tolerance_mm: float | None = None):
    """Compare a program's printed motion lines with the cutter locations, without rs274.

    For the dialects rs274 cannot read (Fanuc ``G43.4``/``G43.5``, Siemens ``TRAORI``,
    Heidenhain Klartext): :func:`blade_cam.cam.posts.readback.read_motion` reads the lines
    under tool-centre-point control, which must be the post's motion lines, in order.

    Returns
    -------
    Rs274Check
        ``returncode`` 0; the same fields as :func:`check_rs274`.
    """
    from blade_cam.cam.posts.readback import read_motion
    from blade_cam.tolerances import POST

    tol = POST.rs274_match_mm if tolerance_mm is None else float(tolerance_mm)
    machine = posted.machine
    rb = read_motion(text, machine.dialect)
    from blade_cam.cam.machines import GcodeDialect

    # LinuxCNC's TCP comes from the configuration: every line is under it.
    by_mode = machine.is_tcp and machine.dialect != GcodeDialect.LINUXCNC
    sel = rb.tcp if by_mode else np.ones(len(rb.rapid), dtype=bool)
    n_got, n_exp = int(sel.sum()), int(posted.joints.shape[0])
    nan = float("nan")
    if n_got != n_exp:
        msg = f"{n_got} motion lines read back, the post wrote {n_exp}"
        return Rs274Check(False, 0, n_got, n_exp, nan, nan, tol, msg)
    if not np.array_equal(rb.rapid[sel], posted.rapid):
        i = int(np.flatnonzero(rb.rapid[sel] != posted.rapid)[0])
        return Rs274Check(False, 0, n_got, n_exp, nan, nan, tol, f"motion line {i}: kind differs")
    vector = posted.programmed.shape[1] == 6
    letters = "XYZIJK" if vector else "".join(machine.axis_names)
    J = rb.columns(letters)[sel][posted.move_line]
    return _compare(J, posted, program, tol, 0, n_got, n_exp)


def verify_posted(path, posted, program) -> Rs274Check:
    """rs274 when it reads the dialect (:func:`rs274_readable`), else :func:`check_readback`."""
    if rs274_readable(posted.machine):
        return check_rs274(run_rs274(path), posted, program)
    return check_readback(Path(path).read_text(encoding="utf-8"), posted, program)
