"""Optimal-step non-rigid ICP (Amberg et al. 2007) of scan points onto the nominal (Eq. 3–4).

Every template point ``p_i`` (segmented scan, nominal frame after rigid ICP) gets an affine
3×4 transform ``X_i``; the energy

``Σ w_i ||X_i p̄_i − q_i||² + α Σ_edges ||(X_i − X_j) G||²_F``,  ``G = diag(1, 1, 1, γ)``

is minimised for a decreasing stiffness α, with ``q_i`` the closest point on the nominal
**triangles**. The normal equations ``(α (L ⊗ G²) + Dᵀ W D) X = Dᵀ W U`` are 4k × 4k with
3 right-hand sides. Rejected correspondences (too far, incompatible normals, on the target's
boundary) are handled as a proximal term — the point is pulled towards its own current
position — so the matrix depends on α only and is factored **once per stage**; at a fixed
point that term vanishes, which gives the same answer as a zero weight.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from blade_cam.errors import BladeCamInputError, RegistrationError
from blade_cam.geometry.mesh_ops import boundary_edges, face_normals
from blade_cam.io.validation import as_points
from blade_cam.tolerances import REGISTRATION

try:  # cholespy bundles CHOLMOD; it is a declared dependency, SuperLU is the fallback.
    import cholespy as _cholespy
except ImportError:  # pragma: no cover - exercised only without cholespy
    _cholespy = None

try:  # qdldl: LDL' of quasi-definite systems (AMD ordering); declared, the fallback is cholespy
    import qdldl as _qdldl
except ImportError:  # pragma: no cover - exercised only without qdldl
    _qdldl = None


def factor_spd(A: sp.spmatrix, *, backend: str = "auto") -> Callable[[np.ndarray], np.ndarray]:
    """Factor a sparse symmetric positive-definite matrix once; return its solve function.

    Parameters
    ----------
    A : (n, n) scipy.sparse matrix
        Symmetric positive definite.
    backend : {"auto", "cholespy", "superlu"}
        ``auto`` uses cholespy (CHOLMOD) when importable, else SuperLU with the
        ``MMD_AT_PLUS_A`` ordering.

    Returns
    -------
    callable
        ``solve(b)`` for ``b`` of shape (n,) or (n, r), returning an array of the same shape.

    Raises
    ------
    RegistrationError
        The matrix is not positive definite (cholespy backend).
    """
    if backend not in ("auto", "cholespy", "superlu"):
        raise BladeCamInputError(
            f"backend: expected 'auto', 'cholespy' or 'superlu', got {backend!r}"
        )
    n = A.shape[0]
    if backend == "cholespy" or (backend == "auto" and _cholespy is not None):
        if _cholespy is None:
            raise BladeCamInputError("backend: 'cholespy' requested but cholespy is not installed")
        C = sp.tril(A, format="coo")
        try:
            solver = _cholespy.CholeskySolverD(
                n,
                C.row.astype(np.int32),
                C.col.astype(np.int32),
                np.ascontiguousarray(C.data, dtype=np.float64),
                _cholespy.MatrixType.COO,
            )
        except ValueError as exc:  # CHOLMOD: "Matrix is not positive definite!"
            raise RegistrationError(
                f"sparse system of size {n} is not positive definite ({exc}); "
                "a part of the neighbour graph is unconstrained"
            ) from None

        def solve(b: np.ndarray) -> np.ndarray:
            b = np.ascontiguousarray(b, dtype=np.float64)
            x = np.zeros_like(b)
            solver.solve(b, x)
            return x

        return solve
    lu = sp.linalg.splu(
        sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True}
    )
    return lu.solve


def factor_spd_low_rank(
    A: sp.spmatrix,
    R: sp.spmatrix,
    *,
    backend: str = "auto",
    residual_limit: float = REGISTRATION.low_rank_solve_residual,
) -> Callable[[np.ndarray], np.ndarray]:
    """Factor ``A + R' R`` once (``A`` sparse SPD, ``R`` few sparse rows); return its solve.

    A row of ``R`` with ``q`` entries puts a dense ``q x q`` block into ``R' R``, and the
    Cholesky factor of ``A + R' R`` takes all of them in (the residual field's thickness
    penalty on patch means: 721 rows of ~50 entries, 6x the nonzeros of ``A``). The
    quasi-definite augmented system

        [[A, R'], [R, -I]] [x; y] = [b; 0]      (so ``y = R x``, ``(A + R' R) x = b``)

    stays as sparse as ``A`` and ``R`` and has an ``L D L'`` factorisation for every
    symmetric ordering (Vanderbei 1995); ``qdldl`` (AMD ordering) computes it. A solve
    whose relative residual on ``A + R' R`` (applied as products, never formed) exceeds
    ``residual_limit`` takes one step of iterative refinement, and if it still does (an
    ill-conditioned ``A`` the indefinite pivots cannot take) this and every later solve
    use the Cholesky factor of the formed ``A + R' R``.

    Measured on the default case's residual field (15.8k unknowns, ``R`` 721 x 15.8k with
    37k entries; idle machine, CPU s): cholespy's Cholesky of the formed matrix (simplicial
    CHOLMOD, nested-dissection ordering) 1.19 s; this LDL' 0.64 s; qdldl on the formed
    matrix 1.04 s; Woodbury on a Cholesky of ``A`` (0.54 s) needs ``A^-1 R'`` for 721
    right-hand sides (1.64 s) and its capacitance (0.37 s); SuperLU on the augmented
    system 1.2-16 s (COLAMD / MMD). Relative residuals 6e-11 either way.

    Parameters
    ----------
    A : (n, n) scipy.sparse matrix
        Symmetric positive definite.
    R : (p, n) scipy.sparse matrix
    backend : {"auto", "qdldl", "cholesky"}
        ``auto``: qdldl when importable (and ``R`` has rows), else ``cholesky``: the
        formed ``A + R' R`` through :func:`factor_spd`.
    residual_limit : float
        Largest accepted relative residual of a solve (default
        ``REGISTRATION.low_rank_solve_residual``).

    Returns
    -------
    callable
        ``solve(b)`` for ``b`` of shape (n,) or (n, r).

    Raises
    ------
    RegistrationError
        ``A + R' R`` is not positive definite (cholespy's Cholesky, also tried when the
        LDL' meets a zero pivot).
    """
    if backend not in ("auto", "qdldl", "cholesky"):
        raise BladeCamInputError(
            f"backend: expected 'auto', 'qdldl' or 'cholesky', got {backend!r}"
        )
    A, R = sp.csr_matrix(A), sp.csr_matrix(R)
    n, p = A.shape[0], R.shape[0]
    if R.shape[1] != n:
        raise BladeCamInputError(f"R: expected (p, {n}) rows, got {R.shape}")
    if backend == "qdldl" and _qdldl is None:
        raise BladeCamInputError("backend: 'qdldl' requested but qdldl is not installed")
    if backend == "cholesky" or p == 0 or _qdldl is None:
        return factor_spd((A + R.T @ R).tocsr())
    K = sp.bmat([[A, R.T], [R, -sp.identity(p)]], format="csc")
    try:
        ldl = _qdldl.Solver(K)
    except RuntimeError:  # a zero pivot (A singular, or a structurally empty diagonal):
        return factor_spd((A + R.T @ R).tocsr())  # the Cholesky factor decides
    pad = np.zeros(p)
    fallback: list = []

    def apply(x: np.ndarray) -> np.ndarray:
        return A @ x + R.T @ (R @ x)

    def solve_one(b: np.ndarray) -> np.ndarray:
        if fallback:
            return fallback[0](b)
        limit = residual_limit * max(float(np.linalg.norm(b)), 1e-300)
        x = ldl.solve(np.concatenate([b, pad]))[:n]
        r = b - apply(x)
        if np.linalg.norm(r) > limit:  # one step of iterative refinement
            x = x + ldl.solve(np.concatenate([r, pad]))[:n]
            r = b - apply(x)
        if np.linalg.norm(r) > limit:  # the indefinite pivots lost too much: Cholesky
            fallback.append(factor_spd((A + R.T @ R).tocsr()))
            x = fallback[0](b)
        return x

    def solve(b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, dtype=np.float64)
        cols = b.reshape(n, -1)
        out = np.empty_like(cols)
        for c in range(cols.shape[1]):
            out[:, c] = solve_one(np.ascontiguousarray(cols[:, c]))
        return out.reshape(b.shape)

    return solve


def subsample_points(points, n: int, *, seed: int = 0) -> np.ndarray:
    """Indices of about ``n`` well-spread points (voxel-grid subsampling, one per cell).

    The voxel size is searched (inside a shrinking bracket, each step interpolated on the
    log-log law count ~ size^-dim of the last two tries: ~5 tries instead of ~15
    bisections) until the number of occupied cells is close to ``n``; one random point per
    cell is kept, then a seeded random subset trims to exactly ``n``.

    Parameters
    ----------
    points : (k, 3) float
        Points.
    n : int
        Wanted number of points (all points are returned when ``k <= n``).
    seed : int
        Seed of the random choices.

    Returns
    -------
    (min(n, k),) int64
        Sorted indices into ``points``.
    """
    P = as_points(points, name="points")
    if n < 1:
        raise BladeCamInputError(f"n: expected >= 1, got {n}")
    if len(P) <= n:
        return np.arange(len(P), dtype=np.int64)
    rng = np.random.default_rng(seed)
    lo = P.min(axis=0)
    extent = P.max(axis=0) - lo
    diag = float(np.linalg.norm(extent)) or 1.0
    order = rng.permutation(len(P))
    Po = P[order] - lo
    # bracket (size, cells): small sizes give >= n cells, large ones < n
    small, large = (diag * 1e-6, float(len(P))), (diag, 1.0)
    h = diag * (2.0 / n) ** 0.5  # a surface's area ~ diag^2 / 2
    best = None
    for _ in range(40):
        if not small[0] < h < large[0]:
            h = float(np.sqrt(small[0] * large[0]))
        first = _first_per_cell(Po, h)
        if len(first) >= n:
            best, small = order[first], (h, float(len(first)))
            if len(first) <= 1.05 * n:
                break
        else:
            large = (h, float(len(first)))
        # the next size on the log-log line through the bracket ends, aiming 2 % above n
        h = 0.0  # (the geometric mean of the bracket when the counts tell nothing)
        if large[1] < small[1]:
            slope = np.log(large[1] / small[1]) / np.log(large[0] / small[0])
            h = small[0] * (1.02 * n / small[1]) ** (1.0 / slope)
    if best is None:  # pragma: no cover - the smallest cell holds one point each
        best = order
    if len(best) > n:
        best = rng.choice(best, size=n, replace=False)
    return np.sort(best).astype(np.int64)


def _first_per_cell(Po: np.ndarray, h: float) -> np.ndarray:
    """Index of one point in every occupied voxel of size ``h`` (``Po`` >= 0).

    Any point of a cell will do (the points come in random order): an unstable sort of
    the cell keys (2.5x faster than ``np.unique(return_index=True)``'s stable one).
    """
    cells = np.floor(Po / h).astype(np.int64)
    dims = cells.max(axis=0) + 1
    keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    idx = np.argsort(keys)
    ks = keys[idx]
    return idx[np.r_[True, ks[1:] != ks[:-1]]]


def knn_edges(points, *, k: int = 8) -> np.ndarray:
    """Unique undirected edges of the k-nearest-neighbour graph.

    Parameters
    ----------
    points : (n, 3) float
        Points.
    k : int
        Neighbours per point.

    Returns
    -------
    (e, 2) int64
        Sorted pairs ``i < j``, unique.
    """
    P = as_points(points, name="points", min_count=2)
    if k < 1:
        raise BladeCamInputError(f"k: expected >= 1, got {k}")
    k = min(k, len(P) - 1)
    _, nn = cKDTree(P).query(P, k=k + 1)
    i = np.repeat(np.arange(len(P)), k)
    j = nn[:, 1:].ravel()
    e = np.sort(np.stack([i, j], axis=1), axis=1)
    e = e[e[:, 0] != e[:, 1]]
    return np.unique(e, axis=0).astype(np.int64)


def check_edges(edges, n: int, *, name: str = "edges") -> np.ndarray:
    """Validate an (e, 2) index array into ``n`` points and return it as int64."""
    E = np.asarray(edges)
    if E.ndim != 2 or E.shape[1] != 2 or len(E) == 0:
        raise BladeCamInputError(f"{name}: expected a non-empty (e, 2) index array, got {E.shape}")
    if not np.issubdtype(E.dtype, np.integer):
        raise BladeCamInputError(f"{name}: expected integer indices, got {E.dtype}")
    E = E.astype(np.int64)
    if E.min() < 0 or E.max() >= n:
        raise BladeCamInputError(
            f"{name}: index out of range [0, {n - 1}] (found {E.min()}..{E.max()})"
        )
    if np.any(E[:, 0] == E[:, 1]):
        raise BladeCamInputError(f"{name}: self-loop edge (i, i) found")
    return E


def graph_laplacian(edges: np.ndarray, n: int, weights: np.ndarray | None = None) -> sp.csr_matrix:
    """Combinatorial Laplacian ``D − W`` of an undirected edge list (n, n)."""
    w = np.ones(len(edges)) if weights is None else np.asarray(weights, dtype=np.float64)
    i, j = edges[:, 0], edges[:, 1]
    W = sp.coo_matrix(
        (np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n)
    ).tocsr()
    return (sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W).tocsr()


def _deformation_nodes(
    Pn: np.ndarray, E: np.ndarray, config: NonrigidIcpConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Nodes carrying the affines: (node_of (k, K), weights (k, K), node edges, m)."""
    k = len(Pn)
    if config.nodes is None or config.nodes >= k:
        return np.arange(k)[:, None], np.ones((k, 1)), E, k
    node_idx = subsample_points(Pn, config.nodes, seed=0)
    m = len(node_idx)
    if m < 2:
        return np.arange(k)[:, None], np.ones((k, 1)), E, k
    K = min(config.node_neighbours, m - 1)
    dist, nn = cKDTree(Pn[node_idx]).query(Pn, k=K + 1)
    dist, nn = dist.reshape(k, K + 1), nn.reshape(k, K + 1)
    # Sumner et al. 2007 weights: (1 − d / d_max)², d_max = distance to the (K+1)-th node.
    wts = (1.0 - dist[:, :K] / np.maximum(dist[:, K:], 1e-300)) ** 2
    wts = np.where(wts.sum(axis=1, keepdims=True) > 0, wts, 1.0)
    wts /= wts.sum(axis=1, keepdims=True)
    node_of = nn[:, :K]
    # Nodes are neighbours when they influence a common point, or hold neighbouring points.
    pairs = [
        np.stack([node_of[:, a], node_of[:, b]], axis=1) for a in range(K) for b in range(a + 1, K)
    ]
    pairs.append(np.stack([node_of[E[:, 0], 0], node_of[E[:, 1], 0]], axis=1))
    ne = np.sort(np.concatenate(pairs), axis=1)
    ne = np.unique(ne[ne[:, 0] != ne[:, 1]], axis=0)
    return node_of, wts, ne, m


@dataclass(frozen=True)
class NonrigidIcpConfig:
    """Options of :func:`nonrigid_icp`.

    Attributes
    ----------
    stiffness : tuple of float
        Decreasing stiffness weights α, one per stage (dimensionless: points are centred and
        scaled by their RMS radius internally).
    iterations_per_stage : int
        Iteration cap per stage.
    gamma : float
        Weight of the translation column in ``G = diag(1, 1, 1, γ)``.
    step_tolerance_mm : float
        A stage stops when no point moves more than this between iterations (mm).
    max_distance_mm : float
        Correspondences farther than this are rejected (mm).
    max_normal_angle_deg : float or None
        Correspondences whose (unsigned) normals differ more are rejected; None: no check.
    reject_boundary : bool
        Reject correspondences that fall on a boundary edge of the target mesh.
    nodes : int or None
        None: one affine per template point (the paper's Eq. 4). An int: that many
        deformation-graph nodes (voxel subsample of the template) carry the affines and
        every point blends its ``node_neighbours`` nearest ones (embedded deformation,
        Sumner et al. 2007) — a far smaller system for large templates.
    node_neighbours : int
        Nodes blended per point.
    """

    stiffness: tuple[float, ...] = (20.0, 5.0, 1.0)
    iterations_per_stage: int = 4
    gamma: float = 1.0
    step_tolerance_mm: float = REGISTRATION.nonrigid_step_tolerance_mm
    max_distance_mm: float = REGISTRATION.nonrigid_max_distance_mm
    max_normal_angle_deg: float | None = REGISTRATION.nonrigid_max_normal_angle_deg
    reject_boundary: bool = True
    nodes: int | None = None
    node_neighbours: int = 4


@dataclass(frozen=True)
class NonrigidIcpResult:
    """Result of :func:`nonrigid_icp`.

    Attributes
    ----------
    points : (k, 3) float
        Matched (deformed) template positions ``X_i p̄_i`` in the nominal frame (mm).
    affine : (k, 3, 4) float
        Per-point affine transforms acting on ``[p, 1]`` in millimetres.
    iterations : int
        Iterations run over all stages.
    residual_mm : float
        RMS distance of the accepted matched points to the nominal surface (mm).
    rejected : (k,) bool
        Points whose last correspondence was rejected.
    history : tuple of float
        RMS distance (mm) of the accepted correspondences at each iteration.
    """

    points: np.ndarray
    affine: np.ndarray
    iterations: int
    residual_mm: float
    rejected: np.ndarray
    history: tuple[float, ...]


def _check_config(config: NonrigidIcpConfig) -> None:
    s = tuple(config.stiffness)
    if len(s) == 0 or any(not np.isfinite(a) or a <= 0 for a in s):
        raise BladeCamInputError(
            f"config.stiffness: expected a non-empty tuple of positive values, got {s}"
        )
    if config.iterations_per_stage < 1:
        raise BladeCamInputError(
            f"config.iterations_per_stage: expected >= 1, got {config.iterations_per_stage}"
        )
    if config.gamma <= 0:
        raise BladeCamInputError(f"config.gamma: expected > 0, got {config.gamma}")
    if config.nodes is not None and config.nodes < 1:
        raise BladeCamInputError(f"config.nodes: expected None or >= 1, got {config.nodes}")
    if config.node_neighbours < 1:
        raise BladeCamInputError(
            f"config.node_neighbours: expected >= 1, got {config.node_neighbours}"
        )
    if config.max_distance_mm <= 0:
        raise BladeCamInputError(
            f"config.max_distance_mm: expected > 0, got {config.max_distance_mm}"
        )


class _Target:
    """Closest points on the nominal plus the data needed for rejection."""

    def __init__(self, query, *, reject_boundary: bool) -> None:
        self.query = query
        V = np.asarray(query.vertices, dtype=np.float64)
        F = np.asarray(query.faces, dtype=np.int64)
        self.normals = face_normals(V, F)
        self.F = F
        self.boundary_keys = None
        if reject_boundary:
            B = boundary_edges(F)
            if len(B):
                B = np.sort(B, axis=1)
                self.n = len(V)
                self.boundary_keys = np.unique(B[:, 0] * len(V) + B[:, 1])

    def on_boundary(self, face: np.ndarray, bary: np.ndarray) -> np.ndarray:
        if self.boundary_keys is None:
            return np.zeros(len(face), dtype=bool)
        out = np.zeros(len(face), dtype=bool)
        tri = self.F[face]
        for k in range(3):
            zero = bary[:, k] <= 1e-9
            if not zero.any():
                continue
            a = tri[zero, (k + 1) % 3]
            b = tri[zero, (k + 2) % 3]
            key = np.minimum(a, b) * self.n + np.maximum(a, b)
            out[np.flatnonzero(zero)[np.isin(key, self.boundary_keys)]] = True
        return out


def _checked_normals_weights(normals, weights, shape) -> tuple[np.ndarray | None, np.ndarray]:
    """Unit template normals (or None) and per-point data weights (ones by default)."""
    N = None
    if normals is not None:
        N = as_points(normals, name="normals")
        if N.shape != shape:
            raise BladeCamInputError(f"normals: expected shape {shape}, got {N.shape}")
        N = N / np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-300)
    k = shape[0]
    w = np.ones(k)
    if weights is not None:
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (k,) or not np.isfinite(w).all() or np.any(w < 0):
            raise BladeCamInputError(f"weights: expected ({k},) finite non-negative values")
    return N, w


