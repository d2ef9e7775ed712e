"""Scanner formats: E57 and OFF/3MF through pymeshlab; PTX, PTS and PCD parsed here.

pymeshlab 2025.7 was checked on every format (see ``tests/test_io_formats_scans.py``):

- E57 (``io_e57``): loads each scan as its own mesh with the scan's pose as the mesh's
  transform, *not applied* to the vertices; :func:`read_e57` merges
  ``transformed_vertex_matrix()`` of every scan and converts metres to mm.
- OFF and 3MF: read correctly (3MF's ``unit`` attribute is ignored, so it is applied here).
- PTX and PTS: load as a mesh with **0 vertices** (and print "Loaded N vert" to stdout),
  and PCD is "Unknown format for load": these three are parsed here.
"""

from __future__ import annotations

import re
import struct
import zipfile
from pathlib import Path

import numpy as np

from blade_cam.errors import BladeCamInputError

__all__ = ["read_e57", "read_pcd", "read_pts", "read_ptx", "read_with_pymeshlab"]

_3MF_UNITS = {
    "micron": 1e-3,
    "millimeter": 1.0,
    "centimeter": 10.0,
    "inch": 25.4,
    "foot": 304.8,
    "meter": 1000.0,
}


def _meshset(path: Path):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    try:
        ms.load_new_mesh(str(path))
    except pymeshlab.PyMeshLabException as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise BladeCamInputError(f"{path}: cannot read ({reason})") from None
    return ms


def read_e57(path: str | Path) -> np.ndarray:
    """Every scan of an E57 file, each moved by its pose, merged, in mm.

    Returns
    -------
    (k, 3) float64 ndarray
        Points in mm (E57 stores metres: ASTM E2807 section 8.4).
    """
    p = Path(path)
    with open(p, "rb") as fh:
        if fh.read(8) != b"ASTM-E57":
            raise BladeCamInputError(f"{p}: not an E57 file (no 'ASTM-E57' signature)")
    ms = _meshset(p)
    scans = [ms.mesh(i).transformed_vertex_matrix() for i in range(ms.mesh_number())]
    pts = np.concatenate([np.asarray(s, dtype=np.float64).reshape(-1, 3) for s in scans])
    return pts * 1000.0


def read_with_pymeshlab(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """A 3MF mesh (every object merged, units to mm; OFF has its own reader, io.off).

    Returns
    -------
    vertices : (n, 3) float64 ndarray
    faces : (m, 3) int64 ndarray (empty for a point-only file)
    """
    p = Path(path)
    scale = _3mf_scale(p) if p.suffix.lower() == ".3mf" else 1.0
    ms = _meshset(p)
    verts, faces, base = [], [], 0
    for i in range(ms.mesh_number()):
        m = ms.mesh(i)
        v = np.asarray(m.transformed_vertex_matrix(), dtype=np.float64).reshape(-1, 3)
        f = np.asarray(m.face_matrix(), dtype=np.int64).reshape(-1, 3)
        verts.append(v)
        faces.append(f + base)
        base += len(v)
    return np.concatenate(verts) * scale, np.concatenate(faces)


def _3mf_scale(path: Path) -> float:
    try:
        with zipfile.ZipFile(path) as zf:
            names = [n for n in zf.namelist() if n.lower().endswith(".model")]
            head = zf.read(names[0])[:4096].decode("utf-8", errors="replace") if names else ""
    except (zipfile.BadZipFile, OSError, KeyError) as exc:
        raise BladeCamInputError(f"{path}: not a 3MF file ({exc})") from None
    if not names:
        raise BladeCamInputError(f"{path}: not a 3MF file (no 3D model part)")
    m = re.search(r"<model\b[^>]*\bunit\s*=\s*[\"']([a-z]+)[\"']", head)
    unit = m.group(1) if m else "millimeter"
    if unit not in _3MF_UNITS:
        raise BladeCamInputError(f"{path}: unknown 3MF unit {unit!r}")
    return _3MF_UNITS[unit]


def _numbers(line: str, path: Path, lineno: int) -> list[float]:
    try:
        return [float(t) for t in line.replace(",", " ").split()]
    except ValueError:
        raise BladeCamInputError(f"{path}:{lineno}: expected numbers, got {line[:60]!r}") from None


def read_pts(path: str | Path) -> np.ndarray:
    """A Leica PTS file: blocks of ``count`` then ``x y z [intensity [r g b]]`` lines.

    Every block's count is checked against the lines that follow it.
    """
    p = Path(path)
    rows: list[list[float]] = []
    expected, in_block, start_line = None, 0, 0
    with open(p, encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, start=1):
            text = line.strip()
            if not text:
                continue
            values = _numbers(text, p, lineno)
            if len(values) == 1:
                _check_block(p, expected, in_block, start_line)
                if values[0] != int(values[0]) or values[0] < 0:
                    raise BladeCamInputError(f"{p}:{lineno}: bad point count {text!r}")
                expected, in_block, start_line = int(values[0]), 0, lineno
                continue
            if len(values) < 3:
                raise BladeCamInputError(f"{p}:{lineno}: expected x y z, got {text[:60]!r}")
            rows.append(values[:3])
            in_block += 1
    _check_block(p, expected, in_block, start_line)
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)


