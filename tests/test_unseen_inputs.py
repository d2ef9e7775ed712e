"""Inputs blade_cam never made, through the CLI (the mended rows of bench_unseen_inputs).

Each case failed before its fix: a far fixture cluster in the scan was refused as a scale
mismatch; a blisk sector of two blades was reconstructed against one scanned blade
(0.12 mm off); a nominal in metres was refused by the tool-size check without naming the
units; a binary PLY of triangles and quads could not be read.
"""

from __future__ import annotations

import numpy as np
from _cli_fixtures import cli_errors

from blade_cam.io.mesh_io import read_mesh, write_mesh
from blade_cam.io.points_io import read_points, write_points


def test_a_far_fixture_cluster_in_the_scan_is_cropped(tmp_path, capsys, tiny_case_dir):
    S = read_points(tiny_case_dir / "scan.ply")
    rng = np.random.default_rng(0)
    centre = S.mean(axis=0) + 100.0 * np.array([0.6, -0.64, 0.48])
    write_points(tmp_path / "s.xyz", np.vstack([S, centre + rng.normal(0, 3, (4000, 3))]))
    out = tmp_path / "d.ply"
    code, err = cli_errors(
        ["reconstruct", tiny_case_dir / "nominal.ply", tmp_path / "s.xyz", "-o", out], capsys
    )
    assert code == 0, err
    Vo, _ = read_mesh(out)
    Vr, _ = read_mesh(tiny_case_dir / "reference.ply")
    assert np.linalg.norm(Vo - Vr, axis=1).max() < 0.06  # 0.034 without the fixture


def test_two_blades_or_a_nominal_in_metres_are_refused_naming_why(tmp_path, capsys, tiny_case_dir):
    V, F = read_mesh(tiny_case_dir / "nominal.ply")
    scan = tiny_case_dir / "scan.ply"
    c = np.array([0.0, 0.0, -80.0])
    t = np.radians(25.0)
    R = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    write_mesh(tmp_path / "two.ply", np.vstack([V, (V - c) @ R.T + c]), np.vstack([F, F + len(V)]))
    write_mesh(tmp_path / "m.ply", V / 1000.0, F)
    out = tmp_path / "out"
    code, err = cli_errors(
        ["reconstruct", tmp_path / "two.ply", scan, "-o", tmp_path / "d.ply"], capsys
    )
    assert code == 2 and len(err) == 1 and "2 separate airfoils" in err[0]
    code, err = cli_errors(["repair", tmp_path / "m.ply", scan, "-o", out], capsys)
    assert code == 2 and len(err) == 1
    assert "is only 0.06" in err[0] and "metres or inches" in err[0]
    code, err = cli_errors(
        ["reconstruct", tmp_path / "m.ply", scan, "-o", tmp_path / "d.ply"], capsys
    )
    assert code == 2 and "nominal looks like metres" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.ply", "two.ply"]
