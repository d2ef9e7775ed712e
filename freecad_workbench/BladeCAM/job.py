"""A BladeCAM repair as FreeCAD Path/CAM Jobs, so FreeCAD's Post, Simulator and Sanity work.

One Job per program frame: a 4/5-axis repair is one Job whose operation is the repair Path
(scan frame, A/B tool tilts); a 3-axis repair is one Job per set-up whose operation is that
set-up's Path in its machine frame. Each Job has

- Model: the deformed blade (the Job's clone of it, placed in the set-up's machine frame);
- Stock: the as-welded part, a solid (``Part::Feature``, stock type "Unknown" as
  FreeCAD's "existing solid" stock) in the same frame, so the weld deposit is inside it
  and the simulator cuts it away: the engine's ``deposited.ply`` (the deformed model with
  the deposit raised to the scanned weld surface) where the repair wrote one; else (an
  older output folder) bounded by the scan points' convex hull, which also fills the
  blade's concave side; a box around the scan plus a margin where SciPy's hull is not
  available;
- SetupSheet: clearance and safe heights above the stock (``ClearanceHeightOffset``,
  ``SafeHeightOffset``), which FreeCAD's post uses for its fixture move;
- Tools: the repair's ToolController (FreeCAD's own default one is removed; a second
  set-up's Job gets a copy, since a ToolController belongs to one Job).

The module names moved between versions (``PathScripts.PathJob`` in 0.20/0.21,
``Path.Main.Job`` in 1.x); they are looked up, never assumed.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
import tempfile

import FreeCAD

from . import toolcontroller

__all__ = [
    "CLEARANCE_OFFSET_MM",
    "SAFE_OFFSET_MM",
    "MESH_SHAPE_TOLERANCE_MM",
    "STOCK_DECIMATE_TOLERANCE_MM",
    "STOCK_MARGIN_MM",
    "STOCK_MAX_TRIANGLES",
    "deposit_solid",
    "export_job",
    "job_module",
    "make_jobs",
    "refresh_stocks",
    "stock_key",
]

#: SetupSheet heights above the stock top (mm) and the stock's margin around the scan.
CLEARANCE_OFFSET_MM = 10.0
SAFE_OFFSET_MM = 5.0
STOCK_MARGIN_MM = 1.0
#: Tolerance (mm) of the B-rep made from the deposit mesh's triangles (they share their
#: vertices exactly; 0.20 sews them at it).
MESH_SHAPE_TOLERANCE_MM = 0.01
#: A deposit mesh with more triangles is decimated (FreeCAD's ``Mesh.decimate``) before its
#: B-rep is made: measured on FreeCAD 0.20.2, the default case's 57,476 triangles took more
#: than 10 min as a B-rep (not finished); decimated to 8,620 in 0.2 s, 17 s as a solid, its
#: volume within 0.001 % of the mesh's. A stock needs no finer surface.
STOCK_MAX_TRIANGLES = 10_000
#: Largest distance (mm) the decimation may move the deposit surface.
STOCK_DECIMATE_TOLERANCE_MM = 0.01


def job_module():
    """FreeCAD's Job module (``Path.Main.Job`` 1.x, ``PathScripts.PathJob`` 0.20); None."""
    for name in ("Path.Main.Job", "PathScripts.PathJob"):
        try:
            return importlib.import_module(name)
        except ImportError:
            continue
    return None


