"""Tests of the nominal-mesh segmentation (SF, PF, LE, TE, tip, platform)."""

from __future__ import annotations

import numpy as np
import pytest
from _segmentation_fixtures import blade_mesh
from scipy.sparse.csgraph import connected_components

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.mesh_ops import vertex_adjacency
from blade_cam.geometry.rigid import rotation_about_axis
from blade_cam.regions import Region
from blade_cam.segmentation import segment_nominal


def _band_components(labels, region, F):
    mask = labels == region
    idx = np.flatnonzero(mask)
    adj = vertex_adjacency(F, len(labels))[idx][:, idx]
    return connected_components(adj, directed=False)[0]


def _check_fixture(V, F, truth, frac):
    seg = segment_nominal(V, F)
    lab = seg.labels
    assert lab.dtype == np.int8 and lab.shape == (len(V),)
    assert seg.mean_curvature.shape == (len(V),)
    wall = np.isfinite(frac)
    n_ring = int(np.sum(truth[: len(frac)] == Region.PLATFORM))
    inner = wall.copy()
    inner[:n_ring] = False  # root ring
    inner[len(frac) - n_ring : len(frac)] = False  # tip ring
    # the LE/TE bands hug the edges: never past 12 % of the chord, always the edge line
    le, te = inner & (lab == Region.LEADING_EDGE), inner & (lab == Region.TRAILING_EDGE)
    assert frac[le].max() < 0.12 and frac[te].min() > 0.88
    assert np.all(lab[inner & (frac == 0.0)] == Region.LEADING_EDGE)
    assert np.all(lab[inner & (frac == 1.0)] == Region.TRAILING_EDGE)
    # mid-chord vertices are on the right flank (the cambered upper side is the suction face)
    mid = inner & (frac > 0.15) & (frac < 0.85)
    assert np.mean(lab[mid] == truth[mid]) > 0.99
    # one connected band along each edge
    assert _band_components(lab, Region.LEADING_EDGE, F) == 1
    assert _band_components(lab, Region.TRAILING_EDGE, F) == 1
    # the caps
    assert lab[-2] == Region.PLATFORM and lab[-1] == Region.TIP
    return seg


def test_segment_nominal_regular_fixture():
    V, F, truth, frac = blade_mesh()
    seg = _check_fixture(V, F, truth, frac)
    # the edges are where |H| is large: the LE band's median |H| is far above the flanks'
    h = np.abs(seg.mean_curvature)
    flank = (seg.labels == Region.SUCTION) | (seg.labels == Region.PRESSURE)
    assert np.median(h[seg.labels == Region.LEADING_EDGE]) > 10 * np.median(h[flank])


def test_segment_nominal_irregular_rotated_blade():
    rot = rotation_about_axis(np.array([1.0, 2.0, 0.5]), 2.0)
    V, F, truth, frac = blade_mesh(seed=3, rotation=rot)
    seg = _check_fixture(V, F, truth, frac)
    assert abs(abs(seg.frame.span_axis @ (rot @ [0, 0, 1.0])) - 1.0) < 1e-2


@pytest.mark.parametrize("rotated", [False, True])
def test_segment_nominal_matches_synthetic_case_labels(rotated):
    case = pytest.importorskip("blade_cam.synth.case").make_case(
        preset="paper", size="tiny", seed=0
    )
    V = case.nominal_vertices
    if rotated:  # not z-up, off the origin: only the blade frame may be used
        V = V @ rotation_about_axis(np.array([0.3, -1.0, 0.6]), 2.2).T + [40.0, -7.0, 13.0]
    seg = segment_nominal(V, case.nominal_faces)
    truth = case.labels
    airfoil = np.isin(
        truth, [Region.SUCTION, Region.PRESSURE, Region.LEADING_EDGE, Region.TRAILING_EDGE]
    )
    assert np.mean(seg.labels[airfoil] == truth[airfoil]) > 0.9
    assert np.mean(seg.labels == truth) > 0.9
    for region in (Region.PLATFORM, Region.TIP):
        assert np.mean(seg.labels[truth == region] == region) > 0.95


