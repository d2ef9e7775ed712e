"""A scan too sparse for the fit is refused before the work, naming the density needed."""

from __future__ import annotations

import numpy as np
import pytest

from blade_cam.cli.main import main
from blade_cam.errors import BladeCamInputError
from blade_cam.io.mesh_io import read_mesh
from blade_cam.io.points_io import read_points, write_points
from blade_cam.reconstruction.scan_density import check_scan_density, scan_density
from blade_cam.tolerances import SCAN_DENSITY


def _plate(length=60.0, width=20.0, thickness=1.0, n=24):
    """A closed thin box (two 60 x 20 mm faces 1 mm apart), triangulated on a grid."""
    import trimesh

    box = trimesh.creation.box(extents=[length, width, thickness])
    for _ in range(3):
        box = box.subdivide()
    return np.asarray(box.vertices, float), np.asarray(box.faces, np.int64)


def _samples(V, F, n, *, noise=0.0, seed=1):
    import trimesh

    m = trimesh.Trimesh(V, F, process=False)
    P, fi = trimesh.sample.sample_surface(m, n, seed=seed)
    rng = np.random.default_rng(seed)
    return P + rng.normal(0.0, noise, (n, 1)) * m.face_normals[fi]


def test_the_points_needed_are_enough_and_half_of_them_are_not():
    V, F = _plate()
    sparse = _samples(V, F, 400, noise=0.01)
    d = scan_density(V, F, sparse)
    # 400 points on 2,560 mm²: the 24 neighbours of a point span both faces of the plate
    assert not d.sufficient and d.bias_mm > 0.1
    assert 0.9 * 2560.0 < d.airfoil_area_mm2 <= 2560.0 + 1e-9  # a box: its sides or less
    assert d.needed_points > 4 * d.points
    enough = scan_density(V, F, _samples(V, F, d.needed_points, noise=0.01, seed=2))
    assert enough.sufficient and enough.bias_mm <= SCAN_DENSITY.bias_floor_mm
    half = scan_density(V, F, _samples(V, F, d.needed_points // 2, noise=0.01, seed=3))
    assert half.bias_mm > SCAN_DENSITY.bias_floor_mm


def test_a_noisy_scan_whose_reading_is_mostly_noise_is_accepted(tiny_case_dir):
    from blade_cam.regions import Region
    from blade_cam.segmentation import segment_nominal

    V, F = read_mesh(tiny_case_dir / "nominal.ply")
    V = 5.0 * V  # a 300 mm blade: 16,000 points leave a curvature bias above the floor
    airfoil = F[segment_nominal(V, F).face_labels != int(Region.PLATFORM)]
    clean = scan_density(V, F, _samples(V, airfoil, 16000))
    assert clean.bias_mm > SCAN_DENSITY.bias_floor_mm and not clean.sufficient
    noisy = scan_density(V, F, _samples(V, airfoil, 16000, noise=0.1))
    assert noisy.bias_mm == clean.bias_mm  # the nominal's, at the same density
    assert noisy.sufficient and noisy.noise_read_mm > 0.1  # the reading is the noise


def test_the_message_names_the_file_the_density_found_and_needed():
    V, F = _plate()
    P = _samples(V, F, 400)
    d = scan_density(V, F, P)
    with pytest.raises(BladeCamInputError) as exc:
        check_scan_density(V, F, P, name="few.xyz")
    msg = str(exc.value)
    assert msg.startswith("few.xyz: too sparse for the fit: 400 points, ")
    assert f"{d.density_per_mm2:.2f} per mm² of the nominal's {d.airfoil_area_mm2:.0f} mm²" in msg
    assert f"scan at least {d.needed_points} points" in msg and "\n" not in msg


@pytest.mark.parametrize("command", ["reconstruct", "repair"])
def test_the_cli_refuses_a_sparse_scan_before_the_work(tmp_path, capsys, tiny_case_dir, command):
    S = read_points(tiny_case_dir / "scan.ply")
    sparse = S[np.random.default_rng(0).choice(len(S), 1500, replace=False)]
    write_points(tmp_path / "few.xyz", sparse)
    out = tmp_path / ("d.ply" if command == "reconstruct" else "out")
    argv = [command, str(tiny_case_dir / "nominal.ply"), str(tmp_path / "few.xyz"), "-o", str(out)]
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("blade-cam:")]
    assert code == 2 and len(err) == 1, err
    assert "few.xyz: too sparse for the fit: 1500 points" in err[0]
    needed = int(err[0].split("scan at least ")[1].split()[0])
    assert 1500 < needed <= len(S)  # the case's own 20,000-point scan is enough
    assert sorted(p.name for p in tmp_path.iterdir()) == ["few.xyz"]


def test_the_case_scan_is_dense_enough(tiny_case_dir):
    V, F = read_mesh(tiny_case_dir / "nominal.ply")
    d = check_scan_density(V, F, read_points(tiny_case_dir / "scan.ply"))
    assert d.sufficient and d.needed_points == d.points


def test_the_repair_api_refuses_a_sparse_scan_before_the_work(tmp_path, tiny_case_dir):
    """``run_repair`` (the API, and each blade of a batch) checks as the command does."""
    from blade_cam.cam.repair import run_repair
    from blade_cam.errors import BladeCamInputError

    S = read_points(tiny_case_dir / "scan.ply")
    sparse = S[np.random.default_rng(0).choice(len(S), 1500, replace=False)]
    write_points(tmp_path / "few.xyz", sparse)
    with pytest.raises(BladeCamInputError, match="few.xyz: too sparse for the fit: 1500 points"):
        run_repair(tiny_case_dir / "nominal.ply", tmp_path / "few.xyz", tmp_path / "out")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["few.xyz"]
