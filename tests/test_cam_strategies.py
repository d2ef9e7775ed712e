"""Tests of the nominal toolpath strategies (isoparametric loops, tip, roughing)."""

import numpy as np
import pytest
from _geometry_fixtures import ring_cylinder

from blade_cam.cam.clipping import clip_to_region
from blade_cam.cam.gouge import check_gouge
from blade_cam.cam.program import Motion
from blade_cam.cam.strategies import (
    isoparametric_finishing,
    roughing_layers,
    stepover_for_scallop,
    tip_finishing,
)
from blade_cam.cam.toolpath import evaluate
from blade_cam.cam.tools import default_tool
from blade_cam.cam.transfer import transfer
from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.regions import Region


def cylinder(radius=10.0, height=40.0, sections=128, rings=41):
    """Closed cylinder about z (rings of vertices, fan caps), labelled like a blade:
    side = SUCTION, bottom cap = PLATFORM, top cap = TIP."""
    V, F = ring_cylinder(radius, height, sections, rings)
    n = sections * rings
    labels = np.full(len(V), int(Region.SUCTION), np.int8)
    labels[n] = Region.PLATFORM
    labels[n + 1] = Region.TIP
    return V, F, labels


def _smooth_normals(path, V, F):
    """Interpolated unit vertex normals at the contacts (the balls sit on the facets)."""
    from blade_cam.geometry.closest_point import interpolate
    from blade_cam.geometry.mesh_ops import vertex_normals

    n = interpolate(vertex_normals(V, F), F, path.face, path.barycentric)
    return n / np.linalg.norm(n, axis=1)[:, None]


def pass_levels(path, g, axis=2):
    return np.array([g.contact[path.pass_id == k, axis].mean() for k in range(path.n_passes)])


def test_isoparametric_loops_on_a_cylinder_have_the_flat_stepover_and_lie_on_it():
    V, F, lab = cylinder()
    tool = default_tool()
    path = isoparametric_finishing(
        V,
        F,
        lab,
        tool,
        scallop_mm=0.01,
        span_axis=(0, 0, 1),
        span_range=(0.1, 0.95),
        settle_balls=False,
    )
    g = evaluate(path, V, F)
    z = pass_levels(path, g)
    s = stepover_for_scallop(3.0, 0.01)
    np.testing.assert_allclose(np.diff(z)[:-1], s, atol=1e-9)
    assert 0 < np.diff(z)[-1] <= s + 1e-12
    assert z[0] == pytest.approx(-16.0) and z[-1] == pytest.approx(18.0)  # span 0.1 .. 0.95
    for k in range(path.n_passes):
        zk = g.contact[path.pass_id == k, 2]
        assert np.ptp(zk) < 1e-8  # constant span
    rad = np.hypot(g.contact[:, 0], g.contact[:, 1])
    assert np.all(rad <= 10.0 + 1e-9) and np.all(rad >= 10.0 * np.cos(np.pi / 128) - 1e-9)
    assert MeshQuery(V, F).closest(g.contact).distance.max() < 1e-9
    # Closed loops, first point of each pass an approach, counter-clockwise about +z.
    first = np.r_[True, np.diff(path.pass_id) != 0]
    last = np.r_[np.diff(path.pass_id) != 0, True]
    np.testing.assert_allclose(g.contact[first], g.contact[last], atol=1e-9)
    assert np.all(path.motion[first] == Motion.RAPID) and np.all(path.motion[~first] == Motion.FEED)
    t = np.diff(g.contact, axis=0)[~last[:-1]]
    assert np.all(np.cross(g.contact[:-1][~last[:-1]], t)[:, 2] > 0)
    # Tool axis: the (smooth) normal tilted by 10 degrees towards the tip (+z).
    ang = np.degrees(np.arccos(np.einsum("ij,ij->i", g.axis, _smooth_normals(path, V, F))))
    np.testing.assert_allclose(ang, 10.0, atol=1e-6)
    assert np.all(g.axis[:, 2] > 0)
    # About 4 points per mm along the loops.
    step = np.linalg.norm(np.diff(g.contact, axis=0), axis=1)[~last[:-1]]
    assert step.max() < 0.26


