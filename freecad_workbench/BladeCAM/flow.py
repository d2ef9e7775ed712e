"""The BladeCAM steps as plain functions for commands, macros and the Python console.

Every function runs the engine first and changes the document only afterwards, inside an
undo transaction; on any error the transaction is aborted and objects it added are removed,
so a failure leaves the document as it was. Errors are :class:`EngineError` (engine's own
``blade-cam: error: ...`` line) or :class:`WorkbenchInputError`.

Example (FreeCAD Python console or macro)::

    import BladeCAM.flow as flow
    doc = App.newDocument("Repair")
    objs = flow.run_flow(doc, "case/nominal.ply", "case/scan.ply", machine="generic-5axis-ac-trt")
    flow.export_gcode([objs["repair"]], "/tmp/repair.ngc", post="linuxcnc")

On a 3-axis machine (``machine="generic-3axis"``) the engine machines the blade in two
set-ups; ``objs["setups"]`` holds one Path per set-up (*Repair setup 1*, *Repair setup 2*)
and :func:`export_setups` posts each to its own file::

    flow.export_setups(objs["repair"], "/tmp/repair.ngc")  # repair_setup1.ngc, ...
"""

from __future__ import annotations

import contextlib
import os
import tempfile

import FreeCAD

from . import colours, features, importers, jobs, pathing, posts, runners
from . import job as path_job
from .importers import WorkbenchInputError

__all__ = [
    "EngineError",
    "WorkbenchInputError",
    "export_gcode",
    "export_job",
    "export_setups",
    "import_nominal",
    "import_scan",
    "post_module",
    "reconstruct",
    "repair",
    "run_flow",
    "show_deviation",
    "toolpaths",
    "transaction",
    "transfer",
]

EngineError = jobs.EngineError
POSTS = posts.POSTS
post_module = posts.post_module


@contextlib.contextmanager
def transaction(doc, name: str):
    """Undo transaction that leaves ``doc`` unchanged when the body raises."""
    before = {o.Name for o in doc.Objects}
    doc.openTransaction(name)
    try:
        yield
    except BaseException:
        doc.abortTransaction()
        for obj_name in [o.Name for o in doc.Objects if o.Name not in before]:
            with contextlib.suppress(Exception):
                doc.removeObject(obj_name)
        raise
    doc.commitTransaction()


def import_nominal(doc, path: str, *, name: str = "Nominal"):
    """Add the nominal model file as a Mesh (see :func:`importers.import_nominal`)."""
    with transaction(doc, "Import nominal"):
        obj = importers.import_nominal(doc, path, name=name)
    _settle(obj)
    return obj


def _settle(obj) -> None:
    """Recompute this object only and clear its touch mark: left touched, the next
    document recompute would also recompute every BladeCAM object that links to it."""
    obj.recompute()
    obj.purgeTouched()


def import_scan(doc, path: str, *, name: str = "Scan"):
    """Add the scan file as Points (see :func:`importers.import_scan`)."""
    with transaction(doc, "Import scan"):
        obj = importers.import_scan(doc, path, name=name)
    _settle(obj)
    return obj


def reconstruct(doc, nominal, scan, *, name: str = "Reconstruction"):
    """Reconstruct the deformed model from a nominal Mesh and a scan Points object."""
    name = features.unique_name(doc, name)
    folder = features.output_folder(doc, name)
    result = features.compute_reconstruction(
        importers.engine_file(nominal, folder), importers.engine_file(scan, folder), folder
    )
    with transaction(doc, "Reconstruct deformed model"):
        obj = features.make_reconstruction(doc, nominal, scan, name=name, result=result)
    return obj


def toolpaths(doc, nominal, *, name: str = "NominalToolpaths", **params):
    """Nominal toolpaths on a nominal Mesh (``blade-cam toolpaths``).

    ``params``: ``tool_diameter_mm``, ``scallop_mm``, ``strategies``, ``output_folder``,
    ``rotary``.
    """
    name = features.unique_name(doc, name)
    folder = features.output_folder(doc, name, str(params.get("output_folder") or ""))
    files = features.compute_toolpaths(
        importers.engine_file(nominal, folder),
        folder,
        tool_diameter_mm=params.get("tool_diameter_mm"),
        scallop_mm=params.get("scallop_mm"),
        strategies=tuple(params.get("strategies") or ()),
    )
    with transaction(doc, "Nominal toolpaths"):
        obj = features.make_toolpaths(doc, nominal, name=name, files=files, **params)
    FreeCAD.Console.PrintMessage(f"BladeCAM: {obj.Label}: {obj.Moves} moves on the nominal\n")
    return obj