def _check_block(path: Path, expected: int | None, got: int, lineno: int) -> None:
    if expected is not None and expected != got:
        raise BladeCamInputError(
            f"{path}:{lineno}: the count line declares {expected} points, {got} follow"
        )


def read_ptx(path: str | Path) -> np.ndarray:
    """A Leica PTX file: every scan moved by its 4x4 transform, missing returns dropped.

    Each scan is ``columns``, ``rows``, the scanner position and axes (4 lines), a 4x4
    row-vector transform (translation on the 4th line), then ``rows * columns`` lines
    ``x y z [intensity [r g b]]``; a point at exactly (0, 0, 0) is "no return".
    """
    p = Path(path)
    with open(p, encoding="utf-8", errors="replace") as fh:
        lines = [(i, t.strip()) for i, t in enumerate(fh, start=1) if t.strip()]
    out, k = [], 0
    while k < len(lines):
        if len(lines) - k < 10:
            raise BladeCamInputError(f"{p}:{lines[k][0]}: incomplete PTX scan header")
        head = [_numbers(t, p, i) for i, t in lines[k : k + 10]]
        if [len(h) for h in head] != [1, 1, 3, 3, 3, 3, 4, 4, 4, 4]:
            raise BladeCamInputError(f"{p}:{lines[k][0]}: malformed PTX scan header")
        cols, rows = head[0][0], head[1][0]
        if cols != int(cols) or rows != int(rows) or cols < 0 or rows < 0:
            raise BladeCamInputError(f"{p}:{lines[k][0]}: bad PTX grid size {cols} x {rows}")
        n = int(cols) * int(rows)
        T = np.asarray(head[6:10], dtype=np.float64)
        body = lines[k + 10 : k + 10 + n]
        if len(body) < n:
            raise BladeCamInputError(
                f"{p}:{lines[k][0]}: the PTX header declares {int(cols)} x {int(rows)} = {n} "
                f"points, {len(body)} follow"
            )
        xyz = np.empty((n, 3))
        for j, (i, t) in enumerate(body):
            v = _numbers(t, p, i)
            if len(v) < 3:
                raise BladeCamInputError(f"{p}:{i}: expected x y z, got {t[:60]!r}")
            xyz[j] = v[:3]
        xyz = xyz[np.any(xyz != 0.0, axis=1)]
        out.append(xyz @ T[:3, :3] + T[3, :3])
        k += 10 + n
    if not out:
        raise BladeCamInputError(f"{p}: the PTX file holds no scan")
    return np.concatenate(out)


_PCD_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT")


