"""Property specifications of the BladeCAM document objects (one place for all of them)."""

from __future__ import annotations

from . import program
from .runners import DIALECTS

__all__ = ["CLEARANCE_MM", "ROTARY", "add_properties"]

ROTARY = list(program.ROTARY)
#: Clearance above the highest point of a program for the first rapid (mm), when no Job
#: SetupSheet gives a clearance height.
CLEARANCE_MM = 10.0

# (type, name, group, tooltip, default, read-only)
_FOLDER = (
    "App::PropertyPath",
    "OutputFolder",
    "Engine",
    "Folder for engine files; empty: preference or next to the document",
    "",
    False,
)
_SECONDS = (
    "App::PropertyFloat",
    "EngineSeconds",
    "Results",
    "Wall time of the last engine run (s)",
    0.0,
    True,
)
#: Fingerprint of the inputs of the last engine run: a recompute with the same inputs
#: (parameters and file contents) re-runs no engine.
_KEY = (
    "App::PropertyString",
    "InputsKey",
    "Results",
    "Fingerprint of the inputs of the last engine run",
    "",
    "hidden",
)
_TOOL = [
    ("App::PropertyLength", "ToolDiameter", "Tool", "Ball-end mill diameter", 6.0, False),
    (
        "App::PropertyLength",
        "Scallop",
        "Tool",
        "Scallop height of the finishing passes",
        0.01,
        False,
    ),
]

#: Properties every Path object the posts read carries (tool controller, coolant, and
#: ``Active``, which a Path Job's post requires of its operations).
_POST_PROPS = (
    (
        "App::PropertyBool",
        "Active",
        "Path",
        "Posted by a Path Job (FreeCAD's operations have this switch too)",
        True,
        False,
    ),
    (
        "App::PropertyLink",
        "ToolController",
        "Path",
        "Tool controller (tool number, spindle, feeds) the posts emit first",
        None,
        False,
    ),
    (
        "App::PropertyEnumeration",
        "CoolantMode",
        "Path",
        "Coolant the posts switch on (from CLDATA COOLNT)",
        ["None", "Flood", "Mist"],
        False,
    ),
)

_PATH = [
    (
        "App::PropertyEnumeration",
        "Rotary",
        "Path",
        "Tool axis in the Path: auto (the tips, XYZ; a tilted axis is drawn by ToolAxes and "
        "posted by the engine), none (XYZ, refused when tilted), ab (A/B tilt words, which "
        "FreeCAD draws as rotary positions)",
        ROTARY,
        False,
    ),
    *_POST_PROPS,
    (
        "App::PropertyBool",
        "MultiAxis",
        "Results",
        "The tool axis is not always +Z: FreeCAD's posts cannot carry it (Rotary auto)",
        False,
        True,
    ),
    (
        "App::PropertyLink",
        "ToolAxes",
        "Results",
        "The tool axis drawn on spread moves (multi-axis programs)",
        None,
        True,
    ),
    (
        "App::PropertyDistance",
        "ClearanceOffset",
        "Path",
        "The program starts with a rapid to this height above its highest point",
        CLEARANCE_MM,
        False,
    ),
    ("App::PropertyFile", "CldataFile", "Results", "The toolpath as APT CLDATA", "", True),
    (
        "App::PropertyFileIncluded",
        "ProgramData",
        "Results",
        "The program's arrays (blade-cam convert), kept in the FCStd",
        None,
        True,
    ),
    ("App::PropertyInteger", "Moves", "Results", "Number of moves in the toolpath", 0, True),
    _KEY,
]

_RECONSTRUCTION_PROPS = [
    ("App::PropertyLink", "Nominal", "Inputs", "Nominal model (mesh)", None, False),
    ("App::PropertyLink", "Scan", "Inputs", "Scan of the deposited blade (points)", None, False),
    _FOLDER,
    (
        "App::PropertyFile",
        "ResultFile",
        "Results",
        "Deformed model written by the engine",
        "",
        True,
    ),
    ("App::PropertyFile", "ReportFile", "Results", "Engine report (JSON)", "", True),
    ("App::PropertyString", "Summary", "Results", "Key figures of the engine report", "", True),
    _SECONDS,
    _KEY,
]

_TOOLPATHS_PROPS = [
    ("App::PropertyLink", "Nominal", "Inputs", "Nominal model (mesh)", None, False),
    *_TOOL,
    (
        "App::PropertyStringList",
        "Strategies",
        "Tool",
        "Engine strategies (finishing, tip, roughing); empty: the engine's default",
        [],
        False,
    ),
    _FOLDER,
    *_PATH,
    (
        "App::PropertyFile",
        "ToolpathFile",
        "Results",
        "Toolpaths bound to the nominal triangles (.npz), input of Transfer",
        "",
        True,
    ),
    (
        "App::PropertyFileIncluded",
        "ToolpathData",
        "Results",
        "The bound toolpaths (.npz) kept in the FCStd (found after a move of the document)",
        None,
        True,
    ),
    _SECONDS,
]

