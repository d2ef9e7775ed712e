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
engine. The engine work is in the ``compute_*`` functions, which touch no document: a failed
run leaves everything as it was.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile

import FreeCAD

from . import jobs, preferences, program, toolcontroller
from . import setups as _setups
from .importers import WorkbenchInputError, engine_file

__all__ = [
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
    "make_reconstruction",
    "make_repair",
    "make_toolpaths",
    "make_transfer",
    "output_folder",
    "setup_lines",
    "summarise",
]

ICON_DIR = os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "Resources", "icons"
)
DIALECTS = ["linuxcnc", "fanuc"]
ROTARY = list(program.ROTARY)
#: Clearance above the highest point of a program for the first rapid (mm), when no Job
#: SetupSheet gives a clearance height.
CLEARANCE_MM = 10.0
_HELP_CACHE: dict[tuple, str] = {}


def icon(name: str) -> str:
    """Absolute path of ``Resources/icons/<name>.svg``."""
    return os.path.join(ICON_DIR, f"{name}.svg")


def output_folder(doc, obj_name: str, override: str = "") -> str:
    """Folder for an object's engine results.

    ``override`` (the object's ``OutputFolder``), else the ``OutputFolder`` preference,
    else ``<document folder>/<FCStd file stem>_BladeCAM`` (the file's own name: a document
    reopened under another case or folder still finds its folder), else a temporary folder;
    then ``/<object name>`` (the object's unique ``Name``).
    """
    base = override or str(preferences.load()["OutputFolder"])
    if not base:
        if doc is not None and getattr(doc, "FileName", ""):
            stem = os.path.splitext(os.path.basename(doc.FileName))[0]
            base = os.path.join(os.path.dirname(doc.FileName), f"{stem}_BladeCAM")
        else:
            name = doc.Name if doc is not None else "BladeCAM"
            base = os.path.join(tempfile.gettempdir(), "BladeCAM", name)
    folder = os.path.join(os.path.expanduser(base), obj_name)
    os.makedirs(folder, exist_ok=True)
    return folder


def unique_name(doc, base: str) -> str:
    """The ``Name`` FreeCAD gives a new object called ``base`` (``base``, ``base001``, ...).

    The engine runs before the object exists; its output folder is named by this, so two
    objects of one kind never share files.
    """
    if doc is None or doc.getObject(base) is None:
        return base
    number = 1
    while doc.getObject(f"{base}{number:03d}") is not None:
        number += 1
    return f"{base}{number:03d}"


def file_digest(path: str) -> str:
    """SHA-1 of a file's bytes ("" when it does not exist)."""
    if not path or not os.path.isfile(path):
        return ""
    digest = hashlib.sha1()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def inputs_key(kind: str, params: dict, files: list) -> str:
    """Fingerprint of an engine step: its kind, parameters and input file contents."""
    text = json.dumps(
        {"kind": kind, "params": params, "files": [file_digest(f) for f in files]},
        sort_keys=True,
        default=str,
    )
    return hashlib.sha1(text.encode("utf-8")).hexdigest()


def convert_program(cl_file: str, folder: str) -> str:
    """``blade-cam convert cldata``: the program's arrays (NPZ) next to ``cl_file``."""
    out = os.path.join(folder, os.path.splitext(os.path.basename(cl_file))[0] + ".program.npz")
    jobs.blade_cam(["convert", "cldata", cl_file, "-o", out], label="read the CLDATA")
    return out


def _subcommand_help(subcommand: str) -> str:
    """``blade-cam SUBCOMMAND --help`` text (cached per engine), "" if it fails."""
    engine = jobs.current_engine()
    key = (engine.mode, engine.argv, subcommand)
    if key not in _HELP_CACHE:
        try:
            result = jobs._engine.run_engine(engine, [subcommand, "--help"], timeout_s=120)
            _HELP_CACHE[key] = "\n".join(result.lines)
        except jobs.EngineError:
            _HELP_CACHE[key] = ""
    return _HELP_CACHE[key]


