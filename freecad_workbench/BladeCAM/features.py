"""Parametric BladeCAM document objects, one per engine step.

- :class:`Reconstruction` (``Mesh::FeaturePython``): the deformed model rebuilt from a
  nominal mesh and a scan (``blade-cam reconstruct``), nominal topology kept.
- :class:`Toolpaths` (``Path::FeaturePython``): nominal toolpaths on the nominal model
  (``blade-cam toolpaths``), bound to its triangles (``ToolpathFile``).
- :class:`Transfer` (``Path::FeaturePython``): those toolpaths on the deformed model,
  clipped to the weld deposit (``blade-cam transfer --clip``).
- :class:`Repair` (``Path::FeaturePython``): the whole ``blade-cam repair`` (reconstruct,
  transfer, clip, gouge check, simulate, post) with its deformed model in a linked
  ``Mesh::Feature``, the engine's G-code and simulation. On a 3-axis machine the engine
  machines the blade in set-ups (set-up 2: the part turned 180 deg about the span axis);
  each set-up gets its own ``Path::Feature`` (*Repair setup N*, listed in ``SetupPaths``):
  its Path is the set-up's CLDATA in **that set-up's machine frame** (so FreeCAD's posts
  write the coordinates the operator zeroes the machine on, as the engine's
  ``repair_setup<N>.ngc``), and its Placement is the inverse set-up transform, so it shows
  on the blade in the document (FreeCAD's posts ignore the Placement).

Every Path object gets its ``Path`` from the engine's CLDATA and a FreeCAD ToolController,
so FreeCAD's own posts (linuxcnc, fanuc, grbl) export it. Parameters are properties with
tooltips, saved with the document (meshes and paths included); a recompute re-runs the
engine only when the inputs changed (``InputsKey``).

This module holds the proxies, view provider and ``make_*``/``apply_*`` functions; the
rest is split by concept: :mod:`.runners` (the engine steps, no document: a failed run
leaves everything as it was), :mod:`.props` (property specifications), :mod:`.pathing`
(a program on a Path object), :mod:`.setup_objects` (3-axis set-up Paths), :mod:`.job`
(Path Jobs). Their public names are re-exported here.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import FreeCAD

from . import job as path_job
from . import jobs, toolcontroller
from .importers import WorkbenchInputError, engine_file
from .pathing import apply_program, ensure_tool_axes, render_program
from .props import (
    _RECONSTRUCTION_PROPS,
    _REPAIR_PROPS,
    _TOOLPATHS_PROPS,
    _TRANSFER_PROPS,
    CLEARANCE_MM,
    ROTARY,
    add_properties,
)
from .runners import (
    DIALECTS,
    compute_reconstruction,
    compute_repair,
    compute_toolpaths,
    compute_transfer,
    convert_program,
    deformed_key,
    file_digest,
    inputs_key,
    output_folder,
    repair_defaults,
    repair_summary,
    report_tool,
    summarise,
    toolpaths_tool,
    unique_name,
)
from .setup_objects import setup_lines, sync_setup_paths

__all__ = [
    "CLEARANCE_MM",
    "DIALECTS",
    "ROTARY",
    "Reconstruction",
    "Repair",
    "Toolpaths",
    "Transfer",
    "apply_program",
    "apply_reconstruction",
    "apply_repair",
    "apply_toolpaths",
    "compute_reconstruction",
    "compute_repair",
    "compute_toolpaths",
    "compute_transfer",
    "convert_program",
    "file_digest",
    "inputs_key",
    "make_reconstruction",
    "make_repair",
    "make_toolpaths",
    "make_transfer",
    "output_folder",
    "render_program",
    "repair_summary",
    "setup_lines",
    "summarise",
    "sync_setup_paths",
    "toolpath_file",
    "unique_name",
]

ICON_DIR = os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "Resources", "icons"
)


def icon(name: str) -> str:
    """Absolute path of ``Resources/icons/<name>.svg``."""
    return os.path.join(ICON_DIR, f"{name}.svg")


class _Proxy:
    """Common behaviour: type tag, (de)serialisation for FreeCAD 0.20 to 1.x, and a
    recompute that runs the engine only when the inputs changed (``InputsKey``)."""

    TYPE = ""
    PROPS: list = []

    def __init__(self, obj):
        self.Type = self.TYPE
        self.filling = True  # set while make_* fills the object: no engine run then
        obj.Proxy = self
        add_properties(obj, self.PROPS)

    def onDocumentRestored(self, obj):
        self.filling = False
        add_properties(obj, self.PROPS)  # objects saved by an older workbench

    def __getstate__(self):
        return {"Type": self.TYPE}

    def __setstate__(self, state):
        self.Type = (state or {}).get("Type", self.TYPE)
        self.filling = False

    dumps = __getstate__
    loads = __setstate__

    def busy_filling(self) -> bool:
        """True while make_* is still setting the object up (a recompute must wait)."""
        return bool(getattr(self, "filling", False))

    def folder(self, obj) -> str:
        """This object's output folder (named by its unique Name)."""
        return output_folder(obj.Document, obj.Name, obj.OutputFolder)

    def key(self, obj, folder: str) -> str:
        """Fingerprint of this object's engine inputs (see :func:`inputs_key`)."""
        params, files = self.inputs(obj, folder)
        return inputs_key(self.TYPE, params, files)

    def execute(self, obj):
        if self.busy_filling():
            return
        folder = self.folder(obj)
        key = self.key(obj, folder)
        if key == obj.InputsKey and self.has_results(obj):
            self.refresh(obj)  # e.g. Rotary changed: the Path again, no engine run
            return
        self.run(obj, folder)
        obj.InputsKey = key

    def inputs(self, obj, folder) -> tuple[dict, list]:  # pragma: no cover - overridden
        raise NotImplementedError

    def has_results(self, obj) -> bool:
        return bool(obj.Path.Commands) if hasattr(obj, "Path") else False

    def refresh(self, obj) -> None:
        if getattr(obj, "ProgramData", ""):
            render_program(obj)

    def run(self, obj, folder):  # pragma: no cover - overridden
        raise NotImplementedError


