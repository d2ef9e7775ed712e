"""freecadcmd script: the addon loads, CLDATA becomes a Path object, FreeCAD's posts export it.

Environment: BLADECAM_RESULT (JSON out), BLADECAM_CLDATA (a CLDATA file), BLADECAM_WORK
(output folder), BLADECAM_ENGINE (the engine: it reads scans and CLDATA for the workbench).
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common  # noqa: E402
import FreeCAD  # noqa: E402
from _common import check  # noqa: E402

WORK = os.environ["BLADECAM_WORK"]


@check("loaded_as_mod")
def _loaded_as_mod():
    # Init.py of the Mod ran if its import type is registered.
    return {
        "json_importers": FreeCAD.getImportType("json"),
        "case_importers": FreeCAD.getImportType("bladecam.json"),
        "gui_up": bool(FreeCAD.GuiUp),
    }


_common.ensure_addon_on_path()


@check("modules")
def _modules():
    import BladeCAM
    from BladeCAM import (  # noqa: F401  # noqa: F401
        case_import,
        colours,
        engine,
        features,
        flow,
        importers,
        jobs,
        preferences,
    )

    return {"version": BladeCAM.__version__, "file": BladeCAM.__file__}


@check("metadata")
def _metadata():
    meta = FreeCAD.Metadata(os.path.join(_common.addon_dir(), "package.xml"))
    content = meta.Content
    workbenches = content.get("workbench", [])
    return {
        "name": meta.Name,
        "version": meta.Version,
        "workbench_classnames": [w.Classname for w in workbenches],
        "workbench_depends": [[d["package"] for d in w.Depend] for w in workbenches],
        "workbench_optional": [
            [d["package"] for d in w.Depend if d.get("optional")] for w in workbenches
        ],
        "workbench_subdirectories": [w.Subdirectory for w in workbenches],
        "icon": meta.Icon,
        "freecadmin": meta.FreeCADMin,
        "depends": [d["package"] for d in meta.Depend],
    }


@check("repair_from_engine_files")
def _repair_from_engine_files():
    # A Repair object filled from engine-style result files (no engine run): CLDATA -> Path,
    # the tool controller, the deformed mesh; then FreeCAD's three posts.
    from BladeCAM import features, flow, preferences

    preferences.save({"EnginePath": os.environ.get("BLADECAM_ENGINE", "")})
    doc = FreeCAD.newDocument("CL")
    nominal = flow.import_nominal(doc, os.environ["BLADECAM_MESH"])
    scan = flow.import_scan(doc, os.environ["BLADECAM_POINTS"])
    files = {
        "mesh": os.environ["BLADECAM_MESH"],
        "cldata": os.environ["BLADECAM_CLDATA"],
        "gcode": "",
        "simulation_file": "",
        "simulation_png": "",
        "report": {"max_gouge_mm": 0.0},
        "seconds": 0.0,
    }
    with flow.transaction(doc, "repair"):
        obj = features.make_repair(
            doc, nominal, scan, files=files, tool_diameter_mm=6.0, rotary="ab"
        )
    commands = obj.Path.Commands
    feeds = [c.Parameters["F"] for c in commands if c.Name == "G1"]
    tc = obj.ToolController
    out = {}
    for post in ("linuxcnc", "fanuc", "grbl"):
        target = os.path.join(WORK, f"cl_{post}.ngc")
        text = flow.export_gcode([obj], target, post=post)
        out[post] = {"file": target, "lines": text.count("\n")}
    out["linuxcnc_text"] = flow.export_gcode([obj], "-", post="linuxcnc")
    return {
        "type": obj.TypeId,
        "obj_moves": obj.Moves,
        "first_g0": commands[[c.Name for c in commands].index("G0")].Parameters,
        "commands": len(commands),
        "feed_mm_per_s": feeds[:3],
        "names": [c.Name for c in commands][:12],
        "tool_controller": None
        if tc is None
        else {
            "number": tc.ToolNumber,
            "diameter": tc.Tool.Diameter.Value,
            "spindle": tc.SpindleSpeed,
            "path": [c.Name for c in tc.Path.Commands],
        },
        "coolant": obj.CoolantMode,
        "deformed_points": obj.Deformed.Mesh.CountPoints,
        "nominal_points": nominal.Mesh.CountPoints,
        "scan_points": scan.Points.CountPoints,
        "summary": obj.Summary,
        "posts": out,
        "undo_names": doc.UndoNames,
    }


@check("multi_axis_auto")
def _multi_axis_auto():
    # Rotary auto on a tilted program: the tips in the Path, the axis drawn beside, and no
    # FreeCAD post (it would drop the axis).
    from BladeCAM import features, flow

    doc = FreeCAD.getDocument("CL")
    files = {"mesh": os.environ["BLADECAM_MESH"], "cldata": os.environ["BLADECAM_CLDATA"]}
    files.update(gcode="", simulation_file="", simulation_png="", report={}, seconds=0.0)
    with flow.transaction(doc, "auto"):
        obj = features.make_repair(
            doc, doc.getObject("Nominal"), doc.getObject("Scan"), files=files, name="Auto"
        )
    try:
        flow.export_gcode([obj], "-", post="linuxcnc")
        refused = ""
    except flow.WorkbenchInputError as exc:
        refused = str(exc)
    axes = obj.ToolAxes
    return {
        "multi_axis": obj.MultiAxis,
        "ab_words": sum(1 for c in obj.Path.Commands if "A" in c.Parameters),
        "axes_edges": len(axes.Shape.Edges) if axes is not None else 0,
        "axes": [list(e.Vertexes[1].Point - e.Vertexes[0].Point) for e in axes.Shape.Edges]
        if axes is not None
        else [],
        "refused": refused,
    }


@check("job")
def _job():
    # The Repair object as a Path Job posted by FreeCAD's own Job post machinery.
    from BladeCAM import flow
    from BladeCAM import job as path_job

    doc = FreeCAD.getDocument("CL")
    repair = doc.getObject("RepairToolpath")
    with flow.transaction(doc, "job"):
        jobs = path_job.make_jobs(doc, repair)
    target = os.path.join(WORK, "job_linuxcnc.ngc")
    text = flow.export_job(jobs[0], target, post="linuxcnc")
    job = jobs[0]
    return {
        "count": len(jobs),
        "type": job.TypeId,
        "tools": [tc.Name for tc in job.Tools.Group],
        "tc": repair.ToolController.Name,
        "operations": [op.Name for op in job.Operations.Group],
        "repair": repair.Name,
        "file": target,
        "lines": text.count("\n"),
        "touched": [o.Name for o in doc.Objects if "Touched" in o.State],
        "stock_source": job.Stock.StockSource,
    }


@check("job_deposit_stock")
def _job_deposit_stock():
    # Engine output with deposited.ply (the part as welded): the Job's Stock is that solid,
    # not the scan's hull; a deposited.ply that is not a closed mesh falls back to the hull.
    import json

    from BladeCAM import features, flow
    from BladeCAM import job as path_job

    doc = FreeCAD.getDocument("CL")
    probes = [FreeCAD.Vector(*p) for p in json.loads(os.environ["BLADECAM_RING_PROBES"])]
    out = {}
    for name, deposited in (
        ("Welded", os.environ["BLADECAM_RING_DEPOSITED"]),
        ("Open", os.environ["BLADECAM_OPEN_MESH"]),
    ):
        files = {"mesh": os.environ["BLADECAM_RING"], "cldata": os.environ["BLADECAM_CLDATA"]}
        files.update(gcode="", simulation_file="", simulation_png="", report={}, seconds=0.0)
        files["deposited"] = deposited
        with flow.transaction(doc, name):
            obj = features.make_repair(
                doc, doc.getObject("Nominal"), doc.getObject("Scan"), files=files, name=name
            )
            (job,) = path_job.make_jobs(doc, obj)
        shape = job.Stock.Shape
        box = shape.BoundBox
        out[name] = {
            "deposited_file": obj.DepositedFile,
            "source": job.Stock.StockSource,
            "stock_type": job.Stock.StockType,
            "closed": shape.isClosed(),
            "valid": shape.isValid(),
            "solids": len(shape.Solids),
            "volume": shape.Volume,
            "box": [box.XMin, box.YMin, box.ZMin, box.XMax, box.YMax, box.ZMax],
            "inside": [shape.isInside(p, 1e-4, True) for p in probes],
        }
    return out


@check("job_stock_refresh")
def _job_stock_refresh():
    # A Repair whose result is replaced (a recompute on another scan) welds another
    # deposit: its Job's Stock follows, in place; the same result again changes nothing.
    from BladeCAM import features, flow
    from BladeCAM import job as path_job

    doc = FreeCAD.getDocument("CL")
    files = {"mesh": os.environ["BLADECAM_RING"], "cldata": os.environ["BLADECAM_CLDATA"]}
    files.update(gcode="", simulation_file="", simulation_png="", report={}, seconds=0.0)
    files["deposited"] = os.environ["BLADECAM_RING"]  # first run: the bare ring
    with flow.transaction(doc, "Refresh"):
        obj = features.make_repair(
            doc, doc.getObject("Nominal"), doc.getObject("Scan"), files=files, name="Refresh"
        )
        (job,) = path_job.make_jobs(doc, obj)
    first = {"name": job.Stock.Name, "volume": job.Stock.Shape.Volume}
    with flow.transaction(doc, "Refresh again"):
        features.apply_repair(obj, dict(files, deposited=os.environ["BLADECAM_RING_DEPOSITED"]))
        second = {"name": job.Stock.Name, "volume": job.Stock.Shape.Volume}
        unchanged = path_job.refresh_stocks(obj)
    return {
        "first": first,
        "second": second,
        "source": job.Stock.StockSource,
        "again": [j.Name for j in unchanged],
        "touched": [o.Name for o in (job, job.Stock) if "Touched" in o.State],
    }


@check("deposit_decimated")
def _deposit_decimated():
    # A deposit mesh above the triangle limit is decimated (FreeCAD's Mesh.decimate) before
    # its B-rep is made; the limit is lowered here so that a small sphere crosses it.
    from BladeCAM import job as path_job

    limit = path_job.STOCK_MAX_TRIANGLES
    path_job.STOCK_MAX_TRIANGLES = 500
    try:
        solid = path_job.deposit_solid(os.environ["BLADECAM_FINE_DEPOSITED"])
    finally:
        path_job.STOCK_MAX_TRIANGLES = limit
    return {
        "valid": solid.isValid(),
        "closed": solid.isClosed(),
        "faces": len(solid.Faces),
        "volume": solid.Volume,
        "limit": 500,
    }


@check("cancel")
def _cancel():
    # The task panel's Cancel (jobs.request_cancel) stops a running engine.
    import threading
    import time

    from BladeCAM import jobs

    out = os.path.join(WORK, "cancelled_case")
    timer = threading.Timer(1.0, jobs.request_cancel)  # the engine is still starting or working
    start = time.monotonic()
    timer.start()
    try:
        jobs.blade_cam(["make-case", out], label="a long run (default case)")
        message = ""
    except jobs.EngineError as exc:
        message = str(exc)
    finally:
        timer.cancel()
    return {"message": message, "seconds": time.monotonic() - start, "busy": jobs.busy()}


@check("bad_cldata_leaves_document_unchanged")
def _bad_cldata():
    from BladeCAM import features, flow

    doc = FreeCAD.getDocument("CL")
    before = [o.Name for o in doc.Objects]
    bad = os.path.join(WORK, "bad.cl")
    with open(bad, "w", encoding="utf-8") as handle:
        handle.write("FEDRAT/100,MMPM\nGOTO/1,2\n")
    files = {"mesh": os.environ["BLADECAM_MESH"], "cldata": bad, "gcode": "", "report": {}}
    files.update(simulation_file="", simulation_png="", seconds=0.0)
    try:
        with flow.transaction(doc, "repair"):
            features.make_repair(doc, doc.getObject("Nominal"), doc.getObject("Scan"), files=files)
    except flow.EngineError as exc:
        message = str(exc)
    else:
        message = ""
    return {"message": message, "unchanged": before == [o.Name for o in doc.Objects]}


@check("step_nominal")
def _step_nominal():
    from BladeCAM import flow

    doc = FreeCAD.newDocument("Step")
    obj = flow.import_nominal(doc, os.environ["BLADECAM_STEP"])
    return {
        "type": obj.TypeId,
        "facets": obj.Mesh.CountFacets,
        "volume": obj.Mesh.Volume,
        "source": obj.SourceFile,
    }


@check("bad_files")
def _bad_files():
    from BladeCAM import flow

    doc = FreeCAD.newDocument("Bad")
    out = {}
    for key, func, path in (
        ("nominal_not_mesh", flow.import_nominal, os.environ["BLADECAM_NOT_MESH"]),
        ("nominal_suffix", flow.import_nominal, os.environ["BLADECAM_CLDATA"]),
        ("scan_not_points", flow.import_scan, os.environ["BLADECAM_NOT_POINTS"]),
    ):
        try:
            func(doc, path)
            out[key] = ""
        except Exception as exc:
            out[key] = f"{type(exc).__name__}: {exc}"
    out["objects"] = [o.Name for o in doc.Objects]
    return out


@check("case_import_and_colours")
def _case_import_and_colours():
    # File > Open of a case.json (Init.py's importer), then deviation colours on a mesh.
    import importlib

    from BladeCAM import colours

    module = importlib.import_module(FreeCAD.getImportType("bladecam.json")[-1])
    doc = module.open(os.environ["BLADECAM_CASE_JSON"])
    nominal = doc.getObject("Nominal")
    n = nominal.Mesh.CountPoints
    colours.apply_vertex_colours(nominal, [i / n for i in range(n)], vmax=1.0)
    try:
        colours.apply_vertex_colours(nominal, [0.0])
        wrong = ""
    except ValueError as exc:
        wrong = str(exc)
    try:
        module.open(os.environ["BLADECAM_FOREIGN_JSON"])
        foreign = ""
    except Exception as exc:
        foreign = str(exc)
    return {
        "foreign": foreign,
        "module": module.__name__,
        "objects": sorted(o.Name for o in doc.Objects),
        "colours": len(nominal.VertexColors),
        "first": list(nominal.VertexColors[0])[:3],
        "last": list(nominal.VertexColors[-1])[:3],
        "wrong": wrong,
    }
