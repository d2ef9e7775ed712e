"""Input-trust checks (issue 13): nominal winding repaired, root coverage measured."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.mesh_ops import is_consistently_oriented, signed_volume
from blade_cam.geometry.rigid import apply_transform
from blade_cam.reconstruction.trust import orient_nominal, root_coverage
from blade_cam.synth.case import read_case


@pytest.fixture(scope="module")
def case(tiny_case_dir):
    return read_case(tiny_case_dir)


def test_half_reversed_nominal_is_rewound_exactly(case):
    V, F = case.nominal_vertices, case.nominal_faces
    rng = np.random.default_rng(3)
    flip = rng.random(len(F)) < 0.5
    bad = F.copy()
    bad[flip] = bad[flip][:, ::-1]
    assert not is_consistently_oriented(bad)
    fixed, details = orient_nominal(V, bad)
    np.testing.assert_array_equal(fixed, F)
    assert details["reoriented_faces"] == int(flip.sum())


def test_consistent_nominal_is_left_alone(case):
    V, F = case.nominal_vertices, case.nominal_faces
    same, details = orient_nominal(V, F)
    assert same is F and details == {"reoriented_faces": 0}


def test_inside_out_patch_of_a_closed_shell_turns_outward():
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=2)
    V, F = np.asarray(ico.vertices), np.asarray(ico.faces, dtype=np.int64)
    bad = F.copy()
    bad[: len(F) // 3] = bad[: len(F) // 3, ::-1]
    fixed, _ = orient_nominal(V, bad)
    assert is_consistently_oriented(fixed) and signed_volume(V, fixed) > 0


def test_non_orientable_nominal_is_refused():
    # A Moebius strip: 12 quads around a twisted band.
    n = 12
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    V = []
    for a in t:
        for w in (-0.3, 0.3):
            V.append(
                [
                    (1 + w * np.cos(a / 2)) * np.cos(a),
                    (1 + w * np.cos(a / 2)) * np.sin(a),
                    w * np.sin(a / 2),
                ]
            )
    V = np.array(V)
    F = []
    for i in range(n):
        a0, a1 = 2 * i, 2 * i + 1
        if i < n - 1:
            b0, b1 = 2 * i + 2, 2 * i + 3
        else:  # the half twist joins the strip to itself upside down
            b0, b1 = 1, 0
        F += [[a0, b0, a1], [a1, b0, b1]]
    F = np.array(F, dtype=np.int64)
    with pytest.raises(BladeCamInputError, match="cannot be wound consistently"):
        orient_nominal(V, F)


def _coverage(case, points_nominal):
    V, F = case.nominal_vertices, case.nominal_faces
    axis = np.array([0.0, 0.0, 1.0])  # synthetic blades: z = span, platform top at z = 0
    air = V[:, 2] > 0.5
    s_root, span = float(V[air, 2].min()), float(np.ptp(V[air, 2]))
    return root_coverage(V, F, points_nominal, axis, s_root, span, root_fraction=0.15)


def test_complete_scan_covers_the_root(case):
    P = apply_transform(case.scan_to_blade, case.scan_points)
    cov = _coverage(case, P)
    assert cov.fraction > 0.95 and cov.warning is None and cov.n_vertices > 100
    assert cov.constraint > 0.9


def test_scan_without_platform_is_flagged(case):
    P = apply_transform(case.scan_to_blade, case.scan_points)
    s_root = float(case.nominal_vertices[case.nominal_vertices[:, 2] > 0.5, 2].min())
    cov = _coverage(case, P[P[:, 2] > s_root])
    assert cov.fraction < 0.6 and cov.constraint < 0.05
    assert abs(cov.weak_direction[2]) > 0.9  # free to slide along the span
    assert "root/platform region" in cov.warning and "position along the span" in cov.warning
    no_root = _coverage(case, P[P[:, 2] > 15.0])
    assert no_root.fraction == 0.0


def test_pipeline_rewinds_the_nominal_and_flags_a_scan_without_platform(case):
    from blade_cam.errors import RegistrationError
    from blade_cam.reconstruction import ReconstructionConfig, reconstruct

    V, F = case.nominal_vertices, case.nominal_faces
    bad = F.copy()
    bad[::2] = bad[::2, ::-1]
    P = apply_transform(case.scan_to_blade, case.scan_points)
    s_root = float(V[V[:, 2] > 0.5, 2].min())
    scan = case.scan_points[P[:, 2] > s_root]  # the platform is not scanned
    try:
        rec = reconstruct((V, bad), scan[::2], ReconstructionConfig(method="paper"))
    except RegistrationError as exc:  # refused: the message must say what is missing
        assert "root/platform region" in str(exc) and "along the span" in str(exc)
        return
    trust = rec.report["trust"]
    assert trust["reoriented_faces"] == len(F[::2])
    np.testing.assert_array_equal(rec.faces, bad)  # the nominal's faces as given
    assert trust["root_coverage"] < 0.6 and len(trust["warnings"]) == 1
    assert rec.confidence.max() <= trust["root_coverage"] + 1e-12


def test_unreferenced_nominal_vertices_are_named_not_a_scale_mismatch(case):
    V = np.vstack([case.nominal_vertices, [[500.0, 500.0, 500.0]]])
    with pytest.raises(BladeCamInputError, match=r"1 of \d+ vertices belong to no face"):
        orient_nominal(V, case.nominal_faces)


def test_scan_without_one_flank_still_fixes_the_root(case):
    from scipy.spatial import cKDTree

    P = apply_transform(case.scan_to_blade, case.scan_points)
    nearest = cKDTree(case.nominal_vertices).query(P)[1]
    cov = _coverage(case, P[case.labels[nearest] != 1])  # no suction-face points
    assert cov.warning is None and 0.5 < cov.constraint < 0.95


@pytest.mark.parametrize(("missing", "name"), [("PF", "pressure"), ("SF", "suction")])
def test_scan_without_one_flank_is_refused_naming_it(missing, name):
    from blade_cam.errors import RegistrationError
    from blade_cam.reconstruction import reconstruct
    from blade_cam.synth.case import make_case

    c = make_case("paper", size="tiny", scan={"missing_regions": (missing,)})
    with pytest.raises(RegistrationError, match=rf"covers only \d+% of the {name} flank"):
        reconstruct((c.nominal_vertices, c.nominal_faces), c.scan_points)


def test_scan_with_holes_is_not_flagged():
    from blade_cam.reconstruction import reconstruct
    from blade_cam.synth.case import make_case

    c = make_case("paper", size="tiny", seed=3, scan={"holes": 12})
    rec = reconstruct((c.nominal_vertices, c.nominal_faces), c.scan_points)
    coverage = rec.report["trust"]["region_coverage"]
    assert rec.report["trust"]["warnings"] == []
    assert min(coverage.values()) < 1.0  # the holes are seen, and are not a missing face


def test_complete_scan_covers_every_region_without_warning(case):
    from blade_cam.reconstruction import reconstruct
    from blade_cam.reconstruction.trust import region_coverage

    rec = reconstruct((case.nominal_vertices, case.nominal_faces), case.scan_points)
    trust = rec.report["trust"]
    assert trust["warnings"] == []
    assert set(trust["region_coverage"]) == {"SF", "PF", "LE", "TE"}
    assert min(trust["region_coverage"].values()) > 0.95
    # The same fitted model with the points of half the suction flank removed: partial.
    P = case.scan_points
    nearest = cKDTree(rec.vertices).query(P)[1]
    on_sf = case.labels[nearest] == 1
    cut = on_sf & (P @ np.array([0.0, 0.0, 1.0]) > np.median(P[on_sf] @ np.array([0, 0, 1.0])))
    cov = region_coverage(rec.vertices, case.nominal_faces, case.labels, P[~cut])
    assert 0.3 < cov.fractions["SF"] < 0.7 and cov.fractions["PF"] > 0.95
    capped = cov.cap(np.ones(len(rec.vertices)), case.labels)
    hole = (case.labels == 1) & ~cov.covered
    assert hole.any() and np.all(capped[hole] <= cov.fractions["SF"])
    assert np.all(capped[~hole] == 1.0)
