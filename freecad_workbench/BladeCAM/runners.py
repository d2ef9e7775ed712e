"""The engine steps of the workbench: one function per ``blade-cam`` call, no document.

Each ``compute_*`` runs the engine into an object's output folder and returns the files;
a failed run raises and changes nothing. Also the fingerprints that let a recompute skip
an engine run whose inputs did not change, and the Report-view summaries.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile

import FreeCAD

from . import jobs, preferences
from . import setups as _setups
from .importers import WorkbenchInputError, capabilities

__all__ = [
    "DIALECTS",
    "compute_reconstruction",
    "compute_repair",
    "compute_toolpaths",
    "compute_transfer",
    "convert_program",
    "deformed_key",
    "file_digest",
    "inputs_key",
    "output_folder",
    "read_json",
    "repair_defaults",
    "report_tool",
    "toolpaths_tool",
    "repair_summary",
    "summarise",
    "unique_name",
]

DIALECTS = ["linuxcnc", "fanuc"]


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


def deformed_key(nominal_file: str, scan_file: str) -> str:
    """Fingerprint of the inputs a deformed model is reconstructed from (nominal, scan)."""
    return inputs_key("deformed", {}, [nominal_file, scan_file])


def convert_program(cl_file: str, folder: str) -> str:
    """``blade-cam convert cldata``: the program's arrays (NPZ) in ``<folder>.programs``.

    Not inside ``folder``: that is the engine's output set, which ``blade-cam repair``
    replaces whole and refuses to replace when it holds files of others.
    """
    side = os.path.normpath(folder) + ".programs"
    os.makedirs(side, exist_ok=True)
    out = os.path.join(side, os.path.splitext(os.path.basename(cl_file))[0] + ".program.npz")
    jobs.blade_cam(["convert", "cldata", cl_file, "-o", out], label="read the CLDATA")
    return out


def toolpaths_tool(npz_path: str) -> dict:
    """The engine's tool of a ``blade-cam toolpaths`` NPZ (its ``meta`` JSON); {} otherwise.

    The tool the engine built (``BallEndMill.to_dict``: diameter, flute, shank and overall
    length, speeds, tool number) by its one rule (``tool_for_diameter``), so the workbench's
    ToolController is that tool and keeps no rule of its own.
    """
    import numpy as np

    try:
        with np.load(npz_path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"])) if "meta" in data.files else {}
    except (OSError, ValueError, KeyError):
        return {}
    tool = meta.get("tool") if isinstance(meta, dict) else None
    return dict(tool) if isinstance(tool, dict) else {}


def report_tool(report: dict) -> dict:
    """The engine's tool in a ``blade-cam repair`` report (``program.tool``); {} without."""
    program = report.get("program") if isinstance(report, dict) else None
    tool = program.get("tool") if isinstance(program, dict) else None
    return dict(tool) if isinstance(tool, dict) else {}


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


def _figure(report: dict, dotted: str):
    value = report
    for key in dotted.split("."):
        value = value.get(key) if isinstance(value, dict) else None
    return value if isinstance(value, (int, float)) and not isinstance(value, bool) else None


#: Figures of a simulation report that tell the operator what the program does to the part.
_REPAIR_FIGURES = (
    ("gouge", "simulation.gouge_mm", "{:.4f} mm"),
    ("max penetration", "gouge.max_penetration_mm", "{:.4f} mm"),
    ("material left (max)", "simulation.max_remaining_mm", "{:.4f} mm"),
    ("deposit left uncut", "simulation.uncut_deposit_mm", "{:.4f} mm"),
    ("scallop", "simulation.scallop_mm", "{:.4f} mm"),
    ("moves", "program.n_moves", "{:.0f}"),
    ("air cutting", "program.air_cut_fraction", "{:.0%}"),
)


def repair_summary(report: dict) -> str:
    """The Report view line of a simulation: gouge and material left first.

    Falls back to :func:`summarise` for a report without those figures.
    """
    items = []
    for label, key, fmt in _REPAIR_FIGURES:
        value = _figure(report, key)
        if value is not None:
            items.append(f"{label} {fmt.format(value)}")
    rs274 = report.get("rs274") if isinstance(report, dict) else None
    if isinstance(rs274, dict) and "ok" in rs274:
        items.append("rs274 " + ("accepted" if rs274["ok"] else "REFUSED"))
    return "; ".join(items) if items else summarise(report)


