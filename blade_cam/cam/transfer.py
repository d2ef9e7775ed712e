"""Transfer of nominal toolpaths onto the reconstructed (deformed) blade.

The reconstructed model keeps the nominal mesh topology (Su et al., Sections 3.4 and 4.2),
so a path bound on the nominal's triangles is re-evaluated on the deformed vertices: each
cutter contact keeps its face and barycentric coordinates, each tool axis keeps its
coordinates in the local face frame and so turns with the surface.
"""

from __future__ import annotations

import numpy as np

from blade_cam.cam.toolpath import BoundToolpath, PathGeometry, check_topology, evaluate
from blade_cam.errors import BladeCamInputError
from blade_cam.io.validation import as_mesh

__all__ = ["transfer"]


def transfer(path: BoundToolpath, V_deformed: np.ndarray, F: np.ndarray) -> PathGeometry:
    """Evaluate a nominal toolpath on the deformed model of the same topology.

    Parameters
    ----------
    path : BoundToolpath
        Path bound on the nominal mesh.
    V_deformed : (n, 3) float
        Vertices of the deformed model (any frame, typically the scan frame).
    F : (m, 3) int
        Its faces, which must be the nominal's faces.

    Returns
    -------
    PathGeometry
        Contacts, normals, axes, ball centres and tips on the deformed model.

    Raises
    ------
    BladeCamInputError
        ``F`` (or the vertex count) differs from the mesh the path was bound on, or the path
        carries no topology fingerprint.
    """
    if not isinstance(path, BoundToolpath):
        raise BladeCamInputError(f"path: expected a BoundToolpath, got {type(path).__name__}")
    if path.topology is None:
        raise BladeCamInputError(
            f"path: the toolpath {path.name!r} has no topology fingerprint; bind it with "
            "blade_cam.cam.toolpath.bind so its mesh can be checked"
        )
    V, F = as_mesh(V_deformed, F, name="deformed mesh")
    check_topology(path, V, F)
    return evaluate(path, V, F)
