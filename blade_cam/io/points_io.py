"""Reading and writing point clouds (PLY, XYZ/TXT/CSV, NPY)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.io.atomic import atomic_output
from blade_cam.io.mesh_io import _existing_file
from blade_cam.io.validation import as_points

POINT_SUFFIXES = (".ply", ".xyz", ".txt", ".csv", ".npy")


def read_points(path: str | os.PathLike, *, min_count: int = 1) -> np.ndarray:
    """Read a point cloud in mm.

    Parameters
    ----------
    path : path-like
        ``.ply`` (its vertices), ``.xyz``/``.txt``/``.csv`` (x y z as the first three
        numeric columns, separated by spaces, commas or semicolons; header lines and
        ``#`` comments skipped) or ``.npy`` ((k, 3) array).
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
    p = _existing_file(path)
    suffix = p.suffix.lower()
    if suffix not in POINT_SUFFIXES:
        raise BladeCamInputError(
            f"{p}: unknown point format {suffix!r} (expected one of {', '.join(POINT_SUFFIXES)})"
        )
    try:
        if suffix == ".npy":
            pts = np.load(p, allow_pickle=False)
        elif suffix == ".ply":
            import trimesh

            loaded = trimesh.load(p, process=False)
            pts = np.asarray(loaded.vertices)
        else:
            pts = _read_text_points(p)
    except BladeCamInputError:
        raise
    except Exception as exc:
        raise BladeCamInputError(f"{p}: cannot read points ({type(exc).__name__}: {exc})") from None
    return as_points(pts, name=str(p), min_count=min_count)


def _read_text_points(path: Path) -> np.ndarray:
    rows: list[list[float]] = []
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        for lineno, line in enumerate(fh, start=1):
            text = line.split("#", 1)[0].strip()
            if not text:
                continue
            tokens = text.replace(",", " ").replace(";", " ").split()
            try:
                values = [float(t) for t in tokens[:3]]
            except ValueError:
                if not rows:  # a header line
                    continue
                raise BladeCamInputError(
                    f"{path}:{lineno}: expected numbers 'x y z', got {text[:60]!r}"
                ) from None
            if len(values) < 3:
                raise BladeCamInputError(
                    f"{path}:{lineno}: expected 3 columns x y z, got {len(values)}"
                )
            rows.append(values)
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)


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
    if suffix not in POINT_SUFFIXES:
        raise BladeCamInputError(
            f"{p}: cannot write point format {suffix!r} "
            f"(expected one of {', '.join(POINT_SUFFIXES)})"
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