def transfer(
    doc,
    toolpaths_obj,
    deformed,
    scan,
    *,
    clip: bool = True,
    name: str = "TransferredToolpaths",
    **params,
):
    """Transfer nominal toolpaths onto a deformed model and clip them to the deposit."""
    name = features.unique_name(doc, name)
    folder = features.output_folder(doc, name, str(params.get("output_folder") or ""))
    paths_file = features.toolpath_file(toolpaths_obj)
    if not paths_file:
        raise WorkbenchInputError(
            "transfer: select nominal toolpaths made by 'Make nominal toolpaths'"
        )
    files = features.compute_transfer(
        paths_file,
        importers.engine_file(deformed, folder),
        folder,
        scan_file=importers.engine_file(scan, folder) if scan is not None else "",
        clip=clip,
    )
    with transaction(doc, "Transfer and clip"):
        obj = features.make_transfer(
            doc, toolpaths_obj, deformed, scan, name=name, files=files, clip=clip, **params
        )
    FreeCAD.Console.PrintMessage(f"BladeCAM: {obj.Label}: {obj.Moves} moves on the deposit\n")
    return obj


def repair(doc, nominal, scan, *, name: str = "RepairToolpath", **params):
    """Repair toolpath (transfer, clip, simulate, post) for a nominal Mesh and a scan.

    ``params``: ``tool_diameter_mm``, ``scallop_mm``, ``finish_allowance_mm`` (None: the
    engine's repair defaults), ``machine``, ``dialect``, ``output_folder``, ``rotary``,
    ``toolpaths`` (a Toolpaths object to use; its tool controller is shared),
    ``reconstruction`` (a Reconstruction: no second reconstruction).
    """
    name = features.unique_name(doc, name)
    folder = features.output_folder(doc, name, str(params.get("output_folder") or ""))
    rec = params.get("reconstruction")
    files = features.compute_repair(
        importers.engine_file(nominal, folder),
        importers.engine_file(scan, folder),
        folder,
        machine=str(params.get("machine") or ""),
        dialect=str(params.get("dialect") or "linuxcnc"),
        tool_diameter_mm=params.get("tool_diameter_mm"),
        scallop_mm=params.get("scallop_mm"),
        toolpaths_file=features.toolpath_file(params.get("toolpaths")),
        deformed_file=importers.engine_file(rec, folder) if rec is not None else "",
        gouge_check=bool(params.get("gouge_check", True)),
        strategies=tuple(params.get("strategies") or ()),
        finish_allowance_mm=params.get("finish_allowance_mm"),
    )
    with transaction(doc, "Repair toolpath"):
        obj = features.make_repair(doc, nominal, scan, name=name, files=files, **params)
        path_job.make_jobs(doc, obj)
    _report_repair(obj)
    return obj


def _report_repair(obj) -> None:
    lines = features.setup_lines(obj)
    if lines:
        where = f"{len(lines)} set-ups (one G-code per set-up, the part turned in between)"
    else:
        where = f"G-code {obj.GcodeFile or '(none)'}"
    FreeCAD.Console.PrintMessage(
        f"BladeCAM: {obj.Label}: {obj.Moves} moves, {where}"
        + (f"; {obj.Summary}" if obj.Summary else "")
        + "\n"
    )
    for line in lines:
        FreeCAD.Console.PrintMessage(f"BladeCAM:   {line}\n")


def run_flow(doc, nominal_path: str, scan_path: str, **params) -> dict:
    """Whole flow from files: import nominal and scan, reconstruct, repair toolpath.

    The engine runs once (``blade-cam repair``) on the files themselves; the document gets
    ``Nominal`` (Mesh), ``Scan`` (Points), ``Deformed`` (Mesh) and ``RepairToolpath``
    (Path) only when it succeeded; on a 3-axis machine also one Path per set-up
    (*Repair setup N*, see :mod:`BladeCAM.features`).

    Parameters
    ----------
    doc : App.Document
    nominal_path, scan_path : str
        Nominal model (STEP or mesh) and scan points.
    **params
        ``tool_diameter_mm``, ``scallop_mm``, ``finish_allowance_mm`` (None: the engine's
        repair defaults), ``machine``, ``dialect``, ``output_folder``, ``rotary``,
        ``gouge_check`` (default True), ``strategies`` (default: the engine's).

    Returns
    -------
    dict
        ``nominal``, ``scan``, ``deformed``, ``repair`` objects, ``setups`` (list of
        the set-up Paths, empty for a one-program machine) and ``jobs`` (the Path Jobs:
        one per set-up, or one; see :mod:`BladeCAM.job`).
    """
    nominal_file = importers._check_file(nominal_path, importers.mesh_suffixes(), "nominal model")
    scan_file = importers._check_file(scan_path, importers.point_suffixes(), "scan")
    name = features.unique_name(doc, "RepairToolpath")
    folder = features.output_folder(doc, name, str(params.get("output_folder") or ""))
    files = features.compute_repair(
        str(nominal_file.resolve()),
        str(scan_file.resolve()),
        folder,
        machine=str(params.get("machine") or ""),
        dialect=str(params.get("dialect") or "linuxcnc"),
        tool_diameter_mm=params.get("tool_diameter_mm"),
        scallop_mm=params.get("scallop_mm"),
        gouge_check=bool(params.get("gouge_check", True)),
        strategies=tuple(params.get("strategies") or ()),
        finish_allowance_mm=params.get("finish_allowance_mm"),
    )
    with transaction(doc, "BladeCAM repair flow"):
        nominal = importers.import_nominal(doc, str(nominal_file))
        scan = importers.import_scan(doc, str(scan_file))
        obj = features.make_repair(doc, nominal, scan, name=name, files=files, **params)
        made = path_job.make_jobs(doc, obj)
    for item in (nominal, scan):
        _settle(item)
    _report_repair(obj)
    if FreeCAD.GuiUp:
        _style_flow_view(nominal, scan, obj)
    return {
        "nominal": nominal,
        "scan": scan,
        "deformed": obj.Deformed,
        "repair": obj,
        "setups": list(obj.SetupPaths),
        "jobs": made,
    }