def _stock_template(points, matrix) -> dict:
    """Job template: a box Stock around ``points`` mapped by ``matrix``, the SetupSheet."""
    xs, ys, zs = [], [], []
    for p in points:
        q = matrix.multiply(p)
        xs.append(q.x)
        ys.append(q.y)
        zs.append(q.z)
    m = STOCK_MARGIN_MM
    lo = (min(xs) - m, min(ys) - m, min(zs) - m)
    size = (max(xs) - min(xs) + 2 * m, max(ys) - min(ys) + 2 * m, max(zs) - min(zs) + 2 * m)
    return {
        "Version": 1,
        "Stock": {
            "version": 1,
            "create": "CreateBox",
            "length": f"{size[0]:.6f} mm",
            "width": f"{size[1]:.6f} mm",
            "height": f"{size[2]:.6f} mm",
            "posX": lo[0],
            "posY": lo[1],
            "posZ": lo[2],
            "rotX": 0.0,
            "rotY": 0.0,
            "rotZ": 0.0,
            "rotW": 1.0,
        },
        "SetupSheet": {
            "ClearanceHeightOffset": f"{CLEARANCE_OFFSET_MM:.2f} mm",
            "SafeHeightOffset": f"{SAFE_OFFSET_MM:.2f} mm",
        },
    }


def _hull_triangles(xyz):
    """Outward-oriented triangles ``(m, 3, 3)`` of the convex hull of ``xyz`` (k, 3); None.

    None when SciPy is missing or the points span no volume.
    """
    try:
        import numpy as np
        from scipy.spatial import ConvexHull
    except ImportError:
        return None
    try:
        hull = ConvexHull(xyz)
    except (RuntimeError, ValueError):  # QhullError (a RuntimeError): flat or too few points
        return None
    tri = xyz[hull.simplices]
    # Qhull's facet equations: outward normal n and offset, n . x + offset <= 0 inside.
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", normals, hull.equations[:, :3]) < 0
    tri[flip] = tri[flip][:, ::-1]
    return tri


def _hull_solid(points, matrix):
    """The solid bounded by the convex hull of ``points`` mapped by ``matrix``; None."""
    import numpy as np
    import Part

    xyz = np.array([tuple(matrix.multiply(p)) for p in points], dtype=float)
    tri = _hull_triangles(xyz)
    if tri is None:
        return None
    faces = [
        Part.Face(Part.makePolygon([FreeCAD.Vector(*map(float, c)) for c in (*t, t[0])]))
        for t in tri
    ]
    solid = Part.Solid(Part.Shell(faces))
    if solid.Volume < 0:
        solid.reverse()
    if not solid.isValid() or solid.Volume <= 0:
        return None
    return solid


def _mesh_shell(mesh):
    """The triangles of a ``Mesh.Mesh`` as one B-rep shell sharing its vertices and edges."""
    import Part

    shape = Part.Shape()
    try:  # 0.21+: the triangles' shared vertices make the topology, no sewing pass
        shape.makeShapeFromMesh(mesh.Topology, MESH_SHAPE_TOLERANCE_MM, False)
    except TypeError:  # 0.20 takes two arguments and sews
        shape.makeShapeFromMesh(mesh.Topology, MESH_SHAPE_TOLERANCE_MM)
    return Part.Shell(shape.Faces)


def deposit_solid(path: str):
    """The as-welded part from the engine's ``deposited.ply`` as a solid (the file's frame).

    A mesh of more than ``STOCK_MAX_TRIANGLES`` triangles is decimated first, within
    ``STOCK_DECIMATE_TOLERANCE_MM``.

    Returns
    -------
    Part.Solid or None
        None when ``path`` is empty or missing (an output folder from before the engine
        wrote it); a warning and None when it is not a closed triangle mesh.
    """
    if not path or not os.path.isfile(path):
        return None
    import Mesh
    import Part

    mesh = Mesh.Mesh(path)
    if mesh.CountFacets > STOCK_MAX_TRIANGLES:
        mesh = mesh.copy()
        mesh.decimate(STOCK_DECIMATE_TOLERANCE_MM, 1.0 - STOCK_MAX_TRIANGLES / mesh.CountFacets)
    solid = None
    if mesh.CountFacets and mesh.isSolid() and not mesh.hasNonManifolds():
        solid = Part.Solid(_mesh_shell(mesh))
        if solid.Volume < 0:
            solid.reverse()
    if solid is None or not solid.isClosed() or solid.Volume <= 0:
        FreeCAD.Console.PrintWarning(
            f"BladeCAM: {path}: not a closed triangle mesh; the stock is the scan's hull\n"
        )
        return None
    return solid


