"""Cutter-location programs as FreeCAD Path commands (pure Python, no FreeCAD import).

The workbench parses no CLDATA: ``blade-cam convert cldata FILE -o FILE.npz`` reads a
program with blade_cam's one CLDATA reader (:mod:`blade_cam.cam.import_paths`) and writes
its arrays; :func:`load_program` reads that NPZ (``numpy.load``, no pickles) and
:func:`to_commands` turns it into Path commands for FreeCAD's posts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "ROTARY",
    "axis_segments",
    "ProgramArrays",
    "RotaryRefused",
    "load_program",
    "tilt_angles_deg",
    "tilted_moves",
    "to_commands",
    "to_path",
]

#: Tool-axis modes of a Path object (property ``Rotary``).
ROTARY = ("auto", "none", "ab")
#: An axis within this angle of +Z counts as vertical (XYZ moves only).
VERTICAL_TOLERANCE_DEG = 1e-3
_RAPID, _FEED = 0, 1


class RotaryRefused(ValueError):
    """``rotary="none"`` asked for a program whose tool axis is not always +Z."""


@dataclass(frozen=True)
class ProgramArrays:
    """A program as written by ``blade-cam convert cldata``.

    Parameters
    ----------
    tip, axis : (k, 3) float
        Ball-end tip (mm) and unit tool axis (tip towards spindle) of each move.
    motion : (k,) int
        0 rapid, 1 feed.
    feed_mm_per_min : (k,) float
    diameter_mm, spindle_rpm : float
        The cutter's ball diameter and spindle speed (< 0: counter-clockwise).
    tool_number : int
    name : str
    """

    tip: np.ndarray
    axis: np.ndarray
    motion: np.ndarray
    feed_mm_per_min: np.ndarray
    diameter_mm: float
    spindle_rpm: float
    tool_number: int
    name: str = ""

    @property
    def moves(self) -> int:
        """Number of moves."""
        return int(self.tip.shape[0])

    @property
    def first_feed(self) -> float:
        """Feed of the first feed move (mm/min), 0 without one."""
        feeds = self.feed_mm_per_min[self.motion == _FEED]
        return float(feeds[0]) if feeds.size else 0.0


def load_program(path: str) -> ProgramArrays:
    """Read the NPZ of ``blade-cam convert cldata``.

    Raises
    ------
    ValueError
        A file that is not such an NPZ (message names the file and the missing array).
    """
    with np.load(path, allow_pickle=False) as data:
        missing = [k for k in ("tip", "axis", "motion", "feed_mm_per_min", "tool") if k not in data]
        if missing:
            raise ValueError(f"{path}: not a 'blade-cam convert cldata' file (no {missing[0]})")
        tool = np.asarray(data["tool"], dtype=float)
        return ProgramArrays(
            tip=np.asarray(data["tip"], dtype=float).reshape(-1, 3),
            axis=np.asarray(data["axis"], dtype=float).reshape(-1, 3),
            motion=np.asarray(data["motion"], dtype=int).reshape(-1),
            feed_mm_per_min=np.asarray(data["feed_mm_per_min"], dtype=float).reshape(-1),
            diameter_mm=float(tool[0]),
            spindle_rpm=float(tool[1]),
            tool_number=int(tool[2]),
            name=str(data["name"]) if "name" in data else "",
        )


def tilt_angles_deg(axis) -> tuple[float, float]:
    """Tilt angles (A, B) in degrees with ``axis = Rx(A) Ry(B) (0, 0, 1)``.

    ``A = atan2(-j, k)``, ``B = asin(i)``: an orientation in the part frame, not the rotary
    positions of a machine.
    """
    i, j, k = (float(v) for v in axis)
    b = math.asin(max(-1.0, min(1.0, i)))
    a = math.atan2(-j, k) if (abs(j) + abs(k)) > 0.0 else 0.0
    return math.degrees(a) + 0.0, math.degrees(b) + 0.0  # + 0.0 turns -0.0 into 0.0


def tilted_moves(program: ProgramArrays) -> np.ndarray:
    """Indices of the moves whose tool axis is not +Z (within the vertical tolerance)."""
    cos_limit = math.cos(math.radians(VERTICAL_TOLERANCE_DEG))
    return np.flatnonzero(program.axis[:, 2] < cos_limit)


def _comment(text: str) -> str:
    return "(" + text.replace("(", "[").replace(")", "]") + ")"


def to_commands(
    program: ProgramArrays,
    *,
    rotary: str = "auto",
    tool_change: bool = True,
    safe_z: float | None = None,
) -> list[tuple[str, dict[str, float]]]:
    """Path command names and parameters for a program.

    Parameters
    ----------
    program : ProgramArrays
    rotary : {"auto", "none", "ab"}
        ``"auto"``: the tips, XYZ only, whatever the tool axis (the Path previews the
        cutter locations in the part frame; the caller draws the axis and must not hand a
        tilted program to a 3-axis post); ``"none"``: XYZ only, refused when an axis is
        not vertical; ``"ab"``: also the tilt angles A, B (degrees,
        :func:`tilt_angles_deg`) on every move, for a post that reads them as tilts (FreeCAD
        draws them as rotary positions).
    tool_change : bool
        Start with ``M6 T<n>`` and the spindle (when no ToolController does it).
    safe_z : float, optional
        Start with a rapid to this height (then over the first point) before any move, as
        FreeCAD's operations do from the Job's clearance height.

    Returns
    -------
    list of (str, dict)
        F in **mm/s** (FreeCAD's convention; its posts print mm/min).

    Raises
    ------
    RotaryRefused
        ``rotary="none"`` with a tilted tool axis.
    ValueError
        Unknown ``rotary``.
    """
    if rotary not in ROTARY:
        raise ValueError(f"rotary: expected one of {ROTARY}, got {rotary!r}")
    tilted = tilted_moves(program)
    if rotary == "none" and tilted.size:
        first = int(tilted[0])
        raise RotaryRefused(
            f"Rotary 'none': move {first + 1} has tool axis "
            f"({', '.join(f'{v:.3f}' for v in program.axis[first])}), not +Z; keep 'auto' or "
            "'ab', or use the engine's G-code for the machine"
        )
    use_ab = rotary == "ab"
    commands: list[tuple[str, dict[str, float]]] = []
    if program.name:
        commands.append((_comment(program.name), {}))
    commands.append((_comment(f"ball-end mill D{program.diameter_mm:g} mm"), {}))
    if tool_change:
        commands.append(("M6", {"T": float(program.tool_number)}))
        rpm = program.spindle_rpm
        if rpm:
            commands.append(("M3" if rpm > 0 else "M4", {"S": abs(rpm)}))
    if safe_z is not None and program.moves:
        x, y, z = (float(v) for v in program.tip[0])
        commands.append(("G0", {"Z": max(float(safe_z), z)}))
        commands.append(("G0", {"X": x, "Y": y}))
    for index in range(program.moves):
        x, y, z = (float(v) for v in program.tip[index])
        params = {"X": x, "Y": y, "Z": z}
        if use_ab:
            params["A"], params["B"] = tilt_angles_deg(program.axis[index])
        if program.motion[index] == _RAPID:
            commands.append(("G0", params))
        else:
            params["F"] = float(program.feed_mm_per_min[index]) / 60.0
            commands.append(("G1", params))
    return commands


def to_path(commands):
    """A ``Path.Path`` from :func:`to_commands` output (needs FreeCAD's ``Path``)."""
    import Path  # FreeCAD module, only available inside FreeCAD

    return Path.Path([Path.Command(name, dict(params)) for name, params in commands])


def axis_segments(program: ProgramArrays, *, length_mm: float, most: int) -> np.ndarray:
    """Tool-axis segments to draw: tip to ``tip + length * axis`` on spread feed moves.

    Returns
    -------
    (s, 2, 3) float
        At most ``most`` segments, on evenly spaced feed moves (all of them when fewer).
    """
    feeds = np.flatnonzero(program.motion == _FEED)
    if feeds.size == 0 or most <= 0:
        return np.zeros((0, 2, 3))
    step = max(1, int(np.ceil(feeds.size / most)))
    pick = feeds[::step]
    tips = program.tip[pick]
    return np.stack([tips, tips + length_mm * program.axis[pick]], axis=1)
