"""FreeCAD Path tool controllers for the engine's cutter (ball-end mill).

FreeCAD's posts take the tool change and spindle start from a ToolController object that
precedes the operations (as a Path Job does), not from the operation's own path. The
module names moved between versions: 0.20 ``PathScripts.PathToolController`` and
``PathToolBit``; 0.21+ ``Path.Tool.Controller`` and ``Path.Tool.Bit``.
"""

from __future__ import annotations

import importlib
import os

__all__ = [
    "BALL_END_BIT",
    "BIT_PARAMETERS",
    "bit_geometry",
    "copy_tool_controller",
    "make_tool_controller",
    "update_tool_controller",
]

#: FreeCAD's shipped ball-end bit definition (relative to the Path module folder).
BALL_END_BIT = os.path.join("Tools", "Bit", "6mm_Ball_End.fctb")


def _modules():
    for controller, bit in (
        ("Path.Tool.Controller", "Path.Tool.Bit"),
        ("PathScripts.PathToolController", "PathScripts.PathToolBit"),
    ):
        try:
            return importlib.import_module(controller), importlib.import_module(bit)
        except ImportError:
            continue
    return None, None


def _bit_file() -> str:
    import FreeCAD

    for root in (FreeCAD.getResourceDir(), FreeCAD.getHomePath()):
        for sub in ("Mod/Path", "Mod/CAM"):
            path = os.path.join(root, sub, BALL_END_BIT)
            if os.path.isfile(path):
                return path
    return ""


def make_tool_controller(doc, *, name: str = "TC_BallEnd", number: int = 1):
    """Add a ToolController with a ball-end bit; None when this FreeCAD has no Path tools."""
    import FreeCAD

    controller_mod, bit_mod = _modules()
    bit_file = _bit_file()
    factory = getattr(bit_mod, "ToolBitFactory", None) or getattr(bit_mod, "Factory", None)
    if controller_mod is None or not bit_file or factory is None:
        # FreeCAD 1.1 has no ToolBit factory (its tool library is Path.Tool.toolbit): the
        # Paths then carry the tool change themselves (M6 in the Path), said once here.
        FreeCAD.Console.PrintWarning(
            "BladeCAM: this FreeCAD has no Path tool-bit factory (or no ball-end bit "
            f"{BALL_END_BIT}): no ToolController; the tool change is in each Path\n"
        )
        return None

    # Path's GUI bit factory opens and commits its own "Create ToolBit" transaction, which
    # would split our undo step: use the plain factory. Both create in the active document.
    active = FreeCAD.ActiveDocument
    gui_factory = getattr(bit_mod, "Factory", None)
    plain = getattr(bit_mod, "ToolBitFactory", None)
    try:
        if active is None or active.Name != doc.Name:
            FreeCAD.setActiveDocument(doc.Name)
        if plain is not None:
            bit_mod.Factory = plain()
        bit = bit_mod.Factory.CreateFrom(bit_file, "BallEnd")
        tc = controller_mod.Create(name, tool=bit, toolNumber=number)
    except Exception:  # a FreeCAD without a working Path tool library
        return None
    finally:
        if gui_factory is not None:
            bit_mod.Factory = gui_factory
        if active is not None and active.Name != doc.Name:
            FreeCAD.setActiveDocument(active.Name)
    # FreeCAD 0.20 saves a ToolController proxy without state as "{}" and reports
    # "setAttr failed" when the document is reopened: give it one attribute to save.
    if not getattr(tc.Proxy, "__dict__", None):
        tc.Proxy.Type = "Path::ToolController"
    # FreeCAD 0.20's fanuc post reads Tool.ToolType (legacy tools) on M3: give it one.
    if "ToolType" not in bit.PropertiesList:
        bit.addProperty("App::PropertyString", "ToolType", "Base", "legacy tool type")
        bit.ToolType = "BallEndMill"
    # Bring both up to date now, object by object: left touched, the next document
    # recompute would also recompute everything that links to them (an engine run).
    for obj in (bit, tc):
        obj.recompute()
        obj.purgeTouched()
    view = getattr(bit, "ViewObject", None)
    if view is not None:  # the bit's solid would sit at the origin of the 3D view
        view.Visibility = False
    return tc


