"""Stitching: the whole nominal deformed as-rigid-as-possible onto fixed vertices (Eq. 10).

The undamaged vertices found by :mod:`~blade_cam.reconstruction.separation` are held at their
scan positions; every other vertex (edges, damaged tip, platform) follows by minimising the
ARAP energy of the nominal mesh (Sorkine & Alexa 2007). Rows and columns of the fixed
vertices are removed from the cotangent Laplacian ``L_Q`` and moved to the right-hand side,
the starting guess minimises ``||L_Q q' - L_Q q||^2`` under the same constraints, and the
reduced matrix is factored once (by :class:`~blade_cam.registration.arap.ArapSolver`) and
reused by every ARAP iteration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import connected_components

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.mesh_ops import vertex_adjacency
from blade_cam.io.validation import as_mesh
from blade_cam.registration.arap import ArapSolver


@dataclass(frozen=True)
class StitchResult:
    """Result of :func:`stitch`.

    Attributes
    ----------
    vertices : (n, 3) float
        Deformed nominal vertices (fixed ones exactly at their given positions).
    energy_history : (k,) float
        ARAP energy after the Laplacian starting guess and after each ARAP iteration (mm²).
    initial_vertices : (n, 3) float
        The Laplacian starting guess (the result with the ARAP step off).
    """

    vertices: np.ndarray
    energy_history: np.ndarray
    initial_vertices: np.ndarray


def _check_fixed(n: int, fixed_idx, fixed_positions) -> tuple[np.ndarray, np.ndarray]:
    idx = np.asarray(fixed_idx)
    if idx.dtype == bool:
        if idx.shape != (n,):
            raise BladeCamInputError(f"fixed_idx: expected a ({n},) mask, got {idx.shape}")
        idx = np.flatnonzero(idx)
    idx = idx.astype(np.int64).ravel()
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        raise BladeCamInputError(f"fixed_idx: vertex index out of range [0, {n - 1}]")
    if len(np.unique(idx)) != len(idx):
        raise BladeCamInputError("fixed_idx: repeated vertex index")
    pos = np.asarray(fixed_positions, dtype=np.float64)
    if pos.shape != (len(idx), 3):
        raise BladeCamInputError(
            f"fixed_positions: expected ({len(idx)}, 3) positions, got shape {pos.shape}"
        )
    if not np.isfinite(pos).all():
        raise BladeCamInputError("fixed_positions: non-finite coordinate (NaN or inf)")
    return idx, pos


def _pin_free_components(V, F, idx, pos) -> tuple[np.ndarray, np.ndarray]:
    """Hold at rest every connected shell of the mesh without a fixed vertex.

    A nominal exported body by body (separate platform, root) has shells the scan does
    not constrain; left free, the ARAP system is singular on them.
    """
    count, comp = connected_components(vertex_adjacency(F, len(V)), directed=False)
    if count == 1:
        return idx, pos
    held = np.zeros(count, dtype=bool)
    held[comp[idx]] = True
    used = np.zeros(len(V), dtype=bool)
    used[F.ravel()] = True
    extra = np.flatnonzero(~held[comp] & used)
    if len(extra) == 0:
        return idx, pos
    return np.concatenate([idx, extra]), np.vstack([pos, V[extra]])


def stitch(
    nominal_V: np.ndarray,
    nominal_F: np.ndarray,
    fixed_idx: np.ndarray,
    fixed_positions: np.ndarray,
    *,
    iterations: int = 10,
    rel_tolerance: float = 1e-4,
) -> StitchResult:
    """Deform the nominal ARAP with some vertices fixed (Su et al. Eq. 10).

    Parameters
    ----------
    nominal_V : (n, 3) float
        Rest (nominal) vertices, same frame as ``fixed_positions``.
    nominal_F : (m, 3) int
        Faces (unchanged by the deformation).
    fixed_idx : (f,) int or (n,) bool
        Vertices held fixed.
    fixed_positions : (f, 3) float
        Their positions.
    iterations : int
        ARAP local/global iterations after the Laplacian starting guess (0: starting guess
        only).
    rel_tolerance : float
        Stop when the energy decreases by less than this fraction in one iteration.

    Returns
    -------
    StitchResult

    Raises
    ------
    BladeCamInputError
        Bad shapes, indices out of range, no fixed vertex, negative ``iterations``.
    """
    V, F = as_mesh(nominal_V, nominal_F, name="nominal")
    n = len(V)
    idx, pos = _check_fixed(n, fixed_idx, fixed_positions)
    if iterations < 0:
        raise BladeCamInputError(f"iterations: expected >= 0, got {iterations}")
    if len(idx) == 0:
        raise BladeCamInputError("fixed_idx: at least one fixed vertex is needed to stitch")
    idx, pos = _pin_free_components(V, F, idx, pos)
    order = np.argsort(idx)
    idx, pos = idx[order], pos[order]
    out = V.copy()
    out[idx] = pos
    if len(idx) == n:
        return StitchResult(vertices=out, energy_history=np.zeros(1), initial_vertices=out)
    solver = ArapSolver(V, faces=F, fixed=idx)
    # Starting guess: min ||L q' - L q||^2 with the fixed positions (Sec. 3.4).
    current = solver.initial_guess(pos)
    initial = current.copy()
    history = [solver.energy(current)]
    for _ in range(iterations):
        result = solver.solve(current, fixed_positions=pos, iterations=1)
        current = result.vertices
        history.append(float(result.energy_history[-1]))
        prev, now = history[-2], history[-1]
        if prev - now <= rel_tolerance * max(prev, 1e-30):
            break
    current[idx] = pos
    return StitchResult(
        vertices=current, energy_history=np.asarray(history), initial_vertices=initial
    )
