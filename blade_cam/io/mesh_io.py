"""Reading and writing triangle meshes (PLY, OBJ, STL, OFF, 3MF; STEP through CadQuery).

Suffixes come from the one format list, :mod:`blade_cam.io.formats`.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.io.atomic import atomic_output
from blade_cam.io.formats import Kind, format_for, read_suffixes, write_suffixes
from blade_cam.io.off import read_off
from blade_cam.io.ply import check_ply_body, has_mixed_lists, read_binary_ply_mesh
from blade_cam.io.scan_formats import read_with_pymeshlab
from blade_cam.io.validation import as_mesh
from blade_cam.tolerances import IO

MESH_READ_SUFFIXES = read_suffixes(Kind.MESH)
MESH_WRITE_SUFFIXES = write_suffixes(Kind.MESH)


def _existing_file(path: str | os.PathLike) -> Path:
    p = Path(path)
    if not p.exists():
        raise BladeCamInputError(f"{p}: file not found")
    if not p.is_file():
        raise BladeCamInputError(f"{p}: not a file")
    if not os.access(p, os.R_OK):
        raise BladeCamInputError(f"{p}: file is not readable")
    return p


def read_mesh(
    path: str | os.PathLike,
    *,
    step_tolerance_mm: float | None = None,
    step_angular_tolerance: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle mesh.

    PLY, OBJ, OFF and 3MF keep the file's vertex order exactly (vertex ``i`` of the result
    is vertex ``i`` of the file; PLY counts are checked against the header); STL triangles
    are welded at shared corners; STEP/STP solids are tessellated with CadQuery and welded
    into one mesh. A mesh with vertices that no face uses is refused (they would distort
    every extent and alignment taken from the vertices).

    Parameters
    ----------
    path : path-like
        A mesh format of :data:`blade_cam.io.formats.FORMATS` (``.ply``, ``.obj``,
        ``.stl``, ``.off``, ``.3mf``, ``.step``, ``.stp``), in mm.
    step_tolerance_mm : float, optional
        Absolute chordal tolerance of the STEP tessellation (default
        ``tolerances.IO.step_tolerance_mm``, 0.005 mm).
    step_angular_tolerance : float, optional
        Angular tolerance (radians) of the STEP tessellation (default
        ``tolerances.IO.step_angular_tolerance``).

    Returns
    -------
    vertices : (n, 3) float64 ndarray
    faces : (m, 3) int64 ndarray

    Raises
    ------
    BladeCamInputError
        Missing or unreadable file, unknown format, counts that disagree with the header,
        no faces, non-finite vertices, unreferenced vertices.
    """
    p = _existing_file(path)
    format_for(p, reads=Kind.MESH)
    suffix = p.suffix.lower()
    vertices, faces = _read_any_mesh(p, suffix, step_tolerance_mm, step_angular_tolerance)
    vertices, faces = as_mesh(vertices, faces, name=str(p))
    _refuse_unreferenced(p, vertices, faces)
    return vertices, faces


def _refuse_unreferenced(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.reshape(-1)] = True
    if not used.all():
        first = int(np.flatnonzero(~used)[0])
        raise BladeCamInputError(
            f"{path}: {int((~used).sum())} of {len(vertices)} vertices belong to no face "
            f"(first: vertex {first}); remove unreferenced vertices (e.g. MeshLab's 'Remove "
            "Unreferenced Vertices')"
        )


def _read_any_mesh(p: Path, suffix: str, step_tolerance_mm, step_angular_tolerance):
    """Vertices and faces of a mesh file by suffix (unvalidated)."""
    try:
        if suffix == ".obj":
            vertices, faces = _read_obj(p)
        elif suffix in (".step", ".stp"):
            tol = IO.step_tolerance_mm if step_tolerance_mm is None else step_tolerance_mm
            ang = step_angular_tolerance
            ang = IO.step_angular_tolerance if ang is None else ang
            if not (tol > 0 and ang > 0):
                raise BladeCamInputError(
                    f"step_tolerance_mm, step_angular_tolerance: expected positive values, "
                    f"got {tol}, {ang}"
                )
            vertices, faces = _read_step(p, tol, ang)
        elif suffix == ".off":  # our reader: pymeshlab crashes on a damaged face count
            vertices, faces = read_off(p)
        elif suffix == ".3mf":
            vertices, faces = read_with_pymeshlab(p)
        else:
            if suffix == ".ply":
                check_ply_body(p)
            if suffix == ".ply" and has_mixed_lists(p):
                # binary face lists of mixed lengths (triangles and quads): trimesh
                # misreads them silently or refuses them
                vertices, faces = read_binary_ply_mesh(p)
            else:
                vertices, faces = _read_with_trimesh(p, weld=suffix == ".stl")
    except BladeCamInputError:
        raise
    except Exception as exc:  # parsers raise anything on a corrupt file
        reason = " ".join(str(exc).split())
        raise BladeCamInputError(
            f"{p}: cannot read mesh ({type(exc).__name__}: {reason})"
        ) from None
    return vertices, faces


def _read_with_trimesh(path: Path, *, weld: bool) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    loaded = trimesh.load(path, process=False, force=None)
    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.geometry.values() if isinstance(g, trimesh.Trimesh)]
        if not geoms:
            raise BladeCamInputError(f"{path}: the file holds no triangle mesh")
        loaded = trimesh.util.concatenate(geoms)
    if not isinstance(loaded, trimesh.Trimesh):
        raise BladeCamInputError(f"{path}: the file holds no faces (expected a triangle mesh)")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    faces = np.asarray(loaded.faces, dtype=np.int64)
    if weld and len(faces):
        vertices, faces = weld_vertices(vertices, faces)
    return vertices, faces


