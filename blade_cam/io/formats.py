"""The one list of file formats blade_cam reads and writes.

Every reader and writer (:func:`blade_cam.io.read_mesh`, :func:`blade_cam.io.read_points`,
the writers, the STEP export), the CLI help, ``blade-cam --capabilities`` and the FreeCAD
workbench take their suffixes from :data:`FORMATS`; nothing else lists them.

A format is read as a *mesh* (a nominal blade: vertices and triangles), as *points* (a
scan), or as both (a scanner's mesh used as a scan). ``units_to_mm`` is the factor the
reader applies: E57 stores metres by the standard (ASTM E2807), every other format here has
no unit field (or, 3MF, one the reader honours) and is taken as mm.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

from blade_cam.errors import BladeCamInputError

__all__ = [
    "FORMATS",
    "FileFormat",
    "Kind",
    "format_for",
    "formats_table",
    "read_suffixes",
    "suffix_help",
    "write_suffixes",
]


class Kind(StrEnum):
    """What a file holds for blade_cam."""

    MESH = "mesh"
    """A triangle mesh (vertices and faces)."""
    POINTS = "points"
    """A point cloud (a scan)."""
    SOLID = "solid"
    """A B-rep solid (STEP)."""


@dataclass(frozen=True)
class FileFormat:
    """One file format.

    Attributes
    ----------
    name : str
        Short name (``"PLY"``).
    suffixes : tuple of str
        Lower-case suffixes with the dot; the first is the canonical one.
    description : str
        One line for help texts.
    reads : frozenset of Kind
        What the file can be read as.
    writes : frozenset of Kind
        What blade_cam writes in this format.
    units : str
        The units of the file's coordinates as blade_cam reads them.
    units_to_mm : float
        Factor applied on reading to get mm.
    library : str
        What parses it.
    """

    name: str
    suffixes: tuple[str, ...]
    description: str
    reads: frozenset[Kind]
    writes: frozenset[Kind]
    units: str = "mm"
    units_to_mm: float = 1.0
    library: str = "blade_cam"

    @property
    def kind(self) -> str:
        """``"mesh"``, ``"points"`` or ``"both"`` (what it is read as); ``"solid"`` for STEP."""
        if {Kind.MESH, Kind.POINTS} <= self.reads:
            return "both"
        if Kind.MESH in self.reads and Kind.SOLID in self.writes:
            return "solid"
        return next(iter(self.reads)).value if self.reads else "none"


_M, _P, _S = Kind.MESH, Kind.POINTS, Kind.SOLID
_SCAN_MESH = "; as a scan: its vertices, or area-weighted samples on its faces when coarse"

#: Every supported format, in help order.
FORMATS: tuple[FileFormat, ...] = (
    FileFormat(
        "PLY",
        (".ply",),
        "Stanford PLY, ASCII or binary (counts checked against the header)" + _SCAN_MESH,
        frozenset({_M, _P}),
        frozenset({_M, _P}),
        library="blade_cam (trimesh)",
    ),
    FileFormat(
        "OBJ",
        (".obj",),
        "Wavefront OBJ (polygons fanned into triangles)" + _SCAN_MESH,
        frozenset({_M, _P}),
        frozenset({_M}),
    ),
    FileFormat(
        "STL",
        (".stl",),
        "STL, ASCII or binary (corners welded)" + _SCAN_MESH,
        frozenset({_M, _P}),
        frozenset({_M}),
        library="trimesh",
    ),
    FileFormat(
        "OFF",
        (".off",),
        "Object File Format" + _SCAN_MESH,
        frozenset({_M, _P}),
        frozenset(),
        library="pymeshlab",
    ),
    FileFormat(
        "3MF",
        (".3mf",),
        "3D Manufacturing Format (its unit attribute honoured)" + _SCAN_MESH,
        frozenset({_M, _P}),
        frozenset(),
        units="the file's unit attribute (default millimeter)",
        library="pymeshlab",
    ),
    FileFormat(
        "STEP",
        (".step", ".stp"),
        "STEP B-rep (read tessellated; the deformed blade written as a solid)",
        frozenset({_M}),
        frozenset({_S}),
        library="CadQuery/OpenCascade",
    ),
    FileFormat(
        "E57",
        (".e57",),
        "ASTM E57 scanner exchange file: every scan merged, each moved by its pose",
        frozenset({_P}),
        frozenset(),
        units="m (by the standard), converted to mm",
        units_to_mm=1000.0,
        library="pymeshlab (io_e57)",
    ),
    FileFormat(
        "PTX",
        (".ptx",),
        "Leica PTX: every scan merged, each moved by its transform; zero points dropped",
        frozenset({_P}),
        frozenset(),
        units="mm (the format has no unit field)",
    ),
    FileFormat(
        "PTS",
        (".pts",),
        "Leica PTS: a point count, then x y z [intensity [r g b]] lines",
        frozenset({_P}),
        frozenset(),
        units="mm (the format has no unit field)",
    ),
    FileFormat(
        "PCD",
        (".pcd",),
        "Point Cloud Library PCD, ASCII, binary or binary_compressed",
        frozenset({_P}),
        frozenset(),
        units="mm (the format has no unit field)",
    ),
    FileFormat(
        "XYZ",
        (".xyz", ".txt", ".csv"),
        "text x y z columns (spaces, commas or semicolons; header lines skipped)",
        frozenset({_P}),
        frozenset({_P}),
    ),
    FileFormat(
        "NPY",
        (".npy",),
        "NumPy (k, 3) float array",
        frozenset({_P}),
        frozenset({_P}),
        library="numpy",
    ),
)


def read_suffixes(kind: Kind | str) -> tuple[str, ...]:
    """Suffixes readable as ``kind``, in :data:`FORMATS` order."""
    k = Kind(kind)
    return tuple(s for f in FORMATS if k in f.reads for s in f.suffixes)


def write_suffixes(kind: Kind | str) -> tuple[str, ...]:
    """Suffixes blade_cam writes ``kind`` to, in :data:`FORMATS` order."""
    k = Kind(kind)
    return tuple(s for f in FORMATS if k in f.writes for s in f.suffixes)


def format_for(path: str | os.PathLike, *, reads: Kind | str | None = None) -> FileFormat:
    """The format of ``path`` by its suffix.

    Parameters
    ----------
    path : path-like
    reads : Kind, optional
        Require a format readable as this kind.

    Raises
    ------
    BladeCamInputError
        Unknown suffix, or a format that cannot be read as ``reads``.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    for fmt in FORMATS:
        if suffix in fmt.suffixes and (reads is None or Kind(reads) in fmt.reads):
            return fmt
    what = "file" if reads is None else Kind(reads).value
    known = (
        read_suffixes(reads) if reads is not None else tuple(s for f in FORMATS for s in f.suffixes)
    )
    raise BladeCamInputError(
        f"{p}: unknown {what} format {suffix!r} (expected one of {', '.join(known)})"
    )


def suffix_help(kind: Kind | str, *, write: bool = False) -> str:
    """``".ply, .obj, ..."`` for a CLI help text."""
    return ", ".join(write_suffixes(kind) if write else read_suffixes(kind))


def formats_table() -> list[dict]:
    """Every format as a JSON-ready dict (for ``--capabilities`` and the workbench)."""
    return [
        {
            "name": f.name,
            "suffixes": list(f.suffixes),
            "kind": f.kind,
            "reads": sorted(k.value for k in f.reads),
            "writes": sorted(k.value for k in f.writes),
            "units": f.units,
            "units_to_mm": f.units_to_mm,
            "description": f.description,
            "library": f.library,
        }
        for f in FORMATS
    ]
