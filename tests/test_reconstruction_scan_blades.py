"""A scan holding a second blade is refused before the work (it was reconstructed instead).

Before: the tiny case's scan plus the true blade sampled again 120 mm away, turned 60°,
gave the neighbour's reconstruction — 155 mm off, exit 0.
"""

from __future__ import annotations

import numpy as np
import pytest

from blade_cam.cli.main import main
from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.mesh_ops import sample_surface
from blade_cam.io.mesh_io import read_mesh
from blade_cam.io.points_io import read_points, write_points
from blade_cam.reconstruction.scan_blades import (
    check_no_other_blade,
    check_one_blade,
    scan_blade_pieces,
)


def _turned(P, deg, shift):
    t = np.radians(deg)
    R = np.array([[np.cos(t), -np.sin(t), 0.0], [np.sin(t), np.cos(t), 0.0], [0.0, 0.0, 1.0]])
    c = P.mean(axis=0)
    return (P - c) @ R.T + c + shift


@pytest.fixture(scope="module")
def parts(tiny_case_dir):
    V, F = read_mesh(tiny_case_dir / "nominal.ply")
    S = read_points(tiny_case_dir / "scan.ply")
    Vr, Fr = read_mesh(tiny_case_dir / "reference.ply")
    second = _turned(sample_surface(Vr, Fr, 15000, seed=3), 60.0, [120.0, 0.0, 0.0])
    return V, F, S, second


def test_a_second_blade_apart_is_refused_naming_both(parts):
    V, F, S, second = parts
    P = np.vstack([S, second])
    blades = scan_blade_pieces(V, F, P)  # the scan's outliers (1 %) are no piece of it
    assert len(blades) == 2 and len(blades[1]) == len(second)
    assert 0.99 * len(S) < len(blades[0]) <= len(S) and blades[0].max() < len(S)
    with pytest.raises(BladeCamInputError, match=r"^s\.xyz: 2 separate pieces shaped like"):
        check_one_blade(V, F, P, name="s.xyz")


def test_fixtures_planes_and_strays_apart_are_not_blades(parts):
    V, F, S, _ = parts
    rng = np.random.default_rng(0)
    far = S.mean(axis=0) + [0.0, 150.0, 0.0]
    blob = far + rng.normal(0.0, 3.0, (4000, 3))  # a clamp
    g = rng.uniform(-40.0, 40.0, (8000, 2))
    plane = S.mean(axis=0) + [0.0, -150.0, 0.0] + np.column_stack([g, np.zeros(8000)])
    P = np.vstack([S, blob, plane])
    assert len(scan_blade_pieces(V, F, P)) == 1
    check_one_blade(V, F, P)  # no error
    assert scan_blade_pieces(V, F, S) == []  # one piece: nothing to tell apart


def test_the_cli_refuses_before_writing(tmp_path, capsys, tiny_case_dir, parts):
    _, _, S, second = parts
    write_points(tmp_path / "two.xyz", np.vstack([S, second]))
    argv = ["reconstruct", str(tiny_case_dir / "nominal.ply"), str(tmp_path / "two.xyz")]
    try:
        code = main([*argv, "-o", str(tmp_path / "d.ply")])
    except SystemExit as exc:
        code = exc.code
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("blade-cam:")]
    assert code == 2 and len(err) == 1 and "crop the neighbouring blades" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two.xyz"]


def _blisk_neighbour(Vr, Fr, tiny_case_dir):
    """The true blade sampled again as its blisk neighbour: 25 deg round a hub 80 mm below."""
    import json

    T = np.asarray(json.loads((tiny_case_dir / "case.json").read_text())["scan_to_blade"])
    R, t = T[:3, :3], T[:3, 3]
    a = np.radians(25.0)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])
    hub = np.array([0.0, 0.0, -80.0])
    B = sample_surface(Vr, Fr, 15000, seed=4) @ R.T + t
    return ((B - hub) @ Rx.T + hub - t) @ R


def test_a_joined_neighbour_left_unexplained_by_the_fit_is_refused(parts, tiny_case_dir):
    V, F, S, _ = parts
    Vr, Fr = read_mesh(tiny_case_dir / "reference.ply")
    neighbour = _blisk_neighbour(Vr, Fr, tiny_case_dir)
    P = np.vstack([S, neighbour])
    assert len(scan_blade_pieces(V, F, P)) < 2  # joined: no separate piece to see before
    with pytest.raises(BladeCamInputError, match=r"^n\.xyz: \d+% of its points lie off"):
        check_no_other_blade(V, F, Vr, P, name="n.xyz")  # Vr: the model fitted to S
    check_no_other_blade(V, F, Vr, S)  # the scan alone is explained


def test_a_fixture_plane_under_the_root_is_no_other_blade(parts, tiny_case_dir):
    V, F, S, _ = parts
    Vr, _ = read_mesh(tiny_case_dir / "reference.ply")
    rng = np.random.default_rng(1)
    c = S.mean(axis=0)
    _, _, vt = np.linalg.svd(S - c, full_matrices=False)  # vt[0]: the span
    g = rng.uniform(-60.0, 60.0, (10000, 2))
    plane = c - 40.0 * vt[0] + g[:, :1] * vt[1] + g[:, 1:] * vt[2]
    check_no_other_blade(V, F, Vr, np.vstack([S, plane]))  # no error


def test_the_parts_of_a_one_flank_scan_are_one_blade(parts, tiny_case_dir):
    # The scan of the faces turned one way splits where the blade twists away (two pieces
    # of 5324 and 2023 points, each shaped like an airfoil): one blade, not two.
    import trimesh

    V, F, S, _ = parts
    Vr, Fr = read_mesh(tiny_case_dir / "reference.ply")
    m = trimesh.Trimesh(Vr, Fr, process=False)
    normals = m.face_normals[trimesh.proximity.closest_point(m, S)[2]]
    thick = np.linalg.svd(Vr - Vr.mean(axis=0), full_matrices=False)[2][2]
    side = S[normals @ thick > 0.2]
    blades = scan_blade_pieces(V, F, side)
    assert len(blades) <= 1
    check_one_blade(V, F, side)  # no error
