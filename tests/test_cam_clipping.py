"""Tests of the deposit mask and of clipping transferred paths into a linked program."""

import numpy as np
import pytest

from blade_cam.cam.clipping import clip_to_region
from blade_cam.cam.deposit import deposit_excess, deposit_mask, geodesic_distance
from blade_cam.cam.gouge import check_gouge, sample_segments
from blade_cam.cam.program import Motion
from blade_cam.cam.toolpath import bind, evaluate
from blade_cam.cam.tools import default_tool
from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery


def plate(nx=41, ny=21, lx=40.0, ly=20.0):
    x, y = np.linspace(0, lx, nx), np.linspace(0, ly, ny)
    X, Y = np.meshgrid(x, y, indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return V, np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])


def box():
    import trimesh

    m = trimesh.creation.box(extents=(40.0, 30.0, 10.0))
    for _ in range(5):
        m = m.subdivide()
    return np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)


def raster(V, F, *, ys, x0=2.0, x1=38.0, n=73, zigzag=False):
    pts, pid, mot = [], [], []
    for k, y in enumerate(ys):
        x = np.linspace(x0, x1, n)
        if zigzag and k % 2:
            x = x[::-1]
        pts.append(np.column_stack([x, np.full(n, y), np.zeros(n)]))
        pid.append(np.full(n, k))
        m = np.ones(n, np.int8)
        m[0] = Motion.RAPID
        mot.append(m)
    P = np.vstack(pts)
    return bind(
        P,
        np.tile([0, 0, 1.0], (len(P), 1)),
        V,
        F,
        tool=default_tool(),
        pass_id=np.concatenate(pid),
        motion=np.concatenate(mot),
        name="raster",
    )


# ---- deposit mask -------------------------------------------------------------------------


def test_deposit_mask_finds_the_bump_and_grows_by_the_margin():
    V, F = box()
    rng = np.random.default_rng(0)
    # Scan of the top face (z = 5): a 0.5 mm deposit on |x|, |y| < 4, small noise elsewhere.
    P = np.column_stack(
        [rng.uniform(-19, 19, 20000), rng.uniform(-14, 14, 20000), np.full(20000, 5.0)]
    )
    bump = (np.abs(P[:, 0]) < 4) & (np.abs(P[:, 1]) < 4)
    P[bump, 2] += 0.5
    P[:, 2] += rng.normal(0, 0.005, len(P))
    mask = deposit_mask(P, V, F, excess_tolerance_mm=0.05, blend_margin_mm=2.0)
    top = V[:, 2] > 4.99
    inner = top & (np.abs(V[:, 0]) < 3.5) & (np.abs(V[:, 1]) < 3.5)
    ring = top & (np.max(np.abs(V[:, :2]), axis=1) < 5.0)  # within 1 mm of the bump
    far = np.max(np.abs(V[:, :2]) - [4.0, 4.0], axis=1) > 2.0 + 1.3  # beyond margin + an edge
    assert mask[inner].all() and mask[ring].all()
    assert not mask[far].any() and not mask[~top].any()
    no_margin = deposit_mask(P, V, F, blend_margin_mm=0.0)
    assert (
        no_margin.sum() < mask.sum()
        and not no_margin[top & (np.max(np.abs(V[:, :2]), axis=1) > 5.5)].any()
    )


def test_isolated_scanner_outliers_are_not_deposit():
    V, F = box()
    rng = np.random.default_rng(3)
    P = np.column_stack(
        [rng.uniform(-19, 19, 20000), rng.uniform(-14, 14, 20000), np.full(20000, 5.0)]
    )
    P[:, 2] += rng.normal(0, 0.005, len(P))
    glints = rng.choice(len(P), 200, replace=False)  # 1 % outliers, 0.5-3 mm off
    P[glints, 2] += rng.uniform(0.5, 3.0, len(glints))
    assert not deposit_mask(P, V, F).any()
    raw = deposit_excess(P, V, F, outlier_mm=np.inf)
    assert raw.max() > 0.3  # without the filter the glints would read as deposit
    assert np.abs(deposit_excess(P, V, F)).max() < 0.05


def test_deposit_mask_is_empty_without_deposit_and_checks_input():
    V, F = box()
    rng = np.random.default_rng(1)
    P = np.column_stack(
        [rng.uniform(-19, 19, 3000), rng.uniform(-14, 14, 3000), np.full(3000, 5.0)]
    )
    assert not deposit_mask(P, V, F).any()
    with pytest.raises(BladeCamInputError, match="excess_tolerance_mm: expected a positive"):
        deposit_mask(P, V, F, excess_tolerance_mm=0.0)
    with pytest.raises(BladeCamInputError, match="blend_margin_mm: expected a length >= 0"):
        deposit_mask(P, V, F, blend_margin_mm=-1.0)
    with pytest.raises(BladeCamInputError, match="scan_points"):
        deposit_mask(P[:, :2], V, F)