#: The engine's tool fields (``BallEndMill.to_dict``) → the ball-end bit's shape parameters.
BIT_PARAMETERS = (
    ("flute_length_mm", "CuttingEdgeHeight"),
    ("overall_length_mm", "Length"),
    ("shank_diameter_mm", "ShankDiameter"),
)


def update_tool_controller(
    tc,
    *,
    number: int,
    diameter_mm: float,
    spindle_rpm: float,
    feed_mm_per_min: float,
    tool: dict | None = None,
) -> None:
    """Set tool number, ball diameter (mm), spindle (rpm, < 0 counter-clockwise), feed.

    ``tool``: the engine's tool (``BallEndMill.to_dict``: ``flute_length_mm``,
    ``overall_length_mm``, ``shank_diameter_mm``, ``plunge_feed_mm_per_min``), from the
    engine's own output (toolpaths NPZ, repair report); its lengths go to the bit's shape
    (``CuttingEdgeHeight``, ``Length``, ``ShankDiameter``) and its plunge feed to VertFeed.
    """
    tc.ToolNumber = int(number)
    bit = tc.Tool
    if diameter_mm > 0 and hasattr(bit, "Diameter"):
        bit.Diameter = float(diameter_mm)
        tc.Label = (
            f"TC ball-end D{float(diameter_mm):g} mm T{int(number)}"  # no ( ): G-code comments
        )
    for key, prop in BIT_PARAMETERS:
        value = float((tool or {}).get(key) or 0.0)
        if value > 0 and hasattr(bit, prop):
            setattr(bit, prop, value)
    tc.SpindleSpeed = abs(float(spindle_rpm))
    if hasattr(tc, "SpindleDir"):
        tc.SpindleDir = "Reverse" if spindle_rpm < 0 else "Forward"
    if feed_mm_per_min > 0:
        tc.HorizFeed = feed_mm_per_min / 60.0  # FreeCAD velocities are mm/s
        tc.VertFeed = feed_mm_per_min / 60.0
    plunge = float((tool or {}).get("plunge_feed_mm_per_min") or 0.0)
    if plunge > 0:
        tc.VertFeed = plunge / 60.0
    for obj in (bit, tc):
        if obj is not None:
            obj.recompute()
            obj.purgeTouched()


def bit_geometry(tc) -> dict:
    """The engine-style tool fields of ``tc``'s bit (mm; absent ones left out)."""
    bit = tc.Tool
    out = {}
    for key, prop in (("diameter_mm", "Diameter"), *BIT_PARAMETERS):
        if hasattr(bit, prop):
            out[key] = float(getattr(bit, prop).Value)
    return out


def copy_tool_controller(doc, tc):
    """A new ToolController with ``tc``'s tool number, ball diameter, spindle and feeds.

    A Path Job owns its ToolControllers (an object sits in one Job's Tools group only), so
    the second set-up's Job gets a copy of the same physical tool.
    """
    copy = make_tool_controller(doc, name=tc.Name, number=int(tc.ToolNumber))
    if copy is None:
        return None
    geometry = bit_geometry(tc)
    spindle = float(tc.SpindleSpeed) * (-1.0 if getattr(tc, "SpindleDir", "") == "Reverse" else 1.0)
    update_tool_controller(
        copy,
        number=int(tc.ToolNumber),
        diameter_mm=geometry.get("diameter_mm", 0.0),
        spindle_rpm=spindle,
        feed_mm_per_min=float(tc.HorizFeed.Value) * 60.0,
        tool={**geometry, "plunge_feed_mm_per_min": float(tc.VertFeed.Value) * 60.0},
    )
    return copy
