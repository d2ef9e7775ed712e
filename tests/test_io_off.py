"""OFF meshes: read by blade_cam (pymeshlab crashed the process on a damaged face count)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.io.mesh_io import read_mesh

BOX = """OFF
# a unit square pyramid, one quad and four triangles
5 5 0
0 0 0
1 0 0
1 1 0
0 1 0
0.5 0.5 1.0 0 0 1
4 3 2 1 0
3 0 1 4 255 0 0
3 1 2 4
3 2 3 4
3 3 0 4
"""


def test_off_quads_are_fanned_and_extra_columns_ignored(tmp_path):
    path = tmp_path / "p.off"
    path.write_text(BOX)
    V, F = read_mesh(path)
    assert V.shape == (5, 3) and V[4].tolist() == [0.5, 0.5, 1.0]
    np.testing.assert_array_equal(F[:2], [[3, 2, 1], [3, 1, 0]])
    assert F.shape == (6, 3)


def test_counts_on_the_header_line_and_crlf(tmp_path):
    path = tmp_path / "c.off"
    head = "OFF\n# a unit square pyramid, one quad and four triangles\n5 5 0"
    path.write_bytes(BOX.replace(head, "COFF 5 5 0").replace("\n", "\r\n").encode())
    assert read_mesh(path)[1].shape == (6, 3)


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("2 1 2 4", "a face needs at least 3 vertex indices"),
        ("7 1 2 4", "a face needs at least 3 vertex indices"),
        ("3 1 2 604", "vertex index out of range 0..4"),
        ("3 1 x 4", "expected a face"),
    ],
)
def test_a_damaged_face_is_one_error_naming_the_line(tmp_path, line, message):
    path = tmp_path / "d.off"
    path.write_text(BOX.replace("3 1 2 4", line))
    with pytest.raises(BladeCamInputError, match=rf"d\.off:11: {message}"):
        read_mesh(path)


def test_a_truncated_file_names_the_counts(tmp_path):
    path = tmp_path / "t.off"
    path.write_text("\n".join(BOX.splitlines()[:8]))
    with pytest.raises(BladeCamInputError, match="announces 5 vertices and 5 faces"):
        read_mesh(path)


def test_the_face_count_that_crashed_pymeshlab_gives_exit_2(tmp_path):
    path = tmp_path / "crash.off"
    path.write_text(BOX.replace("3 1 2 4", "7 1 2 4"))
    out = tmp_path / "o.npz"
    cmd = [sys.executable, "-m", "blade_cam", "convert", "mesh", str(path), "-o", str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and p.stderr.strip().startswith("blade-cam: error:"), p.stderr
    assert not out.exists()
