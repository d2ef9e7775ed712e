"""A program on a Path object: its ``Path`` (safe approach first), ``ProgramData`` kept in
the FCStd, and its ToolController, from the engine's CLDATA (read by the engine)."""

from __future__ import annotations

import os

from . import jobs, program, toolcontroller
from .props import CLEARANCE_MM
from .runners import convert_program

__all__ = ["apply_program", "render_program", "safe_z"]


def _safe_z(obj, prog) -> float | None:
    """Height of the program's first rapid: its highest point plus ``ClearanceOffset``."""
    if not prog.moves:
        return None
    offset = getattr(obj, "ClearanceOffset", None)
    offset_mm = float(offset.Value) if offset is not None else CLEARANCE_MM
    return float(prog.tip[:, 2].max()) + offset_mm


def _commands(obj, prog, *, rotary: str, tool_change: bool):
    """Path commands of ``prog`` for ``obj``; Rotary 'none' on a tilted program falls back
    to 'auto' with one error line (no traceback, the object stays valid)."""
    try:
        return program.to_commands(
            prog, rotary=rotary, tool_change=tool_change, safe_z=_safe_z(obj, prog)
        )
    except program.RotaryRefused as exc:
        jobs.log_error(f"BladeCAM: {obj.Label}: {exc}")
        if "Rotary" in obj.PropertiesList and obj.Rotary != "auto":
            obj.Rotary = "auto"
        return program.to_commands(
            prog, rotary="auto", tool_change=tool_change, safe_z=_safe_z(obj, prog)
        )


def render_program(obj):
    """Set ``obj.Path`` from its ``ProgramData`` (no engine run); return the program."""
    prog = program.load_program(obj.ProgramData)
    tc = obj.ToolController
    obj.Path = program.to_path(_commands(obj, prog, rotary=obj.Rotary, tool_change=tc is None))
    obj.Moves = prog.moves
    return prog


def apply_program(obj, cl_file: str, seconds: float, *, tool_diameter_mm: float = 0.0):
    """Set a Path object's ``Path`` (and its tool controller) from an engine CLDATA file.

    The CLDATA is read by the engine (``blade-cam convert cldata``); its arrays are kept in
    the FCStd (``ProgramData``).

    Returns
    -------
    ProgramArrays
        The program.
    """
    obj.ProgramData = convert_program(cl_file, os.path.dirname(cl_file))
    prog = render_program(obj)
    tc = obj.ToolController
    if tc is not None:
        toolcontroller.update_tool_controller(
            tc,
            number=prog.tool_number,
            diameter_mm=prog.diameter_mm or tool_diameter_mm,
            spindle_rpm=prog.spindle_rpm,
            feed_mm_per_min=prog.first_feed,
        )
    obj.CldataFile = cl_file
    obj.EngineSeconds = float(seconds)
    return prog


safe_z = _safe_z