def test_span_range_in_mm_direction_and_axis_orientation():
    V, F, lab = cylinder()
    tool = default_tool()
    down = isoparametric_finishing(
        V,
        F,
        lab,
        tool,
        span_axis=(0, 0, -1),
        span_range=(5.0, 10.0),
        span_units="mm",
        direction="cw",
        tilt_deg=0.0,
        scallop_mm=0.05,
        settle_balls=False,
    )
    g = evaluate(down, V, F)
    z = pass_levels(down, g)
    # The axis is turned to point from the platform (bottom) to the tip: mm from z = -20.
    assert z[0] == pytest.approx(-15.0) and z[-1] == pytest.approx(-10.0)
    np.testing.assert_allclose(g.axis, _smooth_normals(down, V, F), atol=1e-9)
    first = np.r_[True, np.diff(down.pass_id) != 0]
    t = np.diff(g.contact, axis=0)[~first[1:]]
    assert np.all(np.cross(g.contact[:-1][~first[1:]], t)[:, 2] < 0)  # clockwise


def test_convex_surfaces_get_a_smaller_span_step():
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=5, radius=20.0)
    V, F = np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)
    lab = np.full(len(V), int(Region.SUCTION), np.int8)
    path = isoparametric_finishing(
        V,
        F,
        lab,
        default_tool(),
        span_axis=(0, 0, 1),
        span_range=(0.45, 0.55),
        tilt_deg=0.0,
        settle_balls=False,
    )
    g = evaluate(path, V, F)
    z = pass_levels(path, g)
    arc = 20.0 * np.diff(np.arcsin(z / 20.0))[:-1]
    convex = stepover_for_scallop(3.0, 0.01, 1 / 20.0)
    assert np.all(arc <= convex * 1.001) and np.all(arc >= convex * 0.97)
    assert convex < stepover_for_scallop(3.0, 0.01)


def test_tip_finishing_zigzags_across_the_cap_with_the_span_axis():
    V, F, lab = cylinder()
    lab = lab.copy()
    lab[V[:, 2] > 19.99] = Region.TIP
    path = tip_finishing(
        V,
        F,
        lab,
        default_tool(),
        span_axis=(0, 0, 1),
        chord_axis=(1, 0, 0),
        scallop_mm=0.01,
        settle_balls=False,
    )
    g = evaluate(path, V, F)
    np.testing.assert_allclose(g.contact[:, 2], 20.0, atol=1e-9)
    np.testing.assert_allclose(g.axis, np.tile([0, 0, 1.0], (len(g), 1)), atol=1e-12)
    x = pass_levels(path, g, axis=0)
    s = stepover_for_scallop(3.0, 0.01)
    # Sections normal to the chord, at most one stepover apart (closer where the rim's
    # blended normals tilt), covering the cap.
    assert np.all(np.diff(x) <= s + 1e-9) and np.median(np.diff(x)) > 0.95 * s
    assert x[0] < -10 + s and x[-1] > 10 - s
    dirs = [
        np.sign(g.contact[path.pass_id == k, 1][-1] - g.contact[path.pass_id == k, 1][0])
        for k in range(path.n_passes)
    ]
    assert np.all(np.array(dirs[1:]) == -np.array(dirs[:-1]))  # alternate
    prog = clip_to_region(g, path, np.ones(len(V), bool), V, F, default_tool())
    assert int(np.sum(prog.motion == Motion.RAPID)) == 3  # zig-zag linked by feed moves


