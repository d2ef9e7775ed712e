"""A program on a Path object: its ``Path`` (safe approach first), ``ProgramData`` kept in
the FCStd, and its ToolController, from the engine's CLDATA (read by the engine)."""

from __future__ import annotations

import os

from . import jobs, program, toolcontroller
from .props import CLEARANCE_MM
from .runners import convert_program

__all__ = [
    "AXIS_LENGTH_MM",
    "apply_program",
    "axes_shape",
    "ensure_tool_axes",
    "refuse_freecad_post",
    "render_program",
    "safe_z",
]

#: Drawn tool-axis segments: length (mm) and most per program.
AXIS_LENGTH_MM = 10.0
AXIS_SEGMENTS = 400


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


def axes_shape(prog):
    """A compound of tool-axis segments of a program (``Part``), or None when vertical."""
    if program.tilted_moves(prog).size == 0:
        return None
    import FreeCAD
    import Part

    edges = [
        Part.LineSegment(FreeCAD.Vector(*map(float, a)), FreeCAD.Vector(*map(float, b))).toShape()
        for a, b in program.axis_segments(prog, length_mm=AXIS_LENGTH_MM, most=AXIS_SEGMENTS)
    ]
    return Part.makeCompound(edges)


def ensure_tool_axes(obj) -> None:
    """Add (outside a recompute) the Part object that draws a multi-axis program's axis."""
    if not getattr(obj, "MultiAxis", False) or obj.ToolAxes is not None:
        return
    shape = axes_shape(program.load_program(obj.ProgramData))
    if shape is None:
        return
    axes = obj.Document.addObject("Part::Feature", f"{obj.Name}ToolAxes")
    axes.Label = f"{obj.Label} tool axis"
    axes.Shape = shape
    obj.ToolAxes = axes
    view = getattr(axes, "ViewObject", None)
    if view is not None and hasattr(view, "LineColor"):
        view.LineColor = (0.1, 0.35, 0.9)
    axes.purgeTouched()


def render_program(obj):
    """Set ``obj.Path`` from its ``ProgramData`` (no engine run); return the program.

    A tilted program is previewed as its tips in the part frame (Rotary auto), its axis
    drawn by ``ToolAxes``; FreeCAD would draw A/B words as rotary positions.
    """
    prog = program.load_program(obj.ProgramData)
    tc = obj.ToolController
    obj.Path = program.to_path(_commands(obj, prog, rotary=obj.Rotary, tool_change=tc is None))
    obj.Moves = prog.moves
    if "MultiAxis" in obj.PropertiesList:
        obj.MultiAxis = bool(program.tilted_moves(prog).size)
        axes = obj.ToolAxes
        if axes is not None:
            shape = axes_shape(prog)
            if shape is not None:
                axes.Shape = shape
            axes.purgeTouched()
    return prog


def refuse_freecad_post(objects) -> list:
    """The objects whose Path a FreeCAD post would write without their tool axis."""
    return [
        o for o in objects if getattr(o, "MultiAxis", False) and getattr(o, "Rotary", "") != "ab"
    ]


def apply_program(obj, cl_file: str, seconds: float, *, tool: dict | None = None):
    """Set a Path object's ``Path`` (and its tool controller) from an engine CLDATA file.

    The CLDATA is read by the engine (``blade-cam convert cldata``: diameter from its
    ``CUTTER``, else the engine's default tool); its arrays are kept in the FCStd
    (``ProgramData``). ``tool``: the engine's whole tool when its output has it (lengths for
    the bit's shape; :func:`BladeCAM.runners.toolpaths_tool` / ``report_tool``).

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
            diameter_mm=prog.diameter_mm,
            spindle_rpm=prog.spindle_rpm,
            feed_mm_per_min=prog.first_feed,
            tool=tool,
        )
    obj.CldataFile = cl_file
    obj.EngineSeconds = float(seconds)
    return prog


safe_z = _safe_z
