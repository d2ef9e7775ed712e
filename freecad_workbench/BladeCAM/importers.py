"""Bring the nominal model and the scan into a FreeCAD document.

Both are read by blade_cam's own readers through the engine (``blade-cam convert``), in
the formats the engine lists (``blade-cam --capabilities``): the nominal becomes a
``Mesh::Feature`` (STEP tessellated by the engine), the scan a ``Points::Feature``. Both
remember their file in a ``SourceFile`` property so that the engine works on the original
data, in its original vertex order. Objects made otherwise (no ``SourceFile``) are exported to a
temporary file by :func:`engine_file`.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import FreeCAD

__all__ = [
    "WorkbenchInputError",
    "capabilities",
    "engine_file",
    "import_nominal",
    "import_scan",
    "mesh_suffixes",
    "point_suffixes",
]

#: ``blade-cam --capabilities`` per engine (formats, machines, dialects, strategies).
_CAPABILITIES: dict[tuple, dict] = {}


class WorkbenchInputError(ValueError):
    """A file or object the user gave cannot be used (message names it)."""


def capabilities() -> dict:
    """The engine's ``blade-cam --capabilities`` JSON (asked once per engine and session).

    The one list of formats, machines, dialects and strategies is the engine's
    (:mod:`blade_cam.io.formats`); the workbench keeps none of its own.
    """
    import json

    from . import engine as _engine
    from . import jobs

    found = jobs.current_engine()
    key = (found.mode, found.argv)
    if key not in _CAPABILITIES:
        result = _engine.run_engine(found, ["--capabilities"], timeout_s=120)
        text = "\n".join(result.lines)
        try:
            _CAPABILITIES[key] = json.loads(text[text.index("{") :])
        except ValueError:
            raise jobs.EngineError(
                "blade-cam: error: --capabilities printed no JSON (engine too old?)"
            ) from None
    return _CAPABILITIES[key]


def _suffixes(kind: str) -> tuple[str, ...]:
    return tuple(
        suffix
        for fmt in capabilities().get("formats", [])
        if kind in fmt.get("reads", [])
        for suffix in fmt.get("suffixes", [])
    )


def mesh_suffixes() -> tuple[str, ...]:
    """Suffixes the engine reads as a nominal model (meshes and STEP)."""
    return _suffixes("mesh")


def point_suffixes() -> tuple[str, ...]:
    """Suffixes the engine reads as a scan."""
    return _suffixes("points")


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


def _engine_arrays(kind: str, file: Path, label: str) -> dict:
    """``blade-cam convert KIND FILE``: the file read by blade_cam's own reader, as arrays.

    FreeCAD's readers are not used: a malformed PLY makes FreeCAD 0.20's ``Points.insert``
    throw a C++ exception that takes the application down, and the engine must see the same
    data as the document.
    """
    import numpy as np

    from . import jobs

    with tempfile.TemporaryDirectory(prefix="bladecam_read_") as tmp:
        out = os.path.join(tmp, f"{kind}.npz")
        jobs.blade_cam(["convert", kind, str(file), "-o", out], label=label)
        with np.load(out, allow_pickle=False) as data:
            return {key: np.asarray(data[key]) for key in data.files}


def _add_source(obj, file: Path, kind: str) -> None:
    obj.addProperty(
        "App::PropertyFile", "SourceFile", "BladeCAM", f"{kind} file the engine reads"
    ).SourceFile = str(file.resolve())
    obj.setEditorMode("SourceFile", 1)


def import_nominal(doc, path: str, *, name: str = "Nominal"):
    """Add the nominal model (any mesh or STEP format the engine reads) as a ``Mesh::Feature``.

    The file is read by blade_cam (``blade-cam convert mesh``; STEP tessellated by the
    engine, as the engine itself will see it); a file it refuses adds nothing.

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
    EngineError
        The engine refused the file (its ``blade-cam: error: ...`` line).
    """
    import Mesh

    file = _check_file(path, mesh_suffixes(), "nominal model")
    arrays = _engine_arrays("mesh", file, "read the nominal model")
    corners = arrays["vertices"][arrays["faces"].reshape(-1)]
    mesh = Mesh.Mesh([tuple(map(float, p)) for p in corners])  # 3 points a triangle
    if mesh.CountFacets == 0:
        raise WorkbenchInputError(f"{file}: nominal model has no triangles")
    obj = doc.addObject("Mesh::Feature", name)
    obj.Mesh = mesh
    obj.Label = name
    _add_source(obj, file, "nominal model")
    return obj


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

    file = _check_file(path, point_suffixes(), "scan")
    arr = _engine_arrays("points", file, "read the scan")["points"]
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
