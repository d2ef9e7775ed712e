"""End-to-end reconstruction on a tiny synthetic case, and the pipeline's input checks."""

from __future__ import annotations

import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError, RegistrationError
from blade_cam.geometry.rigid import apply_transform
from blade_cam.inspection.deviation import deviation_report
from blade_cam.reconstruction import (
    Reconstruction,
    ReconstructionConfig,
    ReconstructionLabel,
    reconstruct,
)
from blade_cam.synth.case import make_case


@pytest.fixture(scope="module")
def case():
    return make_case("paper", seed=0, size="tiny")


@pytest.fixture(scope="module")
def result(case):
    steps = []
    rec = reconstruct(
        (case.nominal_vertices, case.nominal_faces),
        case.scan_points,
        progress=lambda name, fraction: steps.append((name, fraction)),
    )
    return rec, steps


@pytest.mark.slow
def test_refined_reconstruction_is_accurate(case, result):
    rec, steps = result
    assert isinstance(rec, Reconstruction)
    np.testing.assert_array_equal(rec.faces, case.nominal_faces)  # topology unchanged
    assert rec.vertices.shape == case.nominal_vertices.shape
    rep = deviation_report(
        rec.vertices,
        case.reference_vertices,
        case.nominal_faces,
        labels=case.labels,
        damaged=case.damaged,
    ).to_dict()
    base = deviation_report(
        apply_transform(np.linalg.inv(case.scan_to_blade), case.nominal_vertices),
        case.reference_vertices,
        case.nominal_faces,
    ).to_dict()
    sd, ve = rep["surface_deviation"], rep["vertex_error"]
    # The best-fit nominal is about 0.08 mm mean / 0.49 mm max off (surface); measured on
    # this case (section field): 0.0018 / 0.046 mm surface deviation, 0.0065 / 0.046 mm
    # vertex error. The bars are the paper's Table 1 (0.02 mean / 0.06 max) and the
    # correspondence bar of the CAM transfer (0.08 mm).
    assert base["surface_deviation"]["all"]["max_mm"] > 0.3
    assert sd["all"]["mean_mm"] <= 0.005
    assert sd["all"]["max_mm"] <= 0.06
    assert sd["damaged"]["max_mm"] <= 0.06
    assert ve["all"]["mean_mm"] <= 0.012
    assert ve["all"]["max_mm"] <= 0.08
    # Scanner offset (paper noise mean 0.02 mm) recovered, not taken for thickness.
    assert abs(rec.report["refinement"]["scanner_offset_mm"] - 0.02) < 0.006
    # Labels, confidence, report, progress.
    assert rec.labels.dtype == np.int8
    assert set(np.unique(rec.labels)) <= {int(x) for x in ReconstructionLabel}
    assert np.all(rec.labels[case.labels == 0] == int(ReconstructionLabel.PLATFORM))
    rebuilt = rec.labels == int(ReconstructionLabel.REBUILT)
    assert rebuilt[case.damaged].mean() > 0.9
    assert np.all((rec.confidence >= 0) & (rec.confidence <= 1))
    assert rec.confidence[rebuilt].mean() < rec.confidence[~rebuilt].mean()
    # the noise's share of each vertex's error: largest where the model extrapolates, and
    # the rebuilt vertices' error within a few of their standard deviations
    psd = rec.position_sd_mm
    assert psd.shape == (len(rec.vertices),) and np.all(psd >= 0)
    assert np.median(psd[rebuilt]) > 2.0 * np.median(psd[~rebuilt])
    err = np.linalg.norm(rec.vertices - case.reference_vertices, axis=1)
    assert np.all(err[rebuilt] <= 4.0 * psd[rebuilt] + 0.01)
    assert rec.report["trust"]["rebuilt_position_sd_mm"] == pytest.approx(psd[rebuilt].max())
    assert rec.report["trust"]["span_position_loose"] is False  # the platform is scanned
    for step in ("rigid_alignment", "refinement", "residual_check"):
        assert step in rec.report and not rec.report["trust"]["warnings"], step
    # the default does not run the paper's matching (its result would be discarded)
    assert "matching" not in rec.report and "stitching" not in rec.report
    assert [s for s, _ in steps][-1] == "done"
    assert all(0.0 <= f <= 1.0 for _, f in steps)
    assert rec.nominal_to_scan.shape == (4, 4)


