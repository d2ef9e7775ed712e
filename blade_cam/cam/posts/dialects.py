"""G-code dialects: what differs between the controllers the post writes for."""

from __future__ import annotations

import re
from dataclasses import dataclass

from blade_cam.errors import BladeCamInputError

__all__ = ["Dialect", "get_dialect"]


@dataclass(frozen=True)
class Dialect:
    """Formatting rules of one controller family.

    Parameters
    ----------
    name : str
        ``"linuxcnc"`` or ``"fanuc"``.
    percent_lines : bool
        Wrap the program in ``%`` lines (tape start / end).
    program_number : bool
        Write an ``O`` number line after the first ``%``.
    line_numbers : bool
        Default for ``N`` words.
    uppercase_comments : bool
        Fanuc controls show only upper-case comment text.
    blend_tolerance_mm : float or None
        LinuxCNC path blending tolerance (``G64 P..``); None for none.
    """

    name: str
    percent_lines: bool
    program_number: bool
    line_numbers: bool
    uppercase_comments: bool
    blend_tolerance_mm: float | None
    tool_change: str = "T{t} M6"
    spindle_on: str = "S{s} M3"

    def comment(self, text: str) -> str:
        """A comment block ``(...)`` with characters a controller chokes on removed."""
        text = re.sub(r"[()\r\n;%]", " ", str(text))
        text = text.encode("ascii", "replace").decode("ascii").replace("?", " ")
        text = re.sub(r"\s+", " ", text).strip()
        if self.uppercase_comments:
            text = text.upper()
        return f"({text})" if text else ""


_DIALECTS = {
    "linuxcnc": Dialect(
        name="linuxcnc",
        percent_lines=True,
        program_number=False,
        line_numbers=False,
        uppercase_comments=False,
        blend_tolerance_mm=0.002,
    ),
    "fanuc": Dialect(
        name="fanuc",
        percent_lines=True,
        program_number=True,
        line_numbers=True,
        uppercase_comments=True,
        blend_tolerance_mm=None,
        tool_change="T{t} M06",
        spindle_on="S{s} M03",
    ),
}


def get_dialect(name: str) -> Dialect:
    """Return a dialect by name; unknown names raise listing the valid ones."""
    try:
        return _DIALECTS[str(name).lower()]
    except KeyError:
        raise BladeCamInputError(
            f"dialect: unknown dialect {name!r}, expected one of " + ", ".join(_DIALECTS)
        ) from None
