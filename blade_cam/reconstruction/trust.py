"""Input-trust checks of the reconstruction: inputs that would give a fit nobody should use.

Two failures gave a wrong blade with exit 0 and no warning (issue 13):

- a nominal whose triangles are not consistently wound (half the faces reversed gave a
  0.78 mm vertex error against 0.05 mm for the same mesh oriented): the curvature signs that
  segment it and the normals of every fit are then wrong. :func:`orient_nominal` repairs the
  winding (libigl's ``bfs_orient`` per orientable patch, then ``orient_outward``) for the
  fit, or refuses a mesh that cannot be oriented; the reconstruction still returns the
  nominal's faces as given (``report["trust"]["reoriented_faces"]`` says how many were
  wound against their neighbours). Callers that need normals of such a nominal (toolpath
  programming) call :func:`orient_nominal` themselves.
- a scan that does not cover the root/platform region: the rigid alignment is seeded at the
  root, and without it nothing fixes where the blade sits along its span (0.65 mm max error,
  the whole blade shifted, while the residual check passed). :func:`root_coverage` measures
  how much of the root region the scan sees; the pipeline then warns (report and stderr)
  and caps the confidence at that coverage.
- a scan without one flank: the fit follows the nominal there with nothing to hold it (tiny
  case: 1.04 mm max error without the pressure flank, 8.9 mm without the suction flank,
  both exit 0). :func:`region_coverage` measures, after the fit, the share of each flank and
  edge that scan points hold; a flank under ``min_flank_coverage`` is refused
  (:class:`~blade_cam.errors.RegistrationError` naming it), a region under
  ``min_region_coverage`` warns and caps the confidence of its unscanned vertices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import (
    face_areas,
    is_consistently_oriented,
    mesh_components,
    signed_volume,
    vertex_normals,
)
from blade_cam.regions import REGION_NAMES, Region
from blade_cam.tolerances import RECONSTRUCTION_TRUST

__all__ = [
    "RegionCoverage",
    "RootCoverage",
    "orient_nominal",
    "region_coverage",
    "root_coverage",
]


def orient_nominal(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, dict]:
    """Consistently wound, outward faces of the nominal (a copy), or raise.

    A mesh already consistently oriented keeps its winding (the common case) unless a shell
    of it encloses a negative volume (every face wound backwards): that shell is turned
    round. Otherwise each orientable patch is oriented by breadth-first search and turned
    to face away from its centroid.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
        Nominal mesh (validated).

    Returns
    -------
    faces : (m, 3) int64
        Same triangles (same rows, same vertex sets), windings repaired.
    details : dict
        ``reoriented_faces``: how many rows were reversed.

    Raises
    ------
    BladeCamInputError
        Vertices that belong to no face, or a mesh that cannot be oriented consistently
        (non-manifold or non-orientable edges).
    """
    used = np.zeros(len(V), dtype=bool)
    used[np.asarray(F).ravel()] = True
    if not used.all():  # they would pass for a "scale mismatch" in the coarse alignment
        first = int(np.flatnonzero(~used)[0])
        raise BladeCamInputError(
            f"nominal: {int((~used).sum())} of {len(V)} vertices belong to no face (first: "
            f"vertex {first}); remove unreferenced vertices before reconstructing"
        )
    F64 = np.ascontiguousarray(F, dtype=np.int64)
    FF = F64
    if not is_consistently_oriented(F):
        import igl

        FF, component = igl.bfs_orient(F64)
        FF, _ = igl.orient_outward(
            np.ascontiguousarray(V, dtype=np.float64), FF, component.reshape(-1, 1)
        )
        FF = np.ascontiguousarray(FF, dtype=np.int64)
        if not is_consistently_oriented(FF):
            raise BladeCamInputError(
                "nominal: its triangles cannot be wound consistently (non-manifold or "
                "non-orientable edges); repair the mesh before reconstructing"
            )
    FF = _outward_shells(V, FF)
    flipped = int(np.count_nonzero(np.any(FF != F64, axis=1)))
    return (F if flipped == 0 else FF), {"reoriented_faces": flipped}


def _outward_shells(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Each consistently wound shell turned round when it encloses a negative volume.

    A mesh whose every face is wound backwards (inward normals; some exporters write them)
    is consistent, so the winding repair leaves it alone, and the fit then reads the weld as
    inside the blade: the deposit mask found nothing and the scanner offset came out with the
    wrong sign (tiny case: 0 points excluded, offset -0.019 mm, 0.045 mm vertex error). The
    volume is taken about the shell's own centroid (the same for a closed shell, the sensible
    reference for a shell left open at a root).
    """
    shell = mesh_components(F, len(V))[F[:, 0]]
    out = F
    for c in np.unique(shell):
        rows = shell == c
        Fs = F[rows]
        centre = V[np.unique(Fs)].mean(axis=0)
        if signed_volume(V - centre, Fs) < 0.0:
            if out is F:
                out = F.copy()
            out[rows] = Fs[:, ::-1]
    return out


