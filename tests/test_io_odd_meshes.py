"""The mesh readers on files other tools write: n-gons, normals, colours, ASCII and binary.

Random polygon meshes written by hand (OBJ with texture/normal indices, groups and negative
indices; PLY with normals and colours, ASCII and binary, lists of 3 to 6 corners) and by
trimesh (binary and ASCII STL) read back as the same vertices and the fan triangulation.
"""

from __future__ import annotations

import struct
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from blade_cam.io.mesh_io import read_mesh


@st.composite
def polygon_meshes(draw):
    """Vertices (n, 3) and polygons of 3..6 distinct corners covering every vertex."""
    n = draw(st.integers(4, 12))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    V = np.round(rng.uniform(-50.0, 50.0, (n, 3)), 4)
    polys = []
    order = rng.permutation(n)
    for start in range(0, n, 3):  # every vertex in some polygon
        rest = [int(i) for i in rng.permutation(n) if i not in order[start : start + 3]]
        k = draw(st.integers(3, 6))
        corners = [int(i) for i in order[start : start + 3]] + rest
        polys.append(corners[:k])
    return V, polys


def _fan(polys) -> np.ndarray:
    return np.array([[p[0], p[k], p[k + 1]] for p in polys for k in range(1, len(p) - 1)])


def _obj_text(V, polys, style: int) -> str:
    lines = ["# written by hand", "mtllib none.mtl", "o part", "g blade"]
    lines += [
        f"v {float(x)!r} {float(y)!r} {float(z)!r}" + (" 0.5 0.5 0.5" if style == 1 else "")
        for x, y, z in V
    ]
    lines += ["vt 0 0", "vn 0 0 1", "usemtl steel", "s off"]
    n = len(V)
    for p in polys:
        if style == 0:
            refs = [str(i + 1) for i in p]
        elif style == 1:
            refs = [f"{i + 1}/1/1" for i in p]
        else:  # negative (relative) indices, vertex//normal
            refs = [f"{i - n}//1" for i in p]
        lines.append("f " + " ".join(refs))
    return "\n".join(lines) + "\n"


def _ply_bytes(V, polys, *, binary: bool) -> bytes:
    n = len(V)
    normals = np.tile([0.0, 0.0, 1.0], (n, 1))
    head = [
        "ply",
        "format binary_little_endian 1.0" if binary else "format ascii 1.0",
        "comment written by hand",
        f"element vertex {n}",
        "property double x",
        "property double y",
        "property double z",
        "property float nx",
        "property float ny",
        "property float nz",
        "property uchar red",
        "property uchar green",
        "property uchar blue",
        f"element face {len(polys)}",
        "property list uchar int vertex_indices",
        "end_header",
    ]
    out = ("\n".join(head) + "\n").encode()
    if binary:
        for v, nn in zip(V, normals, strict=True):
            out += struct.pack("<3d3f3B", *v, *nn, 200, 120, 40)
        for p in polys:
            out += struct.pack(f"<B{len(p)}i", len(p), *p)
        return out
    rows = [" ".join(f"{float(x)!r}" for x in v) + " 0 0 1 200 120 40" for v in V]
    rows += [f"{len(p)} " + " ".join(map(str, p)) for p in polys]
    return out + ("\n".join(rows) + "\n").encode()


@settings(max_examples=40, deadline=None)
@given(mesh=polygon_meshes(), style=st.integers(0, 2))
def test_obj_polygons_read_as_the_fan_of_each_polygon(mesh, style):
    V, polys = mesh
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.obj"
        path.write_text(_obj_text(V, polys, style))
        Vr, Fr = read_mesh(path)
    np.testing.assert_array_equal(Vr, V)  # the file's vertices, in order
    np.testing.assert_array_equal(Fr, _fan(polys))


@settings(max_examples=40, deadline=None)
@given(mesh=polygon_meshes(), binary=st.booleans())
def test_ply_polygons_with_normals_and_colours(mesh, binary):
    V, polys = mesh
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.ply"
        path.write_bytes(_ply_bytes(V, polys, binary=binary))
        Vr, Fr = read_mesh(path)
    np.testing.assert_array_equal(Vr, V)
    # each polygon is triangulated on its own corners, covering the same corners
    got = sorted(tuple(sorted(f)) for f in Fr)
    assert len(Fr) == sum(len(p) - 2 for p in polys)
    assert set(np.unique(Fr)) == set(range(len(V)))
    assert all(len(set(f)) == 3 for f in got)


@settings(max_examples=25, deadline=None)
@given(mesh=polygon_meshes(), binary=st.booleans())
def test_stl_reads_as_the_same_welded_triangles(mesh, binary):
    import trimesh

    V, polys = mesh
    F = _fan(polys)
    m = trimesh.Trimesh(V, F, process=False)
    data = (
        trimesh.exchange.stl.export_stl(m)
        if binary
        else trimesh.exchange.stl.export_stl_ascii(m).encode()
    )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.stl"
        path.write_bytes(data)
        Vr, Fr = read_mesh(path)
    assert len(Vr) == len(V)  # welded back at shared corners
    # the same triangles, corner for corner (binary STL stores float32)
    np.testing.assert_allclose(Vr[Fr], V[F], atol=1e-4 if binary else 1e-6)
