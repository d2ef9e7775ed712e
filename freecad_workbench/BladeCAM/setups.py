"""Set-ups of a repair program: what the engine wrote for each one, and how to show it.

On a 3-axis machine ``blade-cam repair`` machines the blade in two set-ups (set-up 2: the
part turned 180 deg about its span axis) and writes ``repair_setup<N>.ngc`` / ``.cl`` for
each, the CLDATA in that set-up's machine frame, plus ``repair.cl`` with every set-up in the
scan frame and no ``repair.ngc``. The transform of each set-up (scan frame to its machine
frame, ``x' = R x + t``) is in ``simulation.json`` under ``setups`` and in the header
comments of its files.

Pure Python (no FreeCAD, no numpy), like :mod:`BladeCAM.cldata`. Transforms are 4 x 4
row-major tuples of tuples.
"""

from __future__ import annotations

import glob
import math
import os
import re
from dataclasses import dataclass

__all__ = [
    "SetupInfo",
    "describe",
    "header_transform",
    "invert_rigid",
    "read_setups",
    "relative_turn",
    "summary_line",
]

Matrix = tuple[tuple[float, float, float, float], ...]

#: Rotation angles below this (degrees) count as no turn.
_NO_TURN_DEG = 1e-6
#: An axis within this of a machine axis is named after it ("machine X").
_AXIS_NAME_TOLERANCE = 1e-6
_HEADER_MARK = "rows R | t"
_ROW = re.compile(r"^\s*(\S+)\s+(\S+)\s+(\S+)\s*\|\s*(\S+)\s*$")
_SETUP_FILE = re.compile(r"repair_setup(\d+)\.cl$")


@dataclass(frozen=True)
class SetupInfo:
    """One set-up of an engine repair run.

    Parameters
    ----------
    number : int
        Set-up number (1-based, machining order; a set-up with nothing to cut is left out).
    label : str
        The engine's words for it ("part turned 180 deg about the span axis (machine X)").
    scan_to_machine : 4 x 4 tuple of float
        Scan frame to this set-up's machine frame, ``x' = R x + t``.
    cldata : str
        Its CLDATA file (machine frame of the set-up).
    gcode : str
        Its G-code file ("" when the engine wrote none).
    n_moves : int
        Moves of its program (from the report; -1 when unknown).
    """

    number: int
    label: str
    scan_to_machine: Matrix
    cldata: str
    gcode: str
    n_moves: int = -1


def _matrix(rows) -> Matrix | None:
    """A finite 4 x 4 matrix as tuples, or None when ``rows`` is not one."""
    try:
        out = tuple(tuple(float(v) for v in row) for row in rows)
    except (TypeError, ValueError):
        return None
    if len(out) != 4 or any(len(r) != 4 for r in out):
        return None
    if not all(math.isfinite(v) for r in out for v in r):
        return None
    return out


def header_transform(text: str) -> Matrix | None:
    """The set-up transform written in a set-up file's header comments.

    The engine writes ``scan frame to this set-up's machine frame x' = R x + t, rows R | t:``
    followed by three ``r1 r2 r3 | t`` rows, as CLDATA ``$$`` or G-code ``( )`` comments.

    Parameters
    ----------
    text : str
        File contents (only the lines before the first move are needed).

    Returns
    -------
    4 x 4 tuple of float or None
        None when the header has no complete transform.
    """
    lines = text.splitlines()
    for index, line in enumerate(lines):
        if _HEADER_MARK not in line:
            continue
        rows = []
        for raw in lines[index + 1 : index + 4]:
            body = raw.strip().removeprefix("$$").strip().removeprefix("(").removesuffix(")")
            match = _ROW.match(body)
            if match is None:
                return None
            rows.append([*match.groups()])
        if len(rows) != 3:
            return None
        return _matrix([*rows, (0.0, 0.0, 0.0, 1.0)])
    return None


def invert_rigid(T: Matrix) -> Matrix:
    """Inverse of a rigid transform: ``(R, t) -> (R^T, -R^T t)``.

    Parameters
    ----------
    T : 4 x 4 tuple of float

    Returns
    -------
    4 x 4 tuple of float
    """
    R = [[T[i][j] for j in range(3)] for i in range(3)]
    t = [T[i][3] for i in range(3)]
    rows = []
    for i in range(3):
        rt = [R[j][i] for j in range(3)]
        rows.append((*rt, -sum(rt[j] * t[j] for j in range(3))))
    return (*rows, (0.0, 0.0, 0.0, 1.0))


def relative_turn(first: Matrix, other: Matrix) -> tuple[float, tuple[float, float, float]]:
    """How the part is turned in ``other`` compared with ``first``, in machine axes.

    A point at ``x1`` in set-up ``first``'s machine frame sits at
    ``x2 = R2 R1^T (x1 - t1) + t2`` in ``other``'s; this is the angle and unit axis of the
    rotation ``R2 R1^T``.

    Parameters
    ----------
    first, other : 4 x 4 tuple of float
        Scan frame to machine frame of the two set-ups.

    Returns
    -------
    angle_deg : float
        In [0, 180].
    axis : (3,) tuple of float
        Unit axis (machine frame); (0, 0, 1) when there is no turn.
    """
    R = [[sum(other[i][k] * first[j][k] for k in range(3)) for j in range(3)] for i in range(3)]
    skew = (R[2][1] - R[1][2], R[0][2] - R[2][0], R[1][0] - R[0][1])
    norm = math.sqrt(sum(v * v for v in skew))  # 2 sin(angle)
    # atan2 keeps full precision at 0 and 180 deg, where acos of the trace does not.
    angle = math.degrees(math.atan2(norm / 2.0, (R[0][0] + R[1][1] + R[2][2] - 1.0) / 2.0))
    if angle < _NO_TURN_DEG:
        return 0.0, (0.0, 0.0, 1.0)
    if norm > 1e-6:
        axis = tuple(v / norm for v in skew)
    else:  # about 180 deg: the axis is the largest column of (R + I) / 2
        cols = [[(R[i][j] + (1.0 if i == j else 0.0)) / 2.0 for i in range(3)] for j in range(3)]
        col = max(cols, key=lambda c: sum(v * v for v in c))
        n = math.sqrt(sum(v * v for v in col))
        axis = tuple(v / n for v in col)
        big = max(range(3), key=lambda i: abs(axis[i]))
        if axis[big] < 0.0:  # a half turn has no sign: name the positive axis
            axis = tuple(-v for v in axis)
    return angle, (axis[0] + 0.0, axis[1] + 0.0, axis[2] + 0.0)


