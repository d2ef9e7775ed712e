"""Tests of toolpath transfer onto a deformed mesh of the same topology."""

import numpy as np
import pytest
from _geometry_fixtures import ring_cylinder
from scipy.spatial.transform import Rotation

from blade_cam.cam.toolpath import BoundToolpath, bind, evaluate
from blade_cam.cam.tools import default_tool
from blade_cam.cam.transfer import transfer
from blade_cam.errors import BladeCamInputError


def cylinder(radius=10.0, height=40.0, sections=96, rings=41):
    """Closed cylinder about z with ring vertices and fan caps (outward)."""
    return ring_cylinder(radius, height, sections, rings)


def side_path(V, F, k=200, seed=0):
    rng = np.random.default_rng(seed)
    th = rng.uniform(0, 2 * np.pi, k)
    z = rng.uniform(-15, 15, k)
    P = np.column_stack([10 * np.cos(th), 10 * np.sin(th), z])
    n = np.column_stack([np.cos(th), np.sin(th), np.zeros(k)])
    axes = n + 0.2 * np.array([0, 0, 1.0])
    return bind(P, axes, V, F, tool=default_tool(), name="side")


def test_transfer_on_a_rigidly_moved_mesh_moves_the_path_rigidly():
    V, F = cylinder()
    path = side_path(V, F)
    g0 = evaluate(path, V, F)
    R = Rotation.from_rotvec([0.3, -0.7, 1.1]).as_matrix()
    t = np.array([12.0, -4.0, 7.5])
    g1 = transfer(path, V @ R.T + t, F)
    np.testing.assert_allclose(g1.contact, g0.contact @ R.T + t, atol=1e-9)
    np.testing.assert_allclose(g1.axis, g0.axis @ R.T, atol=1e-9)
    np.testing.assert_allclose(g1.normal, g0.normal @ R.T, atol=1e-9)
    np.testing.assert_allclose(g1.tip, g0.tip @ R.T + t, atol=1e-9)


def test_axis_keeps_its_angle_to_the_normal_on_a_bent_mesh():
    V, F = cylinder()
    path = side_path(V, F)
    g0 = evaluate(path, V, F)
    # Smooth bend: shear x by z^2 (the surface tilts, the topology stays).
    Vb = V.copy()
    Vb[:, 0] += 0.004 * V[:, 2] ** 2
    g1 = transfer(path, Vb, F)
    a0 = np.einsum("ij,ij->i", g0.axis, g0.normal)
    a1 = np.einsum("ij,ij->i", g1.axis, g1.normal)
    np.testing.assert_allclose(a1, a0, atol=2e-3)
    # The contacts follow the vertices (same barycentric coordinates).
    np.testing.assert_allclose(
        g1.contact[:, 0] - g0.contact[:, 0], 0.004 * g0.contact[:, 2] ** 2, atol=0.02
    )
    assert np.max(np.abs(g1.axis - g0.axis)) > 0.01  # it did turn


def test_transfer_refuses_another_topology_or_no_fingerprint():
    V, F = cylinder()
    path = side_path(V, F)
    with pytest.raises(BladeCamInputError, match="was bound on a mesh of"):
        transfer(path, V[:-1], F[F.max(axis=1) < len(V) - 1])
    F2 = F.copy()
    F2[[0, 1]] = F2[[1, 0]]
    with pytest.raises(BladeCamInputError, match="other faces"):
        transfer(path, V, F2)
    bare = BoundToolpath(
        face=path.face,
        barycentric=path.barycentric,
        axis_local=path.axis_local,
        motion=path.motion,
        feed_mm_per_min=path.feed_mm_per_min,
        pass_id=path.pass_id,
        tool=path.tool,
    )
    with pytest.raises(BladeCamInputError, match="no topology fingerprint"):
        transfer(bare, V, F)
    with pytest.raises(BladeCamInputError, match="expected a BoundToolpath"):
        transfer("path", V, F)


def test_transfer_of_100k_points_is_fast():
    V, F = cylinder(sections=256, rings=101)
    rng = np.random.default_rng(5)
    k = 100_000
    face = rng.integers(0, 2 * 256 * 100, k)
    b = rng.dirichlet([1, 1, 1], k)
    path = BoundToolpath(
        face=face,
        barycentric=b,
        axis_local=np.tile([0.0, 0.0, 1.0], (k, 1)),
        motion=np.ones(k, np.int8),
        feed_mm_per_min=np.full(k, 1000.0),
        pass_id=np.zeros(k, np.int64),
        tool=default_tool(),
        topology=side_path(V, F, k=2).topology,
    )
    g = transfer(path, V * 1.01, F)  # timing: benchmarks/bench_cam.py
    assert g.tip.shape == (k, 3)
