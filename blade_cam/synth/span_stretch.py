"""The span-wise stretch of a truth deformation, and the truth without it (for scoring).

A blade stretches along its span in service (creep; the elastic stretch under the centrifugal
load of the FEM kinds, :mod:`blade_cam.synth.fem`). No scan point sees it: the flanks' and the
edges' normals are across the span, and the tip cap, the one surface whose normal is along it,
is under the weld of a tip repair (``benchmarks/results_fem_tip.md``: 0.014 mm at the small
case's tip, 30 % of the FEM kind's rebuilt-tip error). Issue 9 leaves it out of the accuracy
figures; this module is how.

The stretch is the span displacement of each section's centroid: ``a(s)``, fitted by least
squares to the span component of the truth's displacement over the airfoil's surface (weights:
the vertices' areas, so the turns of a section about its chord and thickness axes, whose mean
over the section is zero about its centroid, drop out), as a polynomial in the span that
vanishes at the root. The tilts and every displacement across the span stay in the truth. A
truth without span motion (the untwist/bend/camber family, the kinds that move the sections
in their own planes) has ``a = 0`` exactly (span motion below ``SYNTH.stretch_zero_mm`` is the
rounding of a frame change).
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import legendre

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.laplacian import mass_matrix
from blade_cam.io.validation import as_mesh
from blade_cam.tolerances import SYNTH


def span_stretch(
    nominal_vertices: np.ndarray,
    faces: np.ndarray,
    truth_vertices: np.ndarray,
    *,
    span_mm: float,
    degree: int = SYNTH.stretch_degree,
) -> np.ndarray:
    """Span-wise stretch ``a(s)`` of the truth at each vertex (blade frame: z is the span).

    Parameters
    ----------
    nominal_vertices : (n, 3) float
        Nominal, blade frame (platform top at z = 0, z along the span).
    faces : (m, 3) int
    truth_vertices : (n, 3) float
        The deformed truth, same frame and topology.
    span_mm : float
        Platform top to tip.
    degree : int
        Degree of the polynomial ``a(s) = s P(s)`` (``P`` of degree ``degree - 1``).

    Returns
    -------
    (n,) float
        ``a`` at each vertex's nominal height; 0 at and below the platform top (z <= 0).
    """
    V, F = as_mesh(nominal_vertices, faces, name="nominal")
    X = np.asarray(truth_vertices, dtype=np.float64)
    if X.shape != V.shape:
        raise BladeCamInputError(f"truth_vertices: expected shape {V.shape}, got {X.shape}")
    if not (np.isfinite(span_mm) and span_mm > 0):
        raise BladeCamInputError(f"span_mm: expected a positive span, got {span_mm}")
    if degree < 1:
        raise BladeCamInputError(f"degree: expected >= 1, got {degree}")
    u_s = X[:, 2] - V[:, 2]
    s = V[:, 2] / span_mm
    above = s > 0.0
    out = np.zeros(len(V))
    if not np.any(np.abs(u_s[above]) > SYNTH.stretch_zero_mm):  # none: nothing, exactly
        return out
    w = np.sqrt(mass_matrix(V, F, kind="barycentric").diagonal()[above])

    def design(x):  # s P(s), P in Legendre polynomials on [0, 1]
        return x[:, None] * legendre.legvander(2.0 * x - 1.0, degree - 1)

    A = design(s[above])
    coef, *_ = np.linalg.lstsq(A * w[:, None], u_s[above] * w, rcond=None)
    out[above] = design(s[above]) @ coef
    return out


def without_span_stretch(
    nominal_vertices: np.ndarray,
    faces: np.ndarray,
    truth_vertices: np.ndarray,
    *,
    span_mm: float,
    degree: int = SYNTH.stretch_degree,
) -> np.ndarray:
    """The truth with its span-wise stretch taken out (blade frame; see :func:`span_stretch`).

    Returns
    -------
    (n, 3) float
        ``truth - a(s) e_z``; the same array values (a copy) when the truth has no span motion.
    """
    a = span_stretch(nominal_vertices, faces, truth_vertices, span_mm=span_mm, degree=degree)
    out = np.array(truth_vertices, dtype=np.float64, copy=True)
    out[:, 2] -= a
    return out
