import numpy as np
import pytest
import trimesh

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry import (
    mesh_mean_curvature,
    point_mean_curvature,
    point_normals,
    rotation_about_axis,
)


def _sphere_points(n, r, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    return r * d / np.linalg.norm(d, axis=1, keepdims=True)


def _plane_mesh(n=12):
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    V = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], axis=1)
    F = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, i * n + j + 1, (i + 1) * n + j, (i + 1) * n + j + 1
            F += [[a, b, d], [a, d, c]]
    return V, np.asarray(F)


@pytest.mark.parametrize("r", [0.5, 3.0, 40.0])
def test_mesh_sphere_curvature(r):
    m = trimesh.creation.icosphere(subdivisions=4, radius=r)
    H = mesh_mean_curvature(m.vertices, m.faces)
    np.testing.assert_allclose(H, 1.0 / r, rtol=1e-3)
    # Inward normals flip the sign.
    np.testing.assert_allclose(
        mesh_mean_curvature(m.vertices, m.faces[:, ::-1]), -1.0 / r, rtol=1e-3
    )


def test_mesh_plane_curvature_zero_including_boundary():
    V, F = _plane_mesh()
    R = rotation_about_axis(np.array([1.0, 2.0, 3.0]), 0.7)
    V = V @ R.T + [3.0, -2.0, 1.0]
    np.testing.assert_allclose(mesh_mean_curvature(V, F), 0.0, atol=1e-9)


def test_point_normals_sphere_and_orientation():
    P = _sphere_points(4000, 10.0)
    n = point_normals(P, k=16)
    radial = P / 10.0
    assert np.min(np.einsum("ij,ij->i", n, radial)) > 0.995
    # Towards a viewpoint at the centre: all inward.
    n_in = point_normals(P, k=16, viewpoint=np.zeros(3))
    assert np.max(np.einsum("ij,ij->i", n_in, radial)) < -0.995
    # Reference normals win.
    n_ref = point_normals(P, k=16, reference_normals=-radial)
    np.testing.assert_allclose(n_ref, n_in)


def test_point_normals_plane():
    rng = np.random.default_rng(1)
    P = np.c_[rng.uniform(-5, 5, size=(2000, 2)), np.zeros(2000)]
    n = point_normals(P, k=12, orient="none")
    np.testing.assert_allclose(np.abs(n[:, 2]), 1.0, atol=1e-12)
    up = point_normals(P, k=12, viewpoint=np.array([0, 0, 10.0]))
    np.testing.assert_allclose(up[:, 2], 1.0, atol=1e-12)


def test_point_curvature_sphere_plane_cylinder():
    P = _sphere_points(20000, 5.0)
    H = point_mean_curvature(P, P / 5.0, k=40)
    np.testing.assert_allclose(H, 0.2, rtol=5e-3)
    # Normals inward: negative; tilted input normals are absorbed by the linear terms.
    np.testing.assert_allclose(point_mean_curvature(P, -P / 5.0, k=40), -0.2, rtol=5e-3)
    rng = np.random.default_rng(2)
    Q = np.c_[rng.uniform(-5, 5, size=(3000, 2)), np.zeros(3000)]
    tilted = np.tile([0.1, 0.0, 1.0], (3000, 1))
    np.testing.assert_allclose(point_mean_curvature(Q, tilted, k=30), 0.0, atol=1e-6)
    # Cylinder radius 2: H = 1/(2r).
    t = rng.uniform(0, 2 * np.pi, 20000)
    C = np.c_[2 * np.cos(t), 2 * np.sin(t), rng.uniform(-10, 10, 20000)]
    nc = np.c_[np.cos(t), np.sin(t), np.zeros_like(t)]
    H = point_mean_curvature(C, nc, k=40)
    np.testing.assert_allclose(np.median(H), 0.25, rtol=1e-2)


def test_point_curvature_noisy_sphere_large_neighbourhood():
    rng = np.random.default_rng(3)
    P = _sphere_points(15000, 20.0, seed=4)
    P = P + rng.normal(scale=0.02, size=P.shape)
    n = point_normals(P, k=30)
    H = point_mean_curvature(P, n, k=150)
    assert abs(np.median(H) - 0.05) < 0.002


def test_bad_inputs():
    P = _sphere_points(100, 1.0)
    with pytest.raises(BladeCamInputError, match="P: expected"):
        point_normals(P[:, :2])
    with pytest.raises(BladeCamInputError, match="k: expected an integer"):
        point_normals(P, k=2)
    with pytest.raises(BladeCamInputError, match="orient: expected"):
        point_normals(P, orient="mst")
    with pytest.raises(BladeCamInputError, match="reference_normals: expected shape"):
        point_normals(P, reference_normals=P[:5])
    with pytest.raises(BladeCamInputError, match="normals: expected shape"):
        point_mean_curvature(P, P[:3])
    with pytest.raises(BladeCamInputError, match="normals: expected non-zero"):
        point_mean_curvature(P, np.zeros_like(P))
    with pytest.raises(BladeCamInputError, match="at least 6 points"):
        point_mean_curvature(P[:5], P[:5])


def test_point_results_do_not_depend_on_input_order():
    rng = np.random.default_rng(9)
    P = _sphere_points(3000, 4.0, seed=5) + rng.normal(scale=0.01, size=(3000, 3))
    perm = rng.permutation(len(P))
    n = point_normals(P, k=16)
    np.testing.assert_array_equal(point_normals(P[perm], k=16), n[perm])
    H = point_mean_curvature(P, n, k=40)
    np.testing.assert_array_equal(point_mean_curvature(P[perm], n[perm], k=40), H[perm])