def test_geodesic_distance_along_a_plate_is_euclidean_on_axis_lines():
    V, F = plate()
    src = np.flatnonzero((V[:, 0] == 0) & (V[:, 1] == 10))
    d = geodesic_distance(V, F, src)
    on_line = V[:, 1] == 10
    np.testing.assert_allclose(d[on_line], V[on_line, 0], atol=1e-9)


# ---- clipping -----------------------------------------------------------------------------


def test_clipping_keeps_exactly_the_points_inside_the_region():
    V, F = plate()
    path = raster(V, F, ys=[5.0, 10.0, 15.0], n=72)  # x never at 10.5 exactly
    g = evaluate(path, V, F)
    mask = V[:, 0] <= 10.0  # interpolated >= 0.5 up to x = 10.5
    prog = clip_to_region(g, path, mask, V, F, default_tool(), max_link_mm=0.0)
    on_surface = np.abs(prog.tip[:, 2]) < 1e-12
    kept = prog.tip[on_surface]
    expected = g.tip[g.tip[:, 0] <= 10.5]
    assert len(kept) == len(expected)
    np.testing.assert_allclose(
        np.sort(kept[:, 0] * 1000 + kept[:, 1]), np.sort(expected[:, 0] * 1000 + expected[:, 1])
    )
    assert np.all(prog.motion[on_surface] == Motion.FEED)


def test_rapids_stay_above_the_clearance_and_leads_are_along_the_normal():
    V, F = plate()
    tool = default_tool()
    path = raster(V, F, ys=[5.0, 10.0, 15.0])
    g = evaluate(path, V, F)
    mask = (V[:, 0] <= 10.0) | (V[:, 0] >= 30.0)  # two pieces per pass
    prog = clip_to_region(g, path, mask, V, F, tool, clearance_mm=5.0, lead_mm=1.0, max_link_mm=0.0)
    rapid = prog.motion == Motion.RAPID
    moves = np.flatnonzero(rapid[1:]) + 1  # rapid moves (from point i-1 to point i)
    along_axis = np.all(np.abs(prog.tip[moves, :2] - prog.tip[moves - 1, :2]) < 1e-12, axis=1)
    links = moves[~along_axis]
    assert links.size == 5  # between the 6 pieces
    assert np.all(prog.tip[links, 2] >= 6.0 - 1e-9) and np.all(prog.tip[links - 1, 2] >= 6.0 - 1e-9)
    # Every rapid move ends at or above the lead height; leads go straight down the normal.
    assert np.all(prog.tip[rapid, 2] >= 1.0 - 1e-9)
    lead_in = np.flatnonzero(rapid[:-1] & (prog.motion[1:] == Motion.FEED))
    np.testing.assert_allclose(prog.tip[lead_in, :2], prog.tip[lead_in + 1, :2], atol=1e-12)
    np.testing.assert_allclose(prog.tip[lead_in, 2] - prog.tip[lead_in + 1, 2], 1.0, atol=1e-12)
    np.testing.assert_allclose(prog.feed_mm_per_min[lead_in + 1], tool.plunge_feed_mm_per_min)
    check_gouge(prog, V, F, protected_mask=~mask)


def test_rapids_route_over_a_deposit_that_blocks_the_direct_link():
    V, F = plate()
    tool = default_tool()
    path = raster(V, F, ys=[10.0])
    g = evaluate(path, V, F)
    mask = (V[:, 0] <= 10.0) | (V[:, 0] >= 30.0)
    wall = (V[:, 0] > 15) & (V[:, 0] < 25)
    dep = V.copy()
    dep[wall, 2] += 12.0  # a 12 mm obstacle between the pieces
    direct = clip_to_region(g, path, mask, V, F, tool, max_link_mm=0.0)
    routed = clip_to_region(g, path, mask, V, F, tool, deposited_V=dep, max_link_mm=0.0)
    assert len(routed) > len(direct)
    rapid = routed.motion == Motion.RAPID
    seg = np.flatnonzero(rapid[1:]) + 1
    _, tips, axes = sample_segments(
        routed.tip[seg - 1], routed.tip[seg], routed.axis[seg - 1], routed.axis[seg], 0.5
    )
    d = MeshQuery(dep, F).closest(tips + tool.radius_mm * axes, signed=True).distance
    assert np.all(d >= tool.radius_mm)