def test_roughing_layers_stack_offsets_outside_in():
    V, F, lab = cylinder()
    path = roughing_layers(
        V,
        F,
        lab,
        default_tool(),
        depth_of_cut_mm=0.4,
        allowance_mm=0.1,
        stock_mm=1.0,
        span_axis=(0, 0, 1),
        span_range=(0.4, 0.6),
        settle_balls=False,
        tip=False,
    )
    offsets = np.unique(path.offset_mm)
    np.testing.assert_allclose(offsets, [0.1, 0.5, 0.9, 1.3])
    assert path.offset_mm[0] == pytest.approx(1.3) and path.offset_mm[-1] == pytest.approx(0.1)
    g = evaluate(path, V, F)
    rad = np.hypot(g.contact[:, 0], g.contact[:, 1])
    for o in offsets:
        sel = path.offset_mm == o
        assert np.all(np.abs(rad[sel] - (10.0 + o)) < 0.01)
    assert path.n_passes == len(np.unique(path.pass_id))
    # With the tip: each layer also runs the tip passes over the cap, at the same offsets.
    with_tip = roughing_layers(
        V,
        F,
        lab,
        default_tool(),
        depth_of_cut_mm=0.4,
        allowance_mm=0.1,
        stock_mm=1.0,
        span_axis=(0, 0, 1),
        span_range=(0.4, 0.6),
        settle_balls=False,
    )
    np.testing.assert_allclose(np.unique(with_tip.offset_mm), offsets)
    cap = evaluate(with_tip, V, F).contact[:, 2] > 20.0 - 1e-9
    assert np.any(cap) and with_tip.n_passes > path.n_passes
    for o in offsets:  # every layer has its cap passes
        assert np.any(cap & (with_tip.offset_mm == o))
    with pytest.raises(BladeCamInputError, match="stock_mm: expected more than allowance_mm"):
        roughing_layers(
            V, F, lab, default_tool(), allowance_mm=1.0, stock_mm=0.5, span_axis=(0, 0, 1)
        )
    with pytest.raises(BladeCamInputError, match="depth_of_cut_mm"):
        roughing_layers(V, F, lab, default_tool(), depth_of_cut_mm=0.0, span_axis=(0, 0, 1))


def test_strategies_reject_bad_input():
    V, F, lab = cylinder()
    tool = default_tool()
    kw = {"span_axis": (0, 0, 1)}
    with pytest.raises(BladeCamInputError, match=r"labels: expected \(5250,\)"):
        isoparametric_finishing(V, F, lab[:-1], tool, **kw)
    with pytest.raises(BladeCamInputError, match="span_range: expected 0 <= lo < hi <= 1"):
        isoparametric_finishing(V, F, lab, tool, span_range=(0.5, 0.2), **kw)
    with pytest.raises(BladeCamInputError, match="span_units"):
        isoparametric_finishing(V, F, lab, tool, span_units="inch", **kw)
    with pytest.raises(BladeCamInputError, match="span_range: expected 0 <= lo < hi <= 40"):
        isoparametric_finishing(V, F, lab, tool, span_range=(1, 90), span_units="mm", **kw)
    with pytest.raises(BladeCamInputError, match="scallop_mm: expected a height"):
        isoparametric_finishing(V, F, lab, tool, scallop_mm=0.0, **kw)
    with pytest.raises(BladeCamInputError, match="tilt_deg"):
        isoparametric_finishing(V, F, lab, tool, tilt_deg=80.0, **kw)
    with pytest.raises(BladeCamInputError, match="direction"):
        isoparametric_finishing(V, F, lab, tool, direction="up", **kw)
    with pytest.raises(BladeCamInputError, match="more than 3 passes needed"):
        isoparametric_finishing(V, F, lab, tool, max_passes=3, **kw)
    with pytest.raises(BladeCamInputError, match="span_axis: expected a non-zero"):
        isoparametric_finishing(V, F, lab, tool, span_axis=(0, 0, 0))
    with pytest.raises(BladeCamInputError, match="labels: no vertex carries"):
        isoparametric_finishing(V, F, np.zeros(len(V), np.int8), tool, **kw)
    with pytest.raises(BladeCamInputError, match="labels: no tip cap found"):
        tip_finishing(V, F, np.zeros(len(V), np.int8), tool, **kw)
    with pytest.raises(BladeCamInputError, match="tool: expected a BallEndMill"):
        isoparametric_finishing(V, F, lab, "tool", **kw)


