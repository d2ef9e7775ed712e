"""Registration of the scan to the nominal: coarse alignment, rigid ICP, non-rigid ICP, ARAP.

Paper 3.3 (Su et al.): initial matching (Eq. 2), target surface projecting (Eq. 3–4) and
local rigidity keeping (Eq. 5–7); :class:`ArapSolver` also serves the stitching (Eq. 10).
"""

from blade_cam.registration.arap import (
    ArapResult,
    ArapSolver,
    MatchConfig,
    MatchResult,
    arap_energy,
    laplacian_initial_guess,
    match_with_rigidity,
    rigidity_keeping,
)
from blade_cam.registration.coarse import CoarseAlignment, coarse_align, separate_pieces
from blade_cam.registration.nonrigid_icp import (
    NonrigidIcpConfig,
    NonrigidIcpResult,
    SpanwiseFit,
    factor_spd,
    factor_spd_low_rank,
    knn_edges,
    nonrigid_icp,
    spanwise_fit,
    subsample_points,
)
from blade_cam.registration.rigid_icp import (
    RigidIcpConfig,
    RigidIcpResult,
    rigid_icp,
    select_correspondences,
)

__all__ = [
    "ArapResult",
    "ArapSolver",
    "CoarseAlignment",
    "MatchConfig",
    "MatchResult",
    "NonrigidIcpConfig",
    "NonrigidIcpResult",
    "RigidIcpConfig",
    "RigidIcpResult",
    "SpanwiseFit",
    "arap_energy",
    "coarse_align",
    "factor_spd",
    "factor_spd_low_rank",
    "knn_edges",
    "laplacian_initial_guess",
    "match_with_rigidity",
    "nonrigid_icp",
    "rigid_icp",
    "rigidity_keeping",
    "spanwise_fit",
    "select_correspondences",
    "separate_pieces",
    "subsample_points",
]
