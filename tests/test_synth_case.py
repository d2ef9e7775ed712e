"""Tests of the synthetic repair cases: deformation, damage and deposit, scan, case files."""

import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import face_normals
from blade_cam.geometry.rigid import apply_transform
from blade_cam.regions import Region
from blade_cam.synth import make_case, read_case, write_case
from blade_cam.synth.blade_cad import BladeDesign, blade_mesh
from blade_cam.synth.case import SIZE_SPECS, RepairCase
from blade_cam.synth.damage import DamageParams, apply_damage_and_deposit, damage_line
from blade_cam.synth.deformation import DeformationParams, deform
from blade_cam.synth.scanner import ScanParams, simulate_scan

SPAN = 60.0


@pytest.fixture(scope="module")
def case():
    return make_case("paper", seed=3, size="tiny")


@pytest.fixture(scope="module")
def clean_case():
    return make_case("clean", seed=4, size="tiny")


@pytest.fixture(scope="module")
def mesh():
    return blade_mesh(BladeDesign(), resolution=SIZE_SPECS["tiny"][0])


def test_case_shapes_and_dtypes(case):
    n = len(case.nominal_vertices)
    assert 2000 <= n <= 4000
    assert case.nominal_faces.dtype == np.int64
    assert case.reference_vertices.shape == case.deposited_vertices.shape == (n, 3)
    assert case.scan_points.shape == (20_000, 3)
    assert case.labels.dtype == np.int8 and case.labels.shape == (n,)
    assert case.damaged.dtype == bool and case.deposit_excess_mm.shape == (n,)
    assert set(np.unique(case.labels)) == {int(r) for r in Region}
    with pytest.raises(ValueError):
        case.nominal_vertices[0, 0] = 1.0  # arrays are read-only


def test_transform_round_trips_to_deform_of_nominal(case):
    T = case.scan_to_blade
    assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)
    assert np.abs(T[:3, 3]).max() > 1.0  # really moved
    ref_blade = apply_transform(T, case.reference_vertices)
    expected = deform(case.nominal_vertices, DeformationParams(), span_mm=SPAN)
    assert np.allclose(ref_blade, expected, atol=1e-9)
    assert np.allclose(
        apply_transform(case.blade_to_scan, ref_blade), case.reference_vertices, atol=1e-9
    )


def test_deformation_keeps_the_platform_exactly(mesh):
    v = mesh.vertices
    d = deform(v, DeformationParams(), span_mm=SPAN)
    below = v[:, 2] <= 0
    assert below.sum() > 100
    assert np.array_equal(d[below], v[below])
    assert np.all(d[:, 2] == v[:, 2])  # in-plane field
    moved = np.linalg.norm(d - v, axis=1)
    assert moved[v[:, 2] > 30].min() > 0


def test_deformation_magnitude_like_the_paper(mesh):
    v = mesh.vertices
    e = np.linalg.norm(deform(v, DeformationParams(), span_mm=SPAN) - v, axis=1)
    assert 0.45 <= e.max() <= 0.65
    assert 0.09 <= e.mean() <= 0.16
    e2 = np.linalg.norm(deform(v, DeformationParams().scaled(2.0), span_mm=SPAN) - v, axis=1)
    assert np.isclose(e2.max(), 2 * e.max(), rtol=0.05)


def test_deformation_is_smooth_along_the_span(mesh):
    v = mesh.vertices
    e = np.linalg.norm(deform(v, DeformationParams(), span_mm=SPAN) - v, axis=1)
    le = np.flatnonzero((mesh.ring >= 0) & (mesh.chord_fraction == 0.0))
    order = le[np.argsort(v[le, 2])]
    assert np.all(np.diff(e[order]) >= -1e-12)  # grows monotonically towards the tip


def test_deformation_bad_inputs(mesh):
    with pytest.raises(BladeCamInputError, match="span_mm"):
        deform(mesh.vertices, span_mm=-1.0)
    with pytest.raises(BladeCamInputError, match="exponent"):
        DeformationParams(exponent=1.0)
    with pytest.raises(BladeCamInputError, match="vertices"):
        deform(np.zeros((4, 2)), span_mm=SPAN)


def test_damage_and_deposit(case):
    nominal = case.nominal_vertices
    # damaged vertices lie above the damage line, near the tip only
    assert case.damaged.sum() > 50
    z = nominal[case.damaged, 2]
    assert z.min() > SPAN - 3.5 - 1e-9
    assert np.all(case.labels[case.damaged] != Region.PLATFORM)
    assert np.all(case.damaged[case.labels == Region.TIP])
    # deposit: 0.3-1.5 mm over the damaged region, zero away from the tip
    exc = case.deposit_excess_mm
    assert np.all(exc[case.damaged] >= 0.3 - 1e-9) and np.all(exc <= 1.5 + 1e-9)
    far = nominal[:, 2] < SPAN - 3.5 - 1.0 - 1e-6
    assert np.all(exc[far] == 0.0)
    # it overlaps a little below the damage line, blending to zero
    overlap = (~case.damaged) & (exc > 0)
    assert overlap.sum() > 10
    assert exc[overlap].min() < 0.1
    # the deposit displacement equals the recorded excess
    disp = np.linalg.norm(case.deposited_vertices - case.reference_vertices, axis=1)
    assert np.allclose(disp, exc, atol=1e-9)


