"""The reconstruction with the scan checks around it: one sequence for every entry point.

``blade-cam reconstruct``, ``batch --reconstruct-only`` and :func:`blade_cam.cam.repair.run_repair`
refuse, before the fit, a scan too sparse for it
(:func:`~blade_cam.reconstruction.scan_density.check_scan_density`) or holding a second blade
apart from the first (:func:`~blade_cam.reconstruction.scan_blades.check_one_blade`), and after
it one of the nominal's mirror image
(:func:`~blade_cam.reconstruction.scan_handedness.check_handedness`) or holding a blisk
neighbour joined at the hub (:func:`~blade_cam.reconstruction.scan_blades.check_no_other_blade`),
or one that leaves the blade free to slide along its span (:func:`check_span_position`: an
airfoil-only scan of a nominal with a platform slid the model 0.91 mm up the span and
``repair`` machined the weld to it) unless ``allow_loose_span``.
:func:`reconstruct` itself runs none of them (they cost ~0.36 s CPU of its 8 s budget, and the
handedness check ~0.35 s more).
"""

from __future__ import annotations

from blade_cam.errors import BladeCamInputError
from blade_cam.io.validation import as_mesh
from blade_cam.reconstruction.pipeline import Reconstruction, reconstruct
from blade_cam.reconstruction.scan_blades import check_no_other_blade, check_one_blade
from blade_cam.reconstruction.scan_density import airfoil_faces, check_scan_density
from blade_cam.reconstruction.scan_handedness import check_handedness
from blade_cam.tolerances import RECONSTRUCTION_TRUST

__all__ = ["check_span_position", "checked_reconstruct"]


def checked_reconstruct(
    nominal,
    points,
    config=None,
    *,
    name: str = "scan",
    seed: int = 0,
    progress=None,
    allow_loose_span: bool = False,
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
    allow_loose_span : bool
        Return (with the report's warning) a model whose position along the span the scan
        does not fix, instead of refusing it (:func:`check_span_position`).

    Returns
    -------
    Reconstruction

    Raises
    ------
    BladeCamInputError
        One line naming the scan: too sparse, of the nominal's mirror image, more than
        one blade, or not fixing the span position.
    """
    V, F = as_mesh(*nominal, name="nominal")
    airfoil = airfoil_faces(V, F)  # weld, orient, segment: once for the three checks
    check_scan_density(V, F, points, name=name, seed=seed, airfoil=airfoil)
    check_one_blade(V, F, points, name=name, seed=seed, airfoil=airfoil)
    rec = reconstruct((V, F), points, config, progress=progress)
    check_handedness(V, F, points, rec.nominal_to_scan, name=name, seed=seed)
    check_no_other_blade(V, F, rec.vertices, points, name=name, seed=seed, airfoil=airfoil)
    if not allow_loose_span:
        check_span_position(rec.report, name=name)
    return rec


def check_span_position(report: dict, *, name: str = "scan") -> None:
    """Refuse a model whose position along the span the scan leaves free.

    Parameters
    ----------
    report : dict
        :attr:`Reconstruction.report` (its ``trust`` entry: ``span_position_loose``,
        ``root_coverage``, ``root_constraint``).
    name : str
        The scan's file name, for the message.

    Raises
    ------
    BladeCamInputError
        One line naming the scan, what it fixes and what to do.
    """
    trust = report.get("trust", {})
    if not trust.get("span_position_loose", False):
        return
    raise BladeCamInputError(
        f"{name}: the scan does not fix the blade's position along the span: it covers "
        f"{100 * trust['root_coverage']:.0f}% of the root/platform region and holds the slide "
        f"along the span to {100 * trust['root_constraint']:.0f}% of what a complete scan "
        f"does (expected >= {100 * RECONSTRUCTION_TRUST.min_root_constraint:.0f}%), so the "
        "model, the weld's target with it, may sit off along the span; scan the platform top "
        "or root with the airfoil"
    )
