"""PLY header parsing and the check that the body holds what the header declares.

trimesh reads PLY bodies, but accepts an ASCII file whose header declares 500 more
vertices (or 10 more faces) than the body holds; :func:`check_ply_body` refuses those
before trimesh parses the file (ASCII: one line per element, fixed elements with their
property count; binary: the byte length the header implies).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from blade_cam.errors import BladeCamInputError

__all__ = [
    "PlyElement",
    "PlyHeader",
    "check_ply_body",
    "has_mixed_lists",
    "read_binary_ply_mesh",
    "read_ply_header",
]

_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_MAX_HEADER_BYTES = 1 << 16


@dataclass(frozen=True)
class PlyElement:
    """One ``element`` of a PLY header.

    ``properties`` holds ``(name, type)`` for scalars and ``(name, (count_type,
    item_type))`` for lists, types as numpy codes without byte order.
    """

    name: str
    count: int
    properties: tuple[tuple[str, str | tuple[str, str]], ...]

    @property
    def has_lists(self) -> bool:
        """True when a property is a list."""
        return any(isinstance(t, tuple) for _, t in self.properties)


@dataclass(frozen=True)
class PlyHeader:
    """A parsed PLY header: ``format`` is ``ascii``, ``binary_little_endian`` or ``big``."""

    format: str
    elements: tuple[PlyElement, ...]
    header_bytes: int

    def count(self, name: str) -> int:
        """Declared count of element ``name`` (0 when absent)."""
        return next((e.count for e in self.elements if e.name == name), 0)


def _type(path: Path, token: str) -> str:
    if token not in _TYPES:
        raise BladeCamInputError(f"{path}: PLY header has an unknown property type {token!r}")
    return _TYPES[token]


def read_ply_header(path: str | Path) -> PlyHeader:
    """Parse the header of a PLY file.

    Raises
    ------
    BladeCamInputError
        Not a PLY file, no ``end_header``, unknown format or type, bad counts.
    """
    p = Path(path)
    with open(p, "rb") as fh:
        head = fh.read(_MAX_HEADER_BYTES)
    if not head.startswith(b"ply"):
        raise BladeCamInputError(f"{p}: not a PLY file (it does not start with 'ply')")
    end = head.find(b"end_header")
    if end < 0:
        raise BladeCamInputError(f"{p}: PLY header has no 'end_header' line")
    stop = head.find(b"\n", end)
    if stop < 0:
        raise BladeCamInputError(f"{p}: PLY file ends right after its header")
    lines = head[:end].decode("ascii", errors="replace").splitlines()[1:]
    fmt = ""
    elements: list[PlyElement] = []
    props: list = []
    for raw in lines:
        tok = raw.split()
        if not tok or tok[0] in ("comment", "obj_info"):
            continue
        if tok[0] == "format" and len(tok) >= 2:
            fmt = tok[1]
        elif tok[0] == "element" and len(tok) == 3:
            try:
                count = int(tok[2])
            except ValueError:
                raise BladeCamInputError(
                    f"{p}: PLY element {tok[1]!r} has count {tok[2]!r}"
                ) from None
            if count < 0:
                raise BladeCamInputError(f"{p}: PLY element {tok[1]!r} has count {count}")
            props = []
            elements.append(PlyElement(tok[1], count, ()))
        elif tok[0] == "property" and elements:
            if len(tok) == 5 and tok[1] == "list":
                props.append((tok[4], (_type(p, tok[2]), _type(p, tok[3]))))
            elif len(tok) == 3:
                props.append((tok[2], _type(p, tok[1])))
            else:
                raise BladeCamInputError(f"{p}: malformed PLY header line {raw.strip()!r}")
            last = elements[-1]
            elements[-1] = PlyElement(last.name, last.count, tuple(props))
        else:
            raise BladeCamInputError(f"{p}: malformed PLY header line {raw.strip()!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise BladeCamInputError(f"{p}: unknown PLY format {fmt!r}")
    return PlyHeader(fmt, tuple(elements), stop + 1)


def _declared(header: PlyHeader) -> str:
    return ", ".join(f"{e.count} {e.name}" for e in header.elements)


def check_ply_body(path: str | Path) -> PlyHeader:
    """Parse the header and check that the body holds every declared element.

    Returns
    -------
    PlyHeader

    Raises
    ------
    BladeCamInputError
        A body shorter than the header declares (or, ASCII, a line with the wrong number
        of values), naming the element and the counts.
    """
    p = Path(path)
    header = read_ply_header(p)
    if header.format == "ascii":
        _check_ascii(p, header)
    else:
        _check_binary(p, header)
    return header


def _check_ascii(path: Path, header: PlyHeader) -> None:
    with open(path, "rb") as fh:
        fh.seek(header.header_bytes)
        rows = [r for r in fh.read().split(b"\n") if r.strip()]
    start = 0
    for el in header.elements:
        block = rows[start : start + el.count]
        if len(block) < el.count:
            raise BladeCamInputError(
                f"{path}: PLY header declares {_declared(header)}, but the body ends after "
                f"{len(block)} of the {el.count} {el.name} lines"
            )
        if not el.has_lists:
            sizes = np.fromiter((len(r.split()) for r in block), dtype=np.int64, count=el.count)
            bad = np.flatnonzero(sizes != len(el.properties))
            if len(bad):
                raise BladeCamInputError(
                    f"{path}: PLY {el.name} {int(bad[0])} has {int(sizes[bad[0]])} values, "
                    f"the header declares {len(el.properties)} (header: {_declared(header)})"
                )
        start += el.count
    if len(rows) > start:
        raise BladeCamInputError(
            f"{path}: PLY header declares {_declared(header)}, but the body holds "
            f"{len(rows) - start} more lines"
        )


def _binary_body(path: Path, header: PlyHeader) -> tuple[str, bytes]:
    """Byte order (``"<"`` or ``">"``) and the bytes after the header of a binary PLY."""
    order = "<" if header.format == "binary_little_endian" else ">"
    with open(path, "rb") as fh:
        fh.seek(header.header_bytes)
        return order, fh.read()


def _check_binary(path: Path, header: PlyHeader) -> None:
    order, body = _binary_body(path, header)
    pos = 0
    for el in header.elements:
        need = _element_bytes(el, order, body, pos)
        if need is None or pos + need > len(body):
            raise BladeCamInputError(
                f"{path}: PLY header declares {_declared(header)}, but the binary body is "
                f"too short for the {el.count} {el.name} records ({len(body)} bytes in all)"
            )
        pos += need


def _element_bytes(el: PlyElement, order: str, body: bytes, pos: int) -> int | None:
    """Bytes of element ``el`` starting at ``pos``; ``None`` when the body ends inside it."""
    if not el.has_lists:
        return el.count * sum(np.dtype(t).itemsize for _, t in el.properties)
    if el.count == 0:
        return 0
    uniform = _uniform_bytes(el, order, body, pos)
    return uniform if uniform is not None else _walk_lists(el, order, body, pos)


def _uniform_bytes(el: PlyElement, order: str, body: bytes, pos: int) -> int | None:
    """Bytes of ``el`` when every record's lists have the first record's lengths, else None.

    (Triangles: all 3 -> one structured dtype for the whole element.)
    """
    fields, offset, first = [], pos, []
    for name, t in el.properties:
        if isinstance(t, tuple):
            cnt_t = np.dtype(order + t[0])
            if offset + cnt_t.itemsize > len(body):
                return None
            n = int(np.frombuffer(body, cnt_t, 1, offset)[0])
            if n < 0:
                return None
            first.append(n)
            fields += [(f"{name}_n", cnt_t), (name, np.dtype(order + t[1]), (n,))]
            offset += cnt_t.itemsize + n * np.dtype(t[1]).itemsize
        else:
            fields.append((name, np.dtype(order + t)))
            offset += np.dtype(t).itemsize
    rec = np.dtype(fields)
    if pos + el.count * rec.itemsize <= len(body):
        arr = np.frombuffer(body, rec, el.count, pos)
        lists = [nm for nm, t in el.properties if isinstance(t, tuple)]
        if all(np.all(arr[f"{nm}_n"] == n) for nm, n in zip(lists, first, strict=True)):
            return el.count * rec.itemsize
    return None


def has_mixed_lists(path: str | Path) -> bool:
    """True for a binary PLY with an element whose lists vary in length.

    trimesh 4 reads those wrongly without an error (a binary file of triangles and quads
    came back as other triangles) or refuses them; :func:`read_binary_ply_mesh` reads them.
    """
    p = Path(path)
    header = read_ply_header(p)
    if header.format == "ascii":
        return False
    order, body = _binary_body(p, header)
    pos = 0
    for el in header.elements:
        if el.has_lists and el.count and _uniform_bytes(el, order, body, pos) is None:
            return True
        pos += _element_bytes(el, order, body, pos) or 0
    return False


def _walk_lists(el: PlyElement, order: str, body: bytes, pos: int) -> int | None:
    """Record-by-record length of an element with lists of varying length."""
    start = pos
    for _ in range(el.count):
        for _, t in el.properties:
            if isinstance(t, tuple):
                cnt_t = np.dtype(order + t[0])
                if pos + cnt_t.itemsize > len(body):
                    return None
                n = int(np.frombuffer(body, cnt_t, 1, pos)[0])
                if n < 0:
                    return None
                pos += cnt_t.itemsize + n * np.dtype(t[1]).itemsize
            else:
                pos += np.dtype(t).itemsize
            if pos > len(body):
                return None
    return pos - start


def read_binary_ply_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and fan-triangulated faces of a binary PLY whose face lists vary in length.

    trimesh 4 reads binary PLY face lists of one length only ("PLY is unexpected length!"
    on a binary file mixing triangles and quads, which MeshLab and scanners write); this
    decodes every element record by record (structured arrays where the lengths agree).

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64
        Polygon ``[a, b, c, d, ...]`` becomes ``[a, b, c], [a, c, d], ...``.
    """
    p = Path(path)
    header = check_ply_body(p)
    if header.format == "ascii":
        raise BladeCamInputError(f"{p}: expected a binary PLY file")
    order, body = _binary_body(p, header)
    pos, vertices, faces = 0, None, None
    for el in header.elements:
        size = _element_bytes(el, order, body, pos)
        if el.name == "vertex":
            vertices = _vertex_xyz(p, el, order, body, pos)
        elif el.name == "face":
            faces = _face_fans(p, el, order, body, pos)
        pos += size
    if vertices is None or faces is None:
        raise BladeCamInputError(f"{p}: PLY file has no vertex or no face element")
    return vertices, faces


