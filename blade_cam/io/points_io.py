"""Reading and writing point clouds: scans in every format of :mod:`blade_cam.io.formats`.

A mesh file read as a scan (a scanner's STL/OBJ/PLY/OFF/3MF) gives its vertices, or, when
the mesh is coarse (median edge above ``tolerances.IO.scan_mesh_coarse_edge_fraction`` of
its diagonal), its vertices plus ``IO.scan_mesh_samples`` area-weighted samples on its faces
(seeded: the same file gives the same points). :func:`read_scan` says which.
"""

from __future__ import annotations

import logging
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.io.atomic import atomic_output
from blade_cam.io.formats import FileFormat, Kind, format_for, read_suffixes, write_suffixes
from blade_cam.io.mesh_io import _existing_file, _read_any_mesh
from blade_cam.io.ply import check_ply_body
from blade_cam.io.scan_formats import read_e57, read_pcd, read_pts, read_ptx
from blade_cam.io.validation import as_points
from blade_cam.tolerances import IO

__all__ = ["ScanFile", "read_points", "read_scan", "scan_mesh_points", "write_points"]

POINT_SUFFIXES = read_suffixes(Kind.POINTS)
POINT_WRITE_SUFFIXES = write_suffixes(Kind.POINTS)
_NPY_MAGIC = b"\x93NUMPY"
_LOG = logging.getLogger("blade_cam.io")


@dataclass(frozen=True)
class ScanFile:
    """A scan as read from a file.

    Attributes
    ----------
    points : (k, 3) float64 ndarray
        In mm.
    format : FileFormat
    source : str
        ``"points"``, ``"mesh vertices"`` or ``"mesh vertices + samples"``.
    note : str
        One line saying what was read (units converted, vertices or samples).
    """

    points: np.ndarray
    format: FileFormat
    source: str
    note: str


def read_points(path: str | os.PathLike, *, min_count: int = 1) -> np.ndarray:
    """Read a point cloud (a scan) in mm.

    Parameters
    ----------
    path : path-like
        Any format readable as points in :data:`blade_cam.io.formats.FORMATS`: ``.ply``
        (vertices; counts checked against the header), ``.xyz``/``.txt``/``.csv`` (x y z
        as the first three numeric columns, separated by spaces, commas or semicolons;
        header lines and ``#`` comments skipped), ``.npy`` ((k, 3) array), ``.e57``
        (every scan with its pose, metres converted to mm), ``.ptx``, ``.pts``, ``.pcd``,
        or a mesh (``.stl``, ``.obj``, ``.off``, ``.3mf``, a PLY with faces): see
        :func:`read_scan`.
    min_count : int
        Fewest points accepted.

    Returns
    -------
    (k, 3) float64 ndarray

    Raises
    ------
    BladeCamInputError
        Missing or unreadable file, unknown format, wrong shape, NaN, too few points.
    """
    return read_scan(path, min_count=min_count).points


def read_scan(path: str | os.PathLike, *, min_count: int = 1) -> ScanFile:
    """Read a scan and say how it was read (see :func:`read_points`).

    Returns
    -------
    ScanFile
    """
    p = _existing_file(path)
    fmt = format_for(p, reads=Kind.POINTS)
    try:
        pts, source = _read_by_format(p, fmt)
    except BladeCamInputError:
        raise
    except Exception as exc:  # parsers raise anything on a corrupt file
        reason = " ".join(str(exc).split())
        raise BladeCamInputError(
            f"{p}: cannot read points ({type(exc).__name__}: {reason})"
        ) from None
    pts = as_points(pts, name=str(p), min_count=min_count)
    note = f"{p.name}: {len(pts)} points ({source}) from {fmt.name}"
    if fmt.units_to_mm != 1.0:
        note += f", {fmt.units}"
    _LOG.info(note)
    return ScanFile(pts, fmt, source, note)


def _read_by_format(p: Path, fmt: FileFormat) -> tuple[np.ndarray, str]:
    readers = {"NPY": _read_npy, "XYZ": _read_text_points, "E57": read_e57}
    readers |= {"PTX": read_ptx, "PTS": read_pts, "PCD": read_pcd}
    if fmt.name in readers:
        return readers[fmt.name](p), "points"
    if fmt.name == "PLY" and check_ply_body(p).count("face") == 0:
        import trimesh

        return np.asarray(trimesh.load(p, process=False).vertices), "points"
    if fmt.name == "OBJ" and not _obj_has_faces(p):
        vertices, _ = _read_obj_vertices(p)
        return vertices, "points"
    vertices, faces = _read_any_mesh(p, p.suffix.lower(), None, None)
    if len(faces) == 0:
        return vertices, "points"
    return scan_mesh_points(vertices, faces)


def _obj_has_faces(path: Path) -> bool:
    with open(path, encoding="utf-8", errors="replace") as fh:
        return any(line.startswith("f ") for line in fh)


def _read_obj_vertices(path: Path):
    from blade_cam.io.mesh_io import _read_obj

    return _read_obj(path)


def _read_npy(path: Path) -> np.ndarray:
    with open(path, "rb") as fh:
        if fh.read(6) != _NPY_MAGIC:
            raise BladeCamInputError(f"{path}: not a NumPy .npy file (no NPY signature)")
    arr = np.load(path, allow_pickle=False)
    return arr


