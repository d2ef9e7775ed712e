"""End to end on the new deformation kinds (issue 9) and on a nominal our mesher did not make."""

from __future__ import annotations

import numpy as np
import pytest

from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.reconstruction import ReconstructionLabel, reconstruct
from blade_cam.synth.case import make_case


def _score(case, V):
    F = case.nominal_faces
    d = MeshQuery(case.reference_vertices, F).closest(V).distance
    back = MeshQuery(V, F).closest(case.reference_vertices).distance
    dmg = np.asarray(case.damaged, dtype=bool)
    return float(d[~dmg].max()), float(d[dmg].max()), float(d.mean()), float(back.max())


# (kind, intact max, rebuilt max, mean, truth->model max); measured on these small cases
# (benchmarks/results_reconstruction.md): mixed 0.031 / 0.010 / 0.0014 / 0.031, modes
# 0.008 / 0.012 / 0.0014 / 0.010, fem 0.013 / 0.051 / 0.0015 / 0.052 (the FEM tip is the
# known gap: the section field's continuation into the rebuilt tip misses 0.05 mm of it).
CASES = [
    ("mixed", 0.035, 0.04, 0.003, 0.04),
    ("modes", 0.02, 0.04, 0.003, 0.04),
    ("fem", 0.02, 0.07, 0.003, 0.07),
]


@pytest.mark.slow
@pytest.mark.parametrize(("kind", "intact", "rebuilt", "mean", "back"), CASES)
def test_new_kinds_small_case(kind, intact, rebuilt, mean, back):
    case = make_case("paper", seed=0, size="small", deformation=kind)
    rec = reconstruct((case.nominal_vertices, case.nominal_faces), case.scan_points)
    i_max, r_max, d_mean, b_max = _score(case, rec.vertices)
    assert i_max <= intact and r_max <= rebuilt and d_mean <= mean and b_max <= back
    # the biased scanner (0.02 mm mean) goes to the offset, not into a thicker blade
    assert abs(rec.report["refinement"]["scanner_offset_mm"] - 0.02) < 0.004
    # confidence falls where the model extrapolates (the rebuilt tip)
    rebuilt_v = rec.labels == int(ReconstructionLabel.REBUILT)
    assert rec.confidence[rebuilt_v].mean() < 0.9 * rec.confidence[~rebuilt_v].mean()


@pytest.mark.slow
def test_pymeshlab_remeshed_nominal():
    """A nominal with pymeshlab's isotropic remesh: no rings, no chord_fraction structure."""
    from blade_cam.synth.foreign import foreign_case

    case = foreign_case(make_case("paper", seed=1, size="tiny", deformation="mixed"), "remesh")
    rec = reconstruct((case.nominal_vertices, case.nominal_faces), case.scan_points)
    np.testing.assert_array_equal(rec.faces, case.nominal_faces)
    i_max, r_max, d_mean, b_max = _score(case, rec.vertices)
    # measured 0.077 / 0.074 / 0.0023 / 0.057 mm (tiny: 20k points do not resolve the
    # 3 mm dent, and the rebuilt tip misses the bars: a known gap, see the benchmark)
    assert i_max <= 0.09 and r_max <= 0.09 and d_mean <= 0.003 and b_max <= 0.07
    assert abs(rec.report["refinement"]["scanner_offset_mm"] - 0.02) < 0.006
