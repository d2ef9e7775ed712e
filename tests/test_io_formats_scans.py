"""Scanner formats (E57, PTX, PTS, PCD, OFF, 3MF, scan meshes) and header-checked PLY.

Files are written by other tools where one exists (pye57 for E57, trimesh for 3MF/OFF) or by
hand from the format's specification, never by blade_cam's own writers.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from blade_cam.errors import BladeCamInputError
from blade_cam.io import read_mesh, read_points
from blade_cam.io.points_io import read_scan
from blade_cam.io.scan_formats import _lzf_decompress

RNG = np.random.default_rng(7)
PTS_MM = RNG.normal(size=(300, 3)) * [20.0, 8.0, 30.0] + [5.0, -3.0, 40.0]


def _write_e57(path, scans):
    """``scans``: list of (points in metres, quaternion wxyz, translation m)."""
    import pye57

    e = pye57.E57(str(path), mode="w")
    for pts, q, t in scans:
        data = {f"cartesian{c}": np.ascontiguousarray(pts[:, i]) for i, c in enumerate("XYZ")}
        e.write_scan_raw(data, rotation=np.asarray(q, float), translation=np.asarray(t, float))
    e.close()


def _write_3mf(path, V, F, unit):
    """A minimal 3MF package written from the 3MF core specification (not by blade_cam)."""
    import zipfile

    unit_attr = f' unit="{unit}"' if unit else ""
    verts = "".join(f'<vertex x="{x}" y="{y}" z="{z}"/>' for x, y, z in np.asarray(V).tolist())
    tris = "".join(f'<triangle v1="{a}" v2="{b}" v3="{c}"/>' for a, b, c in np.asarray(F).tolist())
    model = (
        f'<?xml version="1.0" encoding="UTF-8"?><model{unit_attr} xml:lang="en-US" '
        'xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/02"><resources>'
        f'<object id="1" type="model"><mesh><vertices>{verts}</vertices><triangles>{tris}'
        '</triangles></mesh></object></resources><build><item objectid="1"/></build></model>'
    )
    types = (
        '<?xml version="1.0" encoding="UTF-8"?><Types xmlns="http://schemas.openxmlformats.org/'
        'package/2006/content-types"><Default Extension="rels" ContentType="application/'
        'vnd.openxmlformats-package.relationships+xml"/><Default Extension="model" '
        'ContentType="application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/></Types>'
    )
    rels = (
        '<?xml version="1.0" encoding="UTF-8"?><Relationships xmlns="http://schemas.'
        'openxmlformats.org/package/2006/relationships"><Relationship Target="/3D/3dmodel.model"'
        ' Id="rel0" Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/>'
        "</Relationships>"
    )
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("[Content_Types].xml", types)
        zf.writestr("_rels/.rels", rels)
        zf.writestr("3D/3dmodel.model", model)


def _write_ply_points_ascii(path, pts):
    head = f"ply\nformat ascii 1.0\nelement vertex {len(pts)}\n"
    head += "property float x\nproperty float y\nproperty float z\nend_header\n"
    path.write_text(head + "".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in np.asarray(pts).tolist()))


def test_e57_merges_scans_with_their_poses_and_converts_metres(tmp_path):
    a, b = PTS_MM[:200] / 1000.0, PTS_MM[200:] / 1000.0
    rot = Rotation.from_euler("xz", [30, 90], degrees=True)
    q = rot.as_quat()  # x y z w
    local_b = rot.inv().apply(b - [0.01, 0.02, -0.03])
    _write_e57(
        tmp_path / "s.e57",
        [(a, [1, 0, 0, 0], [0, 0, 0]), (local_b, [q[3], q[0], q[1], q[2]], [0.01, 0.02, -0.03])],
    )
    scan = read_scan(tmp_path / "s.e57")
    assert scan.format.name == "E57" and "converted to mm" in scan.note
    np.testing.assert_allclose(scan.points, PTS_MM, atol=1e-4)  # mm, float32 in the file


def test_e57_signature_checked(tmp_path):
    (tmp_path / "x.e57").write_bytes(b"not an e57 file at all" * 10)
    with pytest.raises(BladeCamInputError, match=r"x\.e57: not an E57 file"):
        read_points(tmp_path / "x.e57")


def test_ptx_applies_each_scans_transform_and_drops_no_returns(tmp_path):
    T1 = np.eye(4)
    T2 = np.eye(4)
    T2[:3, :3] = Rotation.from_euler("y", 40, degrees=True).as_matrix().T  # row-vector form
    T2[3, :3] = [100.0, -5.0, 2.0]
    local2 = (PTS_MM[150:] - T2[3, :3]) @ np.linalg.inv(T2[:3, :3])
    text = ""
    for local, T in ((PTS_MM[:150], T1), (local2, T2)):
        grid = np.vstack([local, np.zeros((10, 3))])  # 10 missing returns
        text += f"{len(grid) // 2}\n2\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
        text += "".join(" ".join(repr(float(v)) for v in row) + "\n" for row in T)
        text += "".join(f"{x!r} {y!r} {z!r} 0.5\n" for x, y, z in grid.tolist())
    (tmp_path / "s.ptx").write_text(text)
    np.testing.assert_allclose(read_points(tmp_path / "s.ptx"), PTS_MM, atol=1e-9)
    (tmp_path / "short.ptx").write_text(text.rsplit("\n", 30)[0] + "\n")
    with pytest.raises(BladeCamInputError, match=r"short\.ptx:\d+: the PTX header declares"):
        read_points(tmp_path / "short.ptx")


def test_pts_counts_checked(tmp_path):
    body = "".join(f"{x!r} {y!r} {z!r} 12 200 100 50\n" for x, y, z in PTS_MM.tolist())
    (tmp_path / "s.pts").write_text(f"{len(PTS_MM)}\n{body}")
    np.testing.assert_array_equal(read_points(tmp_path / "s.pts"), PTS_MM)
    (tmp_path / "bad.pts").write_text(f"{len(PTS_MM) + 5}\n{body}")
    with pytest.raises(BladeCamInputError, match=r"bad\.pts:1: the count line declares 305"):
        read_points(tmp_path / "bad.pts")


def _pcd_header(fields, sizes, types, n, data):
    return (
        f"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {' '.join(fields)}\n"
        f"SIZE {' '.join(map(str, sizes))}\nTYPE {' '.join(types)}\n"
        f"COUNT {' '.join('1' * len(fields))}\nWIDTH {n}\nHEIGHT 1\n"
        f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n"
    ).encode()


def _lzf_literal_only(data: bytes) -> bytes:
    """A valid LZF stream of literal runs (as liblzf emits for incompressible data)."""
    out = bytearray()
    for i in range(0, len(data), 32):
        chunk = data[i : i + 32]
        out += bytes([len(chunk) - 1]) + chunk
    return bytes(out)


def test_pcd_ascii_binary_and_compressed(tmp_path):
    n = len(PTS_MM)
    rgb = np.arange(n, dtype=np.float32)
    ascii_body = "".join(
        f"{r} {x!r} {y!r} {z!r}\n"
        for (x, y, z), r in zip(PTS_MM.tolist(), rgb.tolist(), strict=True)
    )
    (tmp_path / "a.pcd").write_bytes(
        _pcd_header(["rgb", "x", "y", "z"], [4, 8, 8, 8], "FFFF", n, "ascii") + ascii_body.encode()
    )
    np.testing.assert_array_equal(read_points(tmp_path / "a.pcd"), PTS_MM)
    rec = np.empty(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("i", "<u2")])
    rec["x"], rec["y"], rec["z"] = PTS_MM.T
    rec["i"] = 7
    hdr = _pcd_header(["x", "y", "z", "intensity"], [4, 4, 4, 2], "FFFU", n, "binary")
    (tmp_path / "b.pcd").write_bytes(hdr + rec.tobytes())
    f32 = PTS_MM.astype(np.float32).astype(np.float64)
    np.testing.assert_array_equal(read_points(tmp_path / "b.pcd"), f32)
    (tmp_path / "short.pcd").write_bytes(hdr + rec.tobytes()[:-100])
    with pytest.raises(BladeCamInputError, match=r"short\.pcd: the PCD header declares 300"):
        read_points(tmp_path / "short.pcd")
    soa = b"".join(np.ascontiguousarray(rec[c]).tobytes() for c in ("x", "y", "z", "i"))
    comp = _lzf_literal_only(soa)
    hdr_c = _pcd_header(["x", "y", "z", "intensity"], [4, 4, 4, 2], "FFFU", n, "binary_compressed")
    (tmp_path / "c.pcd").write_bytes(hdr_c + struct.pack("<II", len(comp), len(soa)) + comp)
    np.testing.assert_array_equal(read_points(tmp_path / "c.pcd"), f32)


def test_lzf_back_references():
    # "abcabcabc": literal "abc" then a back reference of length 6 at distance 3.
    stream = bytes([2]) + b"abc" + bytes([(4 << 5) | 0, 2])
    assert _lzf_decompress("x", stream, 9) == b"abcabcabc"


def test_off_and_3mf_meshes_and_3mf_units(tmp_path):
    import trimesh

    box = trimesh.creation.box(extents=(10.0, 20.0, 30.0))
    box.export(tmp_path / "b.off")
    V, F = read_mesh(tmp_path / "b.off")
    assert len(F) == 12 and np.allclose(np.ptp(V, axis=0), [10, 20, 30])
    _write_3mf(tmp_path / "b.3mf", box.vertices, box.faces, None)
    V3, F3 = read_mesh(tmp_path / "b.3mf")
    assert len(F3) == 12 and np.allclose(np.ptp(V3, axis=0), [10, 20, 30])
    _write_3mf(tmp_path / "cm.3mf", box.vertices, box.faces, "centimeter")
    Vc, _ = read_mesh(tmp_path / "cm.3mf")
    assert np.allclose(np.ptp(Vc, axis=0), [100, 200, 300])


def test_scan_meshes_give_vertices_or_samples(tmp_path):
    import trimesh

    fine = trimesh.creation.icosphere(subdivisions=7, radius=20.0)  # 164k vertices, 0.3 mm edges
    fine.export(tmp_path / "fine.stl")
    s = read_scan(tmp_path / "fine.stl")
    assert s.source == "mesh vertices" and len(s.points) == len(fine.vertices)
    coarse = trimesh.creation.icosphere(subdivisions=1, radius=20.0)  # 42 vertices
    coarse.export(tmp_path / "coarse.obj")
    c = read_scan(tmp_path / "coarse.obj")
    assert c.source == "mesh vertices + samples" and len(c.points) > 1000
    _, dist, _ = trimesh.proximity.closest_point(coarse, c.points[::50])
    assert dist.max() < 1e-6  # the samples lie on the faces (OBJ text precision)
    again = read_scan(tmp_path / "coarse.obj")
    np.testing.assert_array_equal(again.points, c.points)  # seeded


def test_ply_counts_checked_against_header_ascii_and_binary(tmp_path):
    import trimesh

    box = trimesh.creation.box(extents=(1, 2, 3))
    text = box.export(file_type="ply", encoding="ascii").decode()
    for what, n in (("vertex", 8), ("face", 12)):
        bad = text.replace(
            f"element {what} {n}\n", f"element {what} {n + (500 if n == 8 else 10)}\n"
        )
        (tmp_path / f"more_{what}.ply").write_text(bad)
        with pytest.raises(BladeCamInputError, match="PLY header declares"):
            read_mesh(tmp_path / f"more_{what}.ply")
    binary = box.export(file_type="ply", encoding="binary")
    head, body = binary.split(b"end_header\n", 1)
    bad = head.replace(b"element face 12", b"element face 22") + b"end_header\n" + body
    (tmp_path / "bin.ply").write_bytes(bad)
    with pytest.raises(BladeCamInputError, match="binary body is too short for the 22 face"):
        read_mesh(tmp_path / "bin.ply")
    (tmp_path / "pts.ply").write_bytes(
        b"ply\nformat ascii 1.0\nelement vertex 510\nproperty float x\nproperty float y\n"
        b"property float z\nend_header\n" + b"1 2 3\n" * 10
    )
    with pytest.raises(BladeCamInputError, match="ends after 10 of the 510 vertex lines"):
        read_points(tmp_path / "pts.ply")


def test_messages_name_the_real_cause(tmp_path):
    (tmp_path / "x.npy").write_bytes(b"hello, not numpy")
    with pytest.raises(BladeCamInputError, match=r"x\.npy: not a NumPy \.npy file"):
        read_points(tmp_path / "x.npy")
    (tmp_path / "u.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 500 500 500\nf 1 2 3\n")
    with pytest.raises(
        BladeCamInputError, match=r"1 of 4 vertices belong to no face \(first: vertex 3\)"
    ):
        read_mesh(tmp_path / "u.obj")


# ---- property tests: a damaged file is a BladeCamInputError, never another exception ----


def _sample_files(tmp_path):
    import trimesh

    box = trimesh.creation.box(extents=(10.0, 20.0, 30.0))
    files = {
        ".ply": box.export(file_type="ply", encoding="binary"),
        ".off": box.export(file_type="off").encode(),
        ".stl": box.export(file_type="stl"),
        ".obj": box.export(file_type="obj").encode(),
        ".pts": (
            f"{len(PTS_MM[:40])}\n" + "".join(f"{x} {y} {z}\n" for x, y, z in PTS_MM[:40])
        ).encode(),
        ".pcd": _pcd_header(["x", "y", "z"], [8, 8, 8], "FFF", 40, "binary")
        + PTS_MM[:40].astype("<f8").tobytes(),
        ".xyz": "".join(f"{x} {y} {z}\n" for x, y, z in PTS_MM[:40]).encode(),
    }
    _write_e57(tmp_path / "s.e57", [(PTS_MM[:40] / 1000, [1, 0, 0, 0], [0, 0, 0])])
    files[".e57"] = (tmp_path / "s.e57").read_bytes()
    _write_ply_points_ascii(tmp_path / "a.ply", PTS_MM[:40])
    files["_ascii.ply"] = (tmp_path / "a.ply").read_bytes()
    return files


@pytest.fixture(scope="module")
def sample_files(tmp_path_factory):
    return _sample_files(tmp_path_factory.mktemp("fuzz_src"))


@pytest.mark.parametrize(
    "suffix", [".ply", "_ascii.ply", ".off", ".stl", ".obj", ".pts", ".pcd", ".xyz", ".e57"]
)
@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_damaged_files_raise_input_errors_only(sample_files, tmp_path, suffix, data):
    raw = bytearray(sample_files[suffix])
    if data.draw(st.booleans(), label="truncate"):
        raw = raw[: data.draw(st.integers(0, len(raw) - 1), label="length")]
    else:
        for _ in range(data.draw(st.integers(1, 4), label="flips")):
            i = data.draw(st.integers(0, len(raw) - 1), label="byte")
            raw[i] ^= 1 << data.draw(st.integers(0, 7), label="bit")
    path = tmp_path / f"damaged{suffix}"
    path.write_bytes(bytes(raw))
    for reader in (read_points, read_mesh):
        try:
            reader(path)
        except BladeCamInputError as exc:
            assert str(exc) and "\n" not in str(exc)