@dataclass(frozen=True, eq=False)
class _AffineSystem:
    """The parts of Eq. 4's normal equations that do not change between iterations.

    Parameters
    ----------
    node_of, node_w : (k, K) int, (k, K) float
        The nodes each point blends and their weights.
    m : int
        Number of affines (nodes).
    D : (k, 4m) sparse
        Row ``i`` holds ``w_ij p̄_iᵀ`` in columns ``4j..4j+3`` of its nodes ``j``.
    DtWD : (4m, 4m) sparse
        ``Dᵀ W D`` with the anchor weights.
    LG : (4m, 4m) sparse
        Stiffness term ``L ⊗ G²`` of the node graph.
    w_eff, anchor_w : (k,) float
        Data weights; rejected points keep ``max(w_i, 1)`` and target their own position.
    eps : float
        Regularisation towards the previous affines.
    """

    node_of: np.ndarray
    node_w: np.ndarray
    m: int
    D: sp.csr_matrix
    DtWD: sp.csr_matrix
    LG: sp.csr_matrix
    w_eff: np.ndarray
    anchor_w: np.ndarray
    eps: float


def _affine_system(Pn: np.ndarray, E: np.ndarray, w: np.ndarray, config) -> _AffineSystem:
    """Assemble the fixed matrices of the non-rigid fit on the normalised template ``Pn``.

    Unknown affines live on the points themselves (paper, Eq. 4) or, with ``config.nodes``,
    on a deformation graph whose affines each point blends (embedded deformation).
    """
    k = len(Pn)
    Ph = np.hstack([Pn, np.ones((k, 1))])  # (k, 4) homogeneous p̄_i
    node_of, node_w, node_edges, m = _deformation_nodes(Pn, E, config)
    K = node_of.shape[1]
    rows = np.repeat(np.arange(k), 4 * K)
    cols = (4 * node_of[:, :, None] + np.arange(4)).ravel()
    vals = (node_w[:, :, None] * Ph[:, None, :]).ravel()
    D = sp.csr_matrix((vals, (rows, cols)), shape=(k, 4 * m))
    w_eff = np.where(w > 0, w, 0.0)
    anchor_w = np.maximum(w_eff, 1.0)
    DtWD = (D.T @ sp.diags(anchor_w) @ D).tocsr()
    G2 = sp.diags([1.0, 1.0, 1.0, config.gamma**2])
    # No rescaling for a coarser graph: its m nodes have ~k/m times fewer edges, but a smooth
    # field differs ~(k/m)^½ times more across each (squared: k/m), so α keeps its meaning.
    LG = sp.kron(graph_laplacian(node_edges, m), G2, format="csr")
    eps = REGISTRATION.sparse_regularisation * float(DtWD.diagonal().mean())
    return _AffineSystem(node_of, node_w, m, D, DtWD, LG, w_eff, anchor_w, eps)


