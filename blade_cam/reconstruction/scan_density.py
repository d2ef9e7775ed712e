"""Is a scan dense enough for the fit? Checked before any work, from the nominal's size.

The reconstruction reads the scanner's noise from local plane fits to each point's ``k``
nearest neighbours (:func:`blade_cam.reconstruction.deposit.local_noise_mm`) and sets the
deposit threshold (``max(0.1 mm, 5 × noise)``) and the final residual check from it. On a
sparse scan those neighbours span a patch wide enough to bend with the blade or to reach
across its thickness to the other flank: the estimate then reads the blade's geometry, not
the noise (0.86 mm on a 1,500-point scan of a blade scanned with 0.02 mm noise), no
deposit point passes the threshold and the fit slides onto the weld.

:func:`scan_density` measures that geometric bias directly: the same estimator on a
noise-free sample of the nominal's airfoil (its faces off the platform) with as many points
as the scan holds. A scan is too sparse when the bias both exceeds
``SCAN_DENSITY.bias_floor_mm`` (below it the deposit threshold keeps its floor) and is more
than ``SCAN_DENSITY.bias_fraction`` of the noise the scan itself reads (then the reading is
mostly geometry). Every scan point is assumed to lie on the airfoil, the most favourable
case (platform, fixture or clutter points only lower the real density), so a scan is never
refused for points it does not have. The points needed are the fewest for which the bias
falls below the floor, found on the same noise-free samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.mesh_ops import face_areas, sample_surface
from blade_cam.geometry.seams import weld_seams
from blade_cam.io.validation import as_mesh, as_points
from blade_cam.reconstruction.deposit import local_noise_mm
from blade_cam.reconstruction.trust import orient_nominal
from blade_cam.regions import Region
from blade_cam.segmentation import segment_nominal
from blade_cam.tolerances import SCAN_DENSITY

__all__ = ["ScanDensity", "airfoil_faces", "check_scan_density", "scan_density"]


@dataclass(frozen=True)
class ScanDensity:
    """How densely a scan samples the nominal's airfoil, and what the fit needs.

    Attributes
    ----------
    points : int
        Scan points (all assumed on the airfoil).
    airfoil_area_mm2 : float
        Area of the nominal's faces off the platform.
    noise_read_mm : float
        The noise the estimator reads on the scan.
    bias_mm : float
        The noise the estimator reads on a noise-free sample of the airfoil with ``points``
        points: its geometric bias at this density.
    needed_points : int
        Fewest points for which the bias is at most ``SCAN_DENSITY.bias_floor_mm`` (equal
        to ``points`` when the scan is dense enough).
    sufficient : bool
        Whether the noise reading is trustworthy at this density.
    judged : bool
        False when the nominal could not be segmented (the fit refuses it, by name, when
        the work starts): nothing was measured and ``sufficient`` is True.
    """

    points: int
    airfoil_area_mm2: float
    noise_read_mm: float
    bias_mm: float
    needed_points: int
    sufficient: bool
    judged: bool = True

    @property
    def density_per_mm2(self) -> float:
        """Scan points per mm² of airfoil."""
        return self.points / self.airfoil_area_mm2


def scan_density(V, F, points, *, seed: int = 0, airfoil=None) -> ScanDensity:
    """Measure whether ``points`` sample the nominal ``(V, F)`` densely enough.

    Parameters
    ----------
    V : (n, 3) float
        Nominal vertices (mm), any pose.
    F : (m, 3) int
        Nominal triangles.
    points : (k, 3) float
        Scan points (mm), any pose.
    seed : int
        Seed of the noise-free samples and of the estimator's subsets.
    airfoil : tuple, optional
        :func:`airfoil_faces` of the nominal when the caller has it (computed otherwise).

    Returns
    -------
    ScanDensity
    """
    V, F = as_mesh(V, F, name="nominal")
    P = as_points(points, name="scan")
    Vw, airfoil, judged = airfoil_faces(V, F) if airfoil is None else airfoil
    area = float(face_areas(Vw, airfoil).sum())
    n = len(P)
    if not judged:
        return ScanDensity(n, area, 0.0, 0.0, n, True, judged=False)
    sample = _Sampler(Vw, airfoil, seed)
    read = local_noise_mm(P, seed=seed)
    cap = min(n, SCAN_DENSITY.probe_points)
    bias = sample.bias(cap)  # the bias falls with the density: a dense probe decides
    if bias > SCAN_DENSITY.bias_floor_mm and cap < n:
        bias = sample.bias(n)
    ok = bias <= SCAN_DENSITY.bias_floor_mm or bias <= SCAN_DENSITY.bias_fraction * read
    need = n if bias <= SCAN_DENSITY.bias_floor_mm else _needed(sample, n)
    return ScanDensity(n, area, read, bias, need, bool(ok))


def check_scan_density(
    V, F, points, *, name: str = "scan", seed: int = 0, airfoil=None
) -> ScanDensity:
    """:func:`scan_density`, raising when the scan is too sparse for the fit.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
    points : (k, 3) float
    name : str
        The scan's file name, for the message.
    seed : int
    airfoil : tuple, optional
        :func:`airfoil_faces` of the nominal when the
        caller has it (computed otherwise).

    Returns
    -------
    ScanDensity

    Raises
    ------
    BladeCamInputError
        One line naming the scan, the density found and the density needed.
    """
    d = scan_density(V, F, points, seed=seed, airfoil=airfoil)
    if not d.sufficient:
        raise BladeCamInputError(
            f"{name}: too sparse for the fit: {d.points} points, {d.density_per_mm2:.2f} per "
            f"mm² of the nominal's {d.airfoil_area_mm2:.0f} mm² airfoil, where the noise "
            f"estimate reads {d.noise_read_mm:.3f} mm and the blade's own curvature and "
            f"thickness {d.bias_mm:.3f} mm; scan at least {d.needed_points} points on the "
            f"blade ({d.needed_points / d.airfoil_area_mm2:.2f} per mm²)"
        )
    return d


class _Sampler:
    """Noise-free samples of the airfoil faces and the estimator's reading on them."""

    def __init__(self, V: np.ndarray, F: np.ndarray, seed: int) -> None:
        self.V, self.F, self.seed = V, F, seed

    def bias(self, n: int) -> float:
        P = sample_surface(self.V, self.F, n, seed=self.seed)
        return local_noise_mm(P, seed=self.seed)