@dataclass(frozen=True)
class RootCoverage:
    """How much of the nominal's root region the (aligned) scan covers, and what it fixes.

    Attributes
    ----------
    fraction : float
        Covered fraction of the root-region vertices, in [0, 1].
    constraint : float
        In [0, 1]: how well the covered root region still fixes the blade's position in its
        weakest direction, relative to a complete root region. The smallest generalised
        eigenvalue of ``sum n nᵀ`` over the covered vertices against the same sum over all
        of them (the point-to-plane normal matrix of the translation; cf. Gelfand et al.
        2003, geometrically stable sampling for ICP): 1 complete, 0 free to slide.
    weak_direction : (3,) float
        Unit direction (nominal frame) of that weakest constraint.
    n_vertices : int
        Root-region vertices considered.
    radius_mm : float
        A vertex is covered when a scan point lies within this distance.
    warning : str or None
        The message to show when the root region is not trusted.
    """

    fraction: float
    constraint: float
    weak_direction: np.ndarray
    n_vertices: int
    radius_mm: float
    warning: str | None

    def loose_along(self, axis: np.ndarray) -> bool:
        """Whether the scan leaves the blade free to slide along the unit ``axis``.

        True when the weakest constraint is below ``min_root_constraint`` and points
        along ``axis`` (an airfoil-only scan of a nominal with a platform: the airfoil's
        taper alone holds the slide along the span).
        """
        return self.constraint < RECONSTRUCTION_TRUST.min_root_constraint and _along(
            self.weak_direction, axis
        )

    def to_dict(self) -> dict:
        """Report entry."""
        return {
            "root_coverage": self.fraction,
            "root_constraint": self.constraint,
            "root_weak_direction": [float(x) for x in self.weak_direction],
            "root_vertices": self.n_vertices,
            "coverage_radius_mm": self.radius_mm,
        }


def _along(direction: np.ndarray, axis: np.ndarray) -> bool:
    """Whether a unit direction lies within 45 degrees of the unit ``axis`` (either way)."""
    return abs(float(np.asarray(direction) @ np.asarray(axis))) > 0.7


