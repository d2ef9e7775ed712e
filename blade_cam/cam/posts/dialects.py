"""G-code dialects: what differs between the controllers the post writes for."""

from __future__ import annotations

import re
from dataclasses import dataclass

from blade_cam.errors import BladeCamInputError
from blade_cam.tolerances import POST

__all__ = ["Dialect", "get_dialect"]


@dataclass(frozen=True)
class Dialect:
    """Formatting rules of one controller family.

    Parameters
    ----------
    name : str
        A :class:`blade_cam.cam.machines.GcodeDialect` value.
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
    tool_change, spindle_on : str
        Formats of the tool change (``{t}``, ``{s}``) and spindle start.
    semicolon_comments : bool
        ``; text`` comments instead of ``(text)``.
    tcp_on, tcp_off : tuple of str
        Blocks that switch tool-centre-point control on (``{t}`` the tool) and off; empty
        for LinuxCNC, whose TCP comes from the configuration's kinematics module.
    conversational : bool
        Heidenhain Klartext instead of ISO G-code.
    """

    name: str
    percent_lines: bool
    program_number: bool
    line_numbers: bool
    uppercase_comments: bool
    blend_tolerance_mm: float | None
    tool_change: str = "T{t} M6"
    spindle_on: str = "S{s} M3"
    semicolon_comments: bool = False
    tcp_on: tuple[str, ...] = ()
    tcp_off: tuple[str, ...] = ()
    conversational: bool = False

    def comment(self, text: str) -> str:
        """A comment (``(...)`` or ``; ...``) with characters a controller chokes on removed."""
        text = re.sub(r"[()\r\n;%]", " ", str(text))
        text = text.encode("ascii", "replace").decode("ascii").replace("?", " ")
        text = re.sub(r"\s+", " ", text).strip()
        if self.uppercase_comments:
            text = text.upper()
        if not text:
            return ""
        return f"; {text}" if self.semicolon_comments else f"({text})"


_DIALECTS = {
    "linuxcnc": Dialect(
        name="linuxcnc",
        percent_lines=True,
        program_number=False,
        line_numbers=False,
        uppercase_comments=False,
        blend_tolerance_mm=POST.linuxcnc_blend_mm,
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
        tcp_on=("G43.4 H{t}",),
        tcp_off=("G49",),
    ),
    # Sinumerik 840D: TRAORI (5-axis transformation, tool tip programmed), D1 the tool's
    # length compensation.
    "siemens": Dialect(
        name="siemens",
        percent_lines=False,
        program_number=False,
        line_numbers=False,
        uppercase_comments=False,
        blend_tolerance_mm=None,
        tool_change="T{t} M6",
        spindle_on="S{s} M3",
        semicolon_comments=True,
        tcp_on=("TRAORI",),
        tcp_off=("TRAFOOF",),
    ),
    # Heidenhain TNC conversational (Klartext): numbered blocks, L lines, FUNCTION TCPM with
    # the tool tip as the programmed point.
    "heidenhain": Dialect(
        name="heidenhain",
        percent_lines=False,
        program_number=False,
        line_numbers=True,
        uppercase_comments=False,
        blend_tolerance_mm=None,
        tool_change="TOOL CALL {t} Z S{s}",
        spindle_on="M3",
        semicolon_comments=True,
        tcp_on=("FUNCTION TCPM F TCP AXIS POS PATHCTRL AXIS REFPNT TIP-TIP",),
        tcp_off=("FUNCTION RESET TCPM",),
        conversational=True,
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
