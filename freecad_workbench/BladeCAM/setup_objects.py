"""Set-up Path objects of a 3-axis repair (one program per set-up, in its machine frame)."""

from __future__ import annotations

import os

import FreeCAD

from . import jobs, program
from . import setups as _setups
from .pathing import safe_z as _safe_z
from .props import _POST_PROPS
from .props import add_properties as _add_properties
from .runners import convert_program

__all__ = ["setup_lines", "sync_setup_paths"]

#: Dynamic properties of a set-up ``Path::Feature`` (same tuple layout as the proxies').
_SETUP_PROPS = [
    *_POST_PROPS,
    ("App::PropertyInteger", "SetupNumber", "Set-up", "Set-up number (machining order)", 0, True),
    ("App::PropertyString", "SetupDescription", "Set-up", "The set-up in words", "", True),
    (
        "App::PropertyMatrix",
        "ScanToMachine",
        "Set-up",
        "Scan frame to this set-up's machine frame (x' = R x + t); the Placement is its "
        "inverse, so the path shows on the blade",
        None,
        True,
    ),
    (
        "App::PropertyString",
        "Frame",
        "Set-up",
        "Frame of the Path coordinates (what FreeCAD's posts write)",
        "",
        True,
    ),
    (
        "App::PropertyFile",
        "GcodeFile",
        "Results",
        "G-code of this set-up posted by the engine (verified with rs274)",
        "",
        True,
    ),
    (
        "App::PropertyFile",
        "CldataFile",
        "Results",
        "This set-up's APT CLDATA (its machine frame)",
        "",
        True,
    ),
    ("App::PropertyInteger", "Moves", "Results", "Number of moves of this set-up", 0, True),
]
#: Feed colours of set-ups 1, 2, ... in the 3D view (rapids keep the Path red).
_SETUP_COLOURS = [(0.0, 0.55, 0.15), (0.1, 0.35, 0.9), (0.8, 0.5, 0.0), (0.6, 0.1, 0.7)]
#: Repair objects whose set-up objects must be added or removed once the recompute is over:
#: ``(document name, object name) -> [SetupInfo]``.
_PENDING: dict[tuple[str, str], list] = {}
_OBSERVER: list = []


def setup_lines(obj) -> list[str]:
    """The set-ups of a Repair object in words (its ``Setups``), one line each."""
    return list(getattr(obj, "Setups", []) or [])


def _setup_label(parent, number: int) -> str:
    base = "Repair" if parent.Label == "RepairToolpath" else parent.Label
    return f"{base} setup {number}"


def _matrix(T):
    return FreeCAD.Matrix(*[float(v) for row in T for v in row])


def _fill_setup(path_obj, info, parent, first) -> None:
    """Set a set-up Path::Feature from its SetupInfo (Path in its machine frame)."""
    _add_properties(path_obj, _SETUP_PROPS)
    prog = program.load_program(convert_program(info.cldata, os.path.dirname(info.cldata)))
    if path_obj.ToolController is None:  # a set-up Job may hold a copy of the tool
        path_obj.ToolController = parent.ToolController
    tool_change = path_obj.ToolController is None
    commands = program.to_commands(
        prog, rotary="auto", tool_change=tool_change, safe_z=_safe_z(parent, prog)
    )
    path_obj.Path = program.to_path(commands)
    path_obj.Placement = FreeCAD.Placement(_matrix(_setups.invert_rigid(info.scan_to_machine)))
    path_obj.setEditorMode("Placement", 1)
    path_obj.ScanToMachine = _matrix(info.scan_to_machine)
    path_obj.SetupNumber = int(info.number)
    path_obj.SetupDescription = _setups.describe(info, first)
    path_obj.Frame = (
        f"machine frame of set-up {info.number} (the Placement shows it on the blade; "
        "FreeCAD's posts write these coordinates)"
    )
    path_obj.Label = _setup_label(parent, info.number)
    path_obj.GcodeFile = info.gcode
    path_obj.CldataFile = info.cldata
    path_obj.Moves = prog.moves


def _observer():
    """Document observer finishing deferred set-up changes after a recompute."""

    class _AfterRecompute:
        def slotRecomputedDocument(self, doc):
            for key in [k for k in _PENDING if k[0] == doc.Name]:
                infos = _PENDING.pop(key)
                obj = doc.getObject(key[1])
                if obj is None:
                    continue
                try:  # the document still reads Recomputing here: do not defer again
                    sync_setup_paths(obj, infos, defer=False)
                    obj.purgeTouched()
                except Exception as exc:  # an observer must not raise into FreeCAD
                    jobs.log_error(f"BladeCAM: {obj.Label}: set-up paths not updated: {exc}")

    if not _OBSERVER:
        _OBSERVER.append(_AfterRecompute())
        FreeCAD.addDocumentObserver(_OBSERVER[0])
    return _OBSERVER[0]


def sync_setup_paths(obj, infos, *, defer: bool | None = None) -> list:
    """Make ``obj.SetupPaths`` one up-to-date Path::Feature per set-up in ``infos``.

    Objects are reused in order, added or removed as the set-up count changes. Adding or
    removing objects inside a document recompute is unsafe in FreeCAD, so during one the
    existing objects are updated and the rest is done right after it (document observer).

    Parameters
    ----------
    obj : Repair object
    infos : list of SetupInfo
        Empty for a one-program run (4/5-axis): any set-up objects are removed.
    defer : bool, optional
        Leave adding / removing objects for after the recompute; default: while the
        document recomputes.

    Returns
    -------
    list
        The set-up objects (may still be short during a recompute).
    """
    doc = obj.Document
    paths = [o for o in (getattr(obj, "SetupPaths", None) or []) if o is not None]
    first = infos[0] if infos else None
    if defer is None:
        defer = bool(getattr(doc, "Recomputing", False))
    if len(paths) != len(infos) and defer:
        _observer()
        _PENDING[(doc.Name, obj.Name)] = list(infos)
        for path_obj, info in zip(paths, infos, strict=False):
            _fill_setup(path_obj, info, obj, first)
            path_obj.purgeTouched()
        return paths
    changed = len(paths) != len(infos)
    while len(paths) > len(infos):
        doc.removeObject(paths.pop().Name)
    while len(paths) < len(infos):
        number = infos[len(paths)].number
        path_obj = doc.addObject("Path::Feature", f"{obj.Name}Setup{number}")
        _add_properties(path_obj, _SETUP_PROPS)
        if FreeCAD.GuiUp and path_obj.ViewObject is not None:
            colour = _SETUP_COLOURS[len(paths) % len(_SETUP_COLOURS)]
            if hasattr(path_obj.ViewObject, "NormalColor"):
                path_obj.ViewObject.NormalColor = colour
        paths.append(path_obj)
    for path_obj, info in zip(paths, infos, strict=True):
        _fill_setup(path_obj, info, obj, first)
    obj.SetupPaths = paths
    obj.Setups = [
        _setups.summary_line(info, first, moves=p.Moves)
        for p, info in zip(paths, infos, strict=True)
    ]
    if changed and FreeCAD.GuiUp and obj.ViewObject is not None:
        # The set-up paths show the same moves: the all-set-ups path would hide them.
        obj.ViewObject.Visibility = not infos
    for path_obj in paths:
        path_obj.purgeTouched()
    return paths
