"""``blade-cam compare --per-vertex``: each vertex's error in the JSON (front-end colour maps)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from blade_cam.cli.main import main
from blade_cam.io import write_mesh


def test_per_vertex_error_in_model_order(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    moved = V.copy()
    moved[2] += [0.0, 0.0, 0.5]
    write_mesh(tmp_path / "ref.ply", V, F)
    write_mesh(tmp_path / "model.ply", moved, F)
    out = tmp_path / "c.json"
    args = ["compare", str(tmp_path / "model.ply"), str(tmp_path / "ref.ply"), "--json", str(out)]
    assert main([*args, "--per-vertex"]) == 0
    values = json.loads(out.read_text())["vertices"]["vertex_error_mm"]
    assert values == pytest.approx([0.0, 0.0, 0.5, 0.0])
    assert main(args) == 0  # without the flag the report stays as it was
    assert "vertices" not in json.loads(out.read_text())