_TRANSFER_PROPS = [
    (
        "App::PropertyLink",
        "Toolpaths",
        "Inputs",
        "Nominal toolpaths (BladeCAM Toolpaths)",
        None,
        False,
    ),
    (
        "App::PropertyLink",
        "Deformed",
        "Inputs",
        "Deformed model of the nominal's topology (Reconstruction)",
        None,
        False,
    ),
    ("App::PropertyLink", "Scan", "Inputs", "Scan (finds the deposit to clip to)", None, False),
    (
        "App::PropertyBool",
        "Clip",
        "Inputs",
        "Keep only the moves over the weld deposit",
        True,
        False,
    ),
    _FOLDER,
    *_PATH,
    _SECONDS,
]

_REPAIR_PROPS = [
    ("App::PropertyLink", "Nominal", "Inputs", "Nominal model (mesh)", None, False),
    ("App::PropertyLink", "Scan", "Inputs", "Scan of the deposited blade (points)", None, False),
    (
        "App::PropertyLink",
        "Toolpaths",
        "Inputs",
        "Nominal toolpaths to use (BladeCAM Toolpaths); empty: the engine programs them",
        None,
        False,
    ),
    (
        "App::PropertyLink",
        "Reconstruction",
        "Inputs",
        "Deformed model already reconstructed (BladeCAM Reconstruction); empty: the engine "
        "reconstructs it",
        None,
        False,
    ),
    *_TOOL,
    (
        "App::PropertyLength",
        "FinishAllowance",
        "Tool",
        "Stock the finishing and tip passes leave on the deformed model (blade-cam repair "
        "--finish-allowance): trades the model's uncertainty on the rebuilt tip between gouge "
        "and material left; a new Repair takes the engine's default, as its Scallop does",
        None,
        False,
    ),
    (
        "App::PropertyStringList",
        "Strategies",
        "Tool",
        "Engine strategies for blade-cam repair --strategy (roughing, finishing, tip); empty: "
        "the engine's default (all three)",
        [],
        False,
    ),
    (
        "App::PropertyString",
        "Machine",
        "Machine",
        "Machine for blade-cam --machine (generic-3axis, generic-4axis-a, generic-5axis-ac-trt "
        "or a machine JSON file); empty: the engine's default",
        "",
        False,
    ),
    (
        "App::PropertyEnumeration",
        "Dialect",
        "Machine",
        "G-code dialect of the engine's post",
        DIALECTS,
        False,
    ),
    (
        "App::PropertyBool",
        "GougeCheck",
        "Machine",
        "Refuse a program whose ball would cut below the target surface",
        True,
        False,
    ),
    _FOLDER,
    *_PATH,
    (
        "App::PropertyLink",
        "Deformed",
        "Results",
        "Deformed model (Mesh) kept up to date",
        None,
        True,
    ),
    (
        "App::PropertyString",
        "DeformedKey",
        "Results",
        "Fingerprint of the nominal and scan files the engine reconstructed Deformed from",
        "",
        "hidden",
    ),
    (
        "App::PropertyFile",
        "GcodeFile",
        "Results",
        "G-code posted by the engine for the machine (its own kinematics); empty when the "
        "engine wrote one program per set-up (3-axis): see GcodeFiles and SetupPaths",
        "",
        True,
    ),
    (
        "App::PropertyStringList",
        "GcodeFiles",
        "Results",
        "Every G-code file of the run, one per set-up (3-axis) or repair.ngc",
        [],
        True,
    ),
    (
        "App::PropertyStringList",
        "Setups",
        "Results",
        "The set-ups in words, with their files and move counts (empty: one set-up)",
        [],
        True,
    ),
    (
        "App::PropertyLinkList",
        "SetupPaths",
        "Results",
        "One Path per set-up (3-axis machines), in its machine frame, placed on the blade",
        None,
        True,
    ),
    ("App::PropertyFile", "SimulationFile", "Results", "Simulation report (JSON)", "", True),
    ("App::PropertyFile", "SimulationImage", "Results", "Simulation picture (PNG)", "", True),
    (
        "App::PropertyFile",
        "DepositedFile",
        "Results",
        "The as-welded part (deposited.ply: the deformed model, its deposit raised to the "
        "scanned weld surface), the Job's Stock; empty: the engine wrote none (scan hull)",
        "",
        True,
    ),
    ("App::PropertyString", "Summary", "Results", "Key figures of the simulation report", "", True),
    _SECONDS,
]


def add_properties(obj, specs) -> None:
    for type_id, name, group, tooltip, default, readonly in specs:
        if name in obj.PropertiesList:
            continue
        obj.addProperty(type_id, name, group, tooltip)
        if default is not None:
            setattr(obj, name, default)
        if readonly:
            obj.setEditorMode(name, 2 if readonly == "hidden" else 1)


_add_properties = add_properties
