import argparse
import json

import numpy as np
import pytest
import trimesh

from blade_cam.cli import cmd_compare
from blade_cam.errors import BladeCamInputError
from blade_cam.geometry import apply_transform, invert_transform, rotation_about_axis
from blade_cam.io import write_json, write_mesh


def _parse(argv):
    parser = argparse.ArgumentParser(prog="blade-cam")
    sub = parser.add_subparsers(dest="command")
    cmd_compare.register(sub)
    return parser.parse_args(["compare", *argv])


@pytest.fixture
def case(tmp_path):
    m = trimesh.creation.icosphere(subdivisions=2, radius=5.0)
    V, F = np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)
    n = len(V)
    write_mesh(tmp_path / "reference.ply", V, F)
    write_mesh(tmp_path / "model.ply", V + [0.0, 0.03, 0.04], F)
    T = np.eye(4)
    T[:3, :3] = rotation_about_axis(np.array([0, 0, 1.0]), 0.3)
    T[:3, 3] = [10.0, 0, 0]  # scan -> blade
    write_mesh(tmp_path / "nominal.ply", apply_transform(T, V + [0.1, 0, 0]), F)
    write_mesh(tmp_path / "small.ply", V[:-1], F[np.all(F < n - 1, axis=1)])
    idx = np.arange(n)
    doc = {
        "scan_to_blade": T.tolist(),
        "labels": {
            "damaged": idx[V[:, 2] > 4].tolist(),
            "tip": idx[V[:, 2] > 0].tolist(),
            "SF": idx[V[:, 2] <= 0].tolist(),
        },
    }
    write_json(tmp_path / "case.json", doc)
    return tmp_path


def test_compare_prints_table_and_writes_outputs(case, capsys):
    args = _parse(
        [
            str(case / "model.ply"),
            str(case / "reference.ply"),
            "--labels",
            str(case / "case.json"),
            "--json",
            str(case / "out.json"),
            "--png",
            str(case / "out.png"),
            "--name",
            "Constructed deformed model",
        ]
    )
    assert args.run(args) == 0
    text = capsys.readouterr().out
    assert "Constructed deformed model" in text
    assert "Max error (mm)" in text and "0.050" in text
    assert "damaged max error (mm)" in text
    doc = json.loads((case / "out.json").read_text())
    assert doc["max_error_mm"] == pytest.approx(0.05)
    assert doc["vertex_error"]["damaged"]["count"] > 0
    assert (case / "out.png").read_bytes().startswith(b"\x89PNG")


def test_compare_blade_frame_model(case, capsys):
    args = _parse(
        [
            str(case / "nominal.ply"),
            str(case / "reference.ply"),
            "--labels",
            str(case / "case.json"),
            "--model-frame",
            "blade",
        ]
    )
    assert cmd_compare.run(args) == 0
    assert "0.100" in capsys.readouterr().out


def test_compare_errors(case):
    args = _parse([str(case / "small.ply"), str(case / "reference.ply")])
    with pytest.raises(BladeCamInputError, match="vertices, but .* has .*same mesh topology"):
        cmd_compare.run(args)
    args = _parse(
        [str(case / "nominal.ply"), str(case / "reference.ply"), "--model-frame", "blade"]
    )
    with pytest.raises(BladeCamInputError, match="needs --labels"):
        cmd_compare.run(args)
    out = case / "bad.json"
    args = _parse([str(case / "small.ply"), str(case / "reference.ply"), "--json", str(out)])
    with pytest.raises(BladeCamInputError):
        cmd_compare.run(args)
    assert not out.exists()
    # Sanity: the inverse transform used for --model-frame blade is a real inverse.
    T = np.asarray(json.loads((case / "case.json").read_text())["scan_to_blade"])
    np.testing.assert_allclose(invert_transform(T) @ T, np.eye(4), atol=1e-12)