def _need(obj, *names) -> None:
    missing = [n for n in names if getattr(obj, n) is None]
    if missing:
        raise WorkbenchInputError(f"{obj.Label}: set {', '.join(missing)} first")


def toolpath_file(toolpaths) -> str:
    """The bound-toolpath NPZ of a Toolpaths object (the copy kept in the FCStd first)."""
    for attr in ("ToolpathData", "ToolpathFile"):
        path = getattr(toolpaths, attr, "") if toolpaths is not None else ""
        if path and os.path.isfile(path):
            return path
    return ""


class Reconstruction(_Proxy):
    """Deformed model from nominal + scan (``Mesh::FeaturePython``)."""

    TYPE = "BladeCAM::Reconstruction"
    PROPS = _RECONSTRUCTION_PROPS

    def inputs(self, obj, folder):
        _need(obj, "Nominal", "Scan")
        return {}, [engine_file(obj.Nominal, folder), engine_file(obj.Scan, folder)]

    def has_results(self, obj):
        return obj.Mesh.CountPoints > 0

    def refresh(self, obj):
        pass

    def run(self, obj, folder):
        _, (nominal, scan) = self.inputs(obj, folder)
        apply_reconstruction(obj, compute_reconstruction(nominal, scan, folder))


class Toolpaths(_Proxy):
    """Nominal toolpaths (roughing, finishing, tip) on the nominal (``Path::FeaturePython``)."""

    TYPE = "BladeCAM::Toolpaths"
    PROPS = _TOOLPATHS_PROPS

    def inputs(self, obj, folder):
        _need(obj, "Nominal")
        params = {
            "tool_diameter_mm": obj.ToolDiameter.Value,
            "scallop_mm": obj.Scallop.Value,
            "strategies": list(obj.Strategies),
        }
        return params, [engine_file(obj.Nominal, folder)]

    def has_results(self, obj):
        return bool(obj.Path.Commands) and bool(toolpath_file(obj))

    def run(self, obj, folder):
        params, (nominal,) = self.inputs(obj, folder)
        files = compute_toolpaths(
            nominal,
            folder,
            tool_diameter_mm=params["tool_diameter_mm"],
            scallop_mm=params["scallop_mm"],
            strategies=tuple(params["strategies"]),
        )
        apply_toolpaths(obj, files)


