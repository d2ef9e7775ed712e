"""File > Open / Import of a blade_cam case folder's ``case.json`` (nominal + scan)."""

from __future__ import annotations

import os

import FreeCAD

from . import flow
from .importers import WorkbenchInputError

__all__ = ["insert", "open"]

_builtin_open = open


#: ``format`` of the case.json files ``blade-cam make-case`` writes.
CASE_FORMAT = "blade_cam repair case"


def _check_case(filename: str) -> None:
    """Refuse a JSON file that is not a blade_cam case (e.g. FEM's JSON meshes)."""
    import json

    try:
        with _builtin_open(filename, encoding="utf-8") as handle:
            doc = json.load(handle)
    except (OSError, ValueError) as exc:
        raise WorkbenchInputError(f"{filename}: cannot read the case file ({exc})") from None
    if not isinstance(doc, dict) or not str(doc.get("format", "")).startswith(CASE_FORMAT):
        raise WorkbenchInputError(
            f"{filename}: not a BladeCAM case file (expected 'format': '{CASE_FORMAT} ...'); "
            "open it with another importer"
        )


def _case_files(filename: str) -> tuple[str, str]:
    _check_case(filename)
    folder = os.path.dirname(os.path.abspath(filename))
    nominal = next(
        (
            os.path.join(folder, n)
            for n in ("nominal.ply", "nominal.step")
            if os.path.isfile(os.path.join(folder, n))
        ),
        "",
    )
    scan = os.path.join(folder, "scan.ply")
    if not nominal or not os.path.isfile(scan):
        raise WorkbenchInputError(
            f"{filename}: expected nominal.ply (or nominal.step) and scan.ply next to it"
        )
    return nominal, scan


def insert(filename: str, docname: str):
    """Import the case's nominal model and scan into document ``docname``."""
    doc = FreeCAD.getDocument(docname)
    nominal, scan = _case_files(filename)
    flow.import_nominal(doc, nominal)
    flow.import_scan(doc, scan)
    return doc


def open(filename: str):  # noqa: A001 - FreeCAD's importer protocol
    """Open the case in a new document (none is made for a file that is not a case)."""
    _check_case(filename)
    name = os.path.basename(os.path.dirname(os.path.abspath(filename))) or "BladeCAMCase"
    doc = FreeCAD.newDocument("".join(c if c.isalnum() else "_" for c in name))
    return insert(filename, doc.Name)
