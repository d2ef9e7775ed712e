"""Tests of the gouge / collision check and of settling balls on a faceted mesh."""

import numpy as np
import pytest

from blade_cam.cam.gouge import check_gouge, settle
from blade_cam.cam.program import ClProgram, Motion
from blade_cam.cam.toolpath import bind, evaluate
from blade_cam.cam.tools import BallEndMill, default_tool
from blade_cam.errors import BladeCamInputError, ToolpathGougeError
from blade_cam.geometry.closest_point import MeshQuery


def plate(nx=21, ny=11, lx=20.0, ly=10.0):
    x, y = np.linspace(0, lx, nx), np.linspace(0, ly, ny)
    X, Y = np.meshgrid(x, y, indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return V, np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])


def icosphere(subdivisions=2, radius=10.0):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)


def program(tips, axes=None, motion=None, tool=None):
    tips = np.asarray(tips, dtype=float)
    k = len(tips)
    axes = np.tile([0, 0, 1.0], (k, 1)) if axes is None else np.asarray(axes, dtype=float)
    motion = np.ones(k, np.int8) if motion is None else np.asarray(motion, np.int8)
    feed = np.where(motion == Motion.FEED, 1000.0, 0.0)
    return ClProgram(
        tip=tips, axis=axes, motion=motion, feed_mm_per_min=feed, tool=tool or default_tool()
    )


def test_a_clean_pass_on_a_plate_passes_with_its_report():
    V, F = plate()
    tips = [[2, 5, 10], [2, 5, 0], [10, 5, 0], [18, 5, 0], [18, 5, 10]]
    rep = check_gouge(program(tips, motion=[0, 1, 1, 1, 0]), V, F)
    assert rep.moves_checked == 5 and rep.samples_checked > 20
    assert abs(rep.min_clearance_mm) < 1e-12 and rep.max_penetration_mm < 1e-12
    assert rep.min_rapid_clearance_mm == pytest.approx(0.0, abs=1e-12)
    assert rep.min_body_clearance_mm >= 0.0 and not rep.region_checked
    assert set(rep.to_dict()) >= {"moves_checked", "min_clearance_mm"}


def test_a_tip_driven_into_the_plate_is_refused_naming_the_move():
    V, F = plate()
    tips = [[2, 5, 0], [6, 5, 0], [10, 5, -0.1], [14, 5, 0]]
    with pytest.raises(
        ToolpathGougeError, match=r"move 2 \(feed\): the ball gouges .* by 0\.1000 mm"
    ):
        check_gouge(program(tips), V, F)
    # Within the tolerance it passes.
    ok = [[2, 5, 0], [10, 5, -0.004]]
    assert check_gouge(program(ok), V, F).max_penetration_mm == pytest.approx(0.004)


def test_deep_penetrations_count_through_the_signed_distance():
    import trimesh

    m = trimesh.creation.box(extents=(20.0, 20.0, 20.0)).subdivide().subdivide()
    V, F = np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)
    tips = [[0, 0, 15.0], [0, 0, 11.0], [0, 0, 7.0]]  # ends 3 mm deep into the top face z = 10
    with pytest.raises(ToolpathGougeError, match=r"move 2 \(feed\).*by 3\.0000 mm"):
        check_gouge(program(tips), V, F)


def test_a_rapid_touching_the_part_is_refused():
    V, F = plate()
    tips = [[2, 5, 10], [2, 5, -0.2], [10, 5, 0.0]]
    with pytest.raises(ToolpathGougeError, match=r"move 1 \(rapid\): a rapid move runs the ball"):
        check_gouge(program(tips, motion=[0, 0, 1]), V, F)


def test_the_shank_is_checked_against_the_model():
    import trimesh

    Vp, Fp = plate()
    cube = trimesh.creation.box(extents=(4.0, 4.0, 4.0))
    Vc = np.asarray(cube.vertices) + [10.0, 5.0, 12.0]
    V = np.vstack([Vp, Vc])
    F = np.vstack([Fp, np.asarray(cube.faces) + len(Vp)])
    tips = [[6, 5, 0], [10, 5, 0], [14, 5, 0]]  # the shank passes through the cube above
    # 1 mm, read by covering spheres at most CORRECTION.body_sliver_mm (0.001) low.
    with pytest.raises(
        ToolpathGougeError, match=r"move 0 \(feed\): the tool body .* by 1\.00[01]\d mm"
    ):
        check_gouge(program(tips), V, F)
    rep = check_gouge(program(tips), V, F, check_body=False)
    assert np.isinf(rep.min_body_clearance_mm)
    short = BallEndMill(
        diameter_mm=6.0, flute_length_mm=6.0, shank_diameter_mm=6.0, overall_length_mm=6.5
    )
    check_gouge(program(tips, tool=short), V, F)  # too short to reach the cube


