import numpy as np
import pytest
import trimesh

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry import cotangent_laplacian, cotangent_weights, face_areas, mass_matrix


def _grid(n=6, jitter=0.0, seed=0):
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 2, n))
    V = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], axis=1)
    interior = (V[:, 0] > 0) & (V[:, 0] < 1) & (V[:, 1] > 0) & (V[:, 1] < 2)
    V[interior, :2] += rng.uniform(-jitter, jitter, size=(interior.sum(), 2))
    F = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, i * n + j + 1, (i + 1) * n + j, (i + 1) * n + j + 1
            F += [[a, b, d], [a, d, c]]
    return V, np.asarray(F, dtype=np.int64), interior


def test_flat_grid_annihilates_linear_functions():
    V, F, interior = _grid(jitter=0.05)
    L = cotangent_laplacian(V, F)
    for f in (V[:, 0], V[:, 1], 3 * V[:, 0] - 2 * V[:, 1] + 5):
        np.testing.assert_allclose((L @ f)[interior], 0.0, atol=1e-12)
    # Constants are in the kernel everywhere (rows sum to zero).
    np.testing.assert_allclose(L @ np.ones(len(V)), 0.0, atol=1e-12)


def test_symmetric_psd_and_known_weights():
    m = trimesh.creation.icosphere(subdivisions=2)
    V, F = np.asarray(m.vertices), np.asarray(m.faces)
    L = cotangent_laplacian(V, F)
    assert abs(L - L.T).max() < 1e-12
    eig = np.linalg.eigvalsh(L.toarray())
    assert eig.min() > -1e-10
    # Right isosceles triangle: weight of the hypotenuse is ½ cot 90° = 0, legs ½ cot 45°.
    V2 = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    W = cotangent_weights(V2, np.array([[0, 1, 2]])).toarray()
    np.testing.assert_allclose(W, [[0, 0.5, 0.5], [0.5, 0, 0], [0.5, 0, 0]], atol=1e-12)


def test_clamp_negative():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 0.1, 0]])  # obtuse at vertex 2
    F = np.array([[0, 1, 2]])
    W = cotangent_weights(V, F)
    assert W[0, 1] < 0
    Wc = cotangent_weights(V, F, clamp_negative=True)
    assert Wc[0, 1] == 0 and Wc.min() >= 0


@pytest.mark.parametrize("kind", ["voronoi", "barycentric"])
def test_mass_matrix_sums_to_area(kind):
    V, F, _ = _grid(jitter=0.08, seed=3)
    M = mass_matrix(V, F, kind=kind)
    assert M.diagonal().min() > 0
    assert M.diagonal().sum() == pytest.approx(face_areas(V, F).sum())


def test_voronoi_regular_grid():
    V, F, interior = _grid(n=5)
    M = mass_matrix(V, F).diagonal()
    # Interior vertex of a regular right-triangle grid: Voronoi cell = hx * hy.
    np.testing.assert_allclose(M[interior], 0.25 * 0.5)


def test_bad_kind():
    V, F, _ = _grid()
    with pytest.raises(BladeCamInputError, match="kind: expected"):
        mass_matrix(V, F, kind="lumped")
