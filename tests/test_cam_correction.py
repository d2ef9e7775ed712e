"""Correct, then check: lift, tilt, named refusals and re-routed links on plates and walls."""

import numpy as np
import pytest
import trimesh

from blade_cam.cam.correction import correct_program
from blade_cam.cam.gouge import check_gouge
from blade_cam.cam.links import rapid_clearance, safe_links, stock_clearance
from blade_cam.cam.program import ClProgram, Motion
from blade_cam.cam.sweep import sweep_verify
from blade_cam.cam.tools import BallEndMill
from blade_cam.errors import ToolpathGougeError
from blade_cam.geometry.closest_point import MeshQuery

TOOL = BallEndMill(diameter_mm=6.0, flute_length_mm=12.0, shank_diameter_mm=6.0)


def boxes(*specs):
    """Closed boxes (separate shells) from (centre, extents) pairs, finely triangulated."""
    meshes = []
    for centre, extents in specs:
        m = trimesh.creation.box(extents=extents)
        m.apply_translation(centre)
        for _ in range(2):
            m = m.subdivide()
        meshes.append(m)
    m = trimesh.util.concatenate(meshes)
    return np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)


def plate():
    """40 x 40 x 10 mm, top at z = 0."""
    return boxes(((0.0, 0.0, -5.0), (40.0, 40.0, 10.0)))


def program(tips, motion, axes=None, tool=TOOL):
    tips = np.asarray(tips, dtype=float)
    axes = np.tile([0.0, 0.0, 1.0], (len(tips), 1)) if axes is None else np.asarray(axes)
    return ClProgram(
        tip=tips,
        axis=axes,
        motion=np.asarray(motion, dtype=np.int8),
        feed_mm_per_min=np.full(len(tips), 1000.0),
        tool=tool,
    )


def dipping_pass(depth_mm, *, x0=-8.0, x1=8.0, n=33):
    """A pass along x on the top, the middle points driven ``depth_mm`` into the plate."""
    x = np.linspace(x0, x1, n)
    z = np.where(np.abs(x) < 2.0, -depth_mm, 0.0)
    tips = [(x0, 0.0, 10.0)] + [(xi, 0.0, zi) for xi, zi in zip(x, z, strict=True)]
    tips += [(x1, 0.0, 10.0)]
    motion = [Motion.RAPID] + [Motion.FEED] * n + [Motion.RAPID]
    return program(tips, motion)


def test_a_gouge_on_a_plate_is_corrected_by_lifting_the_balls():
    V, F = plate()
    prog = dipping_pass(0.05)
    with pytest.raises(ToolpathGougeError):
        check_gouge(prog, V, F)
    fixed, rep = correct_program(prog, V, F)
    assert rep.n_lifted > 0 and rep.n_dropped == 0
    assert rep.max_lift_mm == pytest.approx(0.05, abs=2e-3)
    assert rep.gouge.max_penetration_mm <= 0.005
    # The independent sweep agrees: no gouge, and the lifted balls sit on the top.
    sw = sweep_verify(fixed, V, F)
    assert sw.gouge_mm <= 0.005
    lifted = np.abs(prog.tip[:, 0]) < 2.0
    assert np.allclose(fixed.tip[lifted, 2], 0.0, atol=2e-3)
    # Points beyond the gouging moves stay where they were; their neighbours rise a little.
    far = np.abs(prog.tip[:, 0]) > 2.6
    assert np.array_equal(fixed.tip[far], prog.tip[far])
    assert np.all(fixed.tip[~far & ~lifted, 2] - prog.tip[~far & ~lifted, 2] <= 0.052)