def _rejected_matches(cp, X, N, target, cos_limit, too_far: np.ndarray) -> np.ndarray:
    """Correspondences to reject: too far, normals too different, or on a boundary edge."""
    bad = too_far.copy()
    if cos_limit is not None:
        # x' = Xlinᵀ p + t, so normals map with (Xlinᵀ)⁻ᵀ = Xlin⁻¹.
        nt = np.linalg.solve(X[:, :3, :], N[..., None])[..., 0]
        nt /= np.maximum(np.linalg.norm(nt, axis=1, keepdims=True), 1e-300)
        cosang = np.abs(np.einsum("ij,ij->i", nt, target.normals[cp.face]))
        bad |= cosang < cos_limit
    bad |= target.on_boundary(cp.face, cp.barycentric)
    return bad


def _affine_mm(X: np.ndarray, centre: np.ndarray, scale: float) -> np.ndarray:
    """(k, 3, 4) affines in millimetres from the normalised ones.

    ``q = s Xnᵀ [(p − c)/s; 1] + c = A p + (c + s t − A c)``.
    """
    lin = np.transpose(X[:, :3, :], (0, 2, 1))  # (k, 3, 3)
    trans = X[:, 3, :] * scale + centre - np.einsum("kij,j->ki", lin, centre)
    return np.concatenate([lin, trans[:, :, None]], axis=2)