def summarise(report: dict, *, limit: int = 10) -> str:
    """One line ``key=value; ...`` of the numeric entries of an engine JSON report.

    Breadth first (top-level figures before nested ones), numbers and booleans only.
    """
    items: list[str] = []
    queue = [("", report)]
    while queue and len(items) < limit:
        prefix, value = queue.pop(0)
        if isinstance(value, dict):
            queue.extend((f"{prefix}{k}.", v) for k, v in value.items())
        elif isinstance(value, bool):
            items.append(f"{prefix.rstrip('.')}={value}")
        elif isinstance(value, (int, float)):
            items.append(f"{prefix.rstrip('.')}={value:.4g}")
    return "; ".join(items)


def _read_json(path: str) -> dict:
    if not os.path.isfile(path):
        return {}
    try:
        with open(path, encoding="utf-8") as handle:
            data = json.load(handle)
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {"value": data}


# ---- engine steps (no document access) ----


def _with_options(args: list, subcommand: str, options: dict) -> tuple[list, list]:
    """Append ``--flag value`` for the options the engine's subcommand knows (from --help).

    Options it does not know are left out with one warning, so a workbench newer than its
    engine still runs (on the engine's defaults).
    """
    help_text = _subcommand_help(subcommand)
    args = list(args)
    ignored = []
    for flag, value in options.items():
        if value is None or value == "":
            continue
        if flag in help_text:
            args += [flag, f"{float(value):g}" if isinstance(value, float) else str(value)]
        else:
            ignored.append(flag)
    if ignored and ("warned", subcommand, *ignored) not in _HELP_CACHE:
        _HELP_CACHE[("warned", subcommand, *ignored)] = ""
        FreeCAD.Console.PrintWarning(
            f"BladeCAM: this engine's '{subcommand}' has no "
            + ", ".join(ignored)
            + " option; it uses its own defaults\n"
        )
    return args, ignored


def compute_toolpaths(
    nominal_file: str,
    folder: str,
    *,
    tool_diameter_mm: float | None = None,
    scallop_mm: float | None = None,
    strategies: tuple[str, ...] = (),
) -> dict:
    """Run ``blade-cam toolpaths``: nominal toolpaths bound to the nominal mesh.

    Returns
    -------
    dict
        ``npz`` (bound toolpaths for ``transfer`` / ``repair --toolpaths``), ``cldata``
        (the same paths on the nominal, APT CLDATA), ``seconds``.
    """
    npz = os.path.join(folder, "nominal_paths.npz")
    cl = os.path.join(folder, "nominal.cl")
    args = ["toolpaths", nominal_file, "-o", npz, "--cldata", cl]
    for strategy in strategies:
        args += ["--strategy", strategy]
    args, _ = _with_options(
        args, "toolpaths", {"--tool-diameter": tool_diameter_mm, "--scallop": scallop_mm}
    )
    result = jobs.blade_cam(args, label="nominal toolpaths")
    for path in (npz, cl):
        if not os.path.isfile(path):
            raise jobs.EngineError(f"blade-cam: error: toolpaths wrote no {path}")
    return {"npz": npz, "cldata": cl, "seconds": result.seconds}


def compute_transfer(
    paths_file: str, deformed_file: str, folder: str, *, scan_file: str = "", clip: bool = True
) -> dict:
    """Run ``blade-cam transfer``: nominal toolpaths onto the deformed model, clipped.

    Returns
    -------
    dict
        ``cldata`` (transferred program), ``seconds``.
    """
    if clip and not scan_file:
        raise WorkbenchInputError("transfer: clipping to the deposit needs the scan")
    out = os.path.join(folder, "transfer.cl")
    args = ["transfer", paths_file, deformed_file, "-o", out]
    if scan_file:
        args += ["--scan", scan_file]
    if clip:
        args.append("--clip")
    result = jobs.blade_cam(args, label="transfer and clip to the deposit")
    if not os.path.isfile(out):
        raise jobs.EngineError(f"blade-cam: error: transfer wrote no {out}")
    return {"cldata": out, "seconds": result.seconds}


