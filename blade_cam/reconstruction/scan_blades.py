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

__all__ = [
    "check_no_other_blade",
    "check_one_blade",
    "robust_extents",
    "scan_blade_pieces",
]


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


def scan_blade_pieces(V, F, points, *, seed: int = 0, airfoil=None) -> list[np.ndarray]:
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
    airfoil : tuple, optional
        :func:`~blade_cam.reconstruction.scan_density.airfoil_faces` of the nominal when the
        caller has it (computed otherwise).

    Returns
    -------
    list of (j,) int64 ndarray
        Point indices of each blade-shaped piece (pieces that are shaped like one blade
        together counted as one); empty when the scan is one piece.
    """
    V, F = as_mesh(V, F, name="nominal")
    P = as_points(points, name="scan")
    pieces = separate_pieces(P, seed=seed)
    if len(pieces) < 2:
        return []
    shapes = _blade_shapes(V, F, seed, airfoil)
    blades: list[np.ndarray] = []
    for idx in pieces:
        if not _like_any(robust_extents(P[idx]), shapes):
            continue
        # parts of one blade that a gap split (one flank scanned, the other occluded) fit
        # in one blade's envelope together; two blades side by side do not (their union
        # is a pitch wider, or they lie apart)
        for k, blade in enumerate(blades):
            both = np.concatenate([blade, idx])
            if np.all(robust_extents(P[both]) <= SCAN_BLADES.part_extent_ratio * shapes[0]):
                blades[k] = both
                break
        else:
            blades.append(idx)
    return blades


def check_no_other_blade(
    V_nom, F, V_model, points, *, name: str = "scan", seed: int = 0, airfoil=None
) -> None:
    """Raise when the scan points the fitted model leaves unexplained form another blade.

    A neighbouring blade joined to the scanned one (a blisk's hub, a fixture plate) is no
    separate piece, so :func:`check_one_blade` cannot see it; after the fit the points
    farther than ``SCAN_BLADES.unexplained_fraction`` of the nominal's diagonal from the
    model (a weld bead stands a few mm at most) are tested for the blade's shape.

    Parameters
    ----------
    V_nom : (n, 3) float
        Nominal vertices (its shape).
    F : (m, 3) int
        The nominal's (and the model's) triangles.
    V_model : (n, 3) float
        The fitted model, in the scan frame.
    points : (k, 3) float
        Scan points.
    name : str
    seed : int
    airfoil : tuple, optional
        :func:`~blade_cam.reconstruction.scan_density.airfoil_faces` of the nominal when the
        caller has it (computed otherwise).

    Raises
    ------
    BladeCamInputError
        One line naming the scan and how many of its points form the other blade.
    """
    from blade_cam.geometry.closest_point import MeshQuery

    V_nom, F = as_mesh(V_nom, F, name="nominal")
    P = as_points(points, name="scan")
    diag = float(np.linalg.norm(np.ptp(V_nom, axis=0)))
    rng = np.random.default_rng(seed)
    sub = P[rng.choice(len(P), size=min(len(P), SCAN_BLADES.sample_points), replace=False)]
    d = MeshQuery(V_model, F).closest(sub).distance
    far = sub[d > SCAN_BLADES.unexplained_fraction * diag]
    if len(far) < SCAN_BLADES.unexplained_min_fraction * len(sub):
        return
    pieces = separate_pieces(far, seed=seed) or [np.arange(len(far))]
    shapes = _blade_shapes(V_nom, F, seed, airfoil)
    for idx in pieces:
        if _like_any(robust_extents(far[idx]), shapes):
            share = len(idx) / len(sub)
            raise BladeCamInputError(
                f"{name}: {100 * share:.0f}% of its points lie off the fitted blade and are "
                f"shaped like another blade: expected one blade per scan; crop the "
                f"neighbouring blades from the scan"
            )


def _blade_shapes(V: np.ndarray, F: np.ndarray, seed: int, airfoil=None) -> list[np.ndarray]:
    """Robust extents of the whole nominal and of its airfoil (an airfoil-only scan)."""
    n = SCAN_BLADES.sample_points
    Va, Fa, _ = airfoil_faces(V, F) if airfoil is None else airfoil
    return [
        robust_extents(sample_surface(V, F, n, seed=seed)),
        robust_extents(sample_surface(Va, Fa, n, seed=seed)),
    ]


def _like_any(extents: np.ndarray, shapes: list[np.ndarray]) -> bool:
    r = SCAN_BLADES.extent_ratio
    for ref in shapes:
        ratio = extents / np.maximum(ref, 1e-9)
        if np.all((ratio >= 1.0 / r) & (ratio <= r)):
            return True
    return False


def check_one_blade(V, F, points, *, name: str = "scan", seed: int = 0, airfoil=None) -> None:
    """Raise when the scan holds more than one piece shaped like the nominal blade.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
    points : (k, 3) float
    name : str
        The scan's file name, for the message.
    seed : int
    airfoil : tuple, optional
        :func:`~blade_cam.reconstruction.scan_density.airfoil_faces` of the nominal when the
        caller has it (computed otherwise).

    Raises
    ------
    BladeCamInputError
        One line naming the scan, the number of blades and their point counts.
    """
    blades = scan_blade_pieces(V, F, points, seed=seed, airfoil=airfoil)
    if len(blades) > 1:
        counts = ", ".join(str(len(b)) for b in blades)
        raise BladeCamInputError(
            f"{name}: {len(blades)} separate pieces shaped like the nominal blade ({counts} "
            f"points): expected one blade per scan; crop the neighbouring blades from the scan"
        )
