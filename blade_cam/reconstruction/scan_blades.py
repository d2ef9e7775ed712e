"""Does the scan hold one blade? Checked before any work, against the nominal's shape.

A scan of a blisk, or of a blade in a fixture beside its neighbours, holds several blades.
The coarse alignment splits a scan into pieces that lie apart
(:func:`blade_cam.registration.coarse.separate_pieces`) and keeps the pose that brings the
most points onto the nominal, so it picked the neighbour — a whole blade without the weld,
which fits the nominal best — and the reconstruction described the wrong blade: 60.9 mm
off, exit 0, on the tiny case with one neighbour 25° round a hub 80 mm below.

:func:`scan_blade_pieces` counts the pieces shaped like the nominal: each of the piece's
three robust principal extents (the 2nd–98th percentile range of its points along its
principal axes) within ``SCAN_BLADES.extent_ratio`` of the nominal's, or of its airfoil's
(for an airfoil-only scan), measured the same way on area-weighted samples of their
surfaces. A fixture, a clamp plane or a cluster of stray points differs in at least one
extent (a plane has no thickness, a bolt no length); a neighbouring blade does not.
"""

from __future__ import annotations

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.mesh_ops import sample_surface
from blade_cam.io.validation import as_mesh, as_points
from blade_cam.reconstruction.scan_density import airfoil_faces
from blade_cam.registration.coarse import separate_pieces
from blade_cam.tolerances import SCAN_BLADES

__all__ = ["check_one_blade", "robust_extents", "scan_blade_pieces"]


def robust_extents(points: np.ndarray) -> np.ndarray:
    """Sorted 2nd–98th percentile ranges of ``points`` along their principal axes.

    Parameters
    ----------
    points : (k, 3) float

    Returns
    -------
    (3,) float
        Largest first (mm).
    """
    X = np.asarray(points, dtype=np.float64)
    X = X - X.mean(axis=0)
    _, _, vt = np.linalg.svd(X[:: max(1, len(X) // 20000)], full_matrices=False)
    lo, hi = SCAN_BLADES.percentiles
    Y = X @ vt.T
    ext = np.percentile(Y, hi, axis=0) - np.percentile(Y, lo, axis=0)
    return np.sort(ext)[::-1]


def scan_blade_pieces(V, F, points, *, seed: int = 0) -> list[np.ndarray]:
    """The scan's separate pieces shaped like the nominal blade (largest first).

    Parameters
    ----------
    V : (n, 3) float
        Nominal vertices (mm).
    F : (m, 3) int
        Nominal triangles.
    points : (k, 3) float
        Scan points (mm), any pose.
    seed : int

    Returns
    -------
    list of (j,) int64 ndarray
        Point indices of each blade-shaped piece; empty when the scan is one piece.
    """
    V, F = as_mesh(V, F, name="nominal")
    P = as_points(points, name="scan")
    pieces = separate_pieces(P, seed=seed)
    if len(pieces) < 2:
        return []
    n = SCAN_BLADES.sample_points
    Va, Fa, _ = airfoil_faces(V, F)
    shapes = [robust_extents(sample_surface(V, F, n, seed=seed))]  # the whole nominal ...
    shapes.append(robust_extents(sample_surface(Va, Fa, n, seed=seed)))  # ... its airfoil
    return [idx for idx in pieces if _like_any(robust_extents(P[idx]), shapes)]


def _like_any(extents: np.ndarray, shapes: list[np.ndarray]) -> bool:
    r = SCAN_BLADES.extent_ratio
    for ref in shapes:
        ratio = extents / np.maximum(ref, 1e-9)
        if np.all((ratio >= 1.0 / r) & (ratio <= r)):
            return True
    return False


def check_one_blade(V, F, points, *, name: str = "scan", seed: int = 0) -> None:
    """Raise when the scan holds more than one piece shaped like the nominal blade.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
    points : (k, 3) float
    name : str
        The scan's file name, for the message.
    seed : int

    Raises
    ------
    BladeCamInputError
        One line naming the scan, the number of blades and their point counts.
    """
    blades = scan_blade_pieces(V, F, points, seed=seed)
    if len(blades) > 1:
        counts = ", ".join(str(len(b)) for b in blades)
        raise BladeCamInputError(
            f"{name}: {len(blades)} separate pieces shaped like the nominal blade ({counts} "
            f"points): expected one blade per scan; crop the neighbouring blades from the scan"
        )