def read_pcd(path: str | Path) -> np.ndarray:
    """A PCL PCD file (``DATA ascii``, ``binary`` or ``binary_compressed``): its x y z.

    The ``VIEWPOINT`` is not applied (PCL does not apply it on load either); points with a
    NaN coordinate (PCL's "no return" in organised clouds) are dropped.
    """
    p = Path(path)
    with open(p, "rb") as fh:
        raw = fh.read()
    head: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise BladeCamInputError(f"{p}: PCD header has no DATA line")
        line = raw[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        head[key.upper()] = vals
        if key.upper() == "DATA":
            break
        if key.upper() not in _PCD_KEYS + ("POINTS",):
            raise BladeCamInputError(f"{p}: not a PCD file (header line {line[:40]!r})")
    fields, dtype, npts = _pcd_layout(p, head)
    mode = head["DATA"][0].lower() if head["DATA"] else ""
    if mode == "ascii":
        arr = _pcd_ascii(p, raw[pos:], fields, npts)
    elif mode == "binary":
        if len(raw) - pos < npts * dtype.itemsize:
            raise BladeCamInputError(
                f"{p}: the PCD header declares {npts} points, the binary body holds "
                f"{(len(raw) - pos) // dtype.itemsize}"
            )
        rec = np.frombuffer(raw, dtype, npts, pos)
        arr = np.column_stack([rec[c].astype(np.float64) for c in "xyz"])
    elif mode == "binary_compressed":
        arr = _pcd_compressed(p, raw[pos:], dtype, npts)
    else:
        raise BladeCamInputError(f"{p}: unknown PCD DATA mode {mode!r}")
    return arr[np.isfinite(arr).all(axis=1)]


def _pcd_layout(path: Path, head: dict) -> tuple[list[str], np.dtype, int]:
    try:
        fields = head["FIELDS"]
        sizes = [int(s) for s in head["SIZE"]]
        types = head["TYPE"]
        counts = [int(c) for c in head.get("COUNT", ["1"] * len(fields))]
        width, height = int(head["WIDTH"][0]), int(head.get("HEIGHT", ["1"])[0])
        npts = int(head["POINTS"][0]) if "POINTS" in head else width * height
    except (KeyError, ValueError, IndexError) as exc:
        raise BladeCamInputError(f"{path}: malformed PCD header ({exc})") from None
    if not (len(fields) == len(sizes) == len(types) == len(counts)):
        raise BladeCamInputError(f"{path}: PCD FIELDS, SIZE, TYPE and COUNT differ in length")
    if not {"x", "y", "z"} <= set(fields):
        raise BladeCamInputError(f"{path}: PCD file has no x y z fields (has {fields})")
    if npts != width * height or npts < 0:
        raise BladeCamInputError(f"{path}: PCD POINTS {npts} is not WIDTH x HEIGHT")
    parts = []
    for name, size, kind, cnt in zip(fields, sizes, types, counts, strict=True):
        if kind not in ("F", "I", "U") or size not in (1, 2, 4, 8) or cnt < 1:
            raise BladeCamInputError(f"{path}: PCD field {name!r} has type {kind}{size}x{cnt}")
        code = {"F": "f", "I": "i", "U": "u"}[kind] + str(size)
        if code in ("f1", "f2"):
            raise BladeCamInputError(f"{path}: PCD field {name!r} has type {kind}{size}")
        unique = name if name != "_" else f"_pad{len(parts)}"
        parts.append((unique, "<" + code, (cnt,)) if cnt > 1 else (unique, "<" + code))
    return fields, np.dtype(parts), npts


def _pcd_ascii(path: Path, body: bytes, fields: list[str], npts: int) -> np.ndarray:
    rows = [r for r in body.split(b"\n") if r.strip()]
    if len(rows) != npts:
        raise BladeCamInputError(
            f"{path}: the PCD header declares {npts} points, the body holds {len(rows)} lines"
        )
    cols = [fields.index(c) for c in "xyz"]
    out = np.empty((npts, 3))
    for i, r in enumerate(rows):
        tok = r.split()
        try:
            out[i] = [float(tok[c]) for c in cols]
        except (ValueError, IndexError):
            raise BladeCamInputError(f"{path}: PCD point {i} is malformed") from None
    return out


def _pcd_compressed(path: Path, body: bytes, dtype: np.dtype, npts: int) -> np.ndarray:
    if len(body) < 8:
        raise BladeCamInputError(f"{path}: PCD compressed body is missing")
    csize, usize = struct.unpack("<II", body[:8])
    if usize != npts * dtype.itemsize or len(body) < 8 + csize:
        raise BladeCamInputError(
            f"{path}: PCD compressed sizes do not match the header ({npts} points)"
        )
    data = _lzf_decompress(path, body[8 : 8 + csize], usize)
    # binary_compressed stores each field as one contiguous column (structure of arrays).
    out, offset = {}, 0
    for name in dtype.names:
        ft = dtype.fields[name][0]
        out[name] = np.frombuffer(data, ft, npts, offset)
        offset += npts * ft.itemsize
    return np.column_stack([out[c].astype(np.float64).reshape(npts, -1)[:, 0] for c in "xyz"])


def _lzf_decompress(path: Path, src: bytes, size: int) -> bytes:
    """LZF (liblzf) decompression, as PCL writes ``binary_compressed`` bodies.

    Written here: no maintained LZF wheel is a dependency, and the format is 3 rules.
    """
    out = bytearray()
    i, n = 0, len(src)
    try:
        while i < n:
            ctrl = src[i]
            i += 1
            if ctrl < 32:  # literal run of ctrl + 1 bytes
                out += src[i : i + ctrl + 1]
                if i + ctrl + 1 > n:
                    raise IndexError
                i += ctrl + 1
            else:  # back reference
                length = ctrl >> 5
                if length == 7:
                    length += src[i]
                    i += 1
                ref = len(out) - ((ctrl & 0x1F) << 8) - src[i] - 1
                i += 1
                if ref < 0:
                    raise IndexError
                for _ in range(length + 2):
                    out.append(out[ref])
                    ref += 1
    except IndexError:
        raise BladeCamInputError(f"{path}: corrupt PCD compressed body") from None
    if len(out) != size:
        raise BladeCamInputError(f"{path}: corrupt PCD compressed body")
    return bytes(out)