def _style_flow_view(nominal, scan, repair_obj) -> None:
    """Show the result: deformed blade and repair toolpath; inputs hidden (toggle: Space)."""
    with contextlib.suppress(Exception):
        nominal.ViewObject.Visibility = False
        scan.ViewObject.Visibility = False
        scan.ViewObject.PointSize = 1.0
        repair_obj.Deformed.ViewObject.ShapeColor = (0.72, 0.75, 0.82)
        view = repair_obj.ViewObject
        if hasattr(view, "NormalColor"):
            view.NormalColor = (0.85, 0.15, 0.1)
        import FreeCADGui

        FreeCADGui.activeDocument().activeView().viewIsometric()
        FreeCADGui.SendMsgToActiveView("ViewFit")


def show_deviation(doc, model, reference, *, labels_file: str = "", name: str = "Deviation"):
    """Compare ``model`` with ``reference`` (``blade-cam compare``) and colour ``model``.

    Writes ``compare.json`` and ``compare.png`` in the model's output folder; when the JSON
    holds one value per vertex of ``model`` those become vertex colours (blue 0 → red max),
    and in the GUI the PNG opens in an image view.

    Returns
    -------
    dict
        ``json`` and ``png`` paths, ``report`` (dict), ``coloured`` (bool).
    """
    folder = features.output_folder(doc, f"{name}_{model.Name}")
    model_file = importers.engine_file(model, folder)
    reference_file = importers.engine_file(reference, folder)
    out_json = os.path.join(folder, "compare.json")
    out_png = os.path.join(folder, "compare.png")
    args = ["compare", model_file, reference_file, "--json", out_json, "--png", out_png]
    args.append("--per-vertex")  # each vertex's error: the colour map
    if not labels_file:  # a blade_cam case folder: per-region statistics from its case.json
        candidate = os.path.join(os.path.dirname(reference_file), "case.json")
        labels_file = candidate if os.path.isfile(candidate) else ""
    if labels_file:
        args += ["--labels", labels_file]
    jobs.blade_cam(args, label="deviation map")
    report = runners.read_json(out_json)
    values = colours.find_vertex_values(report, model.Mesh.CountPoints)
    coloured = False
    with transaction(doc, "Deviation colour map"):
        if values is not None:
            colours.apply_vertex_colours(model, values)
            coloured = True
    FreeCAD.Console.PrintMessage(f"BladeCAM: deviation {features.summarise(report)}\n")
    if FreeCAD.GuiUp and os.path.isfile(out_png):
        with contextlib.suppress(Exception):
            import ImageGui

            ImageGui.open(out_png)
    return {"json": out_json, "png": out_png, "report": report, "coloured": coloured}


def _warn_setups(objects) -> None:
    """Warn when an export mixes frames a 3-axis operator must keep apart."""
    for obj in objects:
        kids = list(getattr(obj, "SetupPaths", []) or [])
        if kids:
            FreeCAD.Console.PrintWarning(
                f"BladeCAM: {obj.Label} holds all {len(kids)} set-ups in the scan frame with "
                "A/B tilts; for the 3-axis machine export "
                + ", ".join(repr(k.Label) for k in kids)
                + " (export_setups)\n"
            )
    numbers = {getattr(o, "SetupNumber", 0) for o in objects} - {0}
    if len(numbers) > 1:
        FreeCAD.Console.PrintWarning(
            "BladeCAM: one file with several set-ups: each set-up is in its own machine "
            "frame and the part is turned in between; export them one by one\n"
        )


