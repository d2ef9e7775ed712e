"""APT CLDATA output: machine-independent cutter locations in the workpiece frame.

Written statements::

    PARTNO/<name>
    $$ <comment>               (optional header comments, e.g. the set-up transform)
    UNITS/MM
    MULTAX/ON
    CUTTER/<diameter>,<corner radius>
    LOADTL/<tool number>
    SPINDL/RPM,<rpm>,CLW
    RAPID                      (before each rapid move)
    FEDRAT/<feed>,MMPM         (when the feed of a feed move changes)
    GOTO/x,y,z,i,j,k           (ball tip, unit tool axis from the tip to the spindle)
    FINI

Read back with :func:`blade_cam.cam.import_paths.read_cldata`.
"""

from __future__ import annotations

import re

from blade_cam.cam.program import ClProgram, Motion
from blade_cam.errors import BladeCamInputError
from blade_cam.io.atomic import write_text_atomic

__all__ = ["CLDATA_AXIS_DECIMALS", "CLDATA_LENGTH_DECIMALS", "write_cldata", "write_cldata_file"]

#: Decimals of positions (mm) and feeds in CLDATA.
CLDATA_LENGTH_DECIMALS = 6
#: Decimals of tool-axis components.
CLDATA_AXIS_DECIMALS = 9


def _num(v: float, d: int) -> str:
    s = f"{v:.{d}f}"
    return s[1:] if s.startswith("-") and float(s) == 0.0 else s


def _partno(name: str) -> str:
    text = re.sub(r"[\r\n/,$]", " ", name or "BLADE_CAM").strip()
    return text or "BLADE_CAM"


def write_cldata(program: ClProgram, *, comments=()) -> str:
    """APT CLDATA text of a program (workpiece frame, mm).

    Parameters
    ----------
    program : ClProgram
    comments : sequence of str
        Header comment lines (``$$ ...`` after ``PARTNO``; readers skip them).

    Returns
    -------
    str
    """
    if not isinstance(program, ClProgram):
        raise BladeCamInputError(f"program: expected ClProgram, got {type(program).__name__}")
    tool = program.tool
    dl, da = CLDATA_LENGTH_DECIMALS, CLDATA_AXIS_DECIMALS
    lines = [
        f"PARTNO/{_partno(program.name)}",
        *(f"$$ {' '.join(str(c).split())}" for c in comments),
        "UNITS/MM",
        "MULTAX/ON",
        f"CUTTER/{_num(tool.diameter_mm, dl)},{_num(tool.radius_mm, dl)}",
        f"LOADTL/{int(tool.tool_number)}",
        f"SPINDL/RPM,{_num(float(tool.spindle_rpm), 1)},CLW",
    ]
    tip = program.tip.tolist()
    axis = program.axis.tolist()
    feed = program.feed_mm_per_min.tolist()
    motion = program.motion.tolist()
    last_feed = None
    for i in range(len(tip)):
        if motion[i] == Motion.RAPID:
            lines.append("RAPID")
        else:
            f = _num(feed[i], dl)
            if f != last_feed:
                lines.append(f"FEDRAT/{f},MMPM")
                last_feed = f
        x, y, z = tip[i]
        a, b, c = axis[i]
        lines.append(
            f"GOTO/{_num(x, dl)},{_num(y, dl)},{_num(z, dl)},"
            f"{_num(a, da)},{_num(b, da)},{_num(c, da)}"
        )
    lines.append("FINI")
    return "\n".join(lines) + "\n"


def write_cldata_file(path, program: ClProgram):
    """Write :func:`write_cldata` text to ``path`` atomically; returns the path."""
    return write_text_atomic(path, write_cldata(program))
