"""freecadcmd script: the whole BladeCAM flow on a small case through the real engine.

Environment: BLADECAM_RESULT (JSON out), BLADECAM_ENGINE (engine preference),
BLADECAM_CASE (case folder from ``blade-cam make-case``), BLADECAM_WORK (output folder),
BLADECAM_MACHINE, BLADECAM_BAD_SCAN (points that do not fit the nominal),
BLADECAM_BAD_NOMINAL (a file that is not a mesh).
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common  # noqa: E402
import FreeCAD  # noqa: E402
from _common import check  # noqa: E402

_common.ensure_addon_on_path()

from BladeCAM import features, flow, preferences, toolcontroller  # noqa: E402

CASE = os.environ["BLADECAM_CASE"]
#: Finishing scallop (mm): coarse, so the tiny case programs few passes (engine time).
SCALLOP_MM = 0.1
#: The repair's strategies: finishing only (roughing's layers make the tiny case's repair
#: ~3x dearer, mostly in the engine's clip step; the Toolpaths steps keep all three).
STRATEGIES = ["finishing"]
WORK = os.environ["BLADECAM_WORK"]
MACHINE = os.environ.get("BLADECAM_MACHINE", "generic-5axis-ac-trt")
preferences.save({"EnginePath": os.environ.get("BLADECAM_ENGINE", ""), "OutputFolder": WORK})
STATE = {}


def _path_info(obj):
    return {
        "type": obj.TypeId,
        "proxy": obj.Proxy.Type,
        "moves": obj.Moves,
        "commands": len(obj.Path.Commands),
        "g1": sum(1 for c in obj.Path.Commands if c.Name == "G1"),
        "cldata": obj.CldataFile,
        "tc": None
        if obj.ToolController is None
        else {
            "number": obj.ToolController.ToolNumber,
            "diameter": obj.ToolController.Tool.Diameter.Value,
            "spindle": obj.ToolController.SpindleSpeed,
            "bit": toolcontroller.bit_geometry(obj.ToolController),
            "shape": _bit_shape(obj.ToolController.Tool),
        },
        "seconds": obj.EngineSeconds,
    }


def _bit_shape(bit) -> str:
    """The bit's shape file: ``BitShape`` (a path, 0.20/1.0) or ``ShapeID`` (its stem, 1.1)."""
    if "BitShape" in bit.PropertiesList:
        return os.path.basename(str(bit.BitShape))
    return f"{bit.ShapeID}.fcstd" if "ShapeID" in bit.PropertiesList else ""


@check("flow")
def _flow():
    doc = FreeCAD.newDocument("Flow")
    objs = flow.run_flow(
        doc,
        os.path.join(CASE, "nominal.ply"),
        os.path.join(CASE, "scan.ply"),
        tool_diameter_mm=6.0,
        scallop_mm=SCALLOP_MM,
        strategies=STRATEGIES,
        machine=MACHINE,
        dialect="linuxcnc",
        gouge_check=os.environ.get("BLADECAM_GOUGE_CHECK", "1") == "1",
    )
    STATE.update(objs)
    repair = objs["repair"]
    return {
        "objects": {o.Name: o.TypeId for o in doc.Objects},
        "repair": _path_info(repair),
        "nominal_points": objs["nominal"].Mesh.CountPoints,
        "nominal_facets": objs["nominal"].Mesh.CountFacets,
        "deformed_points": objs["deformed"].Mesh.CountPoints,
        "deformed_facets": objs["deformed"].Mesh.CountFacets,
        "scan_points": objs["scan"].Points.CountPoints,
        "gcode": repair.GcodeFile,
        "gcode_files": list(repair.GcodeFiles),
        "setup_paths": [o.Name for o in repair.SetupPaths],
        "setups_text": list(repair.Setups),
        "returned_setups": [o.Name for o in objs["setups"]],
        "simulation": repair.SimulationFile,
        "simulation_png": repair.SimulationImage,
        "summary": repair.Summary,
        "tool_diameter": repair.ToolDiameter.Value,
        "strategies": list(repair.Strategies),
        "deposited": repair.DepositedFile,
    }