@pytest.fixture(scope="module")
def tiny_case():
    from blade_cam.synth.case import make_case

    return make_case(preset="clean", size="tiny")


def test_blade_loops_are_gouge_free_and_follow_the_deformed_blade(tiny_case):
    c = tiny_case
    V, F, lab = c.nominal_vertices, c.nominal_faces, c.labels
    tool = default_tool()
    path = isoparametric_finishing(V, F, lab, tool, span_range=(0.40, 0.43))
    assert path.n_passes >= 3
    g = evaluate(path, V, F)
    surface = g.contact - path.offset_mm[:, None] * g.normal  # the settle lift is small
    assert MeshQuery(V, F).closest(surface).distance.max() < 1e-9
    assert 0 <= path.offset_mm.min() and path.offset_mm.max() < 0.1
    prog = clip_to_region(g, path, np.ones(len(V), bool), V, F, tool)
    rep = check_gouge(prog, V, F)
    assert rep.max_penetration_mm < 0.005
    # On the deformed blade (scan frame) the contacts stay on its surface.
    gd = transfer(path, c.reference_vertices, F)
    surface = gd.contact - path.offset_mm[:, None] * gd.normal
    assert MeshQuery(c.reference_vertices, F).closest(surface).distance.max() < 1e-9
    tip = tip_finishing(V, F, lab, tool)
    gt = evaluate(tip, V, F)
    frame_span = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(gt.axis @ frame_span, 1.0, atol=1e-9)
    assert gt.contact[:, 2].min() > V[:, 2].max() - 1.0


def _material_left(points, centres, r):
    """Upper bound of the material left at surface points by the balls at ``centres``.

    The distance from a point to the nearest ball surface: the discrete balls are part of
    the swept volume, so the true height left is never larger.
    """
    from scipy.spatial import cKDTree

    d, _ = cKDTree(centres).query(points)
    return d - r


def _surface_samples(V, F, faces, per_mm2, seed=0):
    from blade_cam.geometry.mesh_ops import face_areas

    rng = np.random.default_rng(seed)
    area = face_areas(V, F[faces])
    k = rng.poisson(area * per_mm2)
    f = np.repeat(faces, k)
    u = rng.random((len(f), 2))
    flip = u.sum(axis=1) > 1
    u[flip] = 1 - u[flip]
    tri = V[F[f]]
    return tri[:, 0] + u[:, :1] * (tri[:, 1] - tri[:, 0]) + u[:, 1:] * (tri[:, 2] - tri[:, 0])


