"""Rigid transforms as ``(4, 4)`` matrices acting on column vectors, ``x' = R x + t``."""

from __future__ import annotations

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.tolerances import GEOMETRY


def _transform(T: np.ndarray, *, name: str = "T") -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise BladeCamInputError(f"{name}: expected a (4, 4) transform, got {T.shape}")
    if not np.all(np.isfinite(T)):
        raise BladeCamInputError(f"{name}: transform contains NaN or inf")
    return T


def _points(P: np.ndarray, *, name: str) -> np.ndarray:
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3:
        raise BladeCamInputError(f"{name}: expected (k, 3) points, got {P.shape}")
    return P


def apply_transform(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Transform points.

    Parameters
    ----------
    T : (4, 4) float
        Transform.
    P : (k, 3) float
        Points.

    Returns
    -------
    (k, 3) float
        ``R p + t`` for every point.
    """
    T = _transform(T)
    P = _points(P, name="P")
    return P @ T[:3, :3].T + T[:3, 3]


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (uses ``Rᵀ``; exact for a rotation).

    Parameters
    ----------
    T : (4, 4) float
        Rigid transform.

    Returns
    -------
    (4, 4) float
    """
    T = _transform(T)
    R = T[:3, :3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def compose(*Ts: np.ndarray) -> np.ndarray:
    """Product of transforms, applied right to left: ``compose(A, B) = A @ B``.

    Parameters
    ----------
    *Ts : (4, 4) float
        Transforms; none gives the identity.

    Returns
    -------
    (4, 4) float
    """
    out = np.eye(4)
    for k, T in enumerate(Ts):
        out = out @ _transform(T, name=f"Ts[{k}]")
    return out


def kabsch(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Best rigid transform (rotation + translation, no scale, no reflection) src → dst.

    Minimises ``Σ w_i |R src_i + t - dst_i|²`` (Kabsch / Umeyama without scale).

    Parameters
    ----------
    src, dst : (k, 3) float
        Corresponding points, ``k ≥ 3`` non-collinear for a unique answer.
    weights : (k,) float, optional
        Non-negative weights, at least one positive.

    Returns
    -------
    (4, 4) float
        Proper rigid transform.
    """
    src = _points(src, name="src")
    dst = _points(dst, name="dst")
    if src.shape != dst.shape:
        raise BladeCamInputError(
            f"dst: expected the same shape as src {src.shape}, got {dst.shape}"
        )
    if len(src) == 0:
        raise BladeCamInputError("src: expected at least one point, got 0")
    if weights is None:
        w = np.ones(len(src))
    else:
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (len(src),):
            raise BladeCamInputError(f"weights: expected shape ({len(src)},), got {w.shape}")
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise BladeCamInputError("weights: expected finite non-negative values")
    total = w.sum()
    if total <= 0:
        raise BladeCamInputError("weights: expected at least one positive weight")
    w = w / total
    cs = w @ src
    cd = w @ dst
    H = (src - cs).T @ ((dst - cd) * w[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    D = np.diag([1.0, 1.0, d if d != 0 else 1.0])
    R = Vt.T @ D @ U.T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = cd - R @ cs
    return T


def rotation_about_axis(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """Rotation matrix by Rodrigues' formula (right-hand rule about ``axis``).

    Parameters
    ----------
    axis : (3,) float
        Rotation axis, any non-zero length.
    angle_rad : float
        Angle in radians.

    Returns
    -------
    (3, 3) float
    """
    a = np.asarray(axis, dtype=np.float64)
    if a.shape != (3,):
        raise BladeCamInputError(f"axis: expected a (3,) vector, got {a.shape}")
    norm = np.linalg.norm(a)
    if not np.isfinite(norm) or norm < GEOMETRY.degenerate_length_mm:
        raise BladeCamInputError("axis: expected a finite non-zero vector")
    a = a / norm
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle_rad) * K + (1.0 - np.cos(angle_rad)) * (K @ K)


def random_rigid_transform(
    rng: np.random.Generator,
    *,
    max_translation_mm: float = 50.0,
    max_angle_deg: float = 180.0,
) -> np.ndarray:
    """Random proper rigid transform.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness.
    max_translation_mm : float, optional
        Each translation component is uniform in ``[-max, max]``.
    max_angle_deg : float, optional
        Rotation angle uniform in ``[0, max]`` about a uniformly random axis.

    Returns
    -------
    (4, 4) float
    """
    if max_translation_mm < 0:
        raise BladeCamInputError(
            f"max_translation_mm: expected a non-negative value, got {max_translation_mm}"
        )
    axis = rng.normal(size=3)
    while np.linalg.norm(axis) < 1e-6:
        axis = rng.normal(size=3)
    angle = np.deg2rad(rng.uniform(0.0, max_angle_deg))
    T = np.eye(4)
    T[:3, :3] = rotation_about_axis(axis, angle)
    T[:3, 3] = rng.uniform(-max_translation_mm, max_translation_mm, size=3)
    return T
