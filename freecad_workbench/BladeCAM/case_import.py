"""File > Open / Import of a blade_cam case folder's ``case.json`` (nominal + scan)."""

from __future__ import annotations

import os

import FreeCAD

from . import flow
from .importers import WorkbenchInputError

__all__ = ["insert", "open"]

_builtin_open = open


def _case_files(filename: str) -> tuple[str, str]:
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
    """Open the case in a new document."""
    name = os.path.basename(os.path.dirname(os.path.abspath(filename))) or "BladeCAMCase"
    doc = FreeCAD.newDocument("".join(c if c.isalnum() else "_" for c in name))
    return insert(filename, doc.Name)