def test_cutting_protected_surface_is_refused():
    V, F = plate()
    protected = V[:, 0] > 12.0
    with pytest.raises(ToolpathGougeError, match=r"move 1 \(feed\): cuts protected \(undamaged\)"):
        check_gouge(program([[2, 5, 0], [18, 5, 0]]), V, F, protected_mask=protected)
    rep = check_gouge(program([[2, 5, 0], [11, 5, 0]]), V, F, protected_mask=protected)
    assert rep.region_checked
    # Lifted above the protected surface it does not cut it.
    check_gouge(program([[14, 5, 0.5], [18, 5, 0.5]]), V, F, protected_mask=protected)


def test_check_gouge_rejects_bad_input():
    V, F = plate()
    p = program([[2, 5, 0], [4, 5, 0]])
    with pytest.raises(BladeCamInputError, match="program: expected a ClProgram"):
        check_gouge("p", V, F)
    with pytest.raises(BladeCamInputError, match="tolerance_mm"):
        check_gouge(p, V, F, tolerance_mm=-1.0)
    with pytest.raises(BladeCamInputError, match="sample_fraction"):
        check_gouge(p, V, F, sample_fraction=0.0)
    with pytest.raises(BladeCamInputError, match="protected_mask: expected"):
        check_gouge(p, V, F, protected_mask=np.zeros(3, bool))
    empty = ClProgram(
        np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int8), np.zeros(0), default_tool()
    )
    assert check_gouge(empty, V, F).moves_checked == 0


def test_settle_removes_facet_gouges_of_interpolated_normals():
    V, F = icosphere(1)  # coarse: interpolated normals differ from face normals by ~10 degrees
    th = np.linspace(0, 2 * np.pi, 200)
    d = np.column_stack([np.cos(th), np.sin(th), 0.2 * np.ones(200)])
    d /= np.linalg.norm(d, axis=1)[:, None]
    path = bind(10 * d, d, V, F, tool=default_tool(), name="ring")
    g = evaluate(path, V, F)

    def prog(geo):
        return ClProgram(
            geo.tip,
            geo.axis,
            np.ones(len(geo.tip), np.int8),
            np.full(len(geo.tip), 1e3),
            default_tool(),
        )

    with pytest.raises(ToolpathGougeError, match="the ball gouges"):
        check_gouge(prog(g), V, F)
    settled = settle(path, V, F)
    g2 = evaluate(settled, V, F)
    dist = MeshQuery(V, F).closest(g2.centre, signed=True).distance
    np.testing.assert_allclose(dist, 3.0, atol=2e-5)
    np.testing.assert_allclose(g2.axis, g.axis, atol=1e-12)
    assert settled.centre_local is not None and len(settled) == len(path)
    # The moves between the settled points may still cut the facet edges slightly.
    rep = check_gouge(prog(g2), V, F, tolerance_mm=0.05)
    assert rep.max_penetration_mm < 0.05


def test_settling_a_settled_path_again_lifts_no_ball_a_second_time():
    # A path settled on the nominal is settled again on the deformed model (repair's
    # transfer step): on the same facets its balls must stay where they are, touching.
    V, F = icosphere(1)
    th = np.linspace(0, 2 * np.pi, 200)
    d = np.column_stack([np.cos(th), np.sin(th), 0.2 * np.ones(200)])
    d /= np.linalg.norm(d, axis=1)[:, None]
    once = settle(bind(10 * d, d, V, F, tool=default_tool(), name="ring"), V, F)
    assert once.offset_mm.max() > 0.05  # the coarse facets did lift the balls
    twice = settle(once, V, F)
    np.testing.assert_allclose(twice.offset_mm, once.offset_mm, atol=1e-9)
    c1, c2 = evaluate(once, V, F).centre, evaluate(twice, V, F).centre
    np.testing.assert_allclose(c2, c1, atol=1e-9)
    dist = MeshQuery(V, F).closest(c2, signed=True).distance
    np.testing.assert_allclose(dist, 3.0, atol=2e-5)


