"""Reconstruction of nominals exported body by body: fir-tree root, separate platform.

``reconstruct(nominal, scan)`` with no option must handle several shells, intersecting
shells and a root the scanner never sees, to the accuracy of the fused single-shell case
(tests/test_reconstruction_pipeline.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from blade_cam.inspection.deviation import deviation_report
from blade_cam.reconstruction import ReconstructionLabel, reconstruct
from blade_cam.reconstruction.stitching import stitch
from blade_cam.regions import Region
from blade_cam.synth.case import make_case
from blade_cam.synth.fir_tree import FirTreeDesign, fir_tree_mesh

VARIANTS = {
    "root": {"root": "fir_tree"},
    "separate": {"platform": "separate"},
    "both": {"root": "fir_tree", "platform": "separate"},
}


@pytest.fixture(scope="module", params=sorted(VARIANTS))
def solved(request):
    case = make_case("paper", seed=0, size="tiny", **VARIANTS[request.param])
    rec = reconstruct((case.nominal_vertices, case.nominal_faces), case.scan_points)
    return case, rec


@pytest.mark.slow
def test_variant_reconstruction_is_as_accurate_as_the_fused_case(solved):
    case, rec = solved
    np.testing.assert_array_equal(rec.faces, case.nominal_faces)
    rep = deviation_report(
        rec.vertices,
        case.reference_vertices,
        case.nominal_faces,
        labels=case.labels,
        damaged=case.damaged,
    ).to_dict()
    sd, ve = rep["surface_deviation"], rep["vertex_error"]
    # The bars of the fused tiny case. Measured (tiny, seed 0): surface 0.0016-0.0019 mean /
    # 0.050-0.052 max, vertex error 0.0058-0.0068 mean / 0.051-0.052 max, as the fused
    # case (0.0020 / 0.051, 0.0074 / 0.052).
    assert sd["all"]["mean_mm"] <= 0.005
    assert sd["all"]["max_mm"] <= 0.06
    assert sd["damaged"]["max_mm"] <= 0.06
    assert ve["all"]["mean_mm"] <= 0.012
    assert ve["all"]["max_mm"] <= 0.08
    assert abs(rec.report["refinement"]["scanner_offset_mm"] - 0.02) < 0.006


@pytest.mark.slow
def test_unseen_root_and_embedded_shells_do_not_move(solved):
    case, rec = solved
    below = case.nominal_vertices[:, 2] <= 0.0  # root, platform, airfoil inside it
    err = np.linalg.norm(rec.vertices - case.reference_vertices, axis=1)
    assert err[below].max() <= 0.005  # rigid alignment error only (measured 0.0013 mm)
    platform = case.labels == int(Region.PLATFORM)
    assert np.all(rec.labels[platform] == int(ReconstructionLabel.PLATFORM))
    assert rec.report["segment_nominal"]["regions"]["PLATFORM"] == int(platform.sum())


def test_stitching_holds_a_shell_without_fixed_vertex_at_rest():
    # two shells; only the first has fixed vertices: the second must stay put (it made
    # the ARAP system singular, or let that shell drift 7.7 mm, before)
    V1, F1 = fir_tree_mesh(FirTreeDesign(), underside_z_mm=0.0, step_mm=3.0)
    V2 = V1 + [0.0, 40.0, 0.0]
    V = np.vstack([V1, V2])
    F = np.vstack([F1, F1 + len(V1)])
    fixed = np.flatnonzero(V1[:, 2] > -1.0)
    res = stitch(V, F, fixed, V[fixed] + [0.0, 0.0, 0.5], iterations=3)
    assert np.all(np.isfinite(res.vertices))
    np.testing.assert_allclose(res.vertices[len(V1) :], V2, atol=1e-9)
    np.testing.assert_allclose(res.vertices[fixed], V[fixed] + [0.0, 0.0, 0.5], atol=1e-12)
    moved = res.vertices[: len(V1)] - V1
    assert np.abs(moved[:, 2]).max() > 0.4