def _axis_words(axis: tuple[float, float, float]) -> str:
    for i, name in enumerate("XYZ"):
        if abs(abs(axis[i]) - 1.0) <= _AXIS_NAME_TOLERANCE:
            return f"machine {'-' if axis[i] < 0 else ''}{name}"
    return "axis (" + ", ".join(f"{v:.3f}" for v in axis) + ")"


def describe(info: SetupInfo, first: SetupInfo | None = None) -> str:
    """The set-up in words: ``"set-up 2: part turned 180 deg about the span axis ..."``.

    The engine's label when there is one, else the turn relative to ``first``
    (:func:`relative_turn`).

    Parameters
    ----------
    info : SetupInfo
    first : SetupInfo, optional
        The set-up to compare with (usually set-up 1).

    Returns
    -------
    str
    """
    words = info.label.strip()
    if not words and first is not None and first.number != info.number:
        angle, axis = relative_turn(first.scan_to_machine, info.scan_to_machine)
        if angle >= _NO_TURN_DEG:
            words = (
                f"part turned {angle:.0f} deg about {_axis_words(axis)} from set-up {first.number}"
            )
        else:
            words = f"as set-up {first.number}"
    return f"set-up {info.number}: {words or 'part as placed'}"


def summary_line(info: SetupInfo, first: SetupInfo | None = None, *, moves: int = -1) -> str:
    """One line for the Report view / task panel: words, files and move count.

    Parameters
    ----------
    info : SetupInfo
    first : SetupInfo, optional
        See :func:`describe`.
    moves : int
        Move count to print (default ``info.n_moves``).

    Returns
    -------
    str
    """
    count = info.n_moves if moves < 0 else moves
    files = ", ".join(os.path.basename(f) for f in (info.gcode, info.cldata) if f)
    return describe(info, first) + f" -- {files}" + (f", {count} moves" if count >= 0 else "")


def _local(path: str, folder: str) -> str:
    """The file name of ``path`` in ``folder`` when there (a moved folder), else ``path``."""
    candidate = os.path.join(folder, os.path.basename(path)) if path else ""
    if candidate and os.path.isfile(candidate):
        return candidate
    return path if path and os.path.isfile(path) else ""


def _file_transform(path: str) -> Matrix | None:
    try:
        with open(path, encoding="utf-8", errors="replace") as handle:
            head = "".join(next(handle, "") for _ in range(40))
    except OSError:
        return None
    return header_transform(head)


def _from_entries(entries: list, folder: str) -> list[SetupInfo]:
    out = []
    for entry in entries:
        if not isinstance(entry, dict):
            continue
        files = entry.get("files") or {}
        cl = _local(str(files.get("cldata") or ""), folder)
        if not cl or os.path.basename(cl) == "repair.cl":
            return []  # one program for the whole part: no set-ups to show
        T = _matrix(entry.get("scan_to_machine") or ()) or _file_transform(cl)
        if T is None:
            continue
        out.append(
            SetupInfo(
                number=int(entry.get("number", len(out) + 1)),
                label=str(entry.get("label") or ""),
                scan_to_machine=T,
                cldata=cl,
                gcode=_local(str(files.get("gcode") or ""), folder),
                n_moves=int(entry.get("n_moves", -1)),
            )
        )
    return out


def read_setups(report: dict, folder: str) -> list[SetupInfo]:
    """The set-ups of a repair run, from its ``simulation.json`` and files.

    Parameters
    ----------
    report : dict
        Contents of ``simulation.json`` ({} when absent).
    folder : str
        The run's output folder.

    Returns
    -------
    list of SetupInfo
        By set-up number; empty when the run wrote one program (4/5-axis machines).
        Without a report's ``setups`` the ``repair_setup<N>.cl`` files named in its
        ``files`` (or, with no report at all, found in ``folder``) are used with the
        transform of their header comments.
    """
    entries = report.get("setups") if isinstance(report, dict) else None
    if isinstance(entries, list) and entries:
        return sorted(_from_entries(entries, folder), key=lambda s: s.number)
    named = report.get("files") if isinstance(report, dict) else None
    if isinstance(named, dict):
        cls = [str(v) for k, v in named.items() if str(k).startswith("cldata_setup")]
    elif not report:
        cls = glob.glob(os.path.join(folder, "repair_setup*.cl"))
    else:
        cls = []
    out = []
    for path in cls:
        cl = _local(path, folder)
        match = _SETUP_FILE.search(os.path.basename(cl)) if cl else None
        T = _file_transform(cl) if match else None
        if T is None:
            continue
        gcode = _local(cl[:-3] + ".ngc", folder)
        out.append(SetupInfo(int(match.group(1)), "", T, cl, gcode))
    return sorted(out, key=lambda s: s.number)