@pytest.mark.parametrize("kind", ["capless", "remesh", "decimate", "cad", "gmsh", "rotated"])
def test_strategies_on_foreign_nominals_hold_scallop_and_clear_the_nominal(kind):
    """Tip and finishing passes on nominals blade_cam's mesher did not make."""
    from _foreign_fixtures import tiny_foreign_case

    from blade_cam.segmentation.nominal_regions import face_regions, segment_nominal

    fc = tiny_foreign_case(kind)
    V, F = fc.nominal_vertices, fc.nominal_faces
    seg = segment_nominal(V, F)
    tool = default_tool()
    r, h = tool.radius_mm, 0.01
    query = MeshQuery(V, F)
    up = np.asarray(seg.frame.span_axis)
    regions = face_regions(V, F, seg.labels, frame=seg.frame)

    # the tip cap, with or without vertices of its own
    tip = tip_finishing(V, F, seg.labels, tool, scallop_mm=h, frame=seg.frame)
    gt = evaluate(tip, V, F)
    np.testing.assert_allclose(gt.axis @ up, 1.0, atol=1e-9)
    assert query.closest(gt.centre, signed=True).distance.min() > r - 1e-3
    assert np.all(regions[tip.face] == Region.TIP)
    # scallop held between the first and the last pass (chordwise), inside the cap
    cap = np.flatnonzero(regions == Region.TIP)
    P = _surface_samples(V, F, cap, 40.0)
    chord = np.asarray(seg.frame.chord_axis)
    ends = [gt.contact[tip.pass_id == k] @ chord for k in (0, tip.n_passes - 1)]
    lo, hi = sorted([np.median(ends[0]), np.median(ends[1])])
    inner = (P @ chord > lo) & (P @ chord < hi)
    left = _material_left(P[inner], gt.centre, r)
    assert np.quantile(left, 0.99) <= h + 2e-3

    # finishing loops over a band of the span
    fin = isoparametric_finishing(
        V, F, seg.labels, tool, scallop_mm=h, span_range=(0.5, 0.6), frame=seg.frame
    )
    gf = evaluate(fin, V, F)
    assert query.closest(gf.centre, signed=True).distance.min() > r - 1e-3
    # the axis is the smooth normal tilted by 10° towards the tip; the ball touches on
    # its lower hemisphere (the centre direction less than 90° from the axis)
    smooth = _smooth_normals(fin, V, F)
    tilt = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", gf.axis, smooth), -1, 1)))
    np.testing.assert_allclose(tilt, 10.0, atol=1e-6)
    assert np.einsum("ij,ij->i", gf.axis, gf.normal).min() > 0.1
    airfoil = np.flatnonzero(np.isin(regions, [1, 2, 3, 4]))
    P = _surface_samples(V, F, airfoil, 20.0)
    levels = gf.contact @ up
    band = (P @ up > np.quantile(levels, 0.05)) & (P @ up < np.quantile(levels, 0.95))
    left = _material_left(P[band], gf.centre, r)
    assert np.quantile(left, 0.99) <= h + 2e-3


def test_the_last_finishing_loop_reaches_a_flat_tip_rim_of_a_remeshed_nominal():
    """A plane through the rim's vertices meets the flank triangles along their edges."""
    from _foreign_fixtures import tiny_foreign_case

    from blade_cam.segmentation.nominal_regions import face_regions, segment_nominal

    fc = tiny_foreign_case("remesh")
    V, F = fc.nominal_vertices, fc.nominal_faces
    seg = segment_nominal(V, F)
    tool = default_tool()
    up = np.asarray(seg.frame.span_axis)
    fin = isoparametric_finishing(
        V, F, seg.labels, tool, scallop_mm=0.01, span_range=(0.95, 1.0), frame=seg.frame
    )
    g = evaluate(fin, V, F)
    top = float((V @ up).max())
    last = fin.pass_id == fin.pass_id.max()
    assert top - (g.contact[last] @ up).mean() < 0.01
    # the whole section, not a piece of it
    length = np.linalg.norm(np.diff(g.contact[last], axis=0), axis=1).sum()
    below = fin.pass_id == fin.pass_id.max() - 1
    assert length > 0.9 * np.linalg.norm(np.diff(g.contact[below], axis=0), axis=1).sum()
    # the flank's top band is finished to the scallop
    regions = face_regions(V, F, seg.labels, frame=seg.frame)
    P = _surface_samples(V, F, np.flatnonzero(np.isin(regions, [1, 2, 3, 4])), 20.0)
    band = P @ up > top - 0.3
    left = _material_left(P[band], g.centre, tool.radius_mm)
    assert np.quantile(left, 0.99) <= 0.01 + 2e-3


def _sloped_tip_blade(slope=0.25, band_mm=1.2):
    """Elliptic prism (15 x 4 mm) whose tip cap is the plane z = 20 + slope x (Rotor 37's
    tip follows the casing cone), labelled as the segmentation labels such a tip: the cap
    and a band of flank ``band_mm`` below the rim TIP, the bottom PLATFORM."""
    V, F = ring_cylinder(1.0, 2.0, 120, 31)
    top = 20.0 + slope * 15.0 * V[:, 0]
    V = np.column_stack([15.0 * V[:, 0], 4.0 * V[:, 1], (V[:, 2] + 1.0) / 2.0 * top])
    lab = np.where(V[:, 1] >= 0, int(Region.SUCTION), int(Region.PRESSURE)).astype(np.int8)
    lab[V[:, 2] > 20.0 + slope * V[:, 0] - band_mm] = Region.TIP
    lab[-2] = Region.PLATFORM
    return V, F, lab