def compute_reconstruction(nominal_file: str, scan_file: str, folder: str) -> dict:
    """Run ``blade-cam reconstruct``; return the result files and the report.

    Returns
    -------
    dict
        ``mesh`` (deformed PLY), ``report_file``, ``report`` (dict), ``seconds``.

    Raises
    ------
    EngineError
        The engine failed (message: its ``blade-cam: error:`` line).
    """
    out = os.path.join(folder, "deformed.ply")
    report_file = os.path.join(folder, "reconstruction.json")
    result = jobs.blade_cam(
        ["reconstruct", nominal_file, scan_file, "-o", out, "--report", report_file],
        label="reconstruct the deformed model",
    )
    if not os.path.isfile(out):
        raise jobs.EngineError(f"blade-cam: error: reconstruct wrote no {out}")
    return {
        "mesh": out,
        "report_file": report_file if os.path.isfile(report_file) else "",
        "report": _read_json(report_file),
        "seconds": result.seconds,
    }


def compute_repair(
    nominal_file: str,
    scan_file: str,
    folder: str,
    *,
    machine: str = "",
    dialect: str = "linuxcnc",
    tool_diameter_mm: float | None = None,
    scallop_mm: float | None = None,
    toolpaths_file: str = "",
    deformed_file: str = "",
    gouge_check: bool = True,
) -> dict:
    """Run ``blade-cam repair``; return the result files.

    ``deformed_file``: a deformed model already reconstructed (``--deformed``), so the
    engine does not reconstruct again.

    Tool diameter and scallop are passed when the engine's ``repair`` accepts
    ``--tool-diameter`` / ``--scallop`` (read from its ``--help``).

    Returns
    -------
    dict
        ``folder``, ``mesh`` (deformed.ply), ``cldata`` (repair.cl), ``gcode`` (repair.ngc,
        "" on a 3-axis machine), ``simulation_file``, ``simulation_png`` ("" when absent),
        ``report`` (dict), ``setups`` (list of :class:`BladeCAM.setups.SetupInfo`, empty
        when the engine wrote one program), ``seconds``, ``ignored_options`` (list of str).

    Raises
    ------
    EngineError
        The engine failed or wrote no CLDATA.
    """
    if dialect not in DIALECTS:
        raise WorkbenchInputError(f"dialect: expected one of {DIALECTS}, got {dialect!r}")
    args = ["repair", nominal_file, scan_file, "-o", folder, "--dialect", dialect]
    if machine:
        args += ["--machine", machine]
    if toolpaths_file:
        args += ["--toolpaths", toolpaths_file]
    if deformed_file:
        args += ["--deformed", deformed_file]
    if not gouge_check:
        args.append("--no-gouge-check")
    args, ignored = _with_options(
        args, "repair", {"--tool-diameter": tool_diameter_mm, "--scallop": scallop_mm}
    )
    result = jobs.blade_cam(args, label="repair: reconstruct, transfer, clip, simulate, post")
    files = {
        "folder": folder,
        "mesh": os.path.join(folder, "deformed.ply"),
        "cldata": os.path.join(folder, "repair.cl"),
        "gcode": os.path.join(folder, "repair.ngc"),
        "simulation_file": os.path.join(folder, "simulation.json"),
        "simulation_png": os.path.join(folder, "simulation.png"),
    }
    for key in ("mesh", "cldata"):
        if not os.path.isfile(files[key]):
            raise jobs.EngineError(f"blade-cam: error: repair wrote no {files[key]}")
    for key in ("gcode", "simulation_file", "simulation_png"):
        if not os.path.isfile(files[key]):
            files[key] = ""
    report = _read_json(files["simulation_file"]) if files["simulation_file"] else {}
    files["report"] = report
    files["setups"] = _setups.read_setups(report, folder)
    written = report.get("files")
    if files["gcode"] and (
        files["setups"] or (isinstance(written, dict) and "gcode" not in written)
    ):
        # Left over from an earlier run in the same folder (e.g. on a 5-axis machine).
        FreeCAD.Console.PrintWarning(
            f"BladeCAM: {files['gcode']} is from an earlier run, not used: this run wrote "
            + (
                ", ".join(os.path.basename(s.gcode) for s in files["setups"] if s.gcode)
                or "no repair.ngc"
            )
            + "\n"
        )
        files["gcode"] = ""
    if written and not files["setups"] and any(str(k).startswith("gcode_setup") for k in written):
        raise jobs.EngineError(
            f"blade-cam: error: {files['simulation_file']}: set-up files listed but not found"
        )
    files["seconds"] = result.seconds
    files["ignored_options"] = ignored
    return files