def _turn_past_a_post(deg=30.0, y=0.0):
    """A tool turning about its ball centre (origin) from -deg to +deg in the x-z plane,
    and a post (closed box, 2 mm square, y off the plane) above the centre that only the
    upright tool's shank comes near."""
    import trimesh

    post = trimesh.creation.box(extents=(2.0, 2.0, 20.0))
    post.apply_translation((0.0, y, 40.0))
    V, F = np.asarray(post.vertices), np.asarray(post.faces, dtype=np.int64)
    s, c = np.sin(np.radians(deg)), np.cos(np.radians(deg))
    axes = np.array([[-s, 0.0, c], [s, 0.0, c]])
    tool = default_tool()
    return V, F, -tool.radius_mm * axes, axes, tool


def test_a_shank_crossing_a_post_between_two_clear_points_is_refused():
    # Both points clear the post; half-way the upright shank runs through it.
    # The check used to look at the points only (and passed); the sweep sees the move.
    from blade_cam.cam.gouge import body_clearance
    from blade_cam.cam.sweep import sweep_verify

    V, F, tips, axes, tool = _turn_past_a_post()
    prog = program(tips, axes=axes, tool=tool)
    assert np.all(body_clearance(tips, axes, tool, MeshQuery(V, F))[0] > 0.0)
    with pytest.raises(ToolpathGougeError, match=r"move 1 \(feed\): the tool body"):
        check_gouge(prog, V, F)
    assert sweep_verify(prog, V, F).body_hits == (1,)


def test_the_swept_body_bound_is_a_lower_bound_within_the_resolution():
    # The post 0.2 mm beside the upright shank, clear of it at both ends of a 20-deg turn:
    # the bound over the move is below the densely sampled clearance and within the
    # sliver and resolution of it (the start pose alone clears by more than 0.3 mm).
    from blade_cam.cam.gouge import slerp_axes, swept_body_clearance

    V, F, tips, axes, tool = _turn_past_a_post(deg=10.0, y=4.2)
    q = MeshQuery(V, F)
    u = np.linspace(0.0, 1.0, 401)
    a = slerp_axes(np.repeat(axes[:1], len(u), 0), np.repeat(axes[1:], len(u), 0), u)
    t = -tool.radius_mm * a
    h = np.linspace(tool.flute_length_mm, tool.overall_length_mm, 481)
    pts = (t[:, None, :] + h[None, :, None] * a[:, None, :]).reshape(-1, 3)
    dense = float((q.closest(pts, signed=True).distance - tool.shank_radius_mm).min())
    assert dense == pytest.approx(0.2, abs=1e-9)
    # Refined until proven above the floor (within sliver 0.001 + resolution / 2 = 0.002).
    got, _ = swept_body_clearance(tips, axes, np.array([1]), tool, q, floor=0.197)
    assert 0.197 <= got[0] <= 0.2 + 1e-9
    assert swept_body_clearance(tips, axes, np.array([1]), tool, q, floor=0.0)[0][0] >= 0.0
    assert swept_body_clearance(tips, axes, np.array([0]), tool, q, floor=0.3)[0][0] > 0.3


def test_a_rapid_behind_a_loose_triangle_is_not_refused():
    # Debris above a closed part: one loose triangle facing down; the closest feature's
    # pseudo-normal reads 'inside' (-11 mm) above it, where no surface is within the tool.
    # The rapid used to be refused ("runs the ball into the part by 14 mm"); the sweep's
    # winding-number sign finds it clear. A rapid really into the part still is refused.
    from blade_cam.cam.sweep import sweep_verify

    Vs, Fs = icosphere()
    tri = np.array([[6.0, -6.0, 25.0], [-6.0, -6.0, 25.0], [0.0, 6.0, 25.0]])
    V = np.vstack([Vs, tri])
    F = np.vstack([Fs, [[len(Vs), len(Vs) + 1, len(Vs) + 2]]])
    tips = [[-3.0, 0.0, 33.0], [0.0, 0.0, 33.0], [3.0, 0.0, 33.0]]
    prog = program(tips, motion=[0, 0, 0])
    q = MeshQuery(V, F)
    assert q.closest(np.array([[0.0, 0.0, 36.0]]), signed=True).distance[0] < -10.0
    check_gouge(prog, V, F)
    assert sweep_verify(prog, V, F).links_inside == ()
    with pytest.raises(ToolpathGougeError, match=r"a rapid move runs the ball"):
        check_gouge(program([[0, 0, 33.0], [0, 0, 5.0], [0, 0, 33.0]], motion=[0, 0, 0]), V, F)