def _needed(sample: _Sampler, n: int) -> int:
    """Fewest points (to ``SCAN_DENSITY.need_resolution``) whose bias is below the floor."""
    lo, hi = n, 2 * n
    while sample.bias(hi) > SCAN_DENSITY.bias_floor_mm:
        lo, hi = hi, 2 * hi
        if hi > SCAN_DENSITY.max_probe_points:
            return hi
    while hi > lo * (1.0 + SCAN_DENSITY.need_resolution):
        mid = int(np.sqrt(lo * hi))
        if sample.bias(mid) > SCAN_DENSITY.bias_floor_mm:
            lo = mid
        else:
            hi = mid
    return int(np.ceil(hi / 100.0) * 100)


def airfoil_faces(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """The nominal's distinct faces off the platform, and whether they were found.

    Seams and repeated triangles merged, winding repaired, as the fit does
    (:func:`weld_seams`, :func:`orient_nominal`); a nominal they or the segmentation refuse
    (False: not judged here) is refused by the fit, by name, when the work starts.
    """
    seams = weld_seams(V, F)
    V, F = seams.vertices, seams.faces
    try:
        F = orient_nominal(V, F)[0]
        labels = segment_nominal(V, F).face_labels
    except BladeCamInputError:
        return V, F, False
    keep = labels != int(Region.PLATFORM)
    return V, (F[keep] if keep.any() else F), True