def test_a_shank_touching_a_wall_is_corrected_by_tilting_the_axis():
    # A wall (separate shell) 3.5 mm beside the pass; a shank of Ø10 above the flutes.
    V, F = boxes(((0.0, 0.0, -5.0), (40.0, 40.0, 10.0)), ((7.0, 0.0, 15.5), (7.0, 40.0, 30.0)))
    tool = BallEndMill(diameter_mm=6.0, flute_length_mm=12.0, shank_diameter_mm=10.0)
    y = np.linspace(-5.0, 5.0, 11)
    tips = [(0.0, y[0], 10.0)] + [(0.0, yi, 0.0) for yi in y] + [(0.0, y[-1], 10.0)]
    # Start and end above the plate but clear of the wall (tilted like the cut).
    motion = [Motion.FEED] + [Motion.FEED] * len(y) + [Motion.FEED]
    prog = program(tips, motion, tool=tool)
    with pytest.raises(ToolpathGougeError, match="tool body"):
        check_gouge(prog, V, F)
    fixed, rep = correct_program(prog, V, F)
    assert rep.n_tilted > 0 and rep.n_dropped == 0
    assert 0 < rep.max_tilt_deg <= 30.0
    tilted = fixed.axis[1:-1]
    assert np.all(tilted[:, 0] < 0.0)  # away from the wall at +x
    # The ball centres did not move.
    c0 = prog.tip + 3.0 * prog.axis
    c1 = fixed.tip + 3.0 * fixed.axis
    assert np.allclose(c0, c1, atol=1e-9)
    assert sweep_verify(fixed, V, F).body_hits == ()


def test_on_a_3axis_machine_the_tool_is_not_tilted_and_the_point_is_named():
    from blade_cam.cam.machines import get_machine

    V, F = boxes(((0.0, 0.0, -5.0), (40.0, 40.0, 10.0)), ((7.0, 0.0, 15.5), (7.0, 40.0, 30.0)))
    tool = BallEndMill(diameter_mm=6.0, flute_length_mm=12.0, shank_diameter_mm=10.0)
    tips = [(-8.0, 0.0, 10.0), (-8.0, 0.0, 0.0), (-4.0, 0.0, 0.0), (0.0, 0.0, 0.0)]
    tips += [(-8.0, 0.0, 10.0)]
    motion = [Motion.RAPID, Motion.FEED, Motion.FEED, Motion.FEED, Motion.FEED]
    fixed, rep = correct_program(
        program(tips, motion, tool=tool), V, F, machine=get_machine("generic-3axis")
    )
    assert rep.n_tilted == 0
    assert rep.n_dropped == 1
    (d,) = rep.dropped
    assert d["move"] == 3 and d["tip"] == [0.0, 0.0, 0.0]
    assert "tool body" in d["why"] and d["amount_mm"] > 0
    assert rep.uncut_length_mm == pytest.approx(4.0 + 0.0, abs=1e-9) or rep.uncut_length_mm > 0
    assert np.all(np.abs(fixed.tip[fixed.motion == Motion.FEED][:, 0]) > 1e-9)


def test_an_uncorrectable_gouge_is_dropped_and_named_not_the_whole_program():
    V, F = plate()
    prog = dipping_pass(2.5)  # deeper than the largest lift (1 mm)
    fixed, rep = correct_program(prog, V, F)
    assert rep.n_dropped > 0
    assert all("lift more than" in d["why"] for d in rep.dropped)
    assert all(d["amount_mm"] > 1.0 for d in rep.dropped)
    assert rep.uncut_length_mm > 0
    assert rep.gouge.max_penetration_mm <= 0.005
    assert sweep_verify(fixed, V, F).gouge_mm <= 0.005
    # Every point deep: nothing is left, refused with the move named.
    deep = program([(-8, 0, 10), (-8, 0, -2.5), (8, 0, -2.5), (8, 0, 10)], [0, 1, 1, 0])
    with pytest.raises(ToolpathGougeError, match=r"move \d+ \(feed\).*no move"):
        correct_program(deep, V, F)