class StockViewProvider:
    """View provider of a BladeCAM stock: FreeCAD's Job view provider hands every stock's
    provider its resource-editor callback (``onEdit``); this stock has no editor."""

    def __init__(self, vobj):
        vobj.Proxy = self

    def attach(self, vobj):
        self.Object = vobj.Object

    def onEdit(self, _callback=None):
        return None

    def __getstate__(self):
        return None

    def __setstate__(self, _state):
        return None

    dumps = __getstate__
    loads = __setstate__


def stock_key(deposit_path: str, points) -> str:
    """Fingerprint of what a Job's stock is made from: the bytes of the engine's
    ``deposited.ply`` when there is one, else the scan points (``FreeCAD.Vector`` s)."""
    digest = hashlib.sha1()
    if deposit_path and os.path.isfile(deposit_path):
        with open(deposit_path, "rb") as source:
            digest.update(source.read())
        return f"deposit:{digest.hexdigest()}"
    import numpy as np

    digest.update(np.array([tuple(p) for p in points], dtype=float).tobytes())
    return f"scan:{digest.hexdigest()}"


def _stock_feature(doc, solid, label: str, source: str, key: str):
    """A ``Part::FeaturePython`` holding ``solid`` as a Job's existing-solid stock."""
    stock = doc.addObject("Part::FeaturePython", "Stock")
    stock.Shape = solid
    stock.Label = label
    # PathStock.StockType.Unknown: FreeCAD's name for an existing solid used as stock.
    stock.addProperty("App::PropertyString", "StockType", "Stock", "Stock type (Path)")
    stock.StockType = "Unknown"
    stock.setEditorMode("StockType", 2)
    stock.addProperty("App::PropertyString", "StockSource", "Stock", "What the solid is")
    stock.StockSource = source
    stock.setEditorMode("StockSource", 1)
    stock.addProperty("App::PropertyString", "StockKey", "Stock", "Fingerprint of its source")
    stock.StockKey = key
    stock.setEditorMode("StockKey", 2)
    view = getattr(stock, "ViewObject", None)
    if view is not None:
        StockViewProvider(view)
        # FreeCAD draws its own stock as a transparent wireframe; the deposit's thousands
        # of triangle edges would hide the blade: a transparent shaded solid instead.
        view.Transparency = 90 if source != "deposit" else 75
        view.DisplayMode = "Wireframe" if source != "deposit" else "Shaded"
    return stock


#: A stock's source -> the words its label ends in.
_STOCK_LABELS = {"deposit": "as welded", "scan hull": "scan hull"}


def _stock_solid(points, matrix, deposit):
    """``(solid, source)`` of a Job's stock mapped by ``matrix``: the deposit's solid
    (``deposit``: scan frame, or None), else the scan hull's; None when both fail."""
    if deposit is not None:
        solid = deposit.copy()
        solid.transformShape(matrix)
        return solid, "deposit"
    solid = _hull_solid(points, matrix)
    return None if solid is None else (solid, "scan hull")


def _use_solid_stock(doc, job, points, matrix, deposit, key: str) -> None:
    """Replace the Job's Stock (the template's box, or an older solid) by
    :func:`_stock_solid`; the Stock stays when it fails. ``key``: :func:`stock_key` of
    the source."""
    made = _stock_solid(points, matrix, deposit)
    if made is None:
        FreeCAD.Console.PrintWarning(
            f"BladeCAM: {job.Label}: no convex hull of the scan (SciPy missing or flat "
            "scan): the stock is the scan's bounding box\n"
        )
        return
    solid, source = made
    label = f"{job.Label} stock ({_STOCK_LABELS[source]})"
    stock = _stock_feature(doc, solid, label, source, key)
    old, job.Stock = job.Stock, stock
    if old is not None:
        doc.removeObject(old.Name)


