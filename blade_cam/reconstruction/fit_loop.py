"""The one trimmed point-to-plane fit loop of the refined reconstruction.

Both models of the default reconstruction — the section field
(:mod:`~blade_cam.reconstruction.section_field`) and the local residual field
(:mod:`~blade_cam.reconstruction.residual_field`) — fit a deformed nominal to the scan by
the same loop:

1. **matches**: exact closest points of the scan on the current model, annealed robust
   trimming (:func:`~blade_cam.reconstruction.refinement.trimmed_matches`);
2. **solve**: the model's own linear least-squares step on those matches (the caller's
   ``step``: section coefficients, or the thin-plate field);
3. **stop** once the trimming has annealed to its floor and an iteration moved no vertex
   by more than ``converged_mm`` (or, contracting, the next move is predicted below it);
   else refresh the matches (on the same faces, when the
   model moved by less than ``same_faces_mm``).

This module owns that loop; a model only supplies its ``step``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.curved_facets import curved_height
from blade_cam.reconstruction.refinement import trimmed_matches

__all__ = ["Matches", "TrimmedFitConfig", "TrimmedFitResult", "trimmed_fit"]

#: Width factor of the annealed trimming per iteration (see ``trimmed_matches``).
_ANNEAL = 0.35


@dataclass(frozen=True)
class Matches:
    """Correspondences of the scan points on the current model.

    Attributes
    ----------
    face : (k,) int
        Closest face of every scan point.
    barycentric : (k, 3) float
        Closest point on that face.
    normal : (k, 3) float
        Unit normal of that face (current model).
    used : (k,) bool
        Points kept by the trimming.
    median_residual_mm : float
        Median absolute point-to-plane residual of the kept points (offset removed).
    height : (k,) float
        Height of the curved nominal over the flat facet at each match (0 without
        ``heights``): the point-to-plane residual of a scan point ``p`` to the curved
        model is ``normal . (p - q) - height``.
    """

    face: np.ndarray
    barycentric: np.ndarray
    normal: np.ndarray
    used: np.ndarray
    median_residual_mm: float
    height: np.ndarray


@dataclass(frozen=True)
class TrimmedFitConfig:
    """Options of :func:`trimmed_fit`.

    Attributes
    ----------
    iterations : int
        Most matchings (each followed by one ``step``).
    max_distance_mm : float
        Points farther from the model are ignored; also the first trimming width, shrunk
        by 0.35 per annealing stage.
    trim_sigma : float
        Points whose residual exceeds this many robust standard deviations are dropped.
    min_trim_mm : float
        Floor of the trimming width.
    converged_mm : float
        Stop once annealed and an iteration moved no vertex by more than this (mm).
    same_faces_mm : float
        After an iteration that moved no vertex by more than this (mm), the next matching
        keeps each point on its face; 0: always search the whole mesh.
    min_points : int
        Fewest points within ``max_distance_mm`` accepted.
    """

    iterations: int
    max_distance_mm: float
    trim_sigma: float
    min_trim_mm: float
    converged_mm: float
    same_faces_mm: float = 0.0
    min_points: int = 100


@dataclass(frozen=True)
class TrimmedFitResult:
    """Outcome of :func:`trimmed_fit`.

    Attributes
    ----------
    vertices : (n, 3) float
        Fitted model.
    offset_mm : float
        Scanner offset along the normal returned by the last step.
    matches : Matches
        The last matching (the one the last step solved on).
    residual_history_mm : tuple of float
        Median residual of every matching.
    iterations : int
        Matchings run.
    last_move_mm : float
        Largest vertex move of the last step.
    """

    vertices: np.ndarray
    offset_mm: float
    matches: Matches
    residual_history_mm: tuple[float, ...]
    iterations: int
    last_move_mm: float


#: A model's solve: ``step(matches, model, offset) -> (new model, new offset)``.
Step = Callable[[Matches, np.ndarray, float], tuple[np.ndarray, float]]


def _annealed(cfg: TrimmedFitConfig, stage: int) -> bool:
    """Whether the trimming of annealing ``stage`` is at its floor."""
    return cfg.max_distance_mm * _ANNEAL**stage <= cfg.min_trim_mm


def trimmed_fit(
    model_V: np.ndarray,
    F: np.ndarray,
    points: np.ndarray,
    step: Step,
    *,
    config: TrimmedFitConfig,
    stage: Callable[[int], int] = int,
    offset_mm: float = 0.0,
    start_faces: np.ndarray | None = None,
    heights: np.ndarray | None = None,
) -> TrimmedFitResult:
    """Fit a model to scan points: matches, trimming, the model's ``step``, until converged.

    Parameters
    ----------
    model_V : (n, 3) float
        Starting model (vertices of the mesh ``F``), same frame as ``points``.
    F : (m, 3) int
    points : (k, 3) float
        Scan points (outliers are trimmed).
    step : callable
        ``step(matches, model, offset) -> (model, offset)``: the model's least-squares
        solve on the matches; ``model`` (n, 3) is the current model.
    config : TrimmedFitConfig
    stage : callable
        Annealing stage of iteration ``i`` (default ``i``); e.g. ``lambda i: i + 8`` for a
        start already close, ``lambda i: 2 if i == 0 else 8`` for a wide first trimming
        and the final one after.
    offset_mm : float
        Starting scanner offset.
    start_faces : (k,) int, optional
        Closest faces of ``points`` on ``model_V`` (from a query made anyway): the first
        matching re-projects onto them instead of searching the mesh.
    heights : (m, 3) float, optional
        Curved-facet height coefficients of the nominal
        (:func:`~blade_cam.geometry.curved_facets.phong_height_coefficients`): the
        trimming and ``Matches.height`` refer to the curved surface the facets approximate.

    Returns
    -------
    TrimmedFitResult
    """
    cfg = config
    if cfg.iterations < 1:
        raise BladeCamInputError(f"config: expected iterations >= 1, got {cfg.iterations}")
    X = np.asarray(model_V, dtype=np.float64)
    P = np.asarray(points, dtype=np.float64)
    face, moved = None, np.inf
    if start_faces is not None:
        if np.shape(start_faces) != (len(P),):
            raise BladeCamInputError(
                f"start_faces: expected ({len(P)},) faces of the points on the model, got "
                f"{np.shape(start_faces)}"
            )
        face, moved = np.asarray(start_faces, dtype=np.int64), 0.0
    offset = float(offset_mm)
    history: list[float] = []
    matches = None
    for it in range(cfg.iterations):
        face, bary, nrm, used, residual = trimmed_matches(
            X,
            F,
            P,
            face,
            iteration=stage(it),
            max_distance_mm=cfg.max_distance_mm,
            trim_sigma=cfg.trim_sigma,
            min_trim_mm=cfg.min_trim_mm,
            offset=offset,
            min_points=cfg.min_points,
            same_faces=moved <= cfg.same_faces_mm,
            heights=heights,
        )
        h = np.zeros(len(P)) if heights is None else curved_height(heights, face, bary)
        matches = Matches(face, bary, nrm, used, residual, h)
        history.append(residual)
        X_new, offset = step(matches, X, offset)
        moved = float(np.sqrt(np.max(np.einsum("nd,nd->n", X_new - X, X_new - X))))
        X = X_new
        if _annealed(cfg, stage(it + 1)) and moved <= cfg.converged_mm:
            break
    return TrimmedFitResult(
        vertices=X,
        offset_mm=float(offset),
        matches=matches,
        residual_history_mm=tuple(history),
        iterations=len(history),
        last_move_mm=moved,
    )
