"""Small analytic meshes and point samples for the registration tests."""

from __future__ import annotations

import numpy as np
import trimesh


def blade_like_mesh(subdivisions: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Closed, asymmetric, blade-like surface about 60 × 20 × 6 mm (no rigid symmetry).

    A unit icosphere stretched to a thin slab, bent in y (camber), tapered in thickness
    along x and with a bump on one side near one end.
    """
    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    u = np.asarray(m.vertices, dtype=np.float64)
    x = 30.0 * u[:, 0]
    y = 10.0 * u[:, 1] + 0.004 * x**2
    z = 3.0 * u[:, 2] * (1.0 + 0.4 * u[:, 0])
    z = z + 1.5 * np.exp(-((x - 18.0) ** 2 + (y - 3.0) ** 2) / 30.0) * (u[:, 2] > 0)
    return np.column_stack([x, y, z]), np.asarray(m.faces, dtype=np.int64)


def plate_mesh(nx: int, ny: int, lx: float, ly: float) -> tuple[np.ndarray, np.ndarray]:
    """Flat rectangular grid in z = 0, [0, lx] × [0, ly], two triangles per cell."""
    xs, ys = np.meshgrid(np.linspace(0, lx, nx), np.linspace(0, ly, ny), indexing="ij")
    V = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(nx * ny)])
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return V, F.astype(np.int64)


def sample_surface(V, F, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points uniformly (area-weighted) on the triangles, exactly on the surface."""
    tri = V[F]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    face = rng.choice(len(F), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    bary = np.column_stack([1 - s, s * (1 - r2), s * r2])
    return np.einsum("ki,kij->kj", bary, tri[face])


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniform random proper rotation (3, 3)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def rigid(R: np.ndarray, t) -> np.ndarray:
    """(4, 4) from a rotation and a translation."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def rotation_angle_deg(R: np.ndarray) -> float:
    """Angle of a rotation (degrees)."""
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))


def twisted_blade(theta_tip: float, n: int = 3000, seed: int = 0):
    """Nominal blade-like mesh, samples ``P`` on it and the same samples twisted ``T``.

    The twist is about the x (span) axis through the vertex mean, ``θ = θ_tip s²`` with the
    span coordinate ``s = (x + 30) / 60`` (root at x = −30). Returns ``(V, F, P, T)``.
    """
    V, F = blade_like_mesh(4)
    P = sample_surface(V, F, n, np.random.default_rng(seed))
    c = V.mean(axis=0)
    s = (P[:, 0] + 30.0) / 60.0
    th = theta_tip * s**2
    rel = P - c
    T = P.copy()
    T[:, 1] = c[1] + np.cos(th) * rel[:, 1] - np.sin(th) * rel[:, 2]
    T[:, 2] = c[2] + np.sin(th) * rel[:, 1] + np.cos(th) * rel[:, 2]
    return V, F, P, T