def scan_mesh_points(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, str]:
    """Points of a scan mesh: its vertices, plus area-weighted samples when coarse.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    points : (k, 3) float64 ndarray
        The referenced vertices (and samples).
    source : str
        ``"mesh vertices"`` or ``"mesh vertices + samples"``.
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    used = V[np.unique(F)]
    edges = np.linalg.norm(V[F] - V[np.roll(F, 1, axis=1)], axis=2).ravel()
    diag = float(np.linalg.norm(np.ptp(used, axis=0)))
    if np.median(edges) <= IO.scan_mesh_coarse_edge_fraction * diag:
        return used, "mesh vertices"
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    if not area.sum() > 0:
        return used, "mesh vertices"
    rng = np.random.default_rng(0)
    face = rng.choice(len(F), size=IO.scan_mesh_samples, p=area / area.sum())
    r1, r2 = rng.random((2, IO.scan_mesh_samples))
    s = np.sqrt(r1)
    w = np.column_stack([1 - s, s * (1 - r2), s * r2])
    samples = w[:, :1] * a[face] + w[:, 1:2] * b[face] + w[:, 2:] * c[face]
    return np.vstack([used, samples]), "mesh vertices + samples"


def _read_text_points(path: Path) -> np.ndarray:
    rows: list[list[float]] = []
    columns = [0, 1, 2]
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        for lineno, line in enumerate(fh, start=1):
            text = line.split("#", 1)[0].strip()
            if not text:
                continue
            tokens = _text_tokens(text)
            try:
                values = [float(tokens[i]) for i in columns if i < len(tokens)]
            except ValueError:
                if not rows:  # a header line: it may name the columns
                    columns = _named_columns(text) or columns
                    continue
                raise BladeCamInputError(
                    f"{path}:{lineno}: expected numbers 'x y z', got {text[:60]!r}"
                ) from None
            if len(values) < 3:
                raise BladeCamInputError(
                    f"{path}:{lineno}: expected {max(columns) + 1} columns with x y z, "
                    f"got {len(tokens)}"
                )
            rows.append(values)
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)


def _named_columns(header: str) -> list[int] | None:
    """Columns of x, y and z named by a header line (``id,x,y,z``, ``//X;Y;Z``, ``X [mm]``).

    Returns None unless each of the three is named exactly once.
    """
    names = [t.strip(" /").lower() for t in _text_tokens(re.sub(r"[\[(][^\])]*[\])]", "", header))]
    found = [[i for i, n in enumerate(names) if n == axis] for axis in "xyz"]
    return [f[0] for f in found] if all(len(f) == 1 for f in found) else None


def _text_tokens(text: str) -> list[str]:
    """The numbers of one text line: separators ';', ',', tabs or spaces.

    Quotes round the fields are dropped. A decimal comma (European exports:
    ``12,5;3,25;7,0`` or ``12,5<TAB>3,25<TAB>7,0``) is told from a comma separator by the
    separators around it: with ';' present, or with whitespace between numbers that hold a
    comma inside, the commas are decimal points.
    """
    text = text.replace('"', " ").replace("'", " ")  # quoted fields ("12.5","3.25",...)
    if ";" in text:
        return [t.strip().replace(",", ".") for t in text.split(";") if t.strip()]
    words = text.split()
    if len(words) >= 3 and any("," in w.strip(",") for w in words):
        return [w.replace(",", ".") for w in words]
    return text.replace(",", " ").split()


def write_points(
    path: str | os.PathLike, points: np.ndarray, *, normals: np.ndarray | None = None
) -> Path:
    """Write a point cloud atomically.

    Parameters
    ----------
    path : path-like
        ``.ply`` (binary, with optional normals), ``.xyz``/``.txt``/``.csv`` or ``.npy``.
    points : (k, 3) float
    normals : (k, 3) float, optional
        Written as nx, ny, nz in PLY files.

    Returns
    -------
    pathlib.Path
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in POINT_WRITE_SUFFIXES:
        raise BladeCamInputError(
            f"{p}: cannot write point format {suffix!r} "
            f"(expected one of {', '.join(POINT_WRITE_SUFFIXES)})"
        )
    pts = as_points(points, name=str(p))
    nrm = None if normals is None else as_points(normals, name=f"{p} normals")
    if nrm is not None and len(nrm) != len(pts):
        raise BladeCamInputError(f"{p}: {len(nrm)} normals for {len(pts)} points")
    with atomic_output(p) as tmp:
        if suffix == ".npy":
            with open(tmp, "wb") as fh:
                np.save(fh, pts)
        elif suffix == ".ply":
            _write_ply_points(tmp, pts, nrm)
        else:
            sep = "," if suffix == ".csv" else " "
            np.savetxt(tmp, pts, fmt="%.9g", delimiter=sep)
    return p


def _write_ply_points(path: Path, pts: np.ndarray, nrm: np.ndarray | None) -> None:
    names = ["x", "y", "z"] + (["nx", "ny", "nz"] if nrm is not None else [])
    props = "".join(f"property double {n}\n" for n in names)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment blade_cam points, mm\n"
        f"element vertex {len(pts)}\n{props}end_header\n"
    )
    data = pts if nrm is None else np.hstack([pts, nrm])
    with open(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(np.ascontiguousarray(data, dtype="<f8").tobytes())