class Transfer(_Proxy):
    """Nominal toolpaths transferred onto the deformed model and clipped to the deposit."""

    TYPE = "BladeCAM::Transfer"
    PROPS = _TRANSFER_PROPS

    def inputs(self, obj, folder):
        _need(obj, "Toolpaths", "Deformed")
        paths_file = toolpath_file(obj.Toolpaths)
        if not paths_file:
            raise WorkbenchInputError(
                f"{obj.Label}: {obj.Toolpaths.Label} has no toolpath file; recompute it first"
            )
        scan = engine_file(obj.Scan, folder) if obj.Scan is not None else ""
        return {"clip": bool(obj.Clip)}, [paths_file, engine_file(obj.Deformed, folder), scan]

    def run(self, obj, folder):
        params, (paths_file, deformed, scan) = self.inputs(obj, folder)
        files = compute_transfer(paths_file, deformed, folder, scan_file=scan, clip=params["clip"])
        apply_program(obj, files["cldata"], files["seconds"], tool=toolpaths_tool(paths_file))


class Repair(_Proxy):
    """Repair toolpath (``Path::FeaturePython``): ``blade-cam repair`` in one go."""

    TYPE = "BladeCAM::Repair"
    PROPS = _REPAIR_PROPS

    def inputs(self, obj, folder):
        _need(obj, "Nominal", "Scan")
        rec = getattr(obj, "Reconstruction", None)
        params = {
            "machine": obj.Machine,
            "dialect": obj.Dialect,
            "tool_diameter_mm": obj.ToolDiameter.Value,
            "scallop_mm": obj.Scallop.Value,
            "gouge_check": bool(obj.GougeCheck),
        }
        if getattr(obj, "Strategies", None):  # only when set: older documents' keys stand
            params["strategies"] = list(obj.Strategies)
        if getattr(obj, "FinishAllowance", None) and obj.FinishAllowance.Value > 0:
            # likewise: a Repair saved before the property ran without allowance (it reads 0)
            params["finish_allowance_mm"] = obj.FinishAllowance.Value
        files = [
            engine_file(obj.Nominal, folder),
            engine_file(obj.Scan, folder),
            toolpath_file(obj.Toolpaths),
            engine_file(rec, folder) if rec is not None else "",
        ]
        return params, files

    def has_results(self, obj):
        deformed = obj.Deformed
        return bool(obj.Path.Commands) and deformed is not None and deformed.Mesh.CountPoints > 0

    def run(self, obj, folder):
        params, (nominal, scan, toolpaths, deformed) = self.inputs(obj, folder)
        key = deformed_key(nominal, scan)
        reuse = "" if deformed else _reusable_deformed(obj, folder, key)
        try:
            files = compute_repair(
                nominal,
                scan,
                folder,
                machine=params["machine"],
                dialect=params["dialect"],
                tool_diameter_mm=params["tool_diameter_mm"],
                scallop_mm=params["scallop_mm"],
                toolpaths_file=toolpaths,
                deformed_file=deformed or reuse,
                gouge_check=params["gouge_check"],
                strategies=tuple(params.get("strategies", ())),
                finish_allowance_mm=params.get("finish_allowance_mm", 0.0),
            )
        finally:
            if reuse:
                os.remove(reuse)
        if reuse:
            files["deformed_key"] = key  # still the reconstruction of these inputs
        apply_repair(obj, files)


def _reusable_deformed(obj, folder: str, key: str) -> str:
    """A copy of the deformed model the last run reconstructed from the same nominal and scan
    files, so that a change of machine, tool, dialect or gouge check does not reconstruct
    again; "" when there is none (other inputs, or the folder lost with a moved document).

    A copy (system temp folder): the engine replaces the output folder whole.
    """
    source = os.path.join(folder, "deformed.ply")
    if not key or getattr(obj, "DeformedKey", "") != key or not os.path.isfile(source):
        return ""
    handle, copy = tempfile.mkstemp(prefix=f"bladecam_{obj.Name}_", suffix=".ply")
    os.close(handle)
    shutil.copyfile(source, copy)
    return copy


class ViewProvider:
    """View provider with the workbench icon; keeps no state but the icon name."""

    def __init__(self, vobj, icon_name: str):
        self.icon_name = icon_name
        vobj.Proxy = self

    def getIcon(self):
        return icon(self.icon_name)

    def attach(self, vobj):
        self.Object = vobj.Object

    def claimChildren(self):
        obj = getattr(self, "Object", None)
        axes = getattr(obj, "ToolAxes", None) if obj is not None else None
        if obj is None or getattr(getattr(obj, "Proxy", None), "Type", "") != Repair.TYPE:
            return [axes] if axes is not None else []
        kids = [obj.Deformed] if obj.Deformed is not None else []
        kids += [axes] if axes is not None else []
        # Set-up paths in a Path Job belong to its Operations (one parent in the tree).
        return kids + [
            o
            for o in getattr(obj, "SetupPaths", [])
            if o is not None and not any(p.Name.startswith("Operations") for p in o.InList)
        ]

    def __getstate__(self):
        return {"icon_name": self.icon_name}

    def __setstate__(self, state):
        self.icon_name = (state or {}).get("icon_name", "BladeCAM")

    dumps = __getstate__
    loads = __setstate__


