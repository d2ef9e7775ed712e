"""Read the motion lines of a posted program back (every dialect blade_cam writes).

A small, independent reader of what the posts print — ISO G-code (LinuxCNC, Fanuc,
Siemens) and Heidenhain Klartext ``L`` blocks — to check programs that ``rs274`` cannot
read (``G43.4``, ``TRAORI``, ``FUNCTION TCPM``): it keeps the modal axis words, knows
rapid from feed, and whether tool-centre-point control is on at each line.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from blade_cam.cam.machines import GcodeDialect
from blade_cam.errors import BladeCamInputError

__all__ = ["MotionReadback", "read_motion"]

_LETTERS = "XYZABCIJK"
_WORD = re.compile(r"([A-Z])\s*([+-]?\d+(?:\.\d*)?|[+-]?\.\d+)")
_TCP_ON = ("G43.4", "G43.5", "TRAORI", "FUNCTION TCPM")
_TCP_OFF = ("G49", "TRAFOOF", "FUNCTION RESET TCPM")


@dataclass(frozen=True, eq=False)
class MotionReadback:
    """Motion lines of a program, in order.

    Parameters
    ----------
    values : (q, 9) float
        Modal X Y Z A B C I J K after each motion line (NaN until first given).
    rapid : (q,) bool
    tcp : (q,) bool
        Tool-centre-point control active on the line.
    line : (q,) int
        1-based line number in the text.
    """

    values: np.ndarray
    rapid: np.ndarray
    tcp: np.ndarray
    line: np.ndarray

    def columns(self, letters: str) -> np.ndarray:
        """``(q, len(letters))`` values of some axis letters, e.g. ``"XYZAC"``."""
        return self.values[:, [_LETTERS.index(c) for c in letters]]


def _strip(text: str) -> str:
    text = re.sub(r"\([^)]*\)", " ", text)
    return text.split(";", 1)[0].strip().upper()


def read_motion(text: str, dialect) -> MotionReadback:
    """Parse the motion lines of a posted program.

    Parameters
    ----------
    text : str
    dialect : GcodeDialect
        LinuxCNC has no TCP switching code (the configuration's kinematics decide), so its
        lines are never marked ``tcp`` here.

    Returns
    -------
    MotionReadback
    """
    dia = GcodeDialect(str(dialect).lower())
    conversational = dia == GcodeDialect.HEIDENHAIN
    cur = np.full(len(_LETTERS), np.nan)
    mode_rapid = True
    tcp = False
    vals, rap, tcps, lines = [], [], [], []
    for n, raw in enumerate(text.splitlines(), start=1):
        body = _strip(raw)
        if not body or body == "%":
            continue
        if conversational:
            body = re.sub(r"^\d+\s+", "", body)
        if any(k in body for k in _TCP_OFF):
            tcp = False
        elif any(k in body for k in _TCP_ON):
            tcp = True
        if conversational:
            if not body.startswith("L ") and body != "L":
                continue
            is_rapid = "FMAX" in body
            body = body[1:].replace("FMAX", " ")
            words = _WORD.findall(body)
        else:
            body = re.sub(r"^N\d+\s*", "", body)
            words = _WORD.findall(body)
            for letter, v in words:
                if letter == "G" and v in ("0", "00"):
                    mode_rapid = True
                elif letter == "G" and v in ("1", "01"):
                    mode_rapid = False
            is_rapid = mode_rapid
        moved = False
        for letter, v in words:
            if letter in _LETTERS and letter != "R":
                try:
                    cur[_LETTERS.index(letter)] = float(v)
                except ValueError:
                    raise BladeCamInputError(f"line {n}: bad number {v!r}") from None
                moved = True
        if moved:
            vals.append(cur.copy())
            rap.append(is_rapid)
            tcps.append(tcp)
            lines.append(n)
    return MotionReadback(
        values=np.asarray(vals, dtype=np.float64).reshape(-1, len(_LETTERS)),
        rapid=np.asarray(rap, dtype=bool),
        tcp=np.asarray(tcps, dtype=bool),
        line=np.asarray(lines, dtype=np.int64),
    )
