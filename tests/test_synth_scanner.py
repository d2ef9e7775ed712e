"""Scanner coverage defects (blade_cam.synth.scanner): holes, missing regions."""

from __future__ import annotations

import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.mesh_ops import face_areas
from blade_cam.regions import Region
from blade_cam.synth.case import make_case
from blade_cam.synth.scanner import ScanParams, simulate_scan


def _plate(n=81, size=40.0):
    """A flat square grid (z = 0) of two labelled halves: x < 0 suction, x >= 0 pressure."""
    x, y = np.meshgrid(np.linspace(-size / 2, size / 2, n), np.linspace(-size / 2, size / 2, n))
    v = np.column_stack([x.ravel(), y.ravel(), np.zeros(n * n)])
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    f = np.vstack(
        [
            np.column_stack([a.ravel(), b.ravel(), d.ravel()]),
            np.column_stack([a.ravel(), d.ravel(), c.ravel()]),
        ]
    )
    labels = np.where(v[:, 0] < 0, int(Region.SUCTION), int(Region.PRESSURE)).astype(np.int8)
    return v, f, labels


def test_a_hole_leaves_its_disc_unscanned():
    v, f, labels = _plate()
    params = ScanParams(
        n_points=20_000, noise="none", outlier_fraction=0.0, holes=1, hole_radius_mm=4.0
    )
    scan = simulate_scan(
        v,
        f,
        visible=np.ones(len(f), bool),
        labels=labels,
        params=params,
        rng=np.random.default_rng(3),
    )
    assert len(scan.points) == 20_000
    assert np.all(scan.covered[scan.face])
    area = face_areas(v, f)
    assert area[~scan.covered].sum() == pytest.approx(np.pi * 4.0**2, rel=0.1)
    # the uncovered faces form one disc of radius 4 mm around their mean
    hole = v[f[~scan.covered]].mean(axis=1)
    centre = hole.mean(axis=0)
    assert np.linalg.norm(hole - centre, axis=1).max() <= 4.0
    d = np.linalg.norm(scan.points - centre, axis=1)
    assert d.min() > 3.5


def test_missing_region_is_not_scanned_and_default_scan_unchanged():
    v, f, labels = _plate()
    kw = dict(visible=np.ones(len(f), bool), labels=labels)
    base = ScanParams(n_points=5000)
    a = simulate_scan(v, f, params=base, rng=np.random.default_rng(1), **kw)
    b = simulate_scan(
        v,
        f,
        params=ScanParams(n_points=5000, holes=0, missing_regions=()),
        rng=np.random.default_rng(1),
        **kw,
    )
    np.testing.assert_array_equal(a.points, b.points)
    c = simulate_scan(
        v,
        f,
        params=ScanParams(n_points=5000, missing_regions=("PF",)),
        rng=np.random.default_rng(1),
        **kw,
    )
    assert np.all(c.points[~c.outlier, 0] <= 0.5 + 0.1)
    assert np.any(a.points[:, 0] > 5.0)


def test_case_without_platform_or_flank():
    root_missing = make_case(
        size="tiny", seed=0, scan={"missing_regions": ["platform"], "n_points": 4000}
    )
    from blade_cam.synth.case import scan_truth

    truth = scan_truth(root_missing)
    assert len(root_missing.scan_points) == 4000
    assert not np.any(truth.region[~truth.outlier] == int(Region.PLATFORM))
    assert root_missing.parameters["scan"]["missing_regions"] == ["platform"]


def test_bad_scan_options():
    with pytest.raises(BladeCamInputError, match="missing_regions: unknown region 'root'"):
        ScanParams(missing_regions=("root",))
    with pytest.raises(BladeCamInputError, match="holes: expected a non-negative integer"):
        ScanParams(holes=-1)
    with pytest.raises(BladeCamInputError, match="hole_radius_mm: expected a positive radius"):
        ScanParams(hole_radius_mm=0.0)
    with pytest.raises(BladeCamInputError, match="scan: .*unexpected keyword argument 'dpi'"):
        make_case(size="tiny", scan={"dpi": 3})