def test_deposit_stands_outside_the_reference(case):
    # the deposit grows outwards: deposited vertices are outside the reference solid
    q = MeshQuery(case.reference_vertices, case.nominal_faces)
    moved = case.deposit_excess_mm > 0.3
    cp = q.closest(case.deposited_vertices[moved])
    n = face_normals(case.reference_vertices, case.nominal_faces)[cp.face]
    side = np.einsum("ij,ij->i", case.deposited_vertices[moved] - cp.points, n)
    assert np.mean(side > 0) > 0.99
    assert np.percentile(cp.distance, 50) > 0.3


def test_damage_line_is_deepest_at_the_le():
    u = np.linspace(0, 1, 11)
    zd = damage_line(u, span_mm=SPAN, params=DamageParams())
    assert np.isclose(zd[0], SPAN - 3.5) and np.isclose(zd[-1], SPAN - 2.0)
    assert np.all(np.diff(zd) >= 0)
    with pytest.raises(BladeCamInputError, match="excess_min_mm"):
        DamageParams(excess_min_mm=2.0)
    with pytest.raises(BladeCamInputError, match="depth_le_mm"):
        DamageParams(depth_le_mm=-1.0)


def test_apply_damage_shape_check(mesh):
    with pytest.raises(BladeCamInputError, match="nominal"):
        apply_damage_and_deposit(
            mesh.vertices,
            mesh.faces,
            nominal=mesh.vertices[:10],
            chord_fraction=mesh.chord_fraction,
            chord_mm=mesh.chord_mm,
            face_part=mesh.face_part,
            span_mm=SPAN,
        )


def test_scan_noise_statistics_match_the_model(case):
    q = MeshQuery(case.deposited_vertices, case.nominal_faces)
    outliers = np.zeros(len(case.scan_points), dtype=bool)
    outliers[case.parameters["scan_outlier_indices"]] = True
    assert np.isclose(outliers.mean(), 0.01, atol=1e-4)
    cp = q.closest(case.scan_points[~outliers])
    n = face_normals(case.deposited_vertices, case.nominal_faces)[cp.face]
    signed = np.einsum("ij,ij->i", case.scan_points[~outliers] - cp.points, n)
    # flat regions only (away from sharp edges where the closest point is not the foot)
    flat = np.isin(case.labels[case.nominal_faces[cp.face]], [Region.SUCTION, Region.PRESSURE]).all(
        1
    )
    assert abs(signed[flat].mean() - 0.02) < 0.002
    assert abs(signed[flat].std() - 0.02) < 0.002
    # outliers sit 0.5-3 mm off the surface, on LE/TE
    d_out = q.closest(case.scan_points[outliers]).distance
    assert np.median(d_out) > 0.5 and d_out.max() < 3.0 + 1e-6


def test_scan_does_not_see_the_platform_underside(case):
    pts_blade = apply_transform(case.scan_to_blade, case.scan_points)
    inside = (np.abs(pts_blade[:, 0]) < 24.0) & (np.abs(pts_blade[:, 1]) < 16.5)
    assert np.sum(inside & (pts_blade[:, 2] < -7.5)) == 0
    assert np.sum(pts_blade[:, 2] > 55.0) > 0.02 * len(pts_blade)


def test_clean_scan_lies_on_the_deposited_surface(clean_case):
    q = MeshQuery(clean_case.deposited_vertices, clean_case.nominal_faces)
    d = q.closest(clean_case.scan_points).distance
    assert d.max() < 1e-6
    assert clean_case.parameters["scan_outlier_indices"] == []


def test_scan_sampling_is_area_uniform(mesh):
    rng = np.random.default_rng(1)
    visible = np.ones(len(mesh.faces), dtype=bool)
    res = simulate_scan(
        mesh.vertices,
        mesh.faces,
        visible=visible,
        labels=mesh.labels,
        params=ScanParams(n_points=50_000, noise="none", outlier_fraction=0.0),
        rng=rng,
    )
    # the platform box side walls (x = +-25) get points in proportion to their area
    on_walls = np.abs(np.abs(res.points[:, 0]) - 25.0) < 1e-9
    total_area = 2 * 35 * 8
    from blade_cam.geometry.mesh_ops import face_areas

    fraction = total_area / face_areas(mesh.vertices, mesh.faces).sum()
    assert abs(on_walls.mean() - fraction) < 4 * np.sqrt(fraction / 50_000)


