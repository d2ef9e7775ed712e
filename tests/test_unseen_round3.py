"""Inputs blade_cam never made, round 3 (bench_unseen_inputs): the mended rows, by the CLI.

Each failed before its fix: a triangle soup whose corner copies lie 1e-6 mm apart with a few
loose triangles beside it was refused as "120 separate airfoils ... split a blisk sector"
(and the debris alone as "no mid-span section found"); a left-handed nominal against the
scan of the right-handed 20 mm blade was reconstructed 5 mm off the true blade, exit 0 (on
the 60 mm blade an overlap of 49.4 % against the 50 % limit refused it, by luck).
"""

from __future__ import annotations

import numpy as np
from _cli_fixtures import cli_errors

from blade_cam.io.mesh_io import read_mesh, write_mesh
from blade_cam.io.points_io import read_points


def test_a_jittered_soup_with_debris_is_judged_as_one_blade(tiny_case_dir):
    # What the fit sees of the nominal (seams merged, wound, segmented): the soup read as
    # 120 airfoils was refused before the work (the reconstruction of a soup is tested in
    # test_geometry_seams; 7 s here).
    from blade_cam.reconstruction.scan_density import check_scan_density

    V, F = read_mesh(tiny_case_dir / "nominal.ply")
    rng = np.random.default_rng(0)
    soup = V[F.reshape(-1)] + rng.normal(0.0, 1e-6, (3 * len(F), 3))
    centres = V.mean(0) + rng.uniform(-1, 1, (5, 3)) / np.sqrt(3) * 60.0
    debris = (centres[:, None] + rng.normal(0.0, 0.5, (5, 3, 3))).reshape(-1, 3)
    Vn = np.vstack([soup, debris])
    S = read_points(tiny_case_dir / "scan.ply")
    d = check_scan_density(Vn, np.arange(len(Vn)).reshape(-1, 3), S)
    assert d.judged and d.sufficient
    clean = check_scan_density(V, F, S).airfoil_area_mm2
    assert abs(d.airfoil_area_mm2 - clean) < 0.005 * clean


def test_a_left_handed_nominal_is_refused_after_the_fit(
    tmp_path, capsys, monkeypatch, tiny_case_dir
):
    # The fit of the mirror image costs 11 s CPU: its rigid pose is computed here as the
    # fit's own rigid step would (rigid ICP from the case's true pose), the rest is the CLI.
    import json
    import types

    from blade_cam.geometry import MeshQuery, invert_transform
    from blade_cam.reconstruction import checked
    from blade_cam.registration import rigid_icp

    V, F = read_mesh(tiny_case_dir / "nominal.ply")
    S = read_points(tiny_case_dir / "scan.ply")
    Vl, Fl = V * [1.0, -1.0, 1.0], F[:, ::-1]
    write_mesh(tmp_path / "left.ply", Vl, Fl)
    T = np.asarray(json.loads((tiny_case_dir / "case.json").read_text())["scan_to_blade"])
    pose = rigid_icp(S[::10], MeshQuery(Vl, Fl), init=T).transform
    fitted = types.SimpleNamespace(nominal_to_scan=invert_transform(pose))
    monkeypatch.setattr(checked, "reconstruct", lambda *a, **k: fitted)
    code, err = cli_errors(
        [
            "reconstruct",
            tmp_path / "left.ply",
            tiny_case_dir / "scan.ply",
            "-o",
            tmp_path / "d.ply",
        ],
        capsys,
    )
    assert code == 2 and len(err) == 1, err
    assert "scan.ply: the scan is of the nominal's mirror image" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["left.ply"]