def _vertex_xyz(path: Path, el: PlyElement, order: str, body: bytes, pos: int) -> np.ndarray:
    if el.has_lists:
        raise BladeCamInputError(f"{path}: PLY vertex element holds a list property")
    rec = np.dtype([(name, np.dtype(order + t)) for name, t in el.properties])
    arr = np.frombuffer(body, rec, el.count, pos)
    missing = [c for c in "xyz" if c not in rec.names]
    if missing:
        raise BladeCamInputError(f"{path}: PLY vertex element has no {missing[0]!r} property")
    return np.column_stack([arr[c].astype(np.float64) for c in "xyz"])


def _face_fans(path: Path, el: PlyElement, order: str, body: bytes, pos: int) -> np.ndarray:
    lists = [n for n, t in el.properties if isinstance(t, tuple)]
    key = next((n for n in ("vertex_indices", "vertex_index") if n in lists), None)
    if key is None:
        raise BladeCamInputError(f"{path}: PLY face element has no vertex_indices list")
    fans = []
    for _ in range(el.count):
        for name, t in el.properties:
            if isinstance(t, tuple):
                cnt_t, item_t = np.dtype(order + t[0]), np.dtype(order + t[1])
                n = int(np.frombuffer(body, cnt_t, 1, pos)[0])
                pos += cnt_t.itemsize
                if name == key:
                    idx = np.frombuffer(body, item_t, n, pos).astype(np.int64)
                    if n < 3:
                        raise BladeCamInputError(
                            f"{path}: PLY face {len(fans)} has {n} vertices (expected 3 or more)"
                        )
                    fans.append(np.column_stack([np.full(n - 2, idx[0]), idx[1:-1], idx[2:]]))
                pos += n * item_t.itemsize
            else:
                pos += np.dtype(t).itemsize
    return np.concatenate(fans) if fans else np.zeros((0, 3), dtype=np.int64)