def _attach_job_view(job) -> None:
    """Give a Job FreeCAD's own Job view provider, as its GUI Job command does (the Job
    icon, Operations / Model / Stock / Tools as its children, the Job editor on
    double-click); nothing without the GUI or where the module is not found."""
    view = getattr(job, "ViewObject", None)
    if not FreeCAD.GuiUp or view is None:
        return
    for name in ("Path.Main.Gui.Job", "PathScripts.PathJobGui"):
        try:
            provider = importlib.import_module(name).ViewProvider
        except (ImportError, AttributeError):
            continue
        view.Proxy = provider(view)
        view.addExtension("Gui::ViewProviderGroupExtensionPython")
        return


def _make_job(doc, module, label, model, points, matrix, operations, tool_controller, source):
    handle, template = tempfile.mkstemp(suffix=".json", prefix="bladecam_job_")
    with os.fdopen(handle, "w", encoding="utf-8") as out:
        json.dump(_stock_template(points, matrix), out)
    try:
        job = module.Create("Job", [model], template)
    finally:
        os.remove(template)
    job.Label = label
    for clone in job.Model.Group:  # the model in this Job's frame
        clone.Placement = FreeCAD.Placement(matrix).multiply(clone.Placement)
    _use_solid_stock(doc, job, points, matrix, *source)
    if tool_controller is not None:
        defaults = [tc for tc in job.Tools.Group if tc is not tool_controller]
        job.Proxy.addToolController(tool_controller)
        for tc in defaults:  # FreeCAD's "Default Tool" (a 5 mm end mill), not ours
            tool = getattr(tc, "Tool", None)
            job.Tools.removeObject(tc)
            doc.removeObject(tc.Name)
            if tool is not None and doc.getObject(tool.Name) is not None:
                doc.removeObject(tool.Name)
    if "PostProcessorArgs" in job.PropertiesList:
        job.PostProcessorArgs = "--no-show-editor"
    for op in operations:
        if "Active" not in op.PropertiesList:
            op.addProperty("App::PropertyBool", "Active", "Path", "Posted by the Job")
            op.Active = True
        job.Proxy.addOperation(op)
    _attach_job_view(job)
    return job


def make_jobs(doc, repair_obj) -> list:
    """Add the Path Jobs of a Repair object (see the module docstring); [] without Path.

    Returns
    -------
    list of Job objects
        One per set-up (3-axis) or one.
    """
    module = job_module()
    if module is None or repair_obj.Deformed is None or repair_obj.Scan is None:
        return []
    points = repair_obj.Scan.Points.Points
    deposit_path = str(getattr(repair_obj, "DepositedFile", "") or "")
    source = (deposit_solid(deposit_path), stock_key(deposit_path, points))
    tc = repair_obj.ToolController
    setups = [o for o in (getattr(repair_obj, "SetupPaths", None) or []) if o is not None]
    base = repair_obj.Label
    jobs = []
    if setups:
        for index, op in enumerate(setups):
            if index:  # one Job, one owner of a ToolController: the same tool, copied
                op.ToolController = toolcontroller.copy_tool_controller(doc, tc) or tc
            jobs.append(
                _make_job(
                    doc,
                    module,
                    f"{base} Job set-up {op.SetupNumber}",
                    repair_obj.Deformed,
                    points,
                    op.ScanToMachine,
                    [op],
                    op.ToolController,
                    source,
                )
            )
    else:
        jobs.append(
            _make_job(
                doc,
                module,
                f"{base} Job",
                repair_obj.Deformed,
                points,
                FreeCAD.Matrix(),
                [repair_obj],
                tc,
                source,
            )
        )
        if getattr(repair_obj, "MultiAxis", False):
            FreeCAD.Console.PrintWarning(
                f"BladeCAM: {jobs[0].Label}: a multi-axis program (the tips in the part frame, "
                "the tool axis drawn beside): FreeCAD's posts and simulator cannot carry its "
                "tool axis; posting the Job (flow.export_job) writes the engine's G-code "
                f"{os.path.basename(repair_obj.GcodeFile) or '(repair.ngc)'} for the machine\n"
            )
    for item in jobs:
        for obj in (item, *item.Model.Group, item.Stock):
            obj.purgeTouched()
    return jobs


