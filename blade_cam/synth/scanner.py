"""Simulated 3-D optical scan of a (deposited) blade.

Points are sampled area-uniformly over the visible surface (faces hidden by the fixture,
such as the platform underside, are left out), moved along the surface normal by Gaussian
measurement noise, and a small fraction of points on the leading and trailing edges are
thrown 0.5-3 mm off the surface (the outliers optical scanners make at sharp edges).
Coverage defects of real scans can be added: ``holes`` unscanned round patches (glints,
occlusion) and whole regions left out (``missing_regions``: one flank, or the platform/root
when the fixture hides it). Everything is drawn from ``numpy.random.default_rng(seed)``: the
same seed gives the same scan.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.mesh_ops import face_areas, vertex_normals
from blade_cam.regions import REGION_NAMES, Region

#: Noise profiles: (mean, standard deviation) along the normal, mm.
NOISE_PROFILES: dict[str, tuple[float, float]] = {
    "paper": (0.02, 0.02),
    "zero_mean": (0.0, 0.02),
    "none": (0.0, 0.0),
}


@dataclass(frozen=True)
class ScanParams:
    """Scanner model.

    Attributes
    ----------
    n_points : int
        Number of scan points (outliers included).
    noise : str
        Key of :data:`NOISE_PROFILES` (``"paper"``: mean 0.02 mm, std 0.02 mm, Su et al.
        Section 4.1; ``"zero_mean"``; ``"none"``).
    noise_mean_mm, noise_std_mm : float or None
        Override the profile's mean / standard deviation along the normal.
    outlier_fraction : float
        Fraction of all points made outliers, taken on LE/TE faces.
    outlier_min_mm, outlier_max_mm : float
        Range of the outliers' distance from the surface.
    holes : int
        Number of unscanned round patches (centres uniform over the visible area).
    hole_radius_mm : float
        Radius of each hole (faces whose centroid lies within it are not scanned), mm.
    missing_regions : tuple of str
        Region names (:data:`blade_cam.regions.REGION_NAMES`: ``"SF"``, ``"PF"``,
        ``"LE"``, ``"TE"``, ``"tip"``, ``"platform"``) the scan does not cover: faces
        touching a vertex of one of them are not scanned. ``("platform",)``: the root and
        platform are hidden; ``("PF",)``: one flank is missing.
    """

    n_points: int = 200_000
    noise: str = "paper"
    noise_mean_mm: float | None = None
    noise_std_mm: float | None = None
    outlier_fraction: float = 0.01
    outlier_min_mm: float = 0.5
    outlier_max_mm: float = 3.0
    holes: int = 0
    hole_radius_mm: float = 3.0
    missing_regions: tuple = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "missing_regions", tuple(self.missing_regions))
        names = tuple(REGION_NAMES.values())
        for name in self.missing_regions:
            if name not in names:
                raise BladeCamInputError(
                    f"missing_regions: unknown region {name!r} (expected one of {', '.join(names)})"
                )
        if isinstance(self.holes, bool) or not isinstance(self.holes, int) or self.holes < 0:
            raise BladeCamInputError(f"holes: expected a non-negative integer, got {self.holes!r}")
        if not self.hole_radius_mm > 0:
            raise BladeCamInputError(
                f"hole_radius_mm: expected a positive radius, got {self.hole_radius_mm}"
            )
        if self.noise not in NOISE_PROFILES:
            raise BladeCamInputError(
                f"noise: unknown profile {self.noise!r} (expected one of "
                f"{', '.join(sorted(NOISE_PROFILES))})"
            )
        if int(self.n_points) < 1:
            raise BladeCamInputError(f"n_points: expected at least 1, got {self.n_points}")
        if not 0.0 <= self.outlier_fraction < 0.5:
            raise BladeCamInputError(
                f"outlier_fraction: expected a value in [0, 0.5), got {self.outlier_fraction}"
            )
        if not 0.0 <= self.outlier_min_mm <= self.outlier_max_mm:
            raise BladeCamInputError(
                "outlier_min_mm, outlier_max_mm: expected 0 <= min <= max, got "
                f"{self.outlier_min_mm} and {self.outlier_max_mm}"
            )
        if self.noise_std_mm is not None and self.noise_std_mm < 0:
            raise BladeCamInputError(f"noise_std_mm: expected >= 0, got {self.noise_std_mm}")

    @property
    def mean_mm(self) -> float:
        """Noise mean along the normal, mm."""
        return float(
            NOISE_PROFILES[self.noise][0] if self.noise_mean_mm is None else self.noise_mean_mm
        )

    @property
    def std_mm(self) -> float:
        """Noise standard deviation along the normal, mm."""
        return float(
            NOISE_PROFILES[self.noise][1] if self.noise_std_mm is None else self.noise_std_mm
        )

    def to_dict(self) -> dict:
        """Plain-dict form (for case.json), with the effective mean and std."""
        d = asdict(self)
        d["noise_mean_mm"], d["noise_std_mm"] = self.mean_mm, self.std_mm
        d["missing_regions"] = list(self.missing_regions)
        return d


@dataclass(frozen=True)
class ScanResult:
    """A simulated scan with its truth.

    Attributes
    ----------
    points : (k, 3) float ndarray
        Measured points, in the frame of the scanned mesh.
    face : (k,) int ndarray
        Triangle each point was sampled on.
    barycentric : (k, 3) float ndarray
        Barycentric coordinates of the sampled surface point.
    normal : (k, 3) float ndarray
        Unit surface normal at the sampled point (interpolated vertex normals).
    offset_mm : (k,) float ndarray
        Signed displacement along ``normal`` (noise), or the outlier's distance from its
        surface point (outliers fly outwards within 30 degrees of the normal).
    outlier : (k,) bool ndarray
        Points thrown off the surface.
    covered : (m,) bool ndarray or None
        Faces the scan could sample (visible, not in a hole or a missing region).
    """

    points: np.ndarray
    face: np.ndarray
    barycentric: np.ndarray
    normal: np.ndarray
    offset_mm: np.ndarray
    outlier: np.ndarray
    covered: np.ndarray | None = None


def simulate_scan(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    visible: np.ndarray,
    labels: np.ndarray,
    params: ScanParams | None = None,
    rng: np.random.Generator,
) -> ScanResult:
    """Sample a noisy scan of the visible faces of a mesh.

    Parameters
    ----------
    vertices : (n, 3) float
        Surface to scan (mm).
    faces : (m, 3) int
        Outward-oriented triangles.
    visible : (m,) bool
        Faces the scanner sees.
    labels : (n,) int
        Per-vertex :class:`blade_cam.regions.Region`; outliers go on faces touching an LE
        or TE vertex.
    params : ScanParams, optional
    rng : numpy.random.Generator

    Returns
    -------
    ScanResult
    """
    p = params or ScanParams()
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    visible = np.asarray(visible, dtype=bool)
    if visible.shape != (len(f),):
        raise BladeCamInputError(f"visible: expected shape ({len(f)},), got {visible.shape}")
    if np.shape(labels) != (len(v),):
        raise BladeCamInputError(f"labels: expected shape ({len(v)},), got {np.shape(labels)}")
    visible = visible & _covered(v, f, labels, p, rng, visible)
    area = np.where(visible, face_areas(v, f), 0.0)
    if not area.sum() > 0:
        raise BladeCamInputError("visible: no visible face with a positive area")
    k = int(p.n_points)
    face = rng.choice(len(f), size=k, p=area / area.sum())
    r1, r2 = rng.random(k), rng.random(k)
    s = np.sqrt(r1)
    bary = np.column_stack([1.0 - s, s * (1.0 - r2), s * r2])
    tri = v[f[face]]
    surface = np.einsum("kj,kjd->kd", bary, tri)
    vn = vertex_normals(v, f)
    normal = np.einsum("kj,kjd->kd", bary, vn[f[face]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    offset = rng.normal(p.mean_mm, p.std_mm, size=k) if p.std_mm > 0 else np.full(k, p.mean_mm)

    outlier = np.zeros(k, dtype=bool)
    n_out = int(round(p.outlier_fraction * k))
    if n_out:
        lab = np.asarray(labels)[f[face]]
        edge = np.any(
            (lab == int(Region.LEADING_EDGE)) | (lab == int(Region.TRAILING_EDGE)), axis=1
        )
        candidates = np.flatnonzero(edge)
        if len(candidates) < n_out:
            candidates = np.arange(k)
        chosen = rng.choice(candidates, size=n_out, replace=False)
        outlier[chosen] = True
        offset[chosen] = rng.uniform(p.outlier_min_mm, p.outlier_max_mm, size=n_out)
    points = surface + offset[:, None] * normal
    if n_out:
        # outliers fly off outwards, up to 30 degrees from the normal (spikes, ghost points)
        jitter = rng.normal(size=(n_out, 3))
        jitter -= np.sum(jitter * normal[chosen], axis=1, keepdims=True) * normal[chosen]
        jitter *= (
            np.tan(np.radians(30.0))
            * rng.random(n_out)
            / np.maximum(np.linalg.norm(jitter, axis=1), 1e-12)
        )[:, None]
        direction = normal[chosen] + jitter
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        points[chosen] = surface[chosen] + offset[chosen, None] * direction
    return ScanResult(
        points=points,
        face=face,
        barycentric=bary,
        normal=normal,
        offset_mm=offset,
        outlier=outlier,
        covered=visible,
    )


def _covered(
    v: np.ndarray,
    f: np.ndarray,
    labels: np.ndarray,
    p: ScanParams,
    rng: np.random.Generator,
    visible: np.ndarray,
) -> np.ndarray:
    """(m,) bool: faces the scan covers (not in a missing region, not in a hole)."""
    covered = np.ones(len(f), dtype=bool)
    if p.missing_regions:
        by_name = {name: int(r) for r, name in REGION_NAMES.items()}
        codes = [by_name[name] for name in p.missing_regions]
        covered &= ~np.any(np.isin(np.asarray(labels)[f], codes), axis=1)
    if p.holes:
        from scipy.spatial import cKDTree

        centroid = v[f].mean(axis=1)
        area = np.where(visible & covered, face_areas(v, f), 0.0)
        if area.sum() > 0:
            centres = centroid[rng.choice(len(f), size=p.holes, p=area / area.sum())]
            near = cKDTree(centres).query(centroid, distance_upper_bound=p.hole_radius_mm)[0]
            covered &= ~np.isfinite(near)
    return covered
