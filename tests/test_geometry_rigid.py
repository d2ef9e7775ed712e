import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry import (
    apply_transform,
    compose,
    invert_transform,
    kabsch,
    random_rigid_transform,
    rotation_about_axis,
)


def test_rotation_about_axis():
    R = rotation_about_axis(np.array([0, 0, 2.0]), np.pi / 2)
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_kabsch_recovers_transform():
    rng = np.random.default_rng(1)
    T = random_rigid_transform(rng, max_translation_mm=50.0)
    src = rng.normal(size=(40, 3)) * 20
    dst = apply_transform(T, src)
    np.testing.assert_allclose(kabsch(src, dst), T, atol=1e-12)
    w = rng.uniform(0.1, 2.0, size=40)
    np.testing.assert_allclose(kabsch(src, dst, w), T, atol=1e-12)


def test_kabsch_rejects_reflection():
    rng = np.random.default_rng(2)
    src = rng.normal(size=(30, 3))
    dst = src * np.array([1, 1, -1])  # a mirror image: best proper rotation, not a mirror
    T = kabsch(src, dst)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)


def test_weights_select_points():
    rng = np.random.default_rng(3)
    T = random_rigid_transform(rng)
    src = rng.normal(size=(20, 3))
    dst = apply_transform(T, src)
    dst[10:] += 5.0  # outliers with zero weight
    w = np.r_[np.ones(10), np.zeros(10)]
    np.testing.assert_allclose(kabsch(src, dst, w), T, atol=1e-10)


def test_invert_compose():
    rng = np.random.default_rng(4)
    A = random_rigid_transform(rng)
    B = random_rigid_transform(rng)
    np.testing.assert_allclose(compose(A, invert_transform(A)), np.eye(4), atol=1e-12)
    P = rng.normal(size=(5, 3))
    np.testing.assert_allclose(
        apply_transform(compose(A, B), P), apply_transform(A, apply_transform(B, P))
    )
    assert np.all(np.abs(random_rigid_transform(rng, max_translation_mm=2.0)[:3, 3]) <= 2.0)
    np.testing.assert_array_equal(compose(), np.eye(4))


def test_bad_inputs():
    with pytest.raises(BladeCamInputError, match=r"T: expected a \(4, 4\)"):
        apply_transform(np.eye(3), np.zeros((2, 3)))
    with pytest.raises(BladeCamInputError, match="P: expected"):
        apply_transform(np.eye(4), np.zeros((2, 2)))
    with pytest.raises(BladeCamInputError, match="dst: expected the same shape"):
        kabsch(np.zeros((4, 3)), np.zeros((5, 3)))
    with pytest.raises(BladeCamInputError, match="weights: expected at least one positive"):
        kabsch(np.eye(3), np.eye(3), np.zeros(3))
    with pytest.raises(BladeCamInputError, match="weights: expected finite non-negative"):
        kabsch(np.eye(3), np.eye(3), np.array([1.0, -1, 1]))
    with pytest.raises(BladeCamInputError, match="axis: expected a finite non-zero"):
        rotation_about_axis(np.zeros(3), 1.0)
    with pytest.raises(BladeCamInputError, match="max_translation_mm"):
        random_rigid_transform(np.random.default_rng(0), max_translation_mm=-1.0)
    with pytest.raises(BladeCamInputError, match="Ts\\[1\\]"):
        compose(np.eye(4), np.eye(2))
