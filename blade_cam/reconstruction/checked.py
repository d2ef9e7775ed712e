"""The reconstruction with the scan checks around it: one sequence for every entry point.

``blade-cam reconstruct``, ``batch --reconstruct-only`` and :func:`blade_cam.cam.repair.run_repair`
refuse, before the fit, a scan too sparse for it
(:func:`~blade_cam.reconstruction.scan_density.check_scan_density`) or holding a second blade
apart from the first (:func:`~blade_cam.reconstruction.scan_blades.check_one_blade`), and after
it one of the nominal's mirror image
(:func:`~blade_cam.reconstruction.scan_handedness.check_handedness`) or holding a blisk
neighbour joined at the hub (:func:`~blade_cam.reconstruction.scan_blades.check_no_other_blade`).
:func:`reconstruct` itself runs none of them (they cost ~0.36 s CPU of its 8 s budget, and the
handedness check ~0.35 s more).
"""

from __future__ import annotations

from blade_cam.reconstruction.pipeline import Reconstruction, reconstruct
from blade_cam.reconstruction.scan_blades import check_no_other_blade, check_one_blade
from blade_cam.reconstruction.scan_density import check_scan_density
from blade_cam.reconstruction.scan_handedness import check_handedness

__all__ = ["checked_reconstruct"]


def checked_reconstruct(
    nominal, points, config=None, *, name: str = "scan", seed: int = 0, progress=None
) -> Reconstruction:
    """:func:`~blade_cam.reconstruction.pipeline.reconstruct` between the scan checks.

    Parameters
    ----------
    nominal : tuple of (n, 3) float and (m, 3) int
        Nominal vertices and triangles.
    points : (k, 3) float
        Scan points.
    config : ReconstructionConfig, optional
    name : str
        The scan's file name, for the messages.
    seed : int
        Seed of the checks' samples.
    progress : callable, optional
        Passed to :func:`reconstruct`.

    Returns
    -------
    Reconstruction

    Raises
    ------
    BladeCamInputError
        One line naming the scan: too sparse, of the nominal's mirror image, or more than
        one blade.
    """
    V, F = nominal
    check_scan_density(V, F, points, name=name, seed=seed)
    check_one_blade(V, F, points, name=name, seed=seed)
    rec = reconstruct((V, F), points, config, progress=progress)
    check_handedness(V, F, points, rec.nominal_to_scan, name=name, seed=seed)
    check_no_other_blade(V, F, rec.vertices, points, name=name, seed=seed)
    return rec
