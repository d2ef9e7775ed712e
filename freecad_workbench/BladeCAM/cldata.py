"""APT CLDATA (``repair.cl``) to FreeCAD Path commands.

Pure Python (no FreeCAD, no numpy) so that it runs in FreeCAD's own interpreter and in the
project's test environment alike. :func:`parse_cldata` reads the statements blade_cam's
CLDATA post writes (``GOTO/x,y,z,i,j,k``, ``RAPID``, ``FEDRAT/f,MMPM``, ``CUTTER/d,r``,
``LOADTL``, ``SPINDL``, ``COOLNT``, ``PARTNO``, ``UNITS``, ``MULTAX``, ``FINI``, ``$$``
comments and ``$`` continuations); :func:`to_commands` turns the moves into
``(name, parameters)`` pairs in FreeCAD's conventions (lengths in mm, feeds in **mm/s**), and
:func:`to_path` builds the ``Path.Path`` from them.

Tool orientation: FreeCAD's Path has no tool-axis vector. With ``rotary="auto"`` a program
whose every axis is +Z becomes plain XYZ moves; otherwise each move also carries ``A`` and
``B``, the tool-axis tilt in the workpiece frame, defined by
``axis = Rx(A) Ry(B) (0, 0, 1) = (sin B, -sin A cos B, cos A cos B)`` (degrees). These are
an orientation for display and for a table-less A/B head, not the rotary positions of a
particular machine: machine kinematics belong to blade_cam's own post (``repair.ngc``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = [
    "ClDataError",
    "ClMove",
    "ClProgramText",
    "parse_cldata",
    "read_cldata",
    "tilt_angles_deg",
    "to_commands",
    "to_path",
]

#: Largest accepted deviation of ``|axis|`` from 1 in a GOTO.
_UNIT_AXIS_TOLERANCE = 1e-3
#: Axes within this angle (degrees) of +Z count as vertical for ``rotary="auto"``.
_VERTICAL_DEG = 1e-6
_INCH_MM = 25.4


class ClDataError(ValueError):
    """A CLDATA file has a malformed or unusable statement (message names file and line)."""


@dataclass(frozen=True)
class ClMove:
    """One cutter-location move.

    Parameters
    ----------
    kind : {"rapid", "feed"}
        Rapid traverse (``RAPID`` before the ``GOTO``, or ``FROM``) or feed move.
    tip : (3,) tuple of float
        Ball-end tip (mm).
    axis : (3,) tuple of float
        Unit tool axis, tip towards spindle; (0, 0, 1) when the GOTO has no i, j, k.
    feed_mm_per_min : float
        Feed in force for this move (mm/min); 0 before any ``FEDRAT``.
    line : int
        1-based line number of the statement in the file.
    """

    kind: str
    tip: tuple[float, float, float]
    axis: tuple[float, float, float]
    feed_mm_per_min: float
    line: int


@dataclass(frozen=True)
class ClProgramText:
    """Result of :func:`parse_cldata`: the moves and the set-up statements around them.

    Parameters
    ----------
    moves : list of ClMove
        Moves in file order.
    events : list of tuple
        ``(move_index, kind, value)`` for set-up statements, applied before move
        ``move_index``: ``("tool", n)``, ``("spindle", rpm)`` (0 = off), ``("coolant",
        "flood"|"mist"|"off")``, ``("comment", text)``.
    partno : str
        ``PARTNO`` text ("" if none).
    cutter : tuple of float
        ``CUTTER`` parameters (diameter, corner radius, ...) in mm, empty if none.
    ignored : list of tuple
        ``(line, statement)`` for statements that carry no motion and are not understood.
    """

    moves: list[ClMove]
    events: list[tuple[int, str, object]] = field(default_factory=list)
    partno: str = ""
    cutter: tuple[float, ...] = ()
    ignored: list[tuple[int, str]] = field(default_factory=list)


def _statements(text: str):
    """Yield ``(line_number, statement)`` with comments removed and continuations joined."""
    pending = ""
    start = 0
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("$$", 1)[0].strip()
        comment = raw.split("$$", 1)[1].strip() if "$$" in raw else ""
        if not pending:
            start = number
        if line.endswith("$"):
            pending += line[:-1]
            continue
        statement = (pending + line).strip()
        pending = ""
        if statement:
            yield start, statement
        elif comment:
            yield number, "$$" + comment
    if pending.strip():
        yield start, pending.strip()


def _numbers(args: list[str], *, source: str, number: int, statement: str) -> list[float]:
    try:
        values = [float(a) for a in args]
    except ValueError:
        raise ClDataError(f"{source}: line {number}: expected numbers in {statement!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise ClDataError(f"{source}: line {number}: non-finite number in {statement!r}")
    return values


def parse_cldata(text: str, *, source: str = "CLDATA") -> ClProgramText:
    """Parse APT CLDATA text.

    Parameters
    ----------
    text : str
        File contents.
    source : str
        Name used in error messages (usually the file name).

    Returns
    -------
    ClProgramText
        Moves and set-up events.

    Raises
    ------
    ClDataError
        A GOTO with other than 3 or 6 numbers, a non-unit tool axis, a non-positive feed,
        an unknown unit, or a file with no move.
    """
    moves: list[ClMove] = []
    events: list[tuple[int, str, object]] = []
    ignored: list[tuple[int, str]] = []
    partno = ""
    cutter: tuple[float, ...] = ()
    scale = 1.0
    feed = 0.0
    rapid_next = False
    for number, statement in _statements(text):
        if statement.startswith("$$"):
            events.append((len(moves), "comment", statement[2:].strip()))
            continue
        major, _, rest = statement.partition("/")
        major = major.strip().upper()
        args = [a.strip() for a in rest.split(",")] if rest.strip() else []
        if major == "PARTNO":
            partno = rest.strip() or statement[len("PARTNO") :].strip()
            continue
        if major in ("GOTO", "FROM"):
            values = _numbers(args, source=source, number=number, statement=statement)
            if len(values) not in (3, 6):
                raise ClDataError(
                    f"{source}: line {number}: expected GOTO/x,y,z or GOTO/x,y,z,i,j,k, "
                    f"got {len(values)} numbers in {statement!r}"
                )
            tip = (values[0] * scale, values[1] * scale, values[2] * scale)
            axis = (0.0, 0.0, 1.0)
            if len(values) == 6:
                norm = math.sqrt(values[3] ** 2 + values[4] ** 2 + values[5] ** 2)
                if abs(norm - 1.0) > _UNIT_AXIS_TOLERANCE:
                    raise ClDataError(
                        f"{source}: line {number}: tool axis i,j,k must be a unit vector, "
                        f"got length {norm:.6g} in {statement!r}"
                    )
                axis = (values[3] / norm, values[4] / norm, values[5] / norm)
            kind = "rapid" if (rapid_next or major == "FROM") else "feed"
            if kind == "feed" and feed <= 0.0:
                raise ClDataError(
                    f"{source}: line {number}: feed move before any FEDRAT in {statement!r}"
                )
            moves.append(ClMove(kind, tip, axis, feed, number))
            rapid_next = False
        elif major == "RAPID":
            rapid_next = True
        elif major == "FEDRAT":
            words = [a.upper() for a in args]
            units = ("MMPM", "IPM", "MMPR", "IPR")
            numeric = [a for a, w in zip(args, words, strict=True) if w not in units]
            values = _numbers(numeric, source=source, number=number, statement=statement)
            if len(values) != 1 or values[0] <= 0.0:
                raise ClDataError(
                    f"{source}: line {number}: expected FEDRAT/f,MMPM with f > 0, got {statement!r}"
                )
            if "MMPR" in words or "IPR" in words:
                raise ClDataError(
                    f"{source}: line {number}: feed per revolution is not supported "
                    f"({statement!r}); use MMPM"
                )
            feed = values[0] * (_INCH_MM if "IPM" in words else 1.0)
        elif major == "UNITS":
            unit = args[0].upper() if args else ""
            if unit in ("MM", "MILLIMETERS"):
                scale = 1.0
            elif unit in ("INCHES", "INCH", "IN"):
                scale = _INCH_MM
            else:
                raise ClDataError(
                    f"{source}: line {number}: unknown unit in {statement!r}, "
                    "expected UNITS/MM or UNITS/INCHES"
                )
        elif major == "CUTTER":
            cutter = tuple(
                v * scale for v in _numbers(args, source=source, number=number, statement=statement)
            )
        elif major == "LOADTL":
            values = _numbers(args[:1], source=source, number=number, statement=statement)
            if len(values) != 1 or values[0] < 0 or values[0] != int(values[0]):
                raise ClDataError(f"{source}: line {number}: expected LOADTL/n, got {statement!r}")
            events.append((len(moves), "tool", int(values[0])))
        elif major == "SPINDL":
            words = [a.upper() for a in args]
            if "OFF" in words:
                events.append((len(moves), "spindle", 0.0))
            else:
                keywords = ("RPM", "CLW", "CCLW", "ON")
                numeric = [a for a, w in zip(args, words, strict=True) if w not in keywords]
                values = _numbers(numeric, source=source, number=number, statement=statement)
                rpm = values[0] if values else 0.0
                events.append((len(moves), "spindle", -rpm if "CCLW" in words else rpm))
        elif major == "COOLNT":
            word = args[0].upper() if args else "ON"
            mode = {"ON": "flood", "FLOOD": "flood", "MIST": "mist", "OFF": "off"}.get(word)
            if mode is None:
                ignored.append((number, statement))
            else:
                events.append((len(moves), "coolant", mode))
        elif major in ("PPRINT", "INSERT"):
            events.append((len(moves), "comment", rest.strip()))
        elif major in ("FINI", "END"):
            break
        elif major in ("MULTAX", "TLAXIS", "MODE", "MACHIN", "CLPRNT", "NOPS", "OPSKIP"):
            continue
        else:
            ignored.append((number, statement))
    if not moves:
        raise ClDataError(f"{source}: no GOTO move found")
    return ClProgramText(moves, events, partno, cutter, ignored)


def read_cldata(path: str) -> ClProgramText:
    """Read and parse a CLDATA file (see :func:`parse_cldata`)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as handle:
            text = handle.read()
    except OSError as exc:
        raise ClDataError(f"{path}: cannot read CLDATA file ({exc.strerror})") from None
    return parse_cldata(text, source=str(path))


