"""Mean curvature of meshes and point clouds, and point-cloud normals.

Sign convention everywhere: mean curvature is positive where the surface bends away from
its normal, so a sphere with outward normals has ``H = +1/r`` and a plane ``H = 0``.

Field notes: the cotangent curvature of a *noisy* mesh is useless (use it on clean
nominal meshes); on a scan with ~0.02 mm noise the point quadric fit needs neighbourhoods of
k ≈ 100–300 points to see a ~150 mm flank radius.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.laplacian import cotangent_laplacian, mass_matrix
from blade_cam.geometry.mesh_ops import _mesh, _unit, vertex_normals
from blade_cam.tolerances import GEOMETRY

#: Points per batch in the neighbourhood computations (bounds memory to ~100 MB).
_BATCH_NEIGHBOURS = 400_000


def mesh_mean_curvature(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Discrete mean curvature of a clean mesh from the cotangent Laplacian.

    ``H_i = ½ (L x)_i · n_i / A_i`` with ``L = D - W`` the cotangent Laplacian, ``A_i`` the
    mixed Voronoi area and ``n_i`` the area-weighted vertex normal (Meyer et al. 2003). The
    projection on the normal (rather than the norm of ``L x``) gives the sign, and on a
    boundary vertex it discards the in-plane part of ``L x`` that comes from the missing
    half of the umbrella, so a flat patch has exactly zero curvature up to its border.

    Parameters
    ----------
    V : (n, 3) float
        Vertices.
    F : (m, 3) int
        Triangles, consistently oriented (outward for a closed mesh).

    Returns
    -------
    (n,) float
        Mean curvature in 1/mm; 0 for a vertex in no triangle.
    """
    V, F = _mesh(V, F)
    L = cotangent_laplacian(V, F)
    area = mass_matrix(V, F, kind="voronoi").diagonal()
    normals = vertex_normals(V, F)
    Lx = L @ V
    H = np.zeros(len(V))
    ok = area > GEOMETRY.degenerate_area_mm2
    H[ok] = 0.5 * np.einsum("ij,ij->i", Lx[ok], normals[ok]) / area[ok]
    return H


