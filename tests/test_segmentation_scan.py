"""Tests of the scan segmentation (curvature + smoothness region growing on point clouds)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.rigid import apply_transform, invert_transform, random_rigid_transform
from blade_cam.regions import Region
from blade_cam.segmentation import ScanSegmentationConfig, segment_scan, statistical_outliers


def _plate(rng, *, size=30.0, spacing=0.3, noise=0.02):
    n = int(size / spacing)
    x, y = np.meshgrid(np.linspace(-size / 2, size / 2, n), np.linspace(-size / 2, size / 2, n))
    xy = np.column_stack([x.ravel(), y.ravel()]) + rng.uniform(-0.1, 0.1, (n * n, 2)) * spacing
    z = rng.normal(scale=noise, size=len(xy))
    return np.column_stack([xy, z])


def _placed(rng, P):
    T = random_rigid_transform(rng, max_translation_mm=50.0)
    return apply_transform(T, P)


def test_noisy_plate_is_kept_entirely():
    rng = np.random.default_rng(0)
    P = _plate(rng)
    seg = segment_scan(_placed(rng, P))
    assert seg.keep.mean() > 0.98
    assert set(np.unique(seg.region)) <= {-1, 0}
    assert seg.normals.shape == P.shape and seg.curvature.shape == (len(P),)
    # the paper's thresholds scaled to a 30 mm plate (curvature ~ 1/size, Eq. 1 ~ 1/size²)
    size = seg.blade_size_mm
    assert 29.0 < size < 43.0  # along a principal axis of the square (up to its diagonal)
    assert seg.curvature_threshold_per_mm >= 0.015 * 60.0 / size - 1e-12
    assert seg.smoothness_threshold_per_mm2 >= 1.2e-4 * (60.0 / size) ** 2 - 1e-15


def test_plate_kept_gaussian_bump_rejected():
    rng = np.random.default_rng(1)
    P = _plate(rng)
    r = np.hypot(P[:, 0], P[:, 1])
    P[:, 2] += 1.0 * np.exp(-(r**2) / (2 * 2.0**2))
    seg = segment_scan(_placed(rng, P))
    assert not seg.keep[r < 2.0].any()
    assert seg.keep[r > 7.0].mean() > 0.95


def test_plate_kept_weld_bead_rejected():
    rng = np.random.default_rng(2)
    P = _plate(rng)
    x, y = P[:, 0], P[:, 1]
    bead = (y > 6.0) & (y < 10.0)
    ripple = np.abs(np.sin(np.pi * x / 1.6) * np.sin(np.pi * y / 1.3))
    P[bead, 2] += 0.6 + 0.3 * ripple[bead]
    seg = segment_scan(_placed(rng, P))
    assert not seg.keep[bead].any()
    assert seg.keep[y < 4.0].mean() > 0.95
    # the strip beyond the bead is a separate, smaller region: only the largest is kept
    assert not seg.keep[y > 12.0].any()


def test_outliers_are_rejected():
    rng = np.random.default_rng(3)
    P = _plate(rng)
    pick = rng.choice(len(P), 150, replace=False)
    P[pick, 2] += rng.choice([-1.0, 1.0], 150) * rng.uniform(0.5, 3.0, 150)
    seg = segment_scan(_placed(rng, P))
    assert not seg.keep[pick].any()
    assert (~seg.inlier[pick]).mean() > 0.95
    assert np.isnan(seg.curvature[~seg.inlier]).all()
    good = np.ones(len(P), bool)
    good[pick] = False
    assert seg.keep[good].mean() > 0.9
    # the distance test alone catches the far ones
    inl = statistical_outliers(P, neighbours=16, sigmas=4.0)
    far = np.abs(P[pick, 2]) > 1.0
    assert (~inl[pick][far]).mean() > 0.95


@pytest.fixture(scope="module")
def tiny_case():
    return pytest.importorskip("blade_cam.synth.case").make_case(
        preset="paper", size="tiny", seed=0
    )


def _truth(case):
    """Per scan point: on the deposit, and on an undamaged flank (nearest deposited vertex)."""
    _, near = cKDTree(case.deposited_vertices).query(case.scan_points)
    deposit = case.deposit_excess_mm[near] > 0.05
    lab = case.labels[near]
    flank = np.isin(lab, [Region.SUCTION, Region.PRESSURE]) & ~deposit
    return deposit, flank


def test_segment_scan_on_synthetic_case_drops_deposit_keeps_flanks(tiny_case):
    case = tiny_case
    deposit, flank = _truth(case)
    seg = segment_scan(case.scan_points)
    assert seg.keep[deposit].mean() < 0.01
    assert seg.keep[flank].mean() > 0.5
    assert flank[seg.keep].mean() > 0.9  # precision: kept points on undamaged flanks
    assert np.unique(seg.region[seg.keep]).tolist() == [0, 1]
    # the two kept regions are the two sides of the blade
    assert set(np.unique(seg.side[seg.keep])) == {-1, 1}


def test_segment_scan_with_aligned_nominal(tiny_case):
    case = tiny_case
    deposit, flank = _truth(case)
    V = apply_transform(case.blade_to_scan, case.nominal_vertices)
    seg = segment_scan(case.scan_points, nominal=(V, case.nominal_faces, case.labels))
    assert seg.keep[deposit].mean() < 0.01
    assert seg.keep[flank].mean() > 0.5
    assert flank[seg.keep].mean() > 0.95
    assert np.allclose(invert_transform(case.blade_to_scan), case.scan_to_blade)


def test_segment_scan_bad_inputs():
    rng = np.random.default_rng(4)
    P = _plate(rng, size=6.0)
    with pytest.raises(BladeCamInputError, match="scan points: expected"):
        segment_scan(P[:, :2])
    with pytest.raises(BladeCamInputError, match="scan points: expected at least"):
        segment_scan(P[:10])
    with pytest.raises(BladeCamInputError, match="normals: expected shape"):
        segment_scan(P, normals=np.ones((3, 3)))
    with pytest.raises(BladeCamInputError, match="normals: zero-length"):
        segment_scan(P, normals=np.zeros_like(P))
    with pytest.raises(BladeCamInputError, match="config: expected a ScanSegmentationConfig"):
        segment_scan(P, config={"max_regions": 2})
    with pytest.raises(BladeCamInputError, match="nominal: expected"):
        segment_scan(P, nominal=(P,))
    with pytest.raises(BladeCamInputError, match="nominal labels: expected shape"):
        segment_scan(P, nominal=(P[:3], np.array([[0, 1, 2]]), np.zeros(4)))
    with pytest.raises(BladeCamInputError, match="no suction or pressure"):
        segment_scan(P, nominal=(P[:3], np.array([[0, 1, 2]]), np.zeros(3)))


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("normal_neighbours", 0, "config.normal_neighbours: expected an integer"),
        ("curvature_neighbours", 3, "config.curvature_neighbours: expected None"),
        ("curvature_radius_mm", -1.0, "config.curvature_radius_mm: expected a finite"),
        ("curvature_threshold_per_mm", 0.0, "config.curvature_threshold_per_mm: expected"),
        ("min_region_fraction", 1.0, r"config.min_region_fraction: expected a value in \[0, 1\)"),
        ("max_span_normal_cos", 0.0, "config.max_span_normal_cos: expected a value"),
        ("edge_margin_mm", np.nan, "config.edge_margin_mm: expected a finite"),
    ],
)
def test_scan_config_validation(field, value, message):
    with pytest.raises(BladeCamInputError, match=message):
        ScanSegmentationConfig(**{field: value})


def test_fixed_thresholds_are_used():
    rng = np.random.default_rng(5)
    P = _plate(rng, size=12.0)
    cfg = ScanSegmentationConfig(curvature_threshold_per_mm=0.5, smoothness_threshold_per_mm2=0.1)
    seg = segment_scan(P, config=cfg)
    assert seg.curvature_threshold_per_mm == 0.5
    assert seg.smoothness_threshold_per_mm2 == 0.1
    assert seg.keep.mean() > 0.95
