import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.io import (
    as_mesh,
    as_points,
    atomic_output,
    read_json,
    read_mesh,
    read_points,
    weld_vertices,
    write_json,
    write_mesh,
    write_points,
)


def _tetra():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return v, f


@pytest.mark.parametrize("suffix", [".ply", ".obj"])
def test_mesh_round_trip_keeps_vertex_order(tmp_path, suffix):
    rng = np.random.default_rng(0)
    v, f = _tetra()
    perm = rng.permutation(4)
    v = v[perm] * 12.345678901 + 0.1
    f = np.argsort(perm)[f]
    out = write_mesh(tmp_path / f"m{suffix}", v, f)
    v2, f2 = read_mesh(out)
    np.testing.assert_allclose(v2, v, atol=1e-9)
    np.testing.assert_array_equal(f2, f)


def test_stl_is_welded(tmp_path):
    v, f = _tetra()
    v2, f2 = read_mesh(write_mesh(tmp_path / "m.stl", v, f))
    assert len(v2) == 4 and len(f2) == 4
    np.testing.assert_allclose(np.sort(v2, axis=0), np.sort(v, axis=0), atol=1e-6)


def test_step_is_tessellated_into_a_closed_mesh(tmp_path):
    import cadquery as cq

    box = cq.Workplane().box(10, 20, 30)
    path = tmp_path / "box.step"
    cq.exporters.export(box, str(path))
    v, f = read_mesh(path, step_tolerance_mm=0.1)
    assert np.allclose(v.min(axis=0), [-5, -10, -15]) and np.allclose(v.max(axis=0), [5, 10, 15])
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)


def test_weld_drops_collapsed_faces():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0]])
    f = np.array([[0, 1, 2], [0, 1, 3]])
    v2, f2 = weld_vertices(v, f)
    assert len(v2) == 3 and f2.tolist() == [[0, 1, 2]]


@pytest.mark.parametrize("suffix", [".ply", ".xyz", ".csv", ".txt", ".npy"])
def test_points_round_trip(tmp_path, suffix):
    pts = np.random.default_rng(1).normal(size=(50, 3)) * 10
    p2 = read_points(write_points(tmp_path / f"p{suffix}", pts))
    np.testing.assert_allclose(p2, pts, rtol=1e-8, atol=1e-7)


def test_text_points_with_header_and_extra_columns(tmp_path):
    path = tmp_path / "scan.csv"
    path.write_text("x,y,z,intensity\n1,2,3,9\n4;5;6;9\n# comment\n7 8 9 1\n")
    np.testing.assert_array_equal(read_points(path), [[1, 2, 3], [4, 5, 6], [7, 8, 9]])


def test_missing_file_names_the_file(tmp_path):
    with pytest.raises(BladeCamInputError, match=r"nope\.ply: file not found"):
        read_mesh(tmp_path / "nope.ply")
    with pytest.raises(BladeCamInputError, match=r"nope\.xyz: file not found"):
        read_points(tmp_path / "nope.xyz")


def test_unreadable_and_unknown_formats(tmp_path):
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"not a ply at all")
    with pytest.raises(BladeCamInputError, match=r"bad\.ply: not a PLY file"):
        read_mesh(bad)
    odd = tmp_path / "m.foo"
    odd.write_text("x")
    with pytest.raises(BladeCamInputError, match="unknown mesh format '.foo'"):
        read_mesh(odd)


def test_mesh_without_faces_is_refused(tmp_path):
    path = tmp_path / "pts.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(BladeCamInputError, match="no faces"):
        read_mesh(path)


def test_malformed_text_points_name_the_line(tmp_path):
    path = tmp_path / "scan.xyz"
    path.write_text("1 2 3\n4 5\n")
    with pytest.raises(BladeCamInputError, match=r"scan\.xyz:2: expected 3 columns"):
        read_points(path)


def test_points_validation():
    with pytest.raises(BladeCamInputError, match=r"scan: expected \(n, 3\) points, got shape"):
        as_points(np.zeros((4, 2)), name="scan")
    with pytest.raises(BladeCamInputError, match="NaN"):
        as_points([[0, 0, np.nan]], name="scan")
    with pytest.raises(BladeCamInputError, match="at least 10 points"):
        as_points(np.zeros((3, 3)), name="scan", min_count=10)
    with pytest.raises(BladeCamInputError, match="out of range"):
        as_mesh(np.zeros((3, 3)), [[0, 1, 3]])


def test_atomic_output_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.txt"
    with pytest.raises(RuntimeError), atomic_output(target) as tmp:
        tmp.write_text("partial")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_atomic_output_keeps_old_file_on_failure(tmp_path):
    target = tmp_path / "out.json"
    write_json(target, {"a": np.arange(3), "b": np.float64(1.5)})
    with pytest.raises(TypeError), atomic_output(target) as tmp:
        tmp.write_text("x")
        raise TypeError("boom")
    assert read_json(target) == {"a": [0, 1, 2], "b": 1.5}
    assert len(list(tmp_path.iterdir())) == 1


def test_atomic_output_gives_normal_permissions(tmp_path):
    import os

    umask = os.umask(0o022)
    try:
        out = write_json(tmp_path / "p.json", {})
    finally:
        os.umask(umask)
    assert (out.stat().st_mode & 0o777) == 0o644
