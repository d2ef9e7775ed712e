"""Separation (Su et al. Eq. 8-9) on analytic plate cases."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import Delaunay

from blade_cam.errors import BladeCamInputError
from blade_cam.reconstruction.separation import (
    SeparationConfig,
    flank_parameters,
    separate,
    triangulate_flanks,
)
from blade_cam.regions import Region


def plate(n: int = 11, spacing: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A flat (n x n) grid in z = 0, two triangles per cell."""
    x, y = np.meshgrid(np.arange(n) * spacing, np.arange(n) * spacing, indexing="ij")
    V = np.column_stack([x.ravel(), y.ravel(), np.zeros(n * n)])
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    F = np.concatenate(
        [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
    )
    return V, F.astype(np.int64)


def patch(x0, x1, y0, y1, *, step=0.37, z=0.0, seed=0):
    """Jittered points covering a rectangle, Delaunay-triangulated in the plane."""
    rng = np.random.default_rng(seed)
    xs = np.arange(x0, x1 + 1e-9, step)
    ys = np.arange(y0, y1 + 1e-9, step)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    inner = (pts[:, 0] > x0) & (pts[:, 0] < xs[-1]) & (pts[:, 1] > y0) & (pts[:, 1] < ys[-1])
    pts[inner] += rng.uniform(-0.1, 0.1, size=(inner.sum(), 2)) * step
    tri = Delaunay(pts).simplices.astype(np.int64)
    P = np.column_stack([pts, np.full(len(pts), z)])
    return P, tri, xs[-1], ys[-1]


def test_covered_vertices_marked_and_translation_mapped_exactly():
    V, F = plate()
    labels = np.full(len(V), int(Region.SUCTION), dtype=np.int8)
    P, tri, x1, y1 = patch(2.3, 6.8, 1.6, 7.6)
    shift = np.array([0.5, -1.25, 3.0])
    sep = separate(V, F, labels, P, P + shift, tri)
    inside = (V[:, 0] > 2.3) & (V[:, 0] < x1) & (V[:, 1] > 1.6) & (V[:, 1] < y1)
    np.testing.assert_array_equal(sep.undamaged, inside)
    np.testing.assert_allclose(sep.targets[inside], V[inside] + shift, atol=1e-12)
    assert np.isnan(sep.targets[~inside]).all()
    assert (sep.triangle[inside] >= 0).all() and (sep.triangle[~inside] == -1).all()
    np.testing.assert_allclose(sep.barycentric[inside].sum(axis=1), 1.0)
    assert (sep.barycentric[inside] >= 0).all()
    # Eq. 8: the weights rebuild the vertex from the matched triangle.
    rebuilt = np.einsum("kj,kjd->kd", sep.barycentric[inside], P[tri[sep.triangle[inside]]])
    np.testing.assert_allclose(rebuilt, V[inside], atol=1e-12)


def test_boundary_is_undamaged_next_to_the_rest():
    V, F = plate()
    labels = np.full(len(V), int(Region.PRESSURE), dtype=np.int8)
    P, tri, _, _ = patch(2.3, 6.8, 1.6, 7.6)
    sep = separate(V, F, labels, P, P, tri)
    grid = sep.undamaged.reshape(11, 11)
    inner = np.zeros_like(grid)
    inner[1:-1, 1:-1] = (
        grid[1:-1, 1:-1]
        & grid[:-2, 1:-1]
        & grid[2:, 1:-1]
        & grid[1:-1, :-2]
        & grid[1:-1, 2:]
        & grid[:-2, :-2]
        & grid[2:, 2:]
    )
    expected = grid & ~inner
    np.testing.assert_array_equal(sep.boundary.reshape(11, 11), expected)
    assert sep.boundary.any() and not sep.boundary.all()


def test_non_flank_vertices_and_far_patches_are_not_undamaged():
    V, F = plate()
    labels = np.full(len(V), int(Region.SUCTION), dtype=np.int8)
    labels[V[:, 0] >= 5] = int(Region.LEADING_EDGE)
    P, tri, _, _ = patch(2.3, 6.8, 1.6, 7.6)
    sep = separate(V, F, labels, P, P, tri)
    assert not sep.undamaged[labels == int(Region.LEADING_EDGE)].any()
    assert sep.undamaged[labels == int(Region.SUCTION)].any()
    # A patch 0.2 mm off the plate is beyond the 0.1 mm default: nothing marked ...
    P2, tri2, _, _ = patch(2.3, 6.8, 1.6, 7.6, z=0.2)
    assert not separate(V, F, labels, P2, P2, tri2).undamaged.any()
    # ... unless the threshold allows it.
    cfg = SeparationConfig(distance_mm=0.25)
    assert separate(V, F, labels, P2, P2, tri2, config=cfg).undamaged.any()


def test_separation_bad_inputs():
    V, F = plate(4)
    labels = np.full(len(V), int(Region.SUCTION), dtype=np.int8)
    P, tri, _, _ = patch(0.5, 2.5, 0.5, 2.5)
    with pytest.raises(BladeCamInputError, match="nominal_labels"):
        separate(V, F, labels[:-1], P, P, tri)
    with pytest.raises(BladeCamInputError, match="original_points"):
        separate(V, F, labels, P, P[:-1], tri)
    with pytest.raises(BladeCamInputError, match="scan_triangles"):
        separate(V, F, labels, P, P, tri + len(P))
    with pytest.raises(BladeCamInputError, match="distance_mm"):
        separate(V, F, labels, P, P, tri, config=SeparationConfig(distance_mm=0.0))
    with pytest.raises(BladeCamInputError, match="no faces"):
        separate(V, np.zeros((0, 3), int), labels, P, P, tri)


def _cambered_flank(n_span=30, n_chord=40, stagger_deg=35.0):
    """Points on a cambered, staggered flank z = span, in the x-y plane per section."""
    s, u = np.meshgrid(np.linspace(0, 30, n_span), np.linspace(-10, 10, n_chord), indexing="ij")
    th = np.deg2rad(stagger_deg) * (0.5 + s / 30.0)
    yl = 0.02 * (100 - u**2) / 10.0  # camber
    x = u * np.cos(th) - yl * np.sin(th)
    y = u * np.sin(th) + yl * np.cos(th)
    return np.column_stack([x.ravel(), y.ravel(), s.ravel()]), u.ravel(), s.ravel()


def test_flank_parameters_follow_the_local_chord():
    P, u, s = _cambered_flank()
    uv = flank_parameters(
        P,
        origin=np.zeros(3),
        span_axis=np.array([0.0, 0, 1]),
        chord_axis=np.array([1.0, 0, 0]),
        thickness_axis=np.array([0.0, 1, 0]),
    )
    np.testing.assert_allclose(uv[:, 0], s)
    # v is monotone in the chord coordinate within each section (no fold).
    v = uv[:, 1].reshape(30, 40)
    assert (np.diff(v, axis=1) > 0).all()


def test_triangulate_flanks_keeps_points_and_opens_holes():
    P, u, s = _cambered_flank()
    hole = (np.abs(u) < 3) & (np.abs(s - 15) < 4)
    P = P[~hole]
    flank = np.full(len(P), int(Region.SUCTION))
    flank[:5] = int(Region.LEADING_EDGE)
    tri = triangulate_flanks(
        P,
        flank,
        origin=np.zeros(3),
        span_axis=np.array([0.0, 0, 1]),
        chord_axis=np.array([1.0, 0, 0]),
        thickness_axis=np.array([0.0, 1, 0]),
    )
    assert tri.dtype == np.int64 and tri.shape[1] == 3
    assert not np.isin(tri, np.arange(5)).any()
    assert len(np.unique(tri)) == len(P) - 5
    e = np.linalg.norm(P[tri] - P[np.roll(tri, 1, axis=1)], axis=2)
    assert e.max() < 3.0  # nothing bridges the 6 x 8 mm hole
    with pytest.raises(BladeCamInputError, match="flank"):
        triangulate_flanks(
            P,
            flank[:-1],
            origin=np.zeros(3),
            span_axis=np.array([0.0, 0, 1]),
            chord_axis=np.array([1.0, 0, 0]),
            thickness_axis=np.array([0.0, 1, 0]),
        )