def _multi_axis_export(objects, path: str, post: str) -> str | None:
    """A tilted program (Rotary auto) is not FreeCAD's to post: its engine G-code, or None.

    FreeCAD's posts write XYZ (or A/B words they do not turn into a machine's rotary
    positions): a Repair with the engine's G-code for its 4/5-axis machine exports that file
    (with a note); anything else tilted is refused, naming what to do.
    """
    refused = pathing.refuse_freecad_post(objects)
    if not refused:
        return None
    gcode = getattr(refused[0], "GcodeFile", "")
    if len(objects) == 1 and gcode and os.path.isfile(gcode):
        with open(gcode, encoding="utf-8") as handle:
            text = handle.read()
        if path != "-":
            with open(path, "w", encoding="utf-8") as out:
                out.write(text)
        FreeCAD.Console.PrintWarning(
            f"BladeCAM: {refused[0].Label} is a multi-axis program: FreeCAD's {post} post "
            "cannot carry its tool axis; wrote the engine's G-code for the machine "
            f"({os.path.basename(gcode)}, kinematics done, checked with rs274)"
            + (f" to {path}" if path != "-" else "")
            + "\n"
        )
        return text
    names = ", ".join(o.Label for o in refused)
    raise WorkbenchInputError(
        f"export G-code: {names}: multi-axis program; FreeCAD's posts cannot carry its tool "
        "axis: export the engine's G-code (Simulate / Repair flow), or set Rotary to 'ab' "
        "for A/B tilt words"
    )


def export_setups(repair_obj, path: str, *, post: str = "linuxcnc", args: str = "") -> list:
    """Export each set-up Path of a Repair object to its own file.

    Parameters
    ----------
    repair_obj : Repair object
        With ``SetupPaths`` (3-axis machine); without, the object itself goes to ``path``.
    path : str
        File name; set-up N goes to ``<stem>_setup<N><suffix>`` (``repair.ngc`` ->
        ``repair_setup1.ngc``).
    post, args
        As :func:`export_gcode`.

    Returns
    -------
    list of str
        The files written.
    """
    kids = list(getattr(repair_obj, "SetupPaths", []) or [])
    if not kids:
        export_gcode([repair_obj], path, post=post, args=args)
        return [path]
    stem, suffix = os.path.splitext(path)
    written = []
    for kid in kids:
        target = f"{stem}_setup{kid.SetupNumber}{suffix or '.ngc'}"
        export_gcode([kid], target, post=post, args=args)
        written.append(target)
    return written


def export_gcode(objects, path: str = "-", *, post: str = "linuxcnc", args: str = "") -> str:
    """Export Path objects through a FreeCAD post-processor.

    Parameters
    ----------
    objects : list of Path objects
    path : str
        Output file, or ``"-"`` to only return the text.
    post : {"linuxcnc", "fanuc", "grbl"}
    args : str
        Extra post arguments (``--no-show-editor`` is always added).

    Returns
    -------
    str
        The G-code.
    """
    objects = list(objects)
    if not objects or not all(hasattr(o, "Path") for o in objects):
        raise WorkbenchInputError("export G-code: select one or more Path objects")
    engine_text = _multi_axis_export(objects, path, post)
    if engine_text is not None:
        return engine_text
    _warn_setups(objects)
    module = post_module(post)
    ordered = []
    for obj in objects:  # tool controllers go first, as in a Path Job
        tc = getattr(obj, "ToolController", None)
        for item in (tc, obj):
            if item is not None and item not in ordered:
                ordered.append(item)
    target = path
    if path == "-":  # some posts (grbl) always write a file: use a temporary one
        handle, target = tempfile.mkstemp(suffix=".ngc", prefix="bladecam_post_")
        os.close(handle)
    try:
        text = module.export(ordered, target, f"--no-show-editor {args}".strip())
        if text is None and os.path.isfile(target):
            with open(target, encoding="utf-8") as handle:
                text = handle.read()
    finally:
        if path == "-":
            os.remove(target)
    if not text:
        raise WorkbenchInputError(f"export G-code: the {post} post produced no output")
    FreeCAD.Console.PrintMessage(
        f"BladeCAM: {post} post wrote {text.count(chr(10))} lines"
        + (f" to {path}" if path != "-" else "")
        + "\n"
    )
    return text


def export_job(job, path: str = "-", *, post: str = "linuxcnc") -> str:
    """Post a Path Job with FreeCAD's own Job post machinery (see :func:`job.export_job`).

    A Job whose operation is a multi-axis program (Rotary auto) exports the engine's G-code
    instead, with a note (see :func:`export_gcode`).
    """
    engine_text = _multi_axis_export(list(job.Operations.Group), path, post)
    if engine_text is not None:
        return engine_text
    text = path_job.export_job(job, path, post=post)
    if not text:
        raise WorkbenchInputError(f"export G-code: the {post} post produced no output")
    return text