# ---- apply results to objects ----


def _load_mesh(path: str):
    import Mesh

    mesh = Mesh.Mesh(path)
    if mesh.CountFacets == 0:
        raise jobs.EngineError(f"blade-cam: error: {path}: engine result has no triangles")
    return mesh


def apply_reconstruction(obj, result: dict) -> None:
    """Put a :func:`compute_reconstruction` result into a Reconstruction object."""
    obj.Mesh = _load_mesh(result["mesh"])
    obj.ResultFile = result["mesh"]
    obj.ReportFile = result["report_file"]
    obj.Summary = summarise(result["report"])
    obj.EngineSeconds = float(result["seconds"])


def apply_toolpaths(obj, files: dict) -> None:
    """Put a :func:`compute_toolpaths` result into a Toolpaths object."""
    apply_program(obj, files["cldata"], files["seconds"], tool=toolpaths_tool(files["npz"]))
    obj.ToolpathFile = files["npz"]
    obj.ToolpathData = files["npz"]  # a copy in the document's own folder, saved in the FCStd


def apply_repair(obj, files: dict) -> None:
    """Put a :func:`compute_repair` result into a Repair object (Path and Deformed mesh)."""
    mesh = _load_mesh(files["mesh"])
    apply_program(obj, files["cldata"], files["seconds"], tool=report_tool(files["report"]))
    if obj.Deformed is not None:
        obj.Deformed.Mesh = mesh
        if "SourceFile" in obj.Deformed.PropertiesList:
            obj.Deformed.SourceFile = files["mesh"]
        # A result, not an input: left touched, FreeCAD would run this object (the engine)
        # a second time in the same recompute.
        obj.Deformed.purgeTouched()
    obj.GcodeFile = files["gcode"]
    infos = list(files.get("setups") or [])
    gcodes = [s.gcode for s in infos] if infos else [files["gcode"]]
    obj.GcodeFiles = [g for g in gcodes if g]
    obj.SimulationFile = files["simulation_file"]
    obj.SimulationImage = files["simulation_png"]
    if "DepositedFile" in obj.PropertiesList:  # older documents: added on restore
        obj.DepositedFile = str(files.get("deposited") or "")
    obj.Summary = repair_summary(files["report"])
    if "DeformedKey" in obj.PropertiesList:
        obj.DeformedKey = str(files.get("deformed_key", ""))
    sync_setup_paths(obj, infos)
    path_job.refresh_stocks(obj)  # Jobs made from an earlier run: their Stock as welded now


# ---- object creation ----


def _attach_view(obj, icon_name: str) -> None:
    if FreeCAD.GuiUp and obj.ViewObject is not None:
        ViewProvider(obj.ViewObject, icon_name)


def _finish(obj, fill, extra=()) -> None:
    """Leave set-up mode, fill the object (``fill()`` or an engine run), clear touch marks."""
    obj.Proxy.filling = False
    if fill is None:
        obj.Proxy.execute(obj)
    else:
        fill()
        # The engine ran for these inputs already: a recompute with them runs no engine.
        obj.InputsKey = obj.Proxy.key(obj, obj.Proxy.folder(obj))
    if "ToolAxes" in obj.PropertiesList:
        ensure_tool_axes(obj)
        extra = (*extra, obj.ToolAxes)
    for item in (obj, *extra):
        if item is not None:
            item.purgeTouched()


def make_reconstruction(doc, nominal, scan, *, name: str = "Reconstruction", result=None):
    """Add a Reconstruction object; fill it from ``result`` or run the engine now."""
    obj = doc.addObject("Mesh::FeaturePython", name)
    Reconstruction(obj)
    obj.Nominal = nominal
    obj.Scan = scan
    _attach_view(obj, "Reconstruct")
    _finish(obj, None if result is None else (lambda: apply_reconstruction(obj, result)))
    return obj