def _is_job(obj) -> bool:
    return all(hasattr(obj, name) for name in ("Operations", "Stock", "Model", "Tools"))


def _job_matrix(job):
    """The scan-to-machine matrix of a Job's set-up (identity for a one-program Job)."""
    for op in job.Operations.Group:
        matrix = getattr(op, "ScanToMachine", None)
        if matrix is not None:
            return matrix
    return FreeCAD.Matrix()


def refresh_stocks(repair_obj) -> list:
    """Remake the Stock of the Jobs of ``repair_obj`` whose source changed since they were
    made: a Repair recomputed on another scan or reconstruction welds another deposit.

    Returns
    -------
    list of Job objects
        The Jobs whose Stock was replaced (none when nothing changed, or no Job exists).
    """
    doc = repair_obj.Document
    setups = [o for o in (getattr(repair_obj, "SetupPaths", None) or []) if o is not None]
    names = {repair_obj.Name, *(o.Name for o in setups)}
    jobs = [
        o for o in doc.Objects if _is_job(o) and any(op.Name in names for op in o.Operations.Group)
    ]
    if not jobs or repair_obj.Scan is None:
        return []
    points = repair_obj.Scan.Points.Points
    deposit_path = str(getattr(repair_obj, "DepositedFile", "") or "")
    key = stock_key(deposit_path, points)
    stale = [job for job in jobs if getattr(job.Stock, "StockKey", None) != key]
    if stale:
        deposit = deposit_solid(deposit_path)
        for job in stale:
            _replace_stock(doc, job, points, deposit, key)
    return stale


def _replace_stock(doc, job, points, deposit, key: str) -> None:
    """A new source in a stock of ours: its shape and properties set in place (this runs
    inside a Repair's recompute, where adding and removing objects is not safe); another
    stock (one a user chose in the Job) is replaced as :func:`make_jobs` does."""
    stock, matrix = job.Stock, _job_matrix(job)
    if stock is None or "StockKey" not in stock.PropertiesList:
        _use_solid_stock(doc, job, points, matrix, deposit, key)
    else:
        made = _stock_solid(points, matrix, deposit)
        if made is not None:
            stock.Shape, stock.StockSource, stock.StockKey = *made, key
            stock.Label = f"{job.Label} stock ({_STOCK_LABELS[made[1]]})"
    for obj in (job, job.Stock):
        obj.purgeTouched()


def export_job(job, path: str = "-", *, post: str = "linuxcnc") -> str:
    """Post a Job with FreeCAD's own Job machinery and post-processor ``post``.

    FreeCAD 1.x: ``Path.Post.Processor.PostProcessorFactory`` (class posts with the Job,
    function posts wrapped); 0.20/0.21: ``PathPost.CommandPathPost.buildPostList`` (fixture,
    tool change, operations) and the post's ``export``.

    Returns
    -------
    str
        The G-code (also written to ``path`` unless it is ``"-"``).
    """
    args = getattr(job, "PostProcessorArgs", "") or "--no-show-editor"
    try:
        from Path.Post.Processor import PostProcessorFactory
    except ImportError:
        PostProcessorFactory = None
    if PostProcessorFactory is not None:
        processor = PostProcessorFactory.get_post_processor(job, post)
        text = "".join(gcode or "" for _, gcode in processor.export())
    else:
        from PathScripts import PathPost

        from .posts import post_module

        module = post_module(post)
        text = "".join(
            module.export(sublist, "-", args) or ""
            for sublist in PathPost.CommandPathPost().buildPostList(job)
        )
    if path != "-":
        with open(path, "w", encoding="utf-8") as out:
            out.write(text)
    return text