def test_finishing_and_tip_passes_cover_the_flank_band_labelled_tip_below_a_sloped_tip():
    """Steep TIP triangles are the loops' (the cap passes take the ones facing the span).

    On the old rule they belonged to neither strategy: the loops stopped below them and
    the band was left ~0.1 mm high (0.107 mm on Rotor 37 against its own model).
    """
    from blade_cam.geometry.mesh_ops import face_normals

    V, F, lab = _sloped_tip_blade()
    tool = default_tool()
    h, up = 0.01, (0.0, 0.0, 1.0)
    kw = {"scallop_mm": h, "span_axis": up}
    centres = [
        evaluate(p, V, F).centre[p.motion == Motion.FEED]
        for p in (
            isoparametric_finishing(V, F, lab, tool, span_range=(0.5, 1.0), **kw),
            tip_finishing(V, F, lab, tool, **kw),
        )
    ]
    steep = np.abs(face_normals(V, F)[:, 2]) < 0.7
    upper = np.flatnonzero(steep & (V[F, 2].min(axis=1) > 12.0))
    P = _surface_samples(V, F, upper, 20.0)
    left = _material_left(P, np.vstack(centres), tool.radius_mm)
    assert np.quantile(left, 0.99) <= h + 2e-3  # old rule: 0.27 mm
    # between a sloped rim and the last loop below it the cap ball stands on the cap: at
    # most a stepover s below the rim, s² / 2r = 4h − 2h²/r (old rule: 0.37 mm)
    assert left.max() <= 4 * h
    # a TIP-labelled shell apart from the blade (a shroud) is not sliced with the flank
    box_V = np.array([[x, y, z] for x in (-3, 3) for y in (-3, 3) for z in (30, 32)], float)
    box_F = np.array(
        [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    )  # fmt: skip
    V2, F2 = np.vstack([V, box_V]), np.vstack([F, box_F + len(V)])
    lab2 = np.r_[lab, np.full(8, int(Region.TIP), np.int8)]
    fin = isoparametric_finishing(V2, F2, lab2, tool, scallop_mm=0.05, span_axis=(0, 0, 1))
    assert fin.face.max() < len(F)


def test_straight_moves_between_finishing_centres_stay_off_a_thin_edge():
    """A fixed-axis ball's centre runs the chord between two points: on a 1 mm radius
    (a leading edge) the chords of 4 points/mm sag 0.002 mm towards the surface; the
    points are dense enough there for ``TOOLPATH.centre_chord_scallop_fraction``."""
    from blade_cam.tolerances import TOOLPATH

    V, F, lab = cylinder(radius=1.0, height=20.0, sections=256, rings=21)
    tool = default_tool()
    r, h = tool.radius_mm, 0.002
    tol = TOOLPATH.centre_chord_scallop_fraction * h
    kw = {"scallop_mm": h, "span_axis": (0, 0, 1), "span_range": (0.45, 0.55)}
    query = MeshQuery(V, F)

    def sag(path):
        c = evaluate(path, V, F).centre
        same = path.pass_id[1:] == path.pass_id[:-1]
        mid = 0.5 * (c[1:] + c[:-1])[same]
        return r - query.closest(mid, signed=True).distance.min()

    dense = isoparametric_finishing(V, F, lab, tool, **kw)
    assert sag(dense) <= tol + 1e-4
    plain = isoparametric_finishing(V, F, lab, tool, chord_tolerance_mm=np.inf, **kw)
    assert sag(plain) > 3 * tol  # the step alone: 0.25 mm chords on a 4 mm centre circle
    coarse = isoparametric_finishing(V, F, lab, tool, chord_tolerance_mm=0.01, **kw)
    assert len(plain) <= len(coarse) < len(dense)
    with pytest.raises(BladeCamInputError, match="chord_tolerance_mm"):
        isoparametric_finishing(V, F, lab, tool, chord_tolerance_mm=0.0, **kw)
