"""Bring the nominal model and the scan into a FreeCAD document.

The nominal becomes a ``Mesh::Feature`` (STEP is tessellated by FreeCAD for display only:
the engine reads the STEP file itself), the scan a ``Points::Feature``. Both remember their
file in a ``SourceFile`` property so that the engine works on the original data, in its
original vertex order. Objects made otherwise (no ``SourceFile``) are exported to a
temporary file by :func:`engine_file`.
"""

from __future__ import annotations

import os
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
MESH_SUFFIXES = (".ply", ".stl", ".obj", ".off")
POINT_SUFFIXES = (".ply", ".xyz", ".txt", ".csv", ".asc", ".npy", ".pcd")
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


def _read_point_array(file: Path):
    import numpy as np

    suffix = file.suffix.lower()
    if suffix == ".npy":
        arr = np.load(str(file), allow_pickle=False)
    else:
        delimiter = "," if suffix == ".csv" else None
        rows = []
        with open(file, encoding="utf-8", errors="replace") as handle:
            for line in handle:
                parts = line.replace(",", " ").split() if delimiter else line.split()
                try:
                    rows.append([float(v) for v in parts[:3]])
                except ValueError:
                    if rows:  # a header is allowed only before the data
                        raise WorkbenchInputError(
                            f"{file}: non-numeric line {line.strip()[:40]!r} in point data"
                        ) from None
        arr = np.asarray(rows, dtype=float)
    if arr.ndim != 2 or arr.shape[1] < 3:
        raise WorkbenchInputError(f"{file}: expected (n, 3) points, got shape {arr.shape}")
    return arr[:, :3]


def import_scan(doc, path: str, *, name: str = "Scan"):
    """Add the scan points (PLY, XYZ/TXT/CSV, ASC, PCD, NPY) as a ``Points::Feature``.

    Raises
    ------
    WorkbenchInputError
        Missing file, unsupported suffix, unreadable or empty point data.
    """
    import Points

    file = _check_file(path, POINT_SUFFIXES, "scan")
    suffix = file.suffix.lower()
    obj = None
    if suffix in (".ply", ".asc", ".pcd"):
        before = {o.Name for o in doc.Objects}
        try:
            Points.insert(str(file), doc.Name)
        except Exception as exc:
            raise WorkbenchInputError(f"{file}: cannot read the scan ({exc})") from None
        new = [o for o in doc.Objects if o.Name not in before]
        if not new or new[0].Points.CountPoints == 0:
            for o in new:
                doc.removeObject(o.Name)
            raise WorkbenchInputError(f"{file}: scan holds no points")
        # Re-home the points in an object named like the others ("Scan", not the file stem).
        obj = doc.addObject("Points::Feature", name)
        obj.Points = new[0].Points
        for o in new:
            doc.removeObject(o.Name)
    else:
        try:
            arr = _read_point_array(file)
        except (OSError, ValueError) as exc:
            raise WorkbenchInputError(f"{file}: cannot read the scan ({exc})") from None
        if arr.shape[0] == 0:
            raise WorkbenchInputError(f"{file}: scan holds no points")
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
