import numpy as np
import pytest
from _registration_fixtures import (
    blade_like_mesh,
    random_rotation,
    rigid,
    rotation_angle_deg,
    sample_surface,
)

from blade_cam.errors import BladeCamInputError, RegistrationError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.rigid import apply_transform
from blade_cam.registration import coarse_align, rigid_icp
from blade_cam.registration.coarse import (
    on_nominal,
    proper_signed_permutations,
    separate_pieces,
    surface_moments,
)


@pytest.fixture(scope="module")
def blade():
    V, F = blade_like_mesh(4)
    return V, F, MeshQuery(V, F)


def _scan(V, F, seed, *, n=4000, noise=0.0):
    rng = np.random.default_rng(seed)
    P = sample_surface(V, F, n, rng)
    T = rigid(random_rotation(rng), rng.normal(size=3) * 100.0)
    scan = apply_transform(np.linalg.inv(T), P) + rng.normal(scale=noise, size=P.shape)
    return P, scan, T


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_finds_an_arbitrary_rotation(blade, seed):
    V, F, q = blade
    P, scan, T = _scan(V, F, seed)
    res = coarse_align(scan, V, F, query=q)
    assert rotation_angle_deg(res.transform[:3, :3].T @ T[:3, :3]) < 1.0
    assert np.abs(apply_transform(res.transform, scan) - P).max() < 1.0
    assert res.candidates_tried >= 24  # 24 orientations, then shifted starts
    assert res.inlier_fraction > 0.9
    assert 0.9 < res.scale_ratio < 1.1
    assert res.runner_up_mm > 5 * res.score_mm  # an asymmetric part: no close second pose
    # The coarse result is inside the basin of the exact rigid ICP.
    fine = rigid_icp(scan, q, init=res.transform)
    assert np.abs(fine.transform - T).max() <= 1e-6


def test_partial_noisy_scan(blade):
    V, F, q = blade
    P, scan, T = _scan(V, F, 4, n=6000, noise=0.02)
    keep = P[:, 0] < 22.0  # the tip end is missing (cut off, e.g. damaged)
    res = coarse_align(scan[keep], V, F, query=q)
    assert rotation_angle_deg(res.transform[:3, :3].T @ T[:3, :3]) < 1.0


def test_scan_in_inches_is_detected(blade):
    V, F, q = blade
    _, scan, _ = _scan(V, F, 0)
    with pytest.raises(RegistrationError, match="scan looks like inches: extent"):
        coarse_align(scan / 25.4, V, F, query=q)
    with pytest.raises(RegistrationError, match="scale mismatch.*holds more than the part"):
        coarse_align(scan * 3.0, V, F, query=q)


def test_non_overlapping_cloud_is_rejected(blade):
    V, F, q = blade
    rng = np.random.default_rng(3)
    # A sphere of the blade's length: right extent, wrong shape, no overlap with the surface.
    d = rng.normal(size=(3000, 3))
    sphere = 30.0 * d / np.linalg.norm(d, axis=1, keepdims=True) + 200.0
    with pytest.raises(RegistrationError, match="does not overlap"):
        coarse_align(sphere, V, F, query=q)


def test_scan_with_a_fixture_larger_than_the_blade(blade):
    """60 % of the scan is a plate the nominal does not have (platform, fixture, clamp).

    The median score and the principal frames of the whole scan then fail; the pose comes
    from scan patches with quantile-trimmed scores, and ``on_nominal`` keeps the blade.
    """
    V, F, q = blade
    rng = np.random.default_rng(7)
    P = sample_surface(V, F, 2000, rng)
    plate = np.column_stack(
        [np.full(3000, -31.0), rng.uniform(-35, 35, 3000), rng.uniform(-25, 25, 3000)]
    )
    T = rigid(random_rotation(rng), rng.normal(size=3) * 100.0)
    both = np.vstack([P, plate])
    scan = apply_transform(np.linalg.inv(T), both) + rng.normal(scale=0.02, size=both.shape)
    res = coarse_align(scan, V, F, query=q)
    assert res.partial
    assert 0.25 <= res.inlier_fraction < 0.6
    pose, keep = on_nominal(scan, q, res.transform)
    assert rotation_angle_deg(pose[:3, :3].T @ T[:3, :3]) < 0.5
    assert np.abs(apply_transform(pose, scan[:2000]) - P).max() < 0.2
    assert keep[:2000].all()
    assert keep[2000:].mean() < 0.15  # only the plate's strip next to the blade's end
    fine = rigid_icp(scan[keep], q, init=pose)
    assert np.abs(apply_transform(fine.transform, scan[:2000]) - P).max() < 0.1


def test_far_fixture_cluster_is_not_a_scale_mismatch(blade):
    """A clamp 3 blade lengths away triples the scan's extent: aligned, not refused."""
    V, F, q = blade
    rng = np.random.default_rng(11)
    P = sample_surface(V, F, 3000, rng)
    far = P.mean(axis=0) + [0.0, 0.0, 3.0 * np.ptp(V[:, 0])]
    clamp = far + rng.normal(scale=2.0, size=(600, 3))
    T = rigid(random_rotation(rng), rng.normal(size=3) * 100.0)
    both = np.vstack([P, clamp])
    scan = apply_transform(np.linalg.inv(T), both) + rng.normal(scale=0.02, size=both.shape)
    res = coarse_align(scan, V, F, query=q)
    assert res.partial  # the pipeline crops the scan to the part (on_nominal)
    pose, keep = on_nominal(scan, q, res.transform)
    assert rotation_angle_deg(pose[:3, :3].T @ T[:3, :3]) < 0.5
    assert keep[:3000].all() and not keep[3000:].any()


