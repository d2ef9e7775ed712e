"""Reconstruction of the rebuilt tip on foreign nominals (issue 10's blocker).

The remeshed (1.5 mm) and gmsh (3 mm) nominals of the tiny case cut the 0.1 mm-radius
leading-edge nose off by 0.16 and 0.6 mm (``representation_error_mm``). The section
field's chord-stretch terms then stretch each section to reach the scanned nose and put
the rebuilt LE tip 0.19-0.23 mm outside the blade (measured; our own nominal: 0.026 mm).
The section field has no chord-stretch term (``section_field`` module docstring): 0.020
and 0.054 mm.
"""

from __future__ import annotations

import numpy as np
import pytest
from _foreign_fixtures import tiny_case, tiny_foreign_case

from blade_cam.reconstruction.pipeline import reconstruct

#: Largest vertex error (mm) on the rebuilt region: issue 9's 0.04 mm; the 3 mm gmsh mesh
#: misses the nose by 0.6 mm (measured 0.054 with the fix).
REBUILT_BOUND_MM = {"remesh": 0.04, "gmsh": 0.08}


@pytest.mark.parametrize("kind", sorted(REBUILT_BOUND_MM))
def test_rebuilt_tip_of_a_foreign_nominal_follows_the_truth(kind):
    fc = tiny_foreign_case(kind)
    rec = reconstruct((fc.nominal_vertices, fc.nominal_faces), fc.scan_points)
    err = np.linalg.norm(rec.vertices - fc.reference_vertices, axis=1)
    assert fc.damaged.sum() > 20
    assert err[fc.damaged].max() <= REBUILT_BOUND_MM[kind]


def test_own_nominal_rebuilt_tip_bound_holds():
    """The same bound on our own nominal of the same case (measured 0.026 mm)."""
    case = tiny_case()
    rec = reconstruct((case.nominal_vertices, case.nominal_faces), case.scan_points)
    err = np.linalg.norm(rec.vertices - case.reference_vertices, axis=1)
    assert err[case.damaged].max() <= REBUILT_BOUND_MM["remesh"]