def _path_object(doc, cls, name: str, icon_name: str, params: dict, tool_controller=None):
    # Tool controller first: FreeCAD's tool-bit factory recomputes the whole document.
    if tool_controller is None:
        tool_controller = toolcontroller.make_tool_controller(doc)
    obj = doc.addObject("Path::FeaturePython", name)
    cls(obj)
    obj.ToolController = tool_controller
    obj.Rotary = str(params.get("rotary") or "auto")
    obj.OutputFolder = str(params.get("output_folder") or "")
    if "ToolDiameter" in obj.PropertiesList:
        if params.get("tool_diameter_mm") is not None:
            obj.ToolDiameter = float(params["tool_diameter_mm"])
        if params.get("scallop_mm") is not None:
            obj.Scallop = float(params["scallop_mm"])
    _attach_view(obj, icon_name)
    return obj


def make_toolpaths(doc, nominal, *, name: str = "NominalToolpaths", files=None, **params):
    """Add a Toolpaths object on ``nominal``; fill from ``files`` or run the engine.

    ``params``: ``tool_diameter_mm``, ``scallop_mm``, ``strategies``, ``output_folder``,
    ``rotary``.
    """
    obj = _path_object(doc, Toolpaths, name, "Toolpaths", params)
    obj.Nominal = nominal
    obj.Strategies = list(params.get("strategies") or [])
    _finish(
        obj, None if files is None else (lambda: apply_toolpaths(obj, files)), (obj.ToolController,)
    )
    return obj


def make_transfer(
    doc,
    toolpaths,
    deformed,
    scan,
    *,
    name: str = "TransferredToolpaths",
    files=None,
    clip: bool = True,
    **params,
):
    """Add a Transfer object (toolpaths onto ``deformed``, clipped with ``scan``)."""
    obj = _path_object(
        doc,
        Transfer,
        name,
        "Transfer",
        params,
        tool_controller=getattr(toolpaths, "ToolController", None),
    )
    obj.Toolpaths = toolpaths
    obj.Deformed = deformed
    obj.Scan = scan
    obj.Clip = bool(clip)
    _finish(
        obj,
        None
        if files is None
        else (
            lambda: apply_program(
                obj,
                files["cldata"],
                files["seconds"],
                tool=toolpaths_tool(toolpath_file(toolpaths)),
            )
        ),
    )
    return obj


def make_repair(doc, nominal, scan, *, name: str = "RepairToolpath", files=None, **params):
    """Add a Repair object and its deformed Mesh; fill from ``files`` or run the engine.

    ``params``: ``tool_diameter_mm``, ``scallop_mm``, ``machine``, ``dialect``,
    ``output_folder``, ``rotary``, ``toolpaths`` (a Toolpaths object: its tool controller
    is shared), ``reconstruction`` (a Reconstruction: the engine does not reconstruct).
    """
    toolpaths = params.get("toolpaths")
    obj = _path_object(
        doc,
        Repair,
        name,
        "Simulate",
        params,
        tool_controller=getattr(toolpaths, "ToolController", None),
    )
    obj.Nominal = nominal
    obj.Scan = scan
    obj.Toolpaths = toolpaths
    obj.Reconstruction = params.get("reconstruction")
    obj.Machine = str(params.get("machine") or "")
    obj.Dialect = str(params.get("dialect") or "linuxcnc")
    obj.GougeCheck = bool(params.get("gouge_check", True))
    obj.Strategies = list(params.get("strategies") or [])
    _repair_tool_defaults(obj, params)
    deformed = doc.addObject("Mesh::Feature", "Deformed")
    deformed.Label = "Deformed"
    deformed.addProperty("App::PropertyFile", "SourceFile", "BladeCAM", "deformed model file")
    obj.Deformed = deformed
    _finish(
        obj,
        None if files is None else (lambda: apply_repair(obj, files)),
        (deformed, obj.ToolController),
    )
    return obj


def _repair_tool_defaults(obj, params: dict) -> None:
    """Scallop and finishing allowance not given: the engine's repair defaults.

    What ``blade-cam repair`` uses when the option is left out (``run_flow`` and
    ``flow.repair`` leave it out then), so the properties say what the program was made
    with, and a recompute makes the same program.
    """
    defaults = repair_defaults()
    if params.get("scallop_mm") is None and defaults.get("scallop_mm") is not None:
        obj.Scallop = float(defaults["scallop_mm"])
    allowance = params.get("finish_allowance_mm")
    if allowance is None:
        allowance = defaults.get("finish_allowance_mm")
    if allowance is not None:
        obj.FinishAllowance = float(allowance)