def nonrigid_icp(
    points,
    edges,
    query,
    *,
    normals=None,
    weights=None,
    config: NonrigidIcpConfig | None = None,
) -> NonrigidIcpResult:
    """Deform template points onto the nominal surface with optimal-step NICP (Eq. 4).

    Parameters
    ----------
    points : (k, 3) float
        Template points (segmented scan in the nominal frame, after rigid ICP).
    edges : (e, 2) int
        Neighbour graph of the template (k-NN graph, see :func:`knn_edges`, or the edges of
        a triangulation).
    query : blade_cam.geometry.closest_point.MeshQuery
        Closest-point query on the nominal triangles (``vertices``/``faces`` exposed).
    normals : (k, 3) float, optional
        Template normals (sign ignored) for the normal-compatibility test; without them
        that test is skipped.
    weights : (k,) float, optional
        Non-negative per-point data weights (default 1).
    config : NonrigidIcpConfig, optional
        Options.

    Returns
    -------
    NonrigidIcpResult

    Raises
    ------
    BladeCamInputError
        Bad points, edges, normals, weights or options.
    RegistrationError
        No correspondence survives the rejection.
    """
    config = config or NonrigidIcpConfig()
    _check_config(config)
    P = as_points(points, name="points", min_count=4)
    k = len(P)
    E = check_edges(edges, k)
    N, w = _checked_normals_weights(normals, weights, P.shape)
    target = _Target(query, reject_boundary=config.reject_boundary)
    cos_limit = (
        None
        if config.max_normal_angle_deg is None or N is None
        else float(np.cos(np.radians(config.max_normal_angle_deg)))
    )

    centre = P.mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((P - centre) ** 2, axis=1)))) or 1.0
    Pn = (P - centre) / scale
    Ph = np.hstack([Pn, np.ones((k, 1))])  # (k, 4) homogeneous p̄_i

    system = _affine_system(Pn, E, w, config)
    node_of, node_w, m, D = system.node_of, system.node_w, system.m, system.D
    w_eff, anchor_w, eps = system.w_eff, system.anchor_w, system.eps

    Xn = np.zeros((m, 4, 3))
    Xn[:, :3, :] = np.eye(3)
    X = np.einsum("kj,kjab->kab", node_w, Xn[node_of])
    history: list[float] = []
    total_iterations = 0
    rejected = np.zeros(k, dtype=bool)
    tol = config.step_tolerance_mm / scale
    max_d = config.max_distance_mm / scale
    current = Pn.copy()
    for alpha in config.stiffness:
        A = (alpha * system.LG + system.DtWD + eps * sp.eye(4 * m)).tocsr()
        solve = factor_spd(A)
        for _ in range(config.iterations_per_stage):
            total_iterations += 1
            cp = query.closest(current * scale + centre)
            q = (cp.points - centre) / scale
            bad = _rejected_matches(cp, X, N, target, cos_limit, cp.distance / scale > max_d)
            bad |= w_eff == 0
            if bad.all():
                raise RegistrationError(
                    "non-rigid ICP: every correspondence was rejected (median distance "
                    f"{np.median(cp.distance):.3g} mm, max_distance_mm={config.max_distance_mm})"
                )
            rejected = bad
            history.append(float(np.sqrt(np.mean(cp.distance[~bad] ** 2))))
            U = np.where(bad[:, None], current, q)
            rhs = D.T @ (anchor_w[:, None] * U) + eps * Xn.reshape(4 * m, 3)
            Xn = solve(rhs).reshape(m, 4, 3)
            X = np.einsum("kj,kjab->kab", node_w, Xn[node_of])
            new = np.einsum("ki,kij->kj", Ph, X)
            step = float(np.max(np.linalg.norm(new - current, axis=1)))
            current = new
            if step < tol:
                break

    matched = current * scale + centre
    final = query.closest(matched)
    ok = ~rejected
    residual = float(np.sqrt(np.mean(final.distance[ok] ** 2))) if ok.any() else float("inf")
    return NonrigidIcpResult(
        points=matched,
        affine=_affine_mm(X, centre, scale),
        iterations=total_iterations,
        residual_mm=residual,
        rejected=rejected,
        history=tuple(history),
    )