@check("job")
def _job():
    # The repair as a Path Job: Model, Stock around the scan, SetupSheet, our TC, the op.
    jobs = STATE["jobs"]
    scan_box = STATE["scan"].Points.BoundBox
    out = []
    for job in jobs:
        box = job.Stock.Shape.BoundBox
        out.append(
            {
                "label": job.Label,
                "models": len(job.Model.Group),
                "stock": [box.XMin, box.YMin, box.ZMin, box.XMax, box.YMax, box.ZMax],
                "stock_info": _common.stock_info(
                    job, STATE["scan"].Points.Points, repair=STATE["repair"]
                ),
                "clearance": job.SetupSheet.ClearanceHeightOffset.Value,
                "safe": job.SetupSheet.SafeHeightOffset.Value,
                "tools": [tc.Name for tc in job.Tools.Group],
                "operations": [op.Name for op in job.Operations.Group],
            }
        )
    target = os.path.join(WORK, "job_linuxcnc.ngc")
    text = flow.export_job(jobs[0], target, post="linuxcnc")
    repair = STATE["repair"]
    with open(repair.GcodeFile, encoding="utf-8") as handle:
        engine_text = handle.read()
    xyz = [
        [c.Parameters[k] for k in "XYZ"]
        for c in repair.Path.Commands
        if c.Name == "G1" and {"X", "Y", "Z"} <= set(c.Parameters)
    ]
    box = repair.Deformed.Mesh.BoundBox
    return {
        "jobs": out,
        "scan": [scan_box.XMin, scan_box.YMin, scan_box.ZMin]
        + [scan_box.XMax, scan_box.YMax, scan_box.ZMax],
        "tc": STATE["repair"].ToolController.Name,
        "repair": STATE["repair"].Name,
        "post_file": target,
        "post_is_engine_gcode": text == engine_text,
        "multi_axis": repair.MultiAxis,
        "ab_words": sum(1 for c in repair.Path.Commands if "A" in c.Parameters),
        "feeds_min": [min(p[i] for p in xyz) for i in range(3)],
        "feeds_max": [max(p[i] for p in xyz) for i in range(3)],
        "deformed": [box.XMin, box.YMin, box.ZMin, box.XMax, box.YMax, box.ZMax],
        "axes_edges": len(repair.ToolAxes.Shape.Edges) if repair.ToolAxes else 0,
    }


@check("steps")
def _steps():
    # The step-by-step commands: reconstruct, nominal toolpaths, transfer + clip, deviation.
    doc = FreeCAD.getDocument("Flow")
    rec = flow.reconstruct(doc, STATE["nominal"], STATE["scan"])
    paths = flow.toolpaths(doc, STATE["nominal"], tool_diameter_mm=6.0, scallop_mm=SCALLOP_MM)
    moved = flow.transfer(doc, paths, rec, STATE["scan"], clip=True)
    reference = flow.import_nominal(doc, os.path.join(CASE, "reference.ply"), name="Reference")
    deviation = flow.show_deviation(doc, rec, reference)
    STATE.update(reconstruction=rec, toolpaths=paths, transfer=moved)
    return {
        "reconstruction": {
            "type": rec.TypeId,
            "proxy": rec.Proxy.Type,
            "points": rec.Mesh.CountPoints,
            "facets": rec.Mesh.CountFacets,
            "result": rec.ResultFile,
            "summary": rec.Summary,
            "seconds": rec.EngineSeconds,
        },
        "toolpaths": dict(
            _path_info(paths), npz=paths.ToolpathFile, npz_exists=os.path.isfile(paths.ToolpathFile)
        ),
        "transfer": _path_info(moved),
        "deviation": {
            "png": deviation["png"],
            "coloured": deviation["coloured"],
            "colours": len(getattr(rec, "VertexColors", []) or []),
            "summary": features.summarise(deviation["report"]),
        },
    }