@pytest.mark.slow
def test_paper_mode_runs_and_pins_undamaged_vertices(case):
    rec = reconstruct(
        (case.nominal_vertices, case.nominal_faces),
        case.scan_points,
        ReconstructionConfig(method="paper"),
    )
    assert "refinement" not in rec.report
    und = rec.labels == int(ReconstructionLabel.UNDAMAGED)
    assert und.sum() == rec.report["separation"]["undamaged_vertices"]
    rep = deviation_report(rec.vertices, case.reference_vertices, case.nominal_faces).to_dict()
    # Measured: 0.025 mm mean surface deviation (the noise level, as in the paper).
    assert rep["surface_deviation"]["all"]["mean_mm"] <= 0.04


def _nominal(case):
    return case.nominal_vertices, case.nominal_faces


def test_scan_in_inches_is_rejected(case):
    with pytest.raises(RegistrationError, match="inches"):
        reconstruct(_nominal(case), case.scan_points / 25.4)


def test_scan_of_something_else_is_rejected(case):
    rng = np.random.default_rng(0)
    P = rng.normal(size=(5000, 3))
    P = 30.0 * P / np.linalg.norm(P, axis=1, keepdims=True)  # a sphere of the blade's size
    with pytest.raises(RegistrationError, match="overlap|fit|candidate|scale"):
        reconstruct(_nominal(case), P)


def test_bad_scans_are_rejected(case):
    with pytest.raises(BladeCamInputError, match="at least 200"):
        reconstruct(_nominal(case), case.scan_points[:50])
    line = np.outer(np.linspace(0, 50, 1000), [1.0, 2.0, 3.0])
    with pytest.raises(BladeCamInputError, match="line"):
        reconstruct(_nominal(case), line)
    P = case.scan_points.copy()
    P[7, 1] = np.nan
    with pytest.raises(BladeCamInputError, match="NaN"):
        reconstruct(_nominal(case), P)
    with pytest.raises(BladeCamInputError, match=r"\(n, 3\)"):
        reconstruct(_nominal(case), case.scan_points[:, :2])


def test_bad_nominals_are_rejected(case):
    V = case.nominal_vertices
    with pytest.raises(BladeCamInputError, match="no faces"):
        reconstruct((V, np.zeros((0, 3), dtype=np.int64)), case.scan_points)
    flat = np.zeros_like(V)
    with pytest.raises(BladeCamInputError, match="degenerate"):
        reconstruct((flat, case.nominal_faces), case.scan_points)
    with pytest.raises(BladeCamInputError, match="vertices, faces"):
        reconstruct(V, case.scan_points)


def test_bad_config_is_rejected(case):
    with pytest.raises(BladeCamInputError, match="config.method"):
        reconstruct(_nominal(case), case.scan_points, ReconstructionConfig(method="magic"))
    with pytest.raises(BladeCamInputError, match="config.span_axis"):
        reconstruct(_nominal(case), case.scan_points, ReconstructionConfig(span_axis="w"))
    with pytest.raises(BladeCamInputError, match="ReconstructionConfig"):
        reconstruct(_nominal(case), case.scan_points, config={"method": "paper"})


def test_residual_check_rejects_a_model_that_does_not_fit():
    from blade_cam.reconstruction.deposit import local_noise_mm
    from blade_cam.reconstruction.pipeline import _residual_check

    rng = np.random.default_rng(0)
    x, y = np.meshgrid(np.linspace(0, 20, 60), np.linspace(0, 20, 60))
    V = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    idx = np.arange(3600).reshape(60, 60)
    F = np.concatenate(
        [
            np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:]], -1).reshape(-1, 3),
            np.stack([idx[:-1, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 3),
        ]
    )
    P = np.column_stack([rng.uniform(0, 20, (5000, 2)), rng.normal(0, 0.02, 5000)])
    assert abs(local_noise_mm(P) - 0.02) < 0.005
    cfg = ReconstructionConfig()
    _, details = _residual_check(V, F, P, cfg)
    assert details["median_distance_mm"] < 0.02
    with pytest.raises(RegistrationError, match="does not fit the scan"):
        _residual_check(V + [0.0, 0.0, 0.3], F, P, cfg)
