"""Tests of the as-welded surface (cam/deposit.py: deposited_surface, deposit_estimate).

The truth is a deposited mesh of the model's own topology (the model's vertices moved by a
known field: a plateau with a step toe, a weld over a box's edge with its corner) or an
analytic bump; the scan is area-uniform samples of the truth with Gaussian noise along the
normal and a scanner offset, drawn from a seeded generator.
"""

import numpy as np
import pytest

from blade_cam.cam.deposit import (
    deposit_estimate,
    deposit_excess,
    deposit_mask,
    deposited_surface,
)
from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import face_areas, face_normals, vertex_normals

NOISE_MM = 0.02
OFFSET_MM = 0.02


def slab(edge_mm: float, size=(24.0, 16.0, 6.0)):
    """Closed, outward box surface centred at the origin, edges at most ``edge_mm``."""
    import trimesh

    m = trimesh.creation.box(extents=size)
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=edge_mm)
    m = trimesh.Trimesh(v, f, process=True)
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


def remeshed(V, F, edge_mm: float):
    """The same surface remeshed isotropically by pymeshlab (irregular triangles)."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V, F))
    ms.meshing_isotropic_explicit_remeshing(
        targetlen=pymeshlab.PureValue(edge_mm), iterations=6, featuredeg=60.0
    )
    m = ms.current_mesh()
    return np.asarray(m.vertex_matrix(), np.float64), np.asarray(m.face_matrix(), np.int64)


def scan_of(V, F, *, density_per_mm2: float, seed: int):
    """Noisy area-uniform samples of a mesh, read ``OFFSET_MM`` high; and their noise-free
    positions."""
    rng = np.random.default_rng(seed)
    area = face_areas(V, F)
    k = int(area.sum() * density_per_mm2)
    face = rng.choice(len(F), size=k, p=area / area.sum())
    u, w = rng.random(k), rng.random(k)
    flip = u + w > 1
    u[flip], w[flip] = 1 - u[flip], 1 - w[flip]
    tri = V[F[face]]
    exact = tri[:, 0] + u[:, None] * (tri[:, 1] - tri[:, 0]) + w[:, None] * (tri[:, 2] - tri[:, 0])
    noise = rng.normal(OFFSET_MM, NOISE_MM, k)
    return exact + noise[:, None] * face_normals(V, F)[face], exact


def corner_weld(V):
    """A weld over the slab's +x top edge: the top raised 1.0 mm for x > 4 (a step toe at
    x = 4, one edge wide), the +x side raised 0.8 mm above z = 0 (its toe blending down over
    1 mm below), the corner both; along y it blends out over 1 mm beyond |y| = 4."""
    D = np.zeros_like(V)
    top = V[:, 2] > 3 - 1e-9
    side = V[:, 0] > 12 - 1e-9
    D[top & (V[:, 0] > 4 - 1e-9), 2] = 1.0
    D[side, 0] = 0.8 * smooth(V[side, 2] + 1.0)
    return D * smooth(5.0 - np.abs(V[:, 1]))[:, None]


def smooth(t):
    """0 below 0, 1 above 1, a smoothstep between."""
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3 - 2 * t)


def test_weld_over_an_edge_keeps_its_corner_and_its_toes():
    V, F = slab(0.5, size=(24.0, 12.0, 6.0))
    D_true = corner_weld(V)
    P, _ = scan_of(V + D_true, F, density_per_mm2=30.0, seed=1)
    mask = deposit_mask(P, V, F)
    welded = np.linalg.norm(D_true, axis=1) > 0
    assert mask[welded].all()
    fit = deposited_surface(P, V, F, mask)
    err = np.linalg.norm(fit.vertices - (V + D_true), axis=1)
    corner = (np.linalg.norm(D_true, axis=1) > 1.2) & mask
    assert corner.sum() > 10
    # the corner's vertices at (0.8, 1.0) within the noise, the rest within a few sigmas
    # (a few points per face here), the toe one edge wide
    assert np.median(err[corner]) < 0.03 and err[corner].max() < 0.15
    assert np.sqrt(np.mean(err[mask] ** 2)) < 0.04
    assert np.percentile(err[mask], 99) < 0.15
    assert abs(fit.scanner_offset_mm - OFFSET_MM) < 0.005
    assert np.all(fit.vertices[~mask] == V[~mask])
    # the mean height of the points round each vertex rounds the corner off by ~0.5 mm
    mean = deposit_excess(P, V, F)[:, None] * vertex_normals(V, F)
    err_mean = np.linalg.norm(mean - D_true, axis=1)
    assert err_mean[corner].max() > 0.3
    assert np.sqrt(np.mean(err_mean[mask] ** 2)) > 3 * np.sqrt(np.mean(err[mask] ** 2))


def test_plateau_on_a_plate_has_its_height_up_to_its_edge():
    # a plateau of 0.6 mm with a 0.5 mm steep toe, on a structured and a foreign mesh
    size = (18.0, 16.0, 6.0)
    for V, F in (slab(0.6, size), remeshed(*slab(2.0, size), 0.6)):
        r = np.hypot(V[:, 0], V[:, 1])
        top = V[:, 2] > 3 - 1e-6
        t = np.clip((6.5 - r) / 0.5, 0, 1)
        h = np.where(top, 0.6 * t * t * (3 - 2 * t), 0.0)
        P, _ = scan_of(V + h[:, None] * np.array([0.0, 0.0, 1.0]), F, density_per_mm2=20.0, seed=2)
        est = deposit_estimate(P, V, F)
        assert est.mask[h > 0].all()
        err = est.surface.height - h
        assert np.abs(err[est.mask]).max() < 0.15  # at the toe, a slope of 1.8
        assert np.sqrt(np.mean(err[est.mask] ** 2)) < 0.03
        # the edge is not averaged away: vertices just inside the toe keep the full height
        rim = top & (r > 5.5) & (r < 6.0)
        assert rim.sum() > 5 and np.abs(err[rim]).max() < 0.1


def test_bump_on_a_foreign_mesh_follows_the_scanned_weld():
    # a smooth bead on a pymeshlab-remeshed plate (0.8 mm irregular edges), scanned on the
    # true smooth surface: the fitted surface lies within the noise of the weld, closer than
    # the mean height of the points round each vertex
    V, F = remeshed(*slab(3.0), 0.8)
    up = np.array([0.0, 0.0, 1.0])

    def weld(X):
        r = np.hypot(X[:, 0] + 2, X[:, 1])
        on_top = X[:, 2] > 3 - 1e-6
        return np.where(on_top, 0.8 * np.cos(np.clip(r / 5, 0, 1) * np.pi / 2) ** 2, 0.0)

    fine_V, fine_F = slab(0.3)
    noisy, exact = scan_of(fine_V, fine_F, density_per_mm2=15.0, seed=3)
    P_true = noisy + weld(exact)[:, None] * up
    on_weld = weld(exact) > 0.05
    fit = deposit_estimate(P_true, V, F).surface
    d_fit = MeshQuery(fit.vertices, F).closest(P_true[on_weld], signed=True).distance
    mean = V + (deposit_excess(P_true, V, F) - fit.scanner_offset_mm)[:, None] * up
    d_mean = MeshQuery(mean, F).closest(P_true[on_weld], signed=True).distance
    # the points stand OFFSET_MM + noise off the weld: so they do off the fitted surface
    assert abs(np.median(d_fit) - OFFSET_MM) < 0.01
    assert np.percentile(np.abs(d_fit - OFFSET_MM), 99) < 4 * NOISE_MM
    assert np.sqrt(np.mean((d_fit - OFFSET_MM) ** 2)) < np.sqrt(np.mean((d_mean - OFFSET_MM) ** 2))


def test_sparse_scan_fills_the_vertices_no_point_sees():
    # fewer points than vertices: every vertex still gets the plateau's height
    V, F = slab(0.3, size=(14.0, 10.0, 6.0))
    top = V[:, 2] > 3 - 1e-6
    h = np.where(top & (np.abs(V[:, 0]) < 5) & (np.abs(V[:, 1]) < 4), 0.5, 0.0)
    P, _ = scan_of(V + h[:, None] * np.array([0, 0, 1.0]), F, density_per_mm2=3.0, seed=5)
    region = top & (np.abs(V[:, 0]) < 7) & (np.abs(V[:, 1]) < 6)
    fit = deposited_surface(P, V, F, region)
    inner = top & (np.abs(V[:, 0]) < 4.5) & (np.abs(V[:, 1]) < 3.5)
    near = MeshQuery(V, F).closest(P)
    seen = np.zeros(len(V), dtype=bool)
    seen[F[near.face].ravel()] = True
    assert (inner & ~seen).sum() > 100
    assert abs(np.median(fit.height[inner]) - 0.5) < 0.04
    assert np.sqrt(np.mean((fit.height[inner] - 0.5) ** 2)) < 0.05
    assert np.percentile(np.abs(fit.height[inner & ~seen] - 0.5), 99) < 0.15


def test_deposited_surface_rejects_a_bad_mask():
    V, F = slab(4.0)
    P = V + 0.1
    with pytest.raises(BladeCamInputError, match=r"mask: expected \(\d+,\) booleans"):
        deposited_surface(P, V, F, np.ones(3, dtype=bool))
    with pytest.raises(BladeCamInputError, match="mask: expected"):
        deposited_surface(P, V, F, np.ones(len(V)))
    with pytest.raises(BladeCamInputError, match="blend_margin_mm: expected a length >= 0"):
        deposit_estimate(P, V, F, blend_margin_mm=-1.0)
    empty = deposited_surface(P, V, F, np.zeros(len(V), dtype=bool))
    assert np.array_equal(empty.vertices, V) and empty.n_points == 0


def test_a_displacement_that_folds_the_surface_is_taken_back_there_only():
    from blade_cam.cam.deposit import _unfolded

    V, F = slab(2.0)
    top = V[:, 2] > 3 - 1e-9
    D = np.zeros_like(V)
    D[top, 2] = 0.5 * smooth(8.0 - np.abs(V[top, 0]))  # a weld on the top: no fold
    assert np.array_equal(_unfolded(V, F, D), D)
    i = int(np.argmin(np.linalg.norm(V - [0.0, 0.0, 3.0], axis=1)))
    D[i, 0] = 5.0  # pulled across its neighbours (2 mm edges): faces turn over
    n0 = face_normals(V, F)
    assert np.any(np.einsum("ij,ij->i", n0, face_normals(V + D, F)) < 0)
    out = _unfolded(V, F, D)
    assert np.all(np.einsum("ij,ij->i", n0, face_normals(V + out, F)) >= 0)
    far = np.linalg.norm(V - V[i], axis=1) > 6.0
    assert np.array_equal(out[far], D[far]) and 0 < out[i, 0] < 5.0