def _engine_runs():
    from BladeCAM import jobs

    return [run for run in jobs.HISTORY if run != "convert"]  # convert: reading a file


def _npz_tool(path):
    """The tool the engine wrote into its toolpaths NPZ (``meta`` JSON), read here."""
    import json

    import numpy as np

    with np.load(path, allow_pickle=False) as data:
        return json.loads(str(data["meta"]))["tool"]


@check("second_toolpaths")
def _second_toolpaths():
    # A second toolpaths object with another tool: its own Name, folder, files and tool.
    doc = FreeCAD.getDocument("Flow")
    first = STATE["toolpaths"]
    digest = features.file_digest(features.toolpath_file(first))
    second = flow.toolpaths(
        doc, STATE["nominal"], tool_diameter_mm=4.0, scallop_mm=SCALLOP_MM, strategies=["tip"]
    )
    STATE["toolpaths2"] = second

    def tool(obj):
        comments = [c.Name for c in obj.Path.Commands if c.Name.startswith("(ball-end")]
        return {
            "name": obj.Name,
            "npz": obj.ToolpathFile,
            "data": obj.ToolpathData,
            "tc": obj.ToolController.Name,
            "tc_diameter": obj.ToolController.Tool.Diameter.Value,
            "bit": toolcontroller.bit_geometry(obj.ToolController),
            "engine_tool": _npz_tool(obj.ToolpathFile),
            "comment": comments[0] if comments else "",
        }

    return {
        "first": tool(first),
        "second": tool(second),
        "first_unchanged": digest == features.file_digest(features.toolpath_file(first)),
    }


@check("no_rerun")
def _no_rerun():
    # Touching the imports or changing how the Path is drawn runs no engine.
    doc = FreeCAD.getDocument("Flow")
    before = len(_engine_runs())
    for obj in (STATE["nominal"], STATE["scan"]):
        obj.touch()
    doc.recompute()
    after_touch = len(_engine_runs())
    moved = STATE["transfer"]
    g1_auto = sum(1 for c in moved.Path.Commands if c.Name == "G1")
    moved.Rotary = "none"
    doc.recompute()
    return {
        "runs_after_touch": after_touch - before,
        "runs_after_rotary": len(_engine_runs()) - after_touch,
        "rotary": moved.Rotary,
        "state": list(moved.State),
        "g1": [g1_auto, sum(1 for c in moved.Path.Commands if c.Name == "G1")],
        "invalid": [o.Name for o in doc.Objects if "Invalid" in o.State],
    }


@check("export")
def _export():
    # The 5-axis repair exports the engine's G-code (FreeCAD's post cannot carry the tool
    # axis); the transfer, with Rotary 'ab', goes through FreeCAD's post with A/B words.
    moved = STATE.get("transfer")
    if moved is not None:
        moved.Rotary = "ab"
        moved.Document.recompute()
    out = {}
    for name, obj in (("repair", STATE["repair"]), ("transfer", STATE.get("transfer"))):
        if obj is None:
            continue
        target = os.path.join(WORK, f"freecad_{name}_linuxcnc.ngc")
        text = flow.export_gcode([obj], target, post="linuxcnc")
        out[name] = {"file": target, "lines": text.count("\n")}
    return out


def _simulation_allowance(repair):
    """The finishing allowance the engine says it used (simulation.json), or None."""
    import json

    path = os.path.join(os.path.dirname(repair.CldataFile), "simulation.json")
    if not os.path.isfile(path):
        return None
    with open(path) as fh:
        report = json.load(fh)
    return report.get("program", {}).get("finish_allowance_mm")