def test_segment_nominal_bad_inputs():
    V, F, _, _ = blade_mesh(n_side=20, n_span=10)
    with pytest.raises(BladeCamInputError, match="nominal mesh vertices: expected"):
        segment_nominal(V[:, :2], F)
    with pytest.raises(BladeCamInputError, match="face index out of range"):
        segment_nominal(V, F + len(V))
    with pytest.raises(BladeCamInputError, match="frame: expected a BladeFrame"):
        segment_nominal(V, F, frame=np.eye(3))
    with pytest.raises(BladeCamInputError, match="no faces"):
        segment_nominal(V, np.zeros((0, 3), dtype=np.int64))


@pytest.mark.parametrize("kind", ["gmsh", "remesh", "decimate", "capless", "cad", "rotated"])
def test_segment_nominal_on_foreign_meshes(kind):
    """Tip faces, platform and edge bands on nominals blade_cam's mesher did not make."""
    from _foreign_fixtures import tiny_foreign_case

    from blade_cam.geometry.mesh_ops import face_normals

    fc = tiny_foreign_case(kind)
    V, F = fc.nominal_vertices, fc.nominal_faces
    seg = segment_nominal(V, F)
    lab, flab = seg.labels, seg.face_labels
    assert flab.shape == (len(F),) and flab.dtype == np.int8
    up = np.asarray(seg.frame.span_axis)
    # the tip cap is found from its faces (the capless strip has no TIP vertex at all)
    tip = flab == Region.TIP
    assert tip.sum() >= 10
    fn = face_normals(V, F)
    assert np.all(fn[tip] @ up > np.cos(np.radians(30.0)))
    s = V @ up
    tip_level = s[F[tip]].mean()
    assert tip_level > s.max() - 0.02 * np.ptp(s)
    # ... and covers the cap: its area is most of the tip section's
    from blade_cam.geometry.mesh_ops import face_areas

    truth_cap = (fn @ up > 0.99) & (s[F].min(axis=1) > s.max() - 1e-3 * np.ptp(s))
    area = face_areas(V, F)
    assert area[tip & truth_cap].sum() > 0.95 * area[truth_cap].sum()
    # the platform is found (every case here has one)
    assert np.mean(lab[fc.labels == Region.PLATFORM] == Region.PLATFORM) > 0.7
    # against the truth transferred from the structured case: the labels agree
    airfoil = np.isin(fc.labels, [Region.SUCTION, Region.PRESSURE])
    assert np.mean(lab[airfoil] == fc.labels[airfoil]) > 0.97
    for region in (Region.LEADING_EDGE, Region.TRAILING_EDGE):
        assert np.mean(lab[fc.labels == region] == region) > 0.9
        assert _band_components(lab, region, F) == 1


def _pair(V, F, turn_deg: float, hub_mm: float):
    """The blade and a copy turned about an axis across the span ``hub_mm`` below it."""
    R = rotation_about_axis(np.array([1.0, 0.0, 0.0]), np.radians(turn_deg))
    c = np.array([0.0, 0.0, -hub_mm])
    return np.vstack([V, (V - c) @ R.T + c]), np.vstack([F, F + len(V)])


def test_two_blades_in_one_mesh_are_refused():
    """A blisk sector (two blades about a hub axis) is refused, naming what is expected."""
    V, F, _, _ = blade_mesh(n_side=20, n_span=10)
    for turn, hub in ((30.0, 60.0), (12.0, 150.0)):  # apart, and overlapping boxes
        V2, F2 = _pair(V, F, turn, hub)
        with pytest.raises(BladeCamInputError, match="2 separate airfoils.*one mesh per blade"):
            segment_nominal(V2, F2)


def test_a_cavity_or_a_snubber_is_still_one_blade():
    """A loop inside the airfoil's box (a cooling passage) or a mid-span snubber: one blade."""
    import trimesh

    V, F, _, _ = blade_mesh(n_side=20, n_span=10)
    mid = V.mean(axis=0)
    inner = (V - mid) * [0.3, 0.3, 0.8] + mid  # a shrunken inner shell, wound inward
    z = float(np.median(V[:, 2]))
    x = float(V[:, 0].max())
    snubber = trimesh.creation.box(bounds=[[x + 0.5, -2.0, z - 1.0], [x + 6.0, 2.0, z + 1.0]])
    for extra_V, extra_F in ((inner, F[:, ::-1]), (snubber.vertices, snubber.faces)):
        seg = segment_nominal(np.vstack([V, extra_V]), np.vstack([F, extra_F + len(V)]))
        assert (seg.labels[: len(V)] == Region.LEADING_EDGE).any()
