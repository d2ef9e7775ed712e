"""The rebuilt (unscanned) region on inputs the scanner simulator did not make."""

from __future__ import annotations

import numpy as np
import pytest

from blade_cam.geometry.mesh_ops import face_areas
from blade_cam.reconstruction import reconstruct
from blade_cam.synth.case import make_case
from blade_cam.tolerances import RECONSTRUCTION


@pytest.fixture(scope="module")
def case():
    # default size: its 200k points over 0.25-0.6 mm facets put the noise estimator's
    # neighbourhoods on single facets (the tiny and small cases read 1e-3 mm and pass
    # without the floor)
    return make_case("paper", seed=0, size="default")


def _noise_free_points(V, F, n, seed):
    """``n`` points spread by area over the mesh, exactly on its facets: (n, 3)."""
    a = face_areas(V, F)
    rng = np.random.default_rng(seed)
    f = rng.choice(len(F), size=n, p=a / a.sum())
    u = rng.random((n, 2))
    u[u.sum(axis=1) > 1.0] = 1.0 - u[u.sum(axis=1) > 1.0]
    tri = V[F[f]]
    return tri[:, 0] + u[:, :1] * (tri[:, 1] - tri[:, 0]) + u[:, 1:] * (tri[:, 2] - tri[:, 0])


def test_a_noise_free_scan_keeps_the_tip_on_the_blade(case):
    # Points sampled off the true blade itself (a CAD-derived cloud): the noise estimate
    # reads ~1e-10 mm; the residual field weighted by it left 0.052 mm on the tip (85 mm
    # with another sample). With the floor the model is the truth to 0.011 mm.
    P = _noise_free_points(case.reference_vertices, case.nominal_faces, 200000, seed=1)
    rec = reconstruct((case.nominal_vertices, case.nominal_faces), P)
    err = np.linalg.norm(rec.vertices - case.reference_vertices, axis=1)
    assert err.max() < 0.03
    assert rec.report["refinement"]["noise_mm"] == RECONSTRUCTION.noise_floor_mm


@pytest.fixture(scope="module")
def tiny():
    return make_case("paper", seed=0, size="tiny")


def test_a_nominal_wound_inward_is_turned_round(tiny):
    from blade_cam.reconstruction.trust import orient_nominal

    F = tiny.nominal_faces
    fixed, details = orient_nominal(tiny.nominal_vertices, F[:, ::-1])
    assert np.array_equal(fixed, F)
    assert details["reoriented_faces"] == len(F)
    same, details = orient_nominal(tiny.nominal_vertices, F)
    assert same is F and details["reoriented_faces"] == 0


def test_an_inward_nominal_reconstructs_like_the_outward_one(tiny):
    # every face wound backwards is consistent: before, the fit read the weld as inside
    # (0 deposit points excluded, offset -0.019 mm, 0.045 mm vertex error)
    V, F = tiny.nominal_vertices, tiny.nominal_faces
    out = reconstruct((V, F), tiny.scan_points)
    inward = reconstruct((V, F[:, ::-1]), tiny.scan_points)
    assert np.array_equal(inward.vertices, out.vertices)
    assert np.array_equal(inward.faces, F[:, ::-1])  # the faces as given
    assert inward.report["refinement"]["deposit_points_excluded"] > 0