def _as_points(P: np.ndarray, *, name: str, min_count: int) -> np.ndarray:
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3:
        raise BladeCamInputError(f"{name}: expected (k, 3) points, got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise BladeCamInputError(f"{name}: points contain NaN or inf")
    if len(P) < min_count:
        raise BladeCamInputError(f"{name}: expected at least {min_count} points, got {len(P)}")
    return P


def _check_k(k: int, n: int, *, minimum: int) -> int:
    if int(k) != k or k < minimum:
        raise BladeCamInputError(f"k: expected an integer ≥ {minimum}, got {k}")
    return min(int(k), n)


def _coherent_order(tree: cKDTree) -> np.ndarray:
    """The tree's points in leaf order: neighbouring queries share cache-resident nodes.

    Querying in this order instead of the input order makes the k-nearest search of a
    scan ~1.6 times faster; each point's result does not depend on the order.
    """
    return np.asarray(tree.indices, dtype=np.int64)


def point_normals(
    P: np.ndarray,
    *,
    k: int = 16,
    reference_normals: np.ndarray | None = None,
    viewpoint: np.ndarray | None = None,
    orient: str = "centroid",
    workers: int = 1,
) -> np.ndarray:
    """Unit normals of a point cloud by PCA of each point's ``k`` nearest neighbours.

    Parameters
    ----------
    P : (k, 3) float
        Points, at least 3.
    k : int, optional
        Neighbourhood size, counting the point itself (at least 3).
    reference_normals : (k, 3) float, optional
        Approximate normals (e.g. from an aligned nominal mesh); each normal is flipped to
        agree with its reference. Takes precedence over ``viewpoint`` and ``orient``.
    viewpoint : (3,) float, optional
        Scanner position; normals are flipped to face it. Takes precedence over ``orient``.
    orient : {"centroid", "none"}, optional
        Without a reference or viewpoint: ``"centroid"`` points normals away from the
        cloud's centroid (right for convex-ish closed shapes), ``"none"`` leaves the PCA
        sign.
    workers : int, optional
        Threads for the KD-tree queries (``-1``: all cores).

    Returns
    -------
    (k, 3) float
        Unit normals.
    """
    P = _as_points(P, name="P", min_count=3)
    kk = _check_k(k, len(P), minimum=3)
    if orient not in ("centroid", "none"):
        raise BladeCamInputError(f"orient: expected 'centroid' or 'none', got {orient!r}")
    tree = cKDTree(P)
    normals = np.empty_like(P)
    order = _coherent_order(tree)
    batch = max(1, _BATCH_NEIGHBOURS // kk)
    for start in range(0, len(P), batch):
        sl = order[start : start + batch]
        _, nb = tree.query(P[sl], k=kk, workers=workers)
        X = P[nb]
        X = X - X.mean(axis=1, keepdims=True)
        cov = np.einsum("bki,bkj->bij", X, X)
        _, vecs = np.linalg.eigh(cov)
        normals[sl] = vecs[:, :, 0]
    if reference_normals is not None:
        ref = np.asarray(reference_normals, dtype=np.float64)
        if ref.shape != P.shape:
            raise BladeCamInputError(
                f"reference_normals: expected shape {P.shape}, got {ref.shape}"
            )
        direction = ref
    elif viewpoint is not None:
        vp = np.asarray(viewpoint, dtype=np.float64)
        if vp.shape != (3,):
            raise BladeCamInputError(f"viewpoint: expected a (3,) point, got {vp.shape}")
        direction = vp - P
    elif orient == "centroid":
        direction = P - P.mean(axis=0)
    else:
        return _unit(normals)
    flip = np.einsum("ij,ij->i", normals, direction) < 0
    normals[flip] *= -1.0
    return _unit(normals)


def _tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents ``t1, t2`` with ``(t1, t2, n)`` right-handed, per normal."""
    helper = np.where(
        (np.abs(normals[:, 0]) < 0.9)[:, None], np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    )
    t1 = _unit(np.cross(helper, normals))
    t2 = np.cross(normals, t1)
    return t1, t2


def point_mean_curvature(
    P: np.ndarray, normals: np.ndarray, *, k: int = 60, workers: int = 1
) -> np.ndarray:
    """Mean curvature of a point cloud by a local quadric (height-field) fit.

    In each point's tangent frame ``(u, v, w)`` (``w`` along its normal) the ``k`` nearest
    neighbours are fitted by least squares with
    ``w = a u² + b uv + c v² + d u + e v + f``; the mean curvature of this Monge patch at the
    point is ``((1+e²) 2a - 2de b + (1+d²) 2c) / (2 (1+d²+e²)^{3/2})``. The linear terms
    absorb a tilted input normal. The sign is flipped so that the surface bending away from
    the normal is positive (sphere with outward normals: ``+1/r``).

    Parameters
    ----------
    P : (k, 3) float
        Points, at least 6.
    normals : (k, 3) float
        Unit normals (e.g. from :func:`point_normals`) that fix the sign.
    k : int, optional
        Neighbourhood size, counting the point itself (at least 6). The KD-tree query
        dominates the time (200k scan points, CPU: ~1.5 s of ~2.6 s at k = 60, ~2.4 s of
        ~4 s at k = 100, ~5 s of ~8 s at k = 200; ``workers=-1`` shortens the wall time
        of the query, not its CPU time).
    workers : int, optional
        Threads for the KD-tree queries (``-1``: all cores).

    Returns
    -------
    (k,) float
        Mean curvature in 1/mm.
    """
    P = _as_points(P, name="P", min_count=6)
    N = np.asarray(normals, dtype=np.float64)
    if N.shape != P.shape:
        raise BladeCamInputError(f"normals: expected shape {P.shape}, got {N.shape}")
    N = _unit(N)
    if np.any(np.linalg.norm(N, axis=1) == 0):
        raise BladeCamInputError("normals: expected non-zero normals")
    kk = _check_k(k, len(P), minimum=6)
    tree = cKDTree(P)
    t1, t2 = _tangent_frames(N)
    H = np.empty(len(P))
    order = _coherent_order(tree)
    batch = max(1, _BATCH_NEIGHBOURS // kk)
    for start in range(0, len(P), batch):
        sl = order[start : start + batch]
        _, nb = tree.query(P[sl], k=kk, workers=workers)
        X = P[nb]  # (b, k, 3)
        X -= P[sl, None, :]
        frame = np.stack([t1[sl], t2[sl], N[sl]], axis=2)  # columns t1, t2, n
        local = X @ frame  # (b, k, 3): u, v, w
        u, v, w = local[..., 0], local[..., 1], local[..., 2]
        # Scale to the neighbourhood size for a well-conditioned system.
        s = np.sqrt(np.mean(u**2 + v**2, axis=1, keepdims=True))
        s = np.maximum(s, GEOMETRY.degenerate_length_mm)
        U, Vv, W = u / s, v / s, w / s
        A = np.empty(U.shape + (6,))
        np.multiply(U, U, out=A[..., 0])
        np.multiply(U, Vv, out=A[..., 1])
        np.multiply(Vv, Vv, out=A[..., 2])
        A[..., 3] = U
        A[..., 4] = Vv
        A[..., 5] = 1.0
        At = A.transpose(0, 2, 1)
        AtA = At @ A
        Atw = At @ W[:, :, None]
        ridge = 1e-10 * np.trace(AtA, axis1=1, axis2=2)[:, None, None] * np.eye(6)
        coef = np.linalg.solve(AtA + ridge, Atw)[:, :, 0]
        scale = s[:, 0]
        a, b, c = coef[:, 0] / scale, coef[:, 1] / scale, coef[:, 2] / scale
        d, e = coef[:, 3], coef[:, 4]
        num = (1 + e * e) * 2 * a - 2 * d * e * b + (1 + d * d) * 2 * c
        H[sl] = -num / (2.0 * (1 + d * d + e * e) ** 1.5)
    return H