def root_coverage(
    V: np.ndarray,
    F: np.ndarray,
    points: np.ndarray,
    axis: np.ndarray,
    s_root: float,
    span: float,
    *,
    root_fraction: float,
) -> RootCoverage:
    """How much of the nominal's root region has scan points on it, and what that fixes.

    The root region is the band of the span from ``root_margin_fraction`` below the airfoil
    root (the platform top) to ``root_fraction`` above it, restricted to vertices whose
    outward normal does not point away from the tip (the platform's underside and a
    fir-tree root are never scanned). A vertex is covered when a scan point lies within
    ``max(coverage_spacing_factor x scan spacing, coverage_floor_mm)``. On the tiny case a
    complete scan gives coverage 1.0 and constraint 1.0; without the platform 0.4 and
    0.004 (free along the span); without one flank 0.87 and 0.72.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
        Nominal mesh (consistently oriented).
    points : (k, 3) float
        Scan points in the nominal frame (after the rigid alignment).
    axis : (3,) float
        Unit span axis, root to tip.
    s_root, span : float
        Span coordinate of the airfoil root and the airfoil's span length (mm).
    root_fraction : float
        Fraction of the span, from the root, that seeds the rigid alignment.

    Returns
    -------
    RootCoverage
    """
    from scipy.linalg import eigh

    tol = RECONSTRUCTION_TRUST
    axis = np.asarray(axis, dtype=np.float64)
    s = V @ axis
    normals = vertex_normals(V, F)
    region = (
        (s >= s_root - tol.root_margin_fraction * span)
        & (s <= s_root + root_fraction * span)
        & (normals @ axis > -tol.root_normal_cos)
    )
    tree = cKDTree(points)
    probe = points[:: max(1, len(points) // 5000)]
    spacing = float(np.median(tree.query(probe, k=2)[0][:, 1]))
    radius = max(tol.coverage_spacing_factor * spacing, tol.coverage_floor_mm)
    if not region.any():
        return RootCoverage(1.0, 1.0, axis, 0, radius, None)
    d, _ = tree.query(V[region], distance_upper_bound=radius)
    covered = np.isfinite(d)
    fraction = float(np.mean(covered))
    n = normals[region]
    full = n.T @ n
    seen = n[covered].T @ n[covered]
    lam, vec = eigh(seen, full + tol.constraint_ridge * np.trace(full) * np.eye(3))
    constraint = float(np.clip(lam[0], 0.0, 1.0))
    weak = vec[:, 0] / np.linalg.norm(vec[:, 0])
    warning = None
    if fraction < tol.min_root_coverage or constraint < tol.min_root_constraint:
        where = "along the span" if _along(weak, axis) else "across the span"
        warning = (
            f"the scan covers {100 * fraction:.0f}% of the root/platform region (the first "
            f"{100 * root_fraction:.0f}% of the span and the platform top) and fixes the "
            f"blade's position {where} to {100 * constraint:.0f}% of what a complete scan "
            f"does (expected >= {100 * tol.min_root_coverage:.0f}% covered and "
            f">= {100 * tol.min_root_constraint:.0f}% fixed): the deformation is uncertain "
            f"as a whole; confidence capped at {fraction:.2f}. Scan the platform/root region "
            "to trust the result"
        )
    return RootCoverage(fraction, constraint, weak, int(region.sum()), radius, warning)


#: Regions whose scan coverage is checked after the fit, and their names in messages.
_CHECKED_REGIONS = {
    Region.SUCTION: "suction flank",
    Region.PRESSURE: "pressure flank",
    Region.LEADING_EDGE: "leading edge",
    Region.TRAILING_EDGE: "trailing edge",
}
_FLANKS = (Region.SUCTION, Region.PRESSURE)


@dataclass(frozen=True)
class RegionCoverage:
    """How much of each blade region of the fitted model has scan points on it.

    Attributes
    ----------
    fractions : dict of str to float
        Covered fraction of the region's surface area, by region short name
        (:data:`blade_cam.regions.REGION_NAMES`), in [0, 1].
    covered : (n,) bool
        Per vertex of the fitted model: a scan inlier lies near it on its own region.
    inlier_mm : float
        A scan point is an inlier within this distance of the fitted surface.
    radius_mm : float
        A vertex is covered with an inlier's closest point within this distance.
    refusal : str or None
        Why the fit cannot be trusted at all (a flank under ``min_flank_coverage``).
    warning : str or None
        What is only partly covered (a region under ``min_region_coverage``).
    """

    fractions: dict
    covered: np.ndarray
    inlier_mm: float
    radius_mm: float
    refusal: str | None
    warning: str | None

    def to_dict(self) -> dict:
        """Report entry."""
        return {
            "region_coverage": {k: float(v) for k, v in self.fractions.items()},
            "region_inlier_mm": self.inlier_mm,
            "region_radius_mm": self.radius_mm,
        }

    def cap(self, confidence: np.ndarray, labels: np.ndarray) -> np.ndarray:
        """Confidence with uncovered vertices of under-covered regions capped.

        Parameters
        ----------
        confidence : (n,) float
        labels : (n,) int
            Nominal :class:`Region` labels.

        Returns
        -------
        (n,) float
            A copy; an uncovered vertex of a region under ``min_region_coverage`` gets at
            most that region's covered fraction.
        """
        out = np.array(confidence, dtype=np.float64)
        for region in _CHECKED_REGIONS:
            frac = self.fractions.get(REGION_NAMES[region], 1.0)
            if frac < RECONSTRUCTION_TRUST.min_region_coverage:
                hole = (labels == int(region)) & ~self.covered
                out[hole] = np.minimum(out[hole], frac)
        return out


def region_coverage(
    X: np.ndarray, F: np.ndarray, labels: np.ndarray, points: np.ndarray
) -> RegionCoverage:
    """Fraction of each flank and edge of the fitted model that the scan actually holds.

    Every scan point is projected onto the fitted model (:class:`MeshQuery`); those within
    ``max(region_inlier_factor x median distance, coverage_floor_mm)`` are inliers and are
    attributed to the region of their closest face (so points of one flank never count for
    the other flank of a thin blade). A vertex is covered when an inlier of its own region
    projects within ``max(coverage_spacing_factor x scan spacing, coverage_floor_mm)`` of
    it; a region's fraction is the covered share of its vertex areas. Measured (refined
    method, paper preset): complete scans of the tiny and small cases and of tiny Rotor 37
    cover every region 1.00; tiny with the pressure flank missing PF 0.01 (others 1.00);
    with the suction flank missing SF 0.05 (PF 0.90, LE 0.93, TE 0.90); 12 holes of 3 mm
    SF 0.98, PF 0.98, LE 0.90, TE 1.00.

    Parameters
    ----------
    X : (n, 3) float
    F : (m, 3) int
        Fitted model (nominal topology) in the nominal frame.
    labels : (n,) int
        Nominal :class:`Region` labels of the vertices.
    points : (k, 3) float
        Scan points in the same frame.

    Returns
    -------
    RegionCoverage
    """
    tol = RECONSTRUCTION_TRUST
    P = np.asarray(points, dtype=np.float64)
    P = P[:: max(1, len(P) // tol.region_max_points)]
    hit = MeshQuery(X, F).closest(P)
    inlier_mm = max(
        tol.region_inlier_factor * float(np.median(hit.distance)), tol.region_inlier_floor_mm
    )
    keep = hit.distance <= inlier_mm
    foot, face = hit.points[keep], hit.face[keep]
    face_region = labels[F[face, 0]]
    probe = P[:: max(1, len(P) // 5000)]
    spacing = float(np.median(cKDTree(P).query(probe, k=2)[0][:, 1]))
    radius = max(tol.coverage_spacing_factor * spacing, tol.coverage_floor_mm)
    area = np.zeros(len(X))
    np.add.at(area, np.asarray(F).ravel(), np.repeat(face_areas(X, F) / 3.0, 3))
    covered = np.zeros(len(X), dtype=bool)
    fractions = {}
    for region in _CHECKED_REGIONS:
        mask = labels == int(region)
        if not mask.any():
            continue
        mine = foot[face_region == int(region)]
        if len(mine):
            d, _ = cKDTree(mine).query(X[mask], distance_upper_bound=radius)
            covered[mask] = np.isfinite(d)
        fractions[REGION_NAMES[region]] = float(area[mask & covered].sum() / area[mask].sum())
    return RegionCoverage(fractions, covered, inlier_mm, radius, *_coverage_messages(fractions))


def _coverage_messages(fractions: dict) -> tuple[str | None, str | None]:
    """(refusal, warning) for the measured region fractions."""
    tol = RECONSTRUCTION_TRUST
    low = {
        _CHECKED_REGIONS[r]: fractions[REGION_NAMES[r]]
        for r in _FLANKS
        if fractions.get(REGION_NAMES[r], 1.0) < tol.min_flank_coverage
    }
    refusal = None
    if low:
        what = " and ".join(f"{100 * f:.0f}% of the {name}" for name, f in low.items())
        refusal = (
            f"the scan covers only {what} (expected >= {100 * tol.min_flank_coverage:.0f}%): "
            "the fit has nothing to hold that face; scan both flanks"
        )
    partial = {
        name: fractions[REGION_NAMES[r]]
        for r, name in _CHECKED_REGIONS.items()
        if fractions.get(REGION_NAMES[r], 1.0) < tol.min_region_coverage
    }
    warning = None
    if partial and refusal is None:
        what = ", ".join(f"{100 * f:.0f}% of the {name}" for name, f in partial.items())
        warning = (
            f"the scan covers only {what} (expected >= {100 * tol.min_region_coverage:.0f}%): "
            "the unscanned parts follow the nominal shape; their confidence is capped at the "
            "covered fraction"
        )
    return refusal, warning