def _read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    vertices: list[list[float]] = []
    faces: list[list[int]] = []
    with open(path, encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, start=1):
            parts = line.split()
            if not parts or parts[0].startswith("#"):
                continue
            if parts[0] == "v":
                try:
                    vertices.append([float(x) for x in parts[1:4]])
                except ValueError:
                    raise BladeCamInputError(f"{path}:{lineno}: malformed vertex line") from None
                if len(vertices[-1]) != 3:
                    raise BladeCamInputError(f"{path}:{lineno}: vertex needs 3 coordinates")
            elif parts[0] == "f":
                try:
                    idx = [int(tok.split("/")[0]) for tok in parts[1:]]
                except ValueError:
                    raise BladeCamInputError(f"{path}:{lineno}: malformed face line") from None
                if len(idx) < 3:
                    raise BladeCamInputError(f"{path}:{lineno}: face needs 3 or more vertices")
                n = len(vertices)
                idx = [i - 1 if i > 0 else n + i for i in idx]
                faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    return np.asarray(vertices, dtype=np.float64).reshape(-1, 3), np.asarray(
        faces, dtype=np.int64
    ).reshape(-1, 3)


def _read_step(path: Path, tolerance: float, angular: float) -> tuple[np.ndarray, np.ndarray]:
    import cadquery as cq

    shape = cq.importers.importStep(str(path))
    solid = shape.val() if len(shape.vals()) == 1 else cq.Compound.makeCompound(shape.vals())
    return tessellate_shape(solid, tolerance_mm=tolerance, angular_tolerance=angular)


def tessellate_shape(
    shape, *, tolerance_mm: float = 0.05, angular_tolerance: float = 0.3
) -> tuple[np.ndarray, np.ndarray]:
    """Tessellate a CadQuery/OCP shape into one welded triangle mesh.

    Parameters
    ----------
    shape : cadquery.Shape
        Solid, shell or compound.
    tolerance_mm : float
        Absolute chordal tolerance (largest distance of a triangle from the surface), mm.
    angular_tolerance : float
        Angular tolerance in radians.

    Returns
    -------
    vertices : (n, 3) float64 ndarray
    faces : (m, 3) int64 ndarray
    """
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.BRepTools import BRepTools

    # CadQuery's own ``tessellate`` meshes with a *relative* deflection (the tolerance
    # times each edge's size: 0.1-0.2 mm off a 60 mm blade at "0.01"); mesh with an
    # absolute chordal tolerance first, which ``tessellate`` then reuses.
    BRepTools.Clean_s(shape.wrapped)
    BRepMesh_IncrementalMesh(shape.wrapped, tolerance_mm, False, angular_tolerance, True)
    verts, tris = shape.tessellate(tolerance_mm, angular_tolerance)
    vertices = np.array([v.toTuple() for v in verts], dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
    return weld_vertices(vertices, faces, tolerance_mm=1e-6 * max(1.0, np.ptp(vertices)))


def weld_vertices(
    vertices: np.ndarray, faces: np.ndarray, *, tolerance_mm: float = 1e-9
) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices closer than ``tolerance_mm`` and drop faces that collapse.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    tolerance_mm : float
        Merge distance (coordinates are snapped to this grid).

    Returns
    -------
    vertices : (p, 3) float64 ndarray
        Unique vertices in order of first appearance.
    faces : (q, 3) int64 ndarray
    """
    key = np.round(np.asarray(vertices) / tolerance_mm).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    new_faces = rank[inverse.reshape(-1)][np.asarray(faces)]
    keep = (
        (new_faces[:, 0] != new_faces[:, 1])
        & (new_faces[:, 1] != new_faces[:, 2])
        & (new_faces[:, 0] != new_faces[:, 2])
    )
    return np.asarray(vertices, dtype=np.float64)[first[order]], new_faces[keep].astype(np.int64)


def write_mesh(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray) -> Path:
    """Write a triangle mesh atomically, keeping vertex order.

    Parameters
    ----------
    path : path-like
        ``.ply`` (binary), ``.obj`` or ``.stl`` (binary).
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    pathlib.Path
        The written path.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in MESH_WRITE_SUFFIXES:
        raise BladeCamInputError(
            f"{p}: cannot write mesh format {suffix!r} "
            f"(expected one of {', '.join(MESH_WRITE_SUFFIXES)})"
        )
    v, f = as_mesh(vertices, faces, name=str(p))
    with atomic_output(p) as tmp:
        if suffix == ".obj":
            _write_obj(tmp, v, f)
        elif suffix == ".ply":
            _write_ply_mesh(tmp, v, f)
        else:
            import trimesh

            trimesh.Trimesh(v, f, process=False).export(tmp, file_type="stl")
    return p


def _write_obj(path: Path, v: np.ndarray, f: np.ndarray) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("# blade_cam mesh, mm\n")
        np.savetxt(fh, v, fmt="v %.12g %.12g %.12g")
        np.savetxt(fh, f + 1, fmt="f %d %d %d")


def _write_ply_mesh(path: Path, v: np.ndarray, f: np.ndarray) -> None:
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment blade_cam mesh, mm\n"
        f"element vertex {len(v)}\nproperty double x\nproperty double y\nproperty double z\n"
        f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    face_rec = np.empty(len(f), dtype=[("n", "u1"), ("idx", "<i4", (3,))])
    face_rec["n"] = 3
    face_rec["idx"] = f
    with open(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(v.astype("<f8").tobytes())
        fh.write(face_rec.tobytes())