@dataclass(frozen=True)
class SpanwiseFit:
    """Result of :func:`spanwise_fit`.

    Attributes
    ----------
    points : (k, 3) float
        Template points moved by the fitted span-wise twist and bending.
    twist_rad : (k,) float
        Rotation of each point about the span axis (radians).
    translation : (k, 3) float
        Bending translation of each point (perpendicular to the span axis, mm).
    coefficients : (3, degree + 1) float
        Polynomial coefficients (powers 0 … degree) of twist (rad) and of the two bending
        components (mm) in the span coordinate ``s`` (0 at the root end, 1 at the tip end
        of the nominal).
    residual_mm : float
        RMS point-to-plane distance of the kept points at the last iteration.
    """

    points: np.ndarray
    twist_rad: np.ndarray
    translation: np.ndarray
    coefficients: np.ndarray
    residual_mm: float


def _rotate_about(axis: np.ndarray, angle: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rodrigues rotation of rows ``v`` (k, 3) about unit ``axis`` by ``angle`` (k,)."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return v * c + np.cross(axis, v) * s + np.outer(v @ axis, axis) * (1.0 - c)


def spanwise_fit(
    points,
    query,
    *,
    span_axis=(0.0, 0.0, 1.0),
    centre=None,
    degree: int = 4,
    iterations: int = 10,
    max_distance_mm: float = REGISTRATION.nonrigid_max_distance_mm,
) -> SpanwiseFit:
    """Fit a span-wise twist and bending of the template to the nominal (point-to-plane).

    An extension before the non-rigid ICP (not in the paper): each cross-section of the
    blade is moved rigidly, rotated about the span axis by ``θ(s)`` and translated across it
    by ``t(s)``, with polynomials of degree ``degree`` in the span coordinate ``s`` (their
    constant terms take out what the rigid fit left at the root). Closest-point matching
    only sees the normal part of a deformation; this model also recovers the tangential
    motion that twist and bending give the leading and trailing edges, which a point-wise
    field cannot.

    Parameters
    ----------
    points : (k, 3) float
        Template (scan points in the nominal frame).
    query : MeshQuery
        Closest-point query on the nominal.
    span_axis : (3,) float
        Span (stacking) direction of the nominal, root → tip.
    centre : (3,) float, optional
        A point of the twist axis (default: the nominal vertices' mean).
    degree : int
        Polynomial degree (>= 1).
    iterations : int
        Gauss–Newton iterations (every one on the exact closest points).
    max_distance_mm : float
        Correspondences farther than this are ignored.

    Returns
    -------
    SpanwiseFit
    """
    P = as_points(points, name="points", min_count=4)
    a = np.asarray(span_axis, dtype=np.float64)
    if a.shape != (3,) or not np.isfinite(a).all() or np.linalg.norm(a) == 0:
        raise BladeCamInputError("span_axis: expected a finite non-zero (3,) vector")
    if degree < 1:
        raise BladeCamInputError(f"degree: expected >= 1, got {degree}")
    if iterations < 1:
        raise BladeCamInputError(f"iterations: expected >= 1, got {iterations}")
    a = a / np.linalg.norm(a)
    Vn = np.asarray(query.vertices, dtype=np.float64)
    c = Vn.mean(axis=0) if centre is None else np.asarray(centre, dtype=np.float64)
    if c.shape != (3,) or not np.isfinite(c).all():
        raise BladeCamInputError("centre: expected a finite (3,) point")
    e1 = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    hv = Vn @ a
    s = np.clip((P @ a - hv.min()) / max(np.ptp(hv), 1e-300), 0.0, None)
    # Constant term included: the rigid fit (all points) leaves a little twist and offset at
    # the root that a root-anchored polynomial could not take out.
    B = np.stack([s**k for k in range(degree + 1)], axis=1)
    normals = face_normals(Vn, np.asarray(query.faces, dtype=np.int64))
    coef = np.zeros((3, degree + 1))
    rel = P - c

    def moved(coef: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        theta = B @ coef[0]
        trans = np.outer(B @ coef[1], e1) + np.outer(B @ coef[2], e2)
        return c + _rotate_about(a, theta, rel) + trans, theta, trans

    X, theta, trans = moved(coef)
    residual = float("inf")
    for _ in range(iterations):
        cp = query.closest(X)
        keep = cp.distance <= max_distance_mm
        if keep.sum() < 3 * (degree + 1):
            raise RegistrationError(
                f"span-wise fit: only {int(keep.sum())} correspondences within {max_distance_mm} mm"
            )
        n = normals[cp.face]
        r = np.einsum("ij,ij->i", X - cp.points, n)
        residual = float(np.sqrt(np.mean(r[keep] ** 2)))
        dtheta = np.einsum("ij,ij->i", np.cross(a, X - c - trans), n)
        J = np.hstack([B * dtheta[:, None], B * (n @ e1)[:, None], B * (n @ e2)[:, None]])
        Jk, rk = J[keep], r[keep]
        H = Jk.T @ Jk
        H += np.eye(len(H)) * (1e-9 * np.trace(H) / len(H) + 1e-300)
        coef = coef - np.linalg.solve(H, Jk.T @ rk).reshape(3, degree + 1)
        X, theta, trans = moved(coef)
    return SpanwiseFit(
        points=X, twist_rad=theta, translation=trans, coefficients=coef, residual_mm=residual
    )
