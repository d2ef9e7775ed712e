"""Bring the nominal model and the scan into a FreeCAD document.

The nominal becomes a ``Mesh::Feature`` (STEP is tessellated by FreeCAD for display only:
the engine reads the STEP file itself), the scan a ``Points::Feature``. Both remember their
file in a ``SourceFile`` property so that the engine works on the original data, in its
original vertex order. Objects made otherwise (no ``SourceFile``) are exported to a
temporary file by :func:`engine_file`.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import FreeCAD

__all__ = [
    "MESH_SUFFIXES",
    "POINT_SUFFIXES",
    "STEP_SUFFIXES",
    "WorkbenchInputError",
    "engine_file",
    "import_nominal",
    "import_scan",
]

STEP_SUFFIXES = (".step", ".stp")
MESH_SUFFIXES = (".ply", ".stl", ".obj")
POINT_SUFFIXES = (".ply", ".xyz", ".txt", ".csv", ".npy")
_STEP_LINEAR_DEFLECTION_MM = 0.05
_STEP_ANGULAR_DEFLECTION_RAD = 0.3


class WorkbenchInputError(ValueError):
    """A file or object the user gave cannot be used (message names it)."""


def _check_file(path: str, suffixes: tuple[str, ...], what: str) -> Path:
    file = Path(str(path)).expanduser()
    if not file.is_file():
        raise WorkbenchInputError(f"{file}: {what} file not found")
    if file.suffix.lower() not in suffixes:
        raise WorkbenchInputError(
            f"{file}: expected a {what} file ({', '.join(suffixes)}), "
            f"got {file.suffix or 'no suffix'!r}"
        )
    return file


def _add_source(obj, file: Path, kind: str) -> None:
    obj.addProperty(
        "App::PropertyFile", "SourceFile", "BladeCAM", f"{kind} file the engine reads"
    ).SourceFile = str(file.resolve())
    obj.setEditorMode("SourceFile", 1)


def import_nominal(doc, path: str, *, name: str = "Nominal"):
    """Add the nominal model (STEP, PLY, STL, OBJ, OFF) as a ``Mesh::Feature``.

    Parameters
    ----------
    doc : App.Document
        Target document.
    path : str
        Nominal model file.
    name : str
        Object name/label.

    Returns
    -------
    Mesh.Feature

    Raises
    ------
    WorkbenchInputError
        Missing file, unsupported suffix, or a file that holds no triangles.
    """
    import Mesh

    file = _check_file(path, STEP_SUFFIXES + MESH_SUFFIXES, "nominal model")
    try:
        if file.suffix.lower() in STEP_SUFFIXES:
            import MeshPart
            import Part

            shape = Part.read(str(file))
            mesh = MeshPart.meshFromShape(
                Shape=shape,
                LinearDeflection=_STEP_LINEAR_DEFLECTION_MM,
                AngularDeflection=_STEP_ANGULAR_DEFLECTION_RAD,
                Relative=False,
            )
        else:
            mesh = Mesh.Mesh(str(file))
    except Exception as exc:  # FreeCAD raises Base.FreeCADError / RuntimeError subclasses
        raise WorkbenchInputError(f"{file}: cannot read the nominal model ({exc})") from None
    if mesh.CountFacets == 0:
        raise WorkbenchInputError(f"{file}: nominal model has no triangles")
    obj = doc.addObject("Mesh::Feature", name)
    obj.Mesh = mesh
    obj.Label = name
    _add_source(obj, file, "nominal model")
    return obj


def _engine_points(file: Path):
    """The scan's points read by blade_cam (``blade-cam convert points``), (k, 3) array.

    FreeCAD's own point readers are not used: a malformed PLY makes FreeCAD 0.20's
    ``Points.insert`` throw a C++ exception that takes the application down.
    """
    import numpy as np

    from . import jobs

    with tempfile.TemporaryDirectory(prefix="bladecam_scan_") as tmp:
        out = os.path.join(tmp, "points.npz")
        jobs.blade_cam(["convert", "points", str(file), "-o", out], label="read the scan")
        with np.load(out, allow_pickle=False) as data:
            return np.asarray(data["points"], dtype=float)


def import_scan(doc, path: str, *, name: str = "Scan"):
    """Add the scan points (the engine's point formats) as a ``Points::Feature``.

    The file is read by blade_cam's reader (through the engine), which refuses malformed
    files with a one-line message before anything is added to the document.

    Raises
    ------
    WorkbenchInputError
        Missing file or unsupported suffix.
    EngineError
        The engine refused the file (its ``blade-cam: error: ...`` line).
    """
    import Points

    file = _check_file(path, POINT_SUFFIXES, "scan")
    arr = _engine_points(file)
    obj = doc.addObject("Points::Feature", name)
    obj.Points = Points.Points([FreeCAD.Vector(*map(float, p)) for p in arr])
    obj.Label = name
    _add_source(obj, file, "scan")
    return obj


def engine_file(obj, folder: str) -> str:
    """Path of a file holding ``obj``'s data for the engine.

    ``SourceFile`` (imported) or ``ResultFile`` (engine result) when it still exists,
    else the mesh/points are written to ``folder``
    (PLY for meshes, XYZ for points).

    Raises
    ------
    WorkbenchInputError
        ``obj`` is missing or neither a mesh nor a point cloud.
    """
    if obj is None:
        raise WorkbenchInputError("input object is not set")
    for attr in ("SourceFile", "ResultFile"):  # imported file, or an engine result
        source = getattr(obj, attr, "")
        if source and os.path.isfile(source):
            return source
    os.makedirs(folder, exist_ok=True)
    if obj.isDerivedFrom("Mesh::Feature"):
        out = os.path.join(folder, f"{obj.Name}.ply")
        obj.Mesh.write(out)
        return out
    if obj.isDerivedFrom("Points::Feature"):
        out = os.path.join(folder, f"{obj.Name}.xyz")
        with open(out, "w", encoding="utf-8") as handle:
            for p in obj.Points.Points:
                handle.write(f"{p.x:.6f} {p.y:.6f} {p.z:.6f}\n")
        return out
    raise WorkbenchInputError(
        f"{obj.Label}: expected a mesh (Mesh::Feature) or points (Points::Feature), "
        f"got {obj.TypeId}"
    )