def test_separate_pieces_of_a_scan():
    """A blade-like sheet and a plate 30 mm away are two pieces; a sheet alone is one."""
    rng = np.random.default_rng(5)
    sheet = np.column_stack([rng.uniform(0, 60, 3000), rng.uniform(0, 30, 3000), np.zeros(3000)])
    plate = np.column_stack([rng.uniform(0, 20, 900), rng.uniform(0, 20, 900), np.full(900, 30.0)])
    stray = rng.uniform(-200, -100, (20, 3))  # isolated outliers: no piece of their own
    pieces = separate_pieces(np.vstack([sheet, plate, stray]))
    assert [len(p) for p in pieces] == [3000, 900]
    np.testing.assert_array_equal(pieces[1], np.arange(3000, 3900))
    assert separate_pieces(sheet) == []


def test_nominal_in_metres_is_named(blade):
    V, F, q = blade
    _, scan, _ = _scan(V, F, 0)
    with pytest.raises(RegistrationError, match="nominal looks like metres"):
        coarse_align(scan, V / 1000.0, F)


def test_full_overlap_is_not_partial(blade):
    V, F, q = blade
    _, scan, _ = _scan(V, F, 1)
    assert not coarse_align(scan, V, F, query=q).partial


def test_root_hint(blade):
    V, F, q = blade
    P, scan, T = _scan(V, F, 5)
    i = int(np.argmin(P[:, 0]))
    res = coarse_align(scan, V, F, root_hint=(scan[i], P[i]), query=q)
    assert res.candidates_tried < coarse_align(scan, V, F, query=q).candidates_tried
    assert rotation_angle_deg(res.transform[:3, :3].T @ T[:3, :3]) < 1.0
    with pytest.raises(RegistrationError, match="root_hint excluded"):
        coarse_align(scan, V, F, root_hint=(scan[i], P[i] + 1000.0), query=q)
    with pytest.raises(BladeCamInputError, match="root_hint"):
        coarse_align(scan, V, F, root_hint=(scan[i], P[i][:2]))


def test_bad_inputs(blade):
    V, F, _ = blade
    with pytest.raises(BladeCamInputError, match="points: expected"):
        coarse_align(np.zeros((5, 2)), V, F)
    with pytest.raises(BladeCamInputError, match="nominal"):
        coarse_align(np.zeros((50, 3)), V, F[:, :2])


def test_helpers():
    M = proper_signed_permutations()
    assert M.shape == (24, 3, 3)
    assert np.allclose(np.linalg.det(M), 1.0)
    assert len({m.tobytes() for m in M}) == 24
    # Exact moments of a unit square (two triangles) in z = 0.
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    mean, cov = surface_moments(V, F)
    assert np.allclose(mean, [0.5, 0.5, 0])
    assert np.allclose(np.diag(cov), [1 / 12, 1 / 12, 0])


@pytest.mark.parametrize(("preset", "seed"), [("paper", 0), ("hard", 2)])
def test_synthetic_repair_case_coarse_then_rigid(preset, seed):
    from blade_cam.synth.case import make_case

    case = make_case(preset, size="tiny", seed=seed)
    V, F, P = case.nominal_vertices, case.nominal_faces, case.scan_points
    T = case.scan_to_blade
    q = MeshQuery(V, F)
    coarse = coarse_align(P, V, F, query=q)
    # The pose slid by the platform thickness along the span is a clear second.
    assert coarse.runner_up_mm > 2 * coarse.score_mm
    span = V[:, 2]
    root_limit = span.min() + 0.25 * np.ptp(span)  # platform and blade root: least deformed
    fine = rigid_icp(P, q, init=coarse.transform, root_mask=lambda X: X[:, 2] < root_limit)
    D = fine.transform @ np.linalg.inv(T)
    assert rotation_angle_deg(D[:3, :3]) < 0.5
    assert np.linalg.norm(D[:3, 3]) < 0.5
    assert fine.converged
    # The deposit and the deformation stay outside the trimmed inliers' RMS.
    assert fine.rmse_mm < 0.1


def test_batched_screen_selection_equals_select_correspondences():
    from blade_cam.registration.coarse import _batch_select
    from blade_cam.registration.rigid_icp import select_correspondences

    rng = np.random.default_rng(0)
    for m in (3, 7, 8, 300):
        d = rng.exponential(1.0, (12, m))
        d[3] = 0.0
        d[4, : m // 2] = 100.0
        want = [
            select_correspondences(
                r, trim_fraction=0.2, reject_median_factor=3.0, reject_floor_mm=0.5
            )
            for r in d
        ]
        np.testing.assert_array_equal(_batch_select(d, 0.5), np.array(want))


def test_squat_blade_is_not_slid_onto_the_platform_underside():
    """A 20 mm airfoil on a 50 x 35 mm platform (the tiny case, span x 0.3).

    The two best screened starts converge onto one pose and the third onto the platform's
    underside (2.4 mm off along the span); the search goes on until three distinct poses
    are refined, which finds the true one (before: the slid pose won, 2.4 mm off).
    """
    from blade_cam.synth.case import make_case

    case = make_case("paper", size="tiny", seed=0)
    T = case.scan_to_blade  # scan -> blade frame, the nominal's
    S = np.diag([1.0, 1.0, 0.3, 1.0])  # the span (blade frame z) squashed
    V = apply_transform(S, case.nominal_vertices)
    P = apply_transform(np.linalg.inv(T) @ S @ T, case.scan_points)
    coarse = coarse_align(P, V, case.nominal_faces)
    err = np.linalg.norm(apply_transform(coarse.transform, P) - apply_transform(T, P), axis=1)
    assert err.max() < 0.5, err.max()
