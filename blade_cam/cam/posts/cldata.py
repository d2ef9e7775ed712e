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

import numpy as np

from blade_cam.cam.program import ClProgram, Motion
from blade_cam.cam.toolpath import pass_floor
from blade_cam.errors import BladeCamInputError
from blade_cam.io.atomic import write_text_atomic

__all__ = [
    "CLDATA_AXIS_DECIMALS",
    "CLDATA_LENGTH_DECIMALS",
    "pass_allowance",
    "write_cldata",
    "write_cldata_file",
]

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


def pass_allowance(offset_mm, pass_id) -> np.ndarray:
    """Part-surface allowance of each move for APT ``THICK``: its pass's smallest offset.

    Roughing layers stand above the surface by design. A point's ``offset_mm`` is that
    design stock plus the lift :func:`blade_cam.cam.gouge.settle` gave its ball where it
    would cut into the facets (a few hundredths of a millimetre over a coarse edge); the
    lift only ever adds, so the stock a pass (a run of moves with one ``pass_id``) leaves
    everywhere is its smallest offset: the layer's own for a roughing layer, 0 for a
    finishing pass (its settle lifts are no allowance). Rounded to the CLDATA's length
    decimals.

    Parameters
    ----------
    offset_mm : (k,) float
        Surface offset of each move.
    pass_id : (k,) int
        Pass of each move.

    Returns
    -------
    (k,) float
    """
    return np.round(np.maximum(pass_floor(offset_mm, pass_id), 0.0), CLDATA_LENGTH_DECIMALS)


def write_cldata(program: ClProgram, *, comments=(), thick_mm=None) -> str:
    """APT CLDATA text of a program (workpiece frame, mm).

    Parameters
    ----------
    program : ClProgram
    comments : sequence of str
        Header comment lines (``$$ ...`` after ``PARTNO``; readers skip them).
    thick_mm : (k,) float, optional
        Part-surface allowance of each move (:func:`pass_allowance`): a ``THICK/t`` line
        before each move where it changes (none while it stays 0), which
        :func:`blade_cam.cam.import_paths.read_cldata_moves` honours.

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
    if thick_mm is None:
        thick = [0.0] * len(tip)
    else:
        thick = np.asarray(thick_mm, dtype=np.float64).tolist()
        if len(thick) != len(tip):
            raise BladeCamInputError(
                f"thick_mm: expected one allowance per move ({len(tip)}), got {len(thick)}"
            )
    last_feed, last_thick = None, 0.0
    for i in range(len(tip)):
        if motion[i] == Motion.RAPID:
            lines.append("RAPID")
        else:
            f = _num(feed[i], dl)
            if f != last_feed:
                lines.append(f"FEDRAT/{f},MMPM")
                last_feed = f
        if thick[i] != last_thick:
            lines.append(f"THICK/{thick[i]:.{dl}f}")
            last_thick = thick[i]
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