def test_a_link_that_would_cross_the_part_is_rerouted():
    # Two cuts on either side of a tall block; the direct rapid between them crosses it.
    V, F = boxes(((0.0, 0.0, -5.0), (60.0, 40.0, 10.0)), ((0.0, 0.0, 10.5), (6.0, 40.0, 20.0)))
    tips = [
        (-15, 0, 10),
        (-15, 0, 0),
        (-10, 0, 0),
        (-10, 0, 5),  # piece 1, retract
        (10, 0, 5),
        (10, 0, 0),
        (15, 0, 0),
        (15, 0, 10),  # direct link, piece 2
    ]
    motion = [0, 1, 1, 1, 0, 1, 1, 0]
    prog = program(tips, motion)
    assert sweep_verify(prog, V, F).links_inside == (4,)
    fixed, changed = safe_links(prog, V, F)
    assert changed >= 1
    q = MeshQuery(V, F)
    assert np.all(rapid_clearance(fixed, [q]) >= 0)
    sw = sweep_verify(fixed, V, F)
    assert sw.links_inside == () and sw.gouge_mm <= 1e-9
    # The cuts themselves are unchanged.
    cut = fixed.tip[fixed.motion == Motion.FEED]
    assert any(np.allclose(c, (-10, 0, 0)) for c in cut)
    assert any(np.allclose(c, (15, 0, 0)) for c in cut)


def test_on_a_3axis_machine_a_shank_touch_is_corrected_by_a_shift_across_the_axis():
    from blade_cam.cam.machines import get_machine

    # A ledge (separate shell) from z = 10.5 up, 3.5 mm beside the pass; shank Ø8.
    V, F = boxes(((0.0, 0.0, -5.0), (40.0, 40.0, 10.0)), ((7.0, 0.0, 20.5), (7.0, 40.0, 20.0)))
    tool = BallEndMill(diameter_mm=6.0, flute_length_mm=12.0, shank_diameter_mm=8.0)
    y = np.linspace(-5.0, 5.0, 11)
    tips = [(0.0, y[0], 0.0)] + [(0.0, yi, 0.0) for yi in y]
    prog = program(tips, [Motion.FEED] * len(tips), tool=tool)
    fixed, rep = correct_program(prog, V, F, machine=get_machine("generic-3axis"))
    assert rep.n_tilted == 0 and rep.n_dropped == 0 and rep.n_lifted > 0
    assert rep.max_lift_mm == pytest.approx(0.5, abs=0.01)
    np.testing.assert_allclose(fixed.axis, prog.axis)  # still vertical
    np.testing.assert_allclose(fixed.tip[:, 0], -0.5, atol=0.01)  # moved away from the ledge
    assert sweep_verify(fixed, V, F).body_hits == ()


def test_an_approach_into_the_uncut_stock_becomes_a_feed_move():
    # Stock 2 mm above the plate; the approach rapid ends 1 mm above the plate, inside it.
    V, F = plate()
    dep = V.copy()
    dep[np.abs(V[:, 2]) < 1e-9, 2] += 2.0
    tips = [(0, 0, 10), (0, 0, 1), (0, 0, 0), (5, 0, 0), (5, 0, 10)]
    prog = program(tips, [0, 0, 1, 1, 0])
    alone, _ = safe_links(prog, V, F)
    assert alone.motion[1] == Motion.RAPID  # 1 mm above the target: clear of it
    fixed, changed = safe_links(prog, V, F, deposited_V=dep)
    assert changed >= 1 and fixed.motion[1] == Motion.FEED
    assert fixed.feed_mm_per_min[1] == TOOL.plunge_feed_mm_per_min
    np.testing.assert_allclose(fixed.tip, prog.tip)  # same route, slower


def test_stock_points_count_until_a_feed_ball_has_cut_them():
    # A weld bump scanned 0.8 mm above the plate; a rapid passes through it at z = 0.5.
    V, F = plate()
    bump = np.array([[0.0, 0.0, 0.8], [0.5, 0.0, 0.7]])
    over = [(-30, 0, 0.5), (30, 0, 0.5)]
    cut = [(0, 0, 10), (0, 0, 0), (0, 0, 10)]  # a plunge whose ball takes the bump
    before = program(over + cut, [0, 0, 0, 1, 0])
    after = program(cut + over, [0, 1, 0, 0, 0])
    assert stock_clearance(before, bump)[1] < 0
    assert np.all(stock_clearance(after, bump) >= 0)
    fixed, changed = safe_links(before, V, F, stock_points=bump)
    assert changed >= 1
    assert sweep_verify(fixed, V, F, deposit_points=bump).links_inside == ()