@check("save_reopen")
def _save_reopen():
    doc = FreeCAD.getDocument("Flow")
    path = os.path.join(WORK, "flow.FCStd")
    names = sorted(o.Name for o in doc.Objects)
    doc.saveAs(path)
    FreeCAD.closeDocument(doc.Name)
    doc = FreeCAD.openDocument(path)
    repair = doc.getObject("RepairToolpath")
    info = {
        "names_equal": names == sorted(o.Name for o in doc.Objects),
        "repair": _path_info(repair),
        "tool_diameter": repair.ToolDiameter.Value,
        "scallop": repair.Scallop.Value,
        "finish_allowance": repair.FinishAllowance.Value,
        "simulation_allowance": _simulation_allowance(repair),
        "machine": repair.Machine,
        "dialect": repair.Dialect,
        "gouge_check": repair.GougeCheck,
        "nominal": repair.Nominal.Name,
        "scan": repair.Scan.Name,
        "deformed_points": repair.Deformed.Mesh.CountPoints,
        "tooltip": doc.getObject("RepairToolpath").getDocumentationOfProperty("Scallop"),
    }
    rec = doc.getObject("Reconstruction")
    if rec is not None:
        info["reconstruction"] = {"proxy": rec.Proxy.Type, "points": rec.Mesh.CountPoints}
    target = os.path.join(WORK, "freecad_repair_reopened.ngc")
    flow.export_gcode([repair], target, post="linuxcnc")
    info["reexport"] = target
    # Parametric: touch the transfer and recompute: the engine runs again.
    moved = doc.getObject("TransferredToolpaths")
    if moved is not None:
        before = moved.Moves
        moved.touch()
        doc.recompute()
        info["recompute"] = {
            "moves_before": before,
            "moves_after": moved.Moves,
            "state": list(moved.State),
        }
    return info


@check("moved_document")
def _moved_document():
    # Save, move the FCStd to another folder, lose the old output folders, reopen: the
    # bound toolpaths come from the FCStd and a re-run of the transfer works.
    import shutil

    doc = FreeCAD.ActiveDocument
    doc.save()
    source = doc.FileName
    FreeCAD.closeDocument(doc.Name)
    moved_dir = os.path.join(os.path.dirname(WORK), "moved_elsewhere")
    os.makedirs(moved_dir, exist_ok=True)
    target = os.path.join(moved_dir, "repair_moved.FCStd")
    shutil.copy(source, target)
    for name in ("NominalToolpaths", "NominalToolpaths001"):
        if os.path.isdir(os.path.join(WORK, name)):
            os.rename(os.path.join(WORK, name), os.path.join(WORK, f"gone_{name}"))
    preferences.save({"OutputFolder": ""})  # results next to the moved document
    doc = FreeCAD.openDocument(target)
    paths = doc.getObject("NominalToolpaths")
    moved = doc.getObject("TransferredToolpaths")
    before = len(_engine_runs())
    moved.InputsKey = ""  # as if an input had changed: the engine must run again
    moved.touch()
    doc.recompute()
    found = features.toolpath_file(paths)
    return {
        "toolpath_file": found,
        "toolpath_file_exists": os.path.isfile(found),  # checked here: FreeCAD removes it
        "old_file_exists": os.path.isfile(paths.ToolpathFile),
        "runs": _engine_runs()[before:],
        "moves": moved.Moves,
        "cldata": moved.CldataFile,
        "invalid": [o.Name for o in doc.Objects if "Invalid" in o.State],
    }


@check("engine_runs")
def _engine_runs_check():
    return _engine_runs()


@check("bad_input")
def _bad_input():
    doc = FreeCAD.ActiveDocument
    before = sorted(o.Name for o in doc.Objects)
    out = []
    cases = (
        (os.environ["BLADECAM_BAD_NOMINAL"], os.path.join(CASE, "scan.ply")),
        (os.path.join(CASE, "nominal.ply"), os.path.join(WORK, "missing_scan.ply")),
        (os.path.join(CASE, "nominal.ply"), os.environ["BLADECAM_BAD_SCAN"]),
    )
    for nominal, scan in cases:
        try:
            flow.run_flow(doc, nominal, scan, machine=MACHINE)
        except Exception as exc:
            out.append({"type": type(exc).__name__, "message": str(exc)})
        else:
            out.append({"type": "", "message": ""})
    return {"errors": out, "unchanged": before == sorted(o.Name for o in doc.Objects)}
