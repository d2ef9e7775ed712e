"""``blade-cam reconstruct`` command line."""

from __future__ import annotations

import numpy as np
import pytest

from blade_cam.cli.main import main
from blade_cam.io import read_json, read_mesh, write_mesh, write_points
from blade_cam.synth.case import make_case


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    case = make_case("paper", seed=0, size="tiny")
    d = tmp_path_factory.mktemp("recon_cli")
    write_mesh(d / "nominal.ply", case.nominal_vertices, case.nominal_faces)
    write_points(d / "scan.ply", case.scan_points)
    np.save(d / "scan.npy", case.scan_points)
    return case, d


@pytest.mark.slow
def test_reconstruct_writes_mesh_and_report(files, capsys):
    case, d = files
    out = d / "out.obj"
    code = main(
        [
            "reconstruct",
            str(d / "nominal.ply"),
            str(d / "scan.npy"),
            "-o",
            str(out),
            "--report",
            str(d / "report.json"),
            "--method",
            "paper",
            "--span-axis",
            "z",
        ]
    )
    assert code == 0
    V, F = read_mesh(out)
    np.testing.assert_array_equal(F, case.nominal_faces)  # vertex i is nominal vertex i
    err = np.linalg.norm(V - case.reference_vertices, axis=1)
    assert err.mean() < 0.15
    rep = read_json(d / "report.json")
    assert rep["steps"]["method"] == "paper"
    assert "stitching" in rep["steps"] and np.asarray(rep["nominal_to_scan"]).shape == (4, 4)
    err_text = capsys.readouterr().err
    assert "stitching" in err_text and "%" in err_text


def test_reconstruct_cli_errors(files, capsys):
    case, d = files
    code = main(["reconstruct", str(d / "nominal.ply"), str(d / "scan.ply"), "-o", "x.step"])
    assert code == 2
    assert "blade-cam: error: " in capsys.readouterr().err
    code = main(
        ["reconstruct", str(d / "missing.ply"), str(d / "scan.ply"), "-o", str(d / "o.ply")]
    )
    assert code == 2
    assert "file not found" in capsys.readouterr().err
    small = d / "small.ply"
    write_points(small, case.scan_points[:20])
    code = main(["reconstruct", str(d / "nominal.ply"), str(small), "-o", str(d / "o.ply")])
    assert code == 2
    assert "at least" in capsys.readouterr().err
    code = main(
        [
            "reconstruct",
            str(d / "nominal.ply"),
            str(d / "scan.ply"),
            "-o",
            str(d / "o.ply"),
            "--report",
            str(d / "r.txt"),
        ]
    )
    assert code == 2
    assert ".json" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(
            [
                "reconstruct",
                str(d / "nominal.ply"),
                str(d / "scan.ply"),
                "-o",
                "o.ply",
                "--method",
                "magic",
            ]
        )
