"""OFF meshes (Geomview Object File Format), read and checked by blade_cam.

pymeshlab (MeshLab 2023.12) read OFF before, but it trusts each face's vertex count: a
damaged face line (``2 5 7 1`` or ``7 5 7 1`` for ``3 5 7 1``, one flipped bit) crashed the
whole process with a segmentation fault (2 of 60 bit-flipped or truncated copies of a box,
``tests/test_io_off.py``), so no one-line error could be given. The format is small: a
header line (``OFF``, ``COFF``, ``NOFF``, ``CNOFF``, ``STOFF``..., optionally followed by the
counts), the counts ``vertices faces edges``, one vertex per line (x y z first, then
normals / colours / texture coordinates as the header says) and one face per line
(``n i1 ... in`` then an optional colour). Faces of more than three vertices are
fan-triangulated.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from blade_cam.errors import BladeCamInputError

__all__ = ["read_off"]


def read_off(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of an ASCII OFF file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    vertices : (n, 3) float64 ndarray
    faces : (m, 3) int64 ndarray
        Fan-triangulated; empty for a point-only file.

    Raises
    ------
    BladeCamInputError
        A missing header, counts the body does not hold, a face with fewer than three
        vertices or an index out of range, or a binary OFF; the message names the line.
    """
    p = Path(path)
    lines = _data_lines(p)
    if not lines:
        raise BladeCamInputError(f"{p}: empty OFF file")
    lineno, head = lines[0]
    words = head.split()
    keyword = words[0].upper()
    if not keyword.endswith("OFF"):
        raise BladeCamInputError(f"{p}:{lineno}: expected an OFF header, got {head[:40]!r}")
    if "BINARY" in (w.upper() for w in words[1:]):
        raise BladeCamInputError(f"{p}: binary OFF is not supported; save it as ASCII OFF")
    rest = lines[1:]
    counts = words[1:]
    if not counts:
        if not rest:
            raise BladeCamInputError(f"{p}: no vertex and face counts after the OFF header")
        lineno, text = rest[0]
        counts, rest = text.split(), rest[1:]
    n_v, n_f = _counts(p, lineno, counts)
    if len(rest) < n_v + n_f:
        raise BladeCamInputError(
            f"{p}: the header announces {n_v} vertices and {n_f} faces, the file holds "
            f"{len(rest)} lines after it (truncated?)"
        )
    V = np.array([_vertex(p, i, t) for i, t in rest[:n_v]], dtype=np.float64).reshape(-1, 3)
    tris = [_face(p, i, t, n_v) for i, t in rest[n_v : n_v + n_f]]
    F = np.concatenate(tris) if tris else np.zeros((0, 3), dtype=np.int64)
    return V, F.astype(np.int64).reshape(-1, 3)


def _data_lines(p: Path) -> list[tuple[int, str]]:
    with open(p, "rb") as fh:
        raw = fh.read()
    if b"\0" in raw:
        raise BladeCamInputError(f"{p}: binary bytes in an OFF file (binary OFF is not supported)")
    text = raw.decode("utf-8", errors="replace")
    out = []
    for i, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if body:
            out.append((i, body))
    return out


def _counts(p: Path, lineno: int, words: list[str]) -> tuple[int, int]:
    try:
        n_v, n_f = int(words[0]), int(words[1])
    except (ValueError, IndexError):
        raise BladeCamInputError(
            f"{p}:{lineno}: expected the counts 'vertices faces edges', got "
            f"{' '.join(words)[:40]!r}"
        ) from None
    if n_v < 0 or n_f < 0:
        raise BladeCamInputError(f"{p}:{lineno}: negative vertex or face count")
    return n_v, n_f


def _vertex(p: Path, lineno: int, text: str) -> list[float]:
    bad = BladeCamInputError(f"{p}:{lineno}: expected a vertex 'x y z', got {text[:40]!r}")
    try:
        xyz = [float(w) for w in text.split()[:3]]
    except ValueError:
        raise bad from None
    if len(xyz) < 3:
        raise bad
    return xyz


def _face(p: Path, lineno: int, text: str, n_v: int) -> np.ndarray:
    words = text.split()
    try:
        k = int(words[0])
        idx = np.array([int(w) for w in words[1 : 1 + k]], dtype=np.int64)
    except ValueError:
        raise BladeCamInputError(
            f"{p}:{lineno}: expected a face 'n i1 ... in', got {text[:40]!r}"
        ) from None
    if k < 3 or len(idx) < k:
        raise BladeCamInputError(
            f"{p}:{lineno}: a face needs at least 3 vertex indices after its count, got "
            f"{text[:40]!r}"
        )
    if idx.min() < 0 or idx.max() >= n_v:
        raise BladeCamInputError(
            f"{p}:{lineno}: vertex index out of range 0..{n_v - 1} in face {text[:40]!r}"
        )
    return np.column_stack([np.full(k - 2, idx[0]), idx[1:-1], idx[2:]])
