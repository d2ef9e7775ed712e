"""Tests of the representation error of foreign nominals (how far their facets miss the blade)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from _foreign_fixtures import tiny_case, tiny_foreign_case
from scipy.spatial import ConvexHull

from blade_cam.errors import BladeCamInputError
from blade_cam.regions import REGION_NAMES, Region
from blade_cam.synth.foreign import foreign_nominal, rebind_case, representation_error


def _cut_cube(depth: float):
    """Unit-cube corner points, and the cube with its (1, 1, 1) corner cut off (convex hull).

    The cut plane x + y + z = 3 - depth meets the three edges at ``depth`` from the corner;
    the corner lies ``depth / sqrt(3)`` from it.
    """
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    keep = corners[~np.all(corners == 1.0, axis=1)]
    cut = np.array([[1 - depth, 1, 1], [1, 1 - depth, 1], [1, 1, 1 - depth]])
    V = np.vstack([keep, cut])
    return corners, V, ConvexHull(V).simplices.astype(np.int64)


def test_representation_error_of_a_cut_corner_is_its_distance_to_the_cut():
    corners, V, F = _cut_cube(0.3)
    d = representation_error(SimpleNamespace(nominal_vertices=corners), V, F)
    at = np.all(corners == 1.0, axis=1)
    np.testing.assert_allclose(d[at], 0.3 / np.sqrt(3), atol=1e-12)
    np.testing.assert_allclose(d[~at], 0.0, atol=1e-12)


def test_own_and_rotated_nominals_represent_the_blade_exactly():
    case = tiny_case()
    same = rebind_case(case, case.nominal_vertices, case.nominal_faces)
    info = same.parameters["nominal_mesh"]["representation_error_mm"]
    assert info["max"] < 1e-9 and info["damaged"] < 1e-9
    rot = tiny_foreign_case("rotated").parameters["nominal_mesh"]["representation_error_mm"]
    assert rot["max"] < 1e-9


def test_a_coarse_remesh_cuts_the_leading_edge_nose():
    """Isotropic remeshing at 1.5 mm cannot follow the ~0.1 mm nose radius at the tip."""
    info = tiny_foreign_case("remesh").parameters["nominal_mesh"]["representation_error_mm"]
    flank = max(info[REGION_NAMES[Region.SUCTION]], info[REGION_NAMES[Region.PRESSURE]])
    assert info["LE"] > 0.1
    # the nose is the worst place (measured: LE 0.16, TE 0.06, flanks <= 0.08 mm)
    others = [info[REGION_NAMES[r]] for r in Region if r != Region.LEADING_EDGE]
    assert info["LE"] > 1.5 * flank and info["LE"] == max(others + [info["LE"]])
    assert info["max"] == pytest.approx(max(v for k, v in info.items() if k != "damaged"))


def test_gmsh_smallest_element_is_checked():
    with pytest.raises(BladeCamInputError, match="min_size_mm"):
        foreign_nominal(tiny_case(), "gmsh", size_mm=1.0, min_size_mm=2.0)
    with pytest.raises(BladeCamInputError, match="min_size_mm"):
        foreign_nominal(tiny_case(), "gmsh", size_mm=1.0, min_size_mm=-0.1)
    with pytest.raises(BladeCamInputError, match="unknown option"):
        foreign_nominal(tiny_case(), "remesh", min_size_mm=0.1)