def test_a_corrected_program_the_machine_fit_turns_is_checked_again_as_fitted():
    from blade_cam.cam.machines import Setup, get_machine
    from blade_cam.cam.repair import Deposit, correct_programs
    from blade_cam.errors import ToolpathGougeError

    # A wall 3.2 mm beside the ball centres; the Ø10 shank clears it only tilted away.
    V, F = boxes(((0.0, 0.0, -5.0), (40.0, 40.0, 10.0)), ((6.0, 0.0, 10.0), (4.0, 40.0, 20.0)))
    tool = BallEndMill(diameter_mm=6.0, flute_length_mm=12.0, shank_diameter_mm=10.0)
    a = np.array([-0.5, 0.0, np.sqrt(0.75)])  # 30° away from the wall
    centres = np.array([(0.8, y, 3.0) for y in np.linspace(-5.0, 5.0, 11)])
    prog = program(centres - 3.0 * a, [Motion.FEED] * 11, axes=np.tile(a, (11, 1)), tool=tool)
    deposit = Deposit(np.ones(len(V), bool), np.zeros(len(V)), V.copy())
    planned = [(1, Setup.identity(), prog)]
    q = MeshQuery(V, F)
    five = get_machine("generic-5axis-ac-trt")  # the fit keeps the axes: nothing to recheck
    [(_, _, kept)], _ = correct_programs(planned, V, F, tool, deposit, five, query=q)
    np.testing.assert_allclose(kept.axis, prog.axis)
    # A 3-axis machine holds the tool vertical: then the shank is in the wall.
    with pytest.raises(ToolpathGougeError, match="tool body"):
        correct_programs(planned, V, F, tool, deposit, get_machine("generic-3axis"), query=q)


def test_the_approach_and_retract_of_a_tilted_cut_are_tilted_with_it():
    # The wall test with clipping's links: clearance and lead points above the first and
    # last cut (rapid), straight along the untilted axis. Tilting the cut away from the
    # wall must carry its approach and retract with it, else the rapid down the old axis
    # runs the shank into the wall (a shrouded tip's first approach did).
    V, F = boxes(((0.0, 0.0, -5.0), (40.0, 40.0, 10.0)), ((7.0, 0.0, 15.5), (7.0, 40.0, 30.0)))
    tool = BallEndMill(diameter_mm=6.0, flute_length_mm=12.0, shank_diameter_mm=10.0)
    y = np.linspace(-5.0, 5.0, 11)
    tips = [(0.0, y[0], 6.0), (0.0, y[0], 1.0)] + [(0.0, yi, 0.0) for yi in y]
    tips += [(0.0, y[-1], 1.0), (0.0, y[-1], 6.0)]
    motion = [Motion.RAPID, Motion.RAPID] + [Motion.FEED] * (len(y) + 1) + [Motion.RAPID]
    prog = program(tips, motion, tool=tool)
    fixed, rep = correct_program(prog, V, F)
    assert rep.n_tilted > 0 and rep.n_dropped == 0
    first, last = 2, 2 + len(y) - 1
    # The approach turned with the first cut about its ball centre: same axis, and the
    # lead point still 1 mm from the cut's centre along the turned normal.
    for m, j in ((0, first), (1, first), (len(fixed) - 1, last + 1)):
        np.testing.assert_allclose(fixed.axis[m], fixed.axis[j], atol=1e-9)
    c_cut = fixed.tip[first] + 3.0 * fixed.axis[first]
    c_lead = fixed.tip[1] + 3.0 * fixed.axis[1]
    assert np.linalg.norm(c_lead - c_cut) == pytest.approx(1.0, abs=1e-9)
    assert fixed.axis[1][0] < -0.05  # away from the wall, like the cut
    sw = sweep_verify(fixed, V, F)
    assert sw.body_hits == () and sw.gouge_mm <= 0.005