def read_json(path: str) -> dict:
    """An engine JSON report as a dict ({} when missing or unreadable)."""
    if not os.path.isfile(path):
        return {}
    try:
        with open(path, encoding="utf-8") as handle:
            data = json.load(handle)
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {"value": data}


# ---- engine steps (no document access) ----


def _with_options(args: list, options: dict) -> list:
    """``args`` plus ``--flag value`` for every option that is set (None/"" left out)."""
    args = list(args)
    for flag, value in options.items():
        if value is None or value == "":
            continue
        args += [flag, f"{float(value):g}" if isinstance(value, float) else str(value)]
    return args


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
    args = _with_options(args, {"--tool-diameter": tool_diameter_mm, "--scallop": scallop_mm})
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
        "report": read_json(report_file),
        "seconds": result.seconds,
    }


def repair_defaults() -> dict:
    """The engine's ``blade-cam repair`` defaults: ``scallop_mm``, ``finish_allowance_mm``.

    From ``blade-cam --capabilities`` (the engine keeps them, not the workbench); empty for
    an engine too old to say, whose own defaults then apply.
    """
    found = capabilities().get("repair_defaults")
    return dict(found) if isinstance(found, dict) else {}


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
    strategies: tuple[str, ...] = (),
    finish_allowance_mm: float | None = None,
) -> dict:
    """Run ``blade-cam repair``; return the result files.

    ``deformed_file``: a deformed model already reconstructed (``--deformed``), so the
    engine does not reconstruct again. ``scallop_mm`` / ``finish_allowance_mm``: None for
    the engine's repair defaults (:func:`repair_defaults`).


    Returns
    -------
    dict
        ``folder``, ``mesh`` (deformed.ply), ``cldata`` (repair.cl), ``gcode`` (repair.ngc,
        "" on a 3-axis machine), ``simulation_file``, ``simulation_png``, ``deposited``
        (deposited.ply, the as-welded part; each "" when absent),
        ``report`` (dict), ``setups`` (list of :class:`BladeCAM.setups.SetupInfo`, empty
        when the engine wrote one program), ``seconds``.

    Raises
    ------
    EngineError
        The engine failed or wrote no CLDATA.
    """
    known = capabilities().get("dialects") or DIALECTS
    if dialect not in known:
        raise WorkbenchInputError(f"dialect: expected one of {known}, got {dialect!r}")
    args = ["repair", nominal_file, scan_file, "-o", folder, "--dialect", dialect]
    if machine:
        args += ["--machine", machine]
    if toolpaths_file:
        args += ["--toolpaths", toolpaths_file]
    if deformed_file:
        args += ["--deformed", deformed_file]
    if not gouge_check:
        args.append("--no-gouge-check")
    for strategy in strategies:
        args += ["--strategy", strategy]
    args = _with_options(
        args,
        {
            "--tool-diameter": tool_diameter_mm,
            "--scallop": scallop_mm,
            "--finish-allowance": finish_allowance_mm,
        },
    )
    result = jobs.blade_cam(args, label="repair: reconstruct, transfer, clip, simulate, post")
    files = {
        "folder": folder,
        "mesh": os.path.join(folder, "deformed.ply"),
        "cldata": os.path.join(folder, "repair.cl"),
        "gcode": os.path.join(folder, "repair.ngc"),
        "simulation_file": os.path.join(folder, "simulation.json"),
        "simulation_png": os.path.join(folder, "simulation.png"),
        "deposited": os.path.join(folder, "deposited.ply"),
    }
    for key in ("mesh", "cldata"):
        if not os.path.isfile(files[key]):
            raise jobs.EngineError(f"blade-cam: error: repair wrote no {files[key]}")
    for key in ("gcode", "simulation_file", "simulation_png", "deposited"):
        if not os.path.isfile(files[key]):
            files[key] = ""
    report = read_json(files["simulation_file"]) if files["simulation_file"] else {}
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
    # The engine reconstructed from these very files (not given one): a later run with the
    # same nominal and scan may pass this deformed model (--deformed) instead.
    files["deformed_key"] = "" if deformed_file else deformed_key(nominal_file, scan_file)
    return files
