"""The scan checks around the reconstruction (``checked_reconstruct``)."""

from __future__ import annotations

import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.rigid import apply_transform
from blade_cam.reconstruction.checked import check_span_position, checked_reconstruct
from blade_cam.synth.case import make_case


@pytest.fixture(scope="module")
def airfoil_only():
    """The tiny case's nominal (with its platform) and its scan without the platform."""
    case = make_case("paper", seed=0, size="tiny")
    V = case.nominal_vertices
    s_root = float(V[V[:, 2] > 0.5, 2].min())  # the platform top, blade frame
    z = apply_transform(case.scan_to_blade, case.scan_points)[:, 2]
    # every point up to 0.5 mm above the platform top cut away: the root in a fixture
    return case, case.scan_points[z > s_root + 0.5]


def test_an_airfoil_only_scan_of_a_nominal_with_a_platform_is_refused(airfoil_only):
    case, scan = airfoil_only
    nominal = (case.nominal_vertices, case.nominal_faces)
    with pytest.raises(BladeCamInputError, match="along the span") as err:
        checked_reconstruct(nominal, scan, name="noplat.xyz")
    assert str(err.value).startswith("noplat.xyz: ") and "\n" not in str(err.value)
    rec = checked_reconstruct(nominal, scan, name="noplat.xyz", allow_loose_span=True)
    trust = rec.report["trust"]
    assert trust["span_position_loose"] and trust["root_constraint"] < 0.25
    assert any("along the span" in w for w in trust["warnings"])
    with pytest.raises(BladeCamInputError, match="platform top or root"):
        check_span_position(rec.report, name="noplat.xyz")
    # the slide the refusal prevents: the model sits off the true blade along the span
    frame_err = apply_transform(case.scan_to_blade, rec.vertices) - apply_transform(
        case.scan_to_blade, case.reference_vertices
    )
    assert abs(np.median(frame_err[:, 2])) > 0.05, np.median(frame_err[:, 2])


def test_a_report_without_the_entry_passes():
    check_span_position({"trust": {"span_position_loose": False}})
    check_span_position({})