# ---- proxies ----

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

#: Properties every Path object the posts read carries (tool controller, coolant).
_POST_PROPS = (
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
        "Tool axis in the Path: auto (XYZ when vertical, else A/B tilt), none, ab",
        ROTARY,
        False,
    ),
    *_POST_PROPS,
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
    ("App::PropertyString", "Summary", "Results", "Key figures of the simulation report", "", True),
    _SECONDS,
]


def _add_properties(obj, specs) -> None:
    for type_id, name, group, tooltip, default, readonly in specs:
        if name in obj.PropertiesList:
            continue
        obj.addProperty(type_id, name, group, tooltip)
        if default is not None:
            setattr(obj, name, default)
        if readonly:
            obj.setEditorMode(name, 2 if readonly == "hidden" else 1)


class _Proxy:
    """Common behaviour: type tag, (de)serialisation for FreeCAD 0.20 to 1.x, and a
    recompute that runs the engine only when the inputs changed (``InputsKey``)."""

    TYPE = ""
    PROPS: list = []

    def __init__(self, obj):
        self.Type = self.TYPE
        self.filling = True  # set while make_* fills the object: no engine run then
        obj.Proxy = self
        _add_properties(obj, self.PROPS)

    def onDocumentRestored(self, obj):
        self.filling = False
        _add_properties(obj, self.PROPS)  # objects saved by an older workbench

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
        apply_program(obj, files["cldata"], files["seconds"])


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
        files = compute_repair(
            nominal,
            scan,
            folder,
            machine=params["machine"],
            dialect=params["dialect"],
            tool_diameter_mm=params["tool_diameter_mm"],
            scallop_mm=params["scallop_mm"],
            toolpaths_file=toolpaths,
            deformed_file=deformed,
            gouge_check=params["gouge_check"],
        )
        apply_repair(obj, files)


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
        if obj is None or getattr(getattr(obj, "Proxy", None), "Type", "") != Repair.TYPE:
            return []
        kids = [obj.Deformed] if obj.Deformed is not None else []
        return kids + [o for o in getattr(obj, "SetupPaths", []) if o is not None]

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


def apply_toolpaths(obj, files: dict) -> None:
    """Put a :func:`compute_toolpaths` result into a Toolpaths object."""
    apply_program(obj, files["cldata"], files["seconds"], tool_diameter_mm=obj.ToolDiameter.Value)
    obj.ToolpathFile = files["npz"]
    obj.ToolpathData = files["npz"]  # a copy in the document's own folder, saved in the FCStd


def apply_repair(obj, files: dict) -> None:
    """Put a :func:`compute_repair` result into a Repair object (Path and Deformed mesh)."""
    mesh = _load_mesh(files["mesh"])
    apply_program(obj, files["cldata"], files["seconds"], tool_diameter_mm=obj.ToolDiameter.Value)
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
    obj.Summary = summarise(files["report"])
    sync_setup_paths(obj, infos)


# ---- set-up paths (3-axis machines: one program per set-up) ----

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
    path_obj.ToolController = parent.ToolController
    tool_change = parent.ToolController is None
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
        None if files is None else (lambda: apply_program(obj, files["cldata"], files["seconds"])),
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