def test_scanner_bad_inputs(mesh):
    with pytest.raises(BladeCamInputError, match="noise"):
        ScanParams(noise="loud")
    with pytest.raises(BladeCamInputError, match="outlier_fraction"):
        ScanParams(outlier_fraction=0.9)
    with pytest.raises(BladeCamInputError, match="visible"):
        simulate_scan(
            mesh.vertices,
            mesh.faces,
            visible=np.ones(3, bool),
            labels=mesh.labels,
            rng=np.random.default_rng(0),
        )


def test_same_seed_same_case_other_seed_other_case(case):
    again = make_case("paper", seed=3, size="tiny")
    for name in ("reference_vertices", "deposited_vertices", "scan_points", "scan_to_blade"):
        assert np.array_equal(getattr(case, name), getattr(again, name))
    other = make_case("paper", seed=5, size="tiny")
    assert not np.allclose(other.scan_to_blade, case.scan_to_blade)
    assert np.array_equal(other.nominal_vertices, case.nominal_vertices)


def test_hard_preset_is_harder(case):
    hard = make_case("hard", seed=3, size="tiny")
    d_paper = np.linalg.norm(
        apply_transform(case.scan_to_blade, case.reference_vertices) - case.nominal_vertices, axis=1
    )
    d_hard = np.linalg.norm(
        apply_transform(hard.scan_to_blade, hard.reference_vertices) - hard.nominal_vertices, axis=1
    )
    assert d_hard.max() > 1.8 * d_paper.max()
    assert hard.damaged.sum() > case.damaged.sum()
    assert len(hard.parameters["scan_outlier_indices"]) > len(
        case.parameters["scan_outlier_indices"]
    )


def test_bad_preset_and_size():
    with pytest.raises(BladeCamInputError, match=r"preset.*'wild'.*paper, clean, hard"):
        make_case("wild", size="tiny")
    with pytest.raises(BladeCamInputError, match=r"size.*'huge'.*default, small, tiny"):
        make_case("paper", size="huge")
    with pytest.raises(BladeCamInputError, match="seed"):
        make_case("paper", size="tiny", seed=-1)


def test_write_and_read_case_round_trip(case, tmp_path):
    out = write_case(case, tmp_path / "case")
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(
        ["nominal.step", "nominal.ply", "reference.ply", "deposited.ply", "scan.ply", "case.json"]
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case"]  # no staging leftovers
    back = read_case(out)
    assert isinstance(back, RepairCase)
    for name in (
        "nominal_vertices",
        "nominal_faces",
        "reference_vertices",
        "deposited_vertices",
        "scan_points",
        "scan_to_blade",
        "labels",
        "damaged",
        "deposit_excess_mm",
    ):
        assert np.array_equal(getattr(back, name), getattr(case, name)), name
    assert back.parameters == case.parameters
    import json

    doc = json.loads((out / "case.json").read_text())
    assert set(doc["labels"]) == {"damaged", "LE", "TE", "SF", "PF", "platform", "tip"}
    from blade_cam.io import read_mesh

    v, _ = read_mesh(out / "nominal.step")
    assert np.allclose(v.min(0), case.nominal_vertices.min(0), atol=0.05)
    assert np.allclose(v.max(0), case.nominal_vertices.max(0), atol=0.05)


def test_write_case_failure_leaves_nothing(case, tmp_path, monkeypatch):
    import blade_cam.synth.case as case_mod

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr("blade_cam.io.write_points", boom)
    with pytest.raises(OSError, match="disk full"):
        case_mod.write_case(case, tmp_path / "broken")
    assert list(tmp_path.iterdir()) == []


def test_read_case_errors(tmp_path):
    with pytest.raises(BladeCamInputError, match="case folder not found"):
        read_case(tmp_path / "nope")
    (tmp_path / "c").mkdir()
    with pytest.raises(BladeCamInputError, match="missing case file"):
        read_case(tmp_path / "c")


def test_scan_truth(case):
    from blade_cam.synth import scan_truth

    truth = scan_truth(case)
    k = len(case.scan_points)
    assert truth.region.shape == truth.damaged.shape == truth.outlier.shape == (k,)
    assert truth.outlier.sum() == len(case.parameters["scan_outlier_indices"])
    # outliers are off the surface, inliers within a few noise sigmas
    assert np.mean(truth.distance_mm[truth.outlier] > 0.3) > 0.95
    assert np.percentile(truth.distance_mm[~truth.outlier], 99.9) < 0.1
    # the damaged region is a subset of the deposit, and near the tip
    assert np.all(truth.on_deposit[truth.damaged])
    pts = apply_transform(case.scan_to_blade, case.scan_points)
    assert np.all(pts[truth.damaged & ~truth.outlier, 2] > 60.0 - 3.5 - 0.1)
    assert set(np.unique(truth.region)) == {int(r) for r in Region}