def test_close_pieces_are_joined_by_feed_moves():
    V, F = plate()
    tool = default_tool()
    path = raster(V, F, ys=np.arange(5.0, 15.1, 1.0), zigzag=True)
    g = evaluate(path, V, F)
    mask = np.ones(len(V), bool)
    linked = clip_to_region(g, path, mask, V, F, tool)
    apart = clip_to_region(g, path, mask, V, F, tool, max_link_mm=0.0)
    n_rapid = lambda p: int(np.sum(p.motion == Motion.RAPID))  # noqa: E731
    assert n_rapid(linked) == 3 and n_rapid(apart) == 3 * 11  # approach, lead-in, retract
    check_gouge(linked, V, F)


def test_closed_passes_wrap_around_their_seam():
    import trimesh

    m = trimesh.creation.cylinder(radius=10.0, height=20.0, sections=128)
    V, F = np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)
    th = np.linspace(0, 2 * np.pi, 129)
    P = np.column_stack([10 * np.cos(th), 10 * np.sin(th), np.zeros(129)])
    P[-1] = P[0]
    n = np.column_stack([np.cos(th), np.sin(th), np.zeros(129)])
    mot = np.ones(129, np.int8)
    mot[0] = 0
    path = bind(P, n, V, F, tool=default_tool(), motion=mot)
    g = evaluate(path, V, F)
    mask = V[:, 0] > 5.0  # a region across the seam at theta = 0
    prog = clip_to_region(g, path, mask, V, F, default_tool())
    cut = prog.motion == Motion.FEED
    # One piece only: two rapids to approach, two to leave none (no second piece).
    assert int(np.sum(~cut)) == 3  # clear-in, lead-in start, retract
    assert np.all(g.contact[:, 0][np.isin(np.arange(129), [0, 128])] > 5)


def test_clip_rejects_bad_input():
    V, F = plate()
    path = raster(V, F, ys=[10.0])
    g = evaluate(path, V, F)
    tool = default_tool()
    mask = np.ones(len(V), bool)
    with pytest.raises(BladeCamInputError, match="vertex_mask: expected"):
        clip_to_region(g, path, mask[:-1], V, F, tool)
    with pytest.raises(BladeCamInputError, match="clearance_mm: expected a positive"):
        clip_to_region(g, path, mask, V, F, tool, clearance_mm=0.0)
    with pytest.raises(BladeCamInputError, match="geometry: expected the PathGeometry"):
        clip_to_region(evaluate(raster(V, F, ys=[1.0, 2.0]), V, F), path, mask, V, F, tool)
    with pytest.raises(BladeCamInputError, match="mask_threshold"):
        clip_to_region(g, path, mask, V, F, tool, mask_threshold=0.0)
    with pytest.raises(BladeCamInputError, match="deposited_V: expected"):
        clip_to_region(g, path, mask, V, F, tool, deposited_V=V[:5])
    assert len(clip_to_region(g, path, np.zeros(len(V), bool), V, F, tool)) == 0


def test_clipping_handles_100k_points():
    # Timing lives in benchmarks/bench_cam.py; here only that a large path clips correctly.
    V, F = plate(nx=201, ny=101)
    ys = np.linspace(1.0, 19.0, 100)
    path = raster(V, F, ys=ys, x0=1.0, x1=39.0, n=1000, zigzag=True)
    g = evaluate(path, V, F)
    mask = (V[:, 0] - 20) ** 2 + (V[:, 1] - 10) ** 2 < 64  # a disc: ~200 pieces
    prog = clip_to_region(g, path, mask, V, F, default_tool())
    assert len(prog) > 1000


def test_a_small_cluster_of_glints_is_not_deposit_but_a_weld_patch_is():
    V, F = box()
    rng = np.random.default_rng(4)
    P = np.column_stack(
        [rng.uniform(-19, 19, 40000), rng.uniform(-14, 14, 40000), np.full(40000, 5.0)]
    )
    glints = (np.abs(P[:, 0] - 10) < 0.4) & (np.abs(P[:, 1] - 5) < 0.4)  # 0.64 mm²
    weld = (np.abs(P[:, 0] + 8) < 3) & (np.abs(P[:, 1] + 4) < 3)  # 36 mm²
    P[glints | weld, 2] += 0.5
    mask = deposit_mask(P, V, F, blend_margin_mm=0.0)
    top = V[:, 2] > 4.99
    near_glints = top & (np.abs(V[:, 0] - 10) < 1.0) & (np.abs(V[:, 1] - 5) < 1.0)
    in_weld = top & (np.abs(V[:, 0] + 8) < 2.5) & (np.abs(V[:, 1] + 4) < 2.5)
    assert not mask[near_glints].any()
    assert mask[in_weld].all()
    # With no area floor the glints would seed a region.
    assert deposit_mask(P, V, F, blend_margin_mm=0.0, min_area_mm2=0.0)[near_glints].any()
