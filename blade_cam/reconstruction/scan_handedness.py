"""Is the scan of the nominal's blade or of its mirror image? Checked after the fit.

A left-handed nominal (its CAD mirrored, or the wrong hand of a blade pair chosen) against
the scan of a right-handed blade has the same size and principal extents, so the scale
and blade-shape checks pass and the coarse alignment finds a pose that covers most of the
scan. The fit then bends the wrong blade onto the scan: on the 20 mm blade of the unseen-
input bench the model lay 5 mm off the true blade (vertex error 23 mm), exit 0; on the
60 mm blade only an overlap of 49.4 % against the 50 % limit refused it, by luck.

:func:`check_handedness` takes the fit's rigid pose, reflects the posed scan sample in each
principal plane of the nominal, refines each reflection by :func:`rigid_icp` as it does the
scan itself, and compares their distances to the nominal: a scan of the mirror image
sits many times closer to the nominal once reflected (the 75th percentiles of the distances:
0.044 against 2.76 mm on the tiny case, 0.014 against 0.95 mm at 20 mm, 0.22 against 14.3 mm
at 300 mm, 0.47 against 1.90 mm on a squat blade over a wide platform; a median read the
platform's points, which fit either way). A part
that is its own mirror image fits both ways alike and passes.
"""

from __future__ import annotations

import numpy as np

from blade_cam.errors import BladeCamInputError, RegistrationError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import sample_surface
from blade_cam.geometry.rigid import apply_transform, invert_transform
from blade_cam.io.validation import as_mesh, as_points
from blade_cam.registration.rigid_icp import RigidIcpConfig, rigid_icp
from blade_cam.tolerances import SCAN_HANDEDNESS

__all__ = ["check_handedness", "mirror_fit"]


def mirror_fit(V, F, points, scan_to_nominal, *, seed: int = 0) -> tuple[float, float]:
    """Distance of the scan to the nominal as posed, and reflected.

    Parameters
    ----------
    V : (n, 3) float
        Nominal vertices.
    F : (m, 3) int
        Nominal triangles.
    points : (k, 3) float
        Scan points (scan frame).
    scan_to_nominal : (4, 4) float
        The fit's rigid pose, scan frame -> nominal frame.
    seed : int
        Seed of the scan subsample.

    Returns
    -------
    given_mm : float
        The ``SCAN_HANDEDNESS.quantile`` of the scan sample's closest-point distances to
        the triangles after :func:`rigid_icp` from the pose (mm).
    mirrored_mm : float
        The least such quantile over the sample reflected in each principal plane of the
        nominal through its centroid, each refined the same way (mm).
    """
    V, F = as_mesh(V, F, name="nominal")
    P = as_points(points, name="scan")
    rng = np.random.default_rng(seed)
    k = min(len(P), SCAN_HANDEDNESS.sample_points)
    X = apply_transform(np.asarray(scan_to_nominal, float), P[rng.choice(len(P), k, False)])
    Y = sample_surface(V, F, k, seed=seed)
    centre = Y.mean(axis=0)
    axes = np.linalg.svd(Y - centre, full_matrices=False)[2]
    query = MeshQuery(V, F)
    given = _refined_distance(X, query)
    mirrored = min(
        _refined_distance((X - centre) @ (np.eye(3) - 2.0 * np.outer(a, a)) + centre, query)
        for a in axes
    )
    return given, mirrored


def _refined_distance(X: np.ndarray, query: MeshQuery) -> float:
    """The distance quantile of ``X`` after point-to-plane ICP on the triangles.

    (Point-to-point ICP on surface samples, 4 starts batched, was no cheaper here and slid
    along the flanks: 0.065 instead of 0.044 mm as posed, and missed the mirror image.)
    """
    config = RigidIcpConfig(max_iterations=SCAN_HANDEDNESS.icp_iterations)
    try:
        T = rigid_icp(X, query, config=config).transform
    except RegistrationError:  # too few pairs: this start does not fit at all
        return float("inf")
    d = query.closest(apply_transform(T, X)).distance
    return float(np.quantile(d, SCAN_HANDEDNESS.quantile))


def check_handedness(V, F, points, nominal_to_scan, *, name: str = "scan", seed: int = 0) -> None:
    """Refuse a scan that fits the nominal's mirror image clearly better than the nominal.

    Parameters
    ----------
    V : (n, 3) float
        Nominal vertices.
    F : (m, 3) int
        Nominal triangles.
    points : (k, 3) float
        Scan points (scan frame).
    nominal_to_scan : (4, 4) float
        The fit's rigid pose (``Reconstruction.nominal_to_scan``).
    name : str
        The scan's file name, for the message.
    seed : int

    Raises
    ------
    BladeCamInputError
        When the reflected scan's distance is below ``SCAN_HANDEDNESS.ratio`` times the
        scan's own.
    """
    given, mirrored = mirror_fit(V, F, points, invert_transform(nominal_to_scan), seed=seed)
    if mirrored < SCAN_HANDEDNESS.ratio * given:
        raise BladeCamInputError(
            f"{name}: the scan is of the nominal's mirror image: reflected, it lies "
            f"{mirrored:.3g} mm from the nominal ({SCAN_HANDEDNESS.quantile:.0%} of it "
            f"within) against {given:.3g} mm as it is; "
            "the nominal is the other hand (left- / right-handed) of this blade: "
            "use the blade's own nominal"
        )