def tilt_angles_deg(axis: tuple[float, float, float]) -> tuple[float, float]:
    """Tilt angles (A, B) in degrees with ``axis = Rx(A) Ry(B) (0, 0, 1)``.

    Parameters
    ----------
    axis : (3,) tuple of float
        Unit tool axis.

    Returns
    -------
    tuple of float
        ``A = atan2(-j, k)``, ``B = asin(i)``.
    """
    i, j, k = axis
    b = math.asin(max(-1.0, min(1.0, i)))
    a = math.atan2(-j, k) if (abs(j) + abs(k)) > 0.0 else 0.0
    return math.degrees(a) + 0.0, math.degrees(b) + 0.0  # + 0.0 turns -0.0 into 0.0


def _comment(text: str) -> str:
    return "(" + text.replace("(", "[").replace(")", "]") + ")"


def to_commands(
    program: ClProgramText, *, rotary: str = "auto", tool_change: bool = True
) -> list[tuple[str, dict[str, float]]]:
    """Turn a parsed CLDATA program into Path command names and parameters.

    Parameters
    ----------
    program : ClProgramText
        Output of :func:`parse_cldata`.
    rotary : {"auto", "none", "ab"}
        ``"none"``: XYZ only (refused when an axis is not vertical); ``"ab"``: always add the
        tilt angles A, B (degrees, see module docstring); ``"auto"``: ``"none"`` when every
        axis is +Z, else ``"ab"``.
    tool_change : bool
        Emit ``M6 T<n>`` / ``M3``/``M4``/``M5 S`` / ``M7``/``M8``/``M9`` for LOADTL, SPINDL
        and COOLNT events.

    Returns
    -------
    list of (str, dict)
        ``("G0"|"G1", {"X","Y","Z"[, "A","B"][, "F"]})`` with F in **mm/s** (FreeCAD's
        convention; its posts print mm/min), comments as ``("(text)", {})``.

    Raises
    ------
    ValueError
        Unknown ``rotary`` or ``rotary="none"`` with a tilted axis.
    """
    if rotary not in ("auto", "none", "ab"):
        raise ValueError(f"rotary: expected 'auto', 'none' or 'ab', got {rotary!r}")
    cos_limit = math.cos(math.radians(_VERTICAL_DEG))
    tilted = [m for m in program.moves if m.axis[2] < cos_limit]
    if rotary == "none" and tilted:
        raise ValueError(
            f"rotary='none': move at line {tilted[0].line} has tool axis {tilted[0].axis}, "
            "not +Z; use rotary='ab' or blade_cam's machine post"
        )
    use_ab = rotary == "ab" or (rotary == "auto" and bool(tilted))
    commands: list[tuple[str, dict[str, float]]] = []
    if program.partno:
        commands.append((_comment(program.partno), {}))
    if program.cutter:
        values = ", ".join(f"{v:g}" for v in program.cutter)
        commands.append((_comment(f"CUTTER {values} mm"), {}))
    by_index: dict[int, list[tuple[str, object]]] = {}
    for index, kind, value in program.events:
        by_index.setdefault(index, []).append((kind, value))

    def emit_events(index: int) -> None:
        for kind, value in by_index.get(index, []):
            if kind == "comment":
                commands.append((_comment(str(value)), {}))
            elif not tool_change:
                continue
            elif kind == "tool":
                commands.append(("M6", {"T": float(value)}))
            elif kind == "spindle":
                rpm = float(value)
                if rpm == 0.0:
                    commands.append(("M5", {}))
                else:
                    commands.append(("M3" if rpm > 0 else "M4", {"S": abs(rpm)}))
            elif kind == "coolant":
                commands.append(({"flood": "M8", "mist": "M7", "off": "M9"}[value], {}))

    for index, move in enumerate(program.moves):
        emit_events(index)
        params = {"X": move.tip[0], "Y": move.tip[1], "Z": move.tip[2]}
        if use_ab:
            params["A"], params["B"] = tilt_angles_deg(move.axis)
        if move.kind == "rapid":
            commands.append(("G0", params))
        else:
            params["F"] = move.feed_mm_per_min / 60.0
            commands.append(("G1", params))
    emit_events(len(program.moves))
    return commands


def to_path(commands):
    """Build a ``Path.Path`` from :func:`to_commands` output (needs FreeCAD's ``Path``)."""
    import Path  # FreeCAD module, only available inside FreeCAD

    return Path.Path([Path.Command(name, dict(params)) for name, params in commands])
