"""Safe links: a 5-axis link round the part (clearance sphere) and what it keeps."""

import numpy as np
import pytest

from blade_cam.cam.links import rapid_clearance, safe_links
from blade_cam.cam.program import Motion
from blade_cam.cam.sweep import sweep_verify
from blade_cam.errors import ToolpathGougeError
from blade_cam.geometry.closest_point import MeshQuery
from tests.test_cam_correction import boxes, program


def test_a_tilted_link_through_the_part_goes_round_the_clearance_sphere():
    # Two cuts on opposite flanks of a block, the tool normal to each flank: the straight
    # rapid between them passes through the block, and the axes differ (no plane route).
    V, F = boxes(((0.0, 0.0, 0.0), (10.0, 30.0, 10.0)))
    s = np.sqrt(0.5)
    a, c = 0.96, 0.28  # not opposite axes: a rapid turns the tool less than 180 degrees
    tips = [(-12, 0, 6), (-5.2, 0, 1), (-5.2, 5, 1), (5.2, 5, 1), (5.2, 0, 1), (12, 0, 6)]
    axes = [(-s, 0, s), (-a, 0, c), (-a, 0, c), (a, 0, c), (a, 0, c), (s, 0, s)]
    prog = program(tips, [0, 1, 1, 0, 1, 0], axes=axes)
    assert 3 in sweep_verify(prog, V, F).links_inside
    fixed, changed = safe_links(prog, V, F)
    assert changed >= 1
    assert np.all(rapid_clearance(fixed, [MeshQuery(V, F)]) >= 0)
    sw = sweep_verify(fixed, V, F)
    assert sw.links_inside == () and sw.gouge_mm <= 1e-9
    # The route leaves along the first cut's axis and arrives along the second's, both
    # at the plunge feed; every cut point is kept.
    feed = fixed.motion == Motion.FEED
    for c in ((-5.2, 0, 1), (-5.2, 5, 1), (5.2, 5, 1), (5.2, 0, 1)):
        assert any(np.allclose(t, c) for t in fixed.tip[feed])
    assert len(fixed) > len(prog)
    assert not np.allclose(fixed.axis, fixed.axis[0])


def test_a_link_no_route_clears_that_misses_the_target_is_cut_at_the_plunge_feed():
    # The deposited part as an inside-out shell (its point reflection: every point outside
    # it reads as inside), so no rapid and no route round the part is clear of it; the
    # link never touches the target: its failing moves become plunge-feed moves, not
    # rapids left into the part.
    V, F = boxes(((0.0, 0.0, -5.0), (40.0, 40.0, 10.0)))
    Vd = 2.0 * V.mean(axis=0) - V
    tips = [(-8, 0, 10), (-8, 0, 0), (-4, 0, 0), (-4, 0, 10), (4, 0, 10), (4, 0, 2), (4, 0, 0)]
    prog = program(tips, [0, 1, 1, 0, 0, 0, 1])
    assert np.all(rapid_clearance(prog, [MeshQuery(V, F)], clearance_mm=0.0)[3:6] >= -1e-9)
    assert np.all(rapid_clearance(prog, [MeshQuery(Vd, F)])[3:6] < 0)
    fixed, changed = safe_links(prog, V, F, deposited_V=Vd)
    assert len(fixed) == len(prog) and np.array_equal(fixed.tip, prog.tip)
    assert list(fixed.motion[3:6]) == [Motion.FEED] * 3 and changed == 3
    assert np.all(fixed.feed_mm_per_min[3:6] == prog.tool.plunge_feed_mm_per_min)
    assert np.all(rapid_clearance(fixed, [MeshQuery(Vd, F)]) >= 0)


def test_a_link_into_the_target_that_no_route_clears_is_refused_by_name():
    # The rapid link between two cuts dips 1 mm into the plate; the deposited part is an
    # inside-out shell (every point outside it reads as inside), so no route round the part
    # is clear either. It used to be left as it was for the gouge check (which sees a
    # rapid's ball, not its body along the move nor the stock): a rapid inside the part.
    V, F = boxes(((0.0, 0.0, -5.0), (40.0, 40.0, 10.0)))
    Vd = 2.0 * V.mean(axis=0) - V
    tips = [(-8, 0, 10), (-8, 0, 0), (-4, 0, 0), (0, 0, -1), (4, 0, 0), (8, 0, 0)]
    prog = program(tips, [0, 1, 1, 0, 0, 1])
    clear = rapid_clearance(prog, [MeshQuery(V, F)], clearance_mm=0.0)
    assert clear[3] < -0.9 and clear[4] < -0.9
    with pytest.raises(ToolpathGougeError, match=r"move [34] \(rapid\): the tool runs 1\.0"):
        safe_links(prog, V, F, deposited_V=Vd)
    # With a part the routes can go round, the same link is re-routed, not refused.
    fixed, changed = safe_links(prog, V, F)
    assert changed >= 1
    assert np.all(rapid_clearance(fixed, [MeshQuery(V, F)]) >= 0)


def test_a_link_behind_a_loose_triangle_is_not_taken_for_a_touch():
    # Debris: one loose triangle 12 mm above the plate, facing down: above it the closest
    # feature's pseudo-normal reads 'inside' (-11 mm) though no surface is within 8 mm of
    # the ball. No route clears (inside-out deposited part), yet nothing touches: the link
    # is kept, not refused; the sweep (winding-number sign) finds it clear.
    Vp, Fp = boxes(((0.0, 0.0, -5.0), (40.0, 40.0, 10.0)))
    tri = np.array([[6.0, -6.0, 12.0], [-6.0, -6.0, 12.0], [0.0, 6.0, 12.0]])
    V = np.vstack([Vp, tri])
    F = np.vstack([Fp, [[len(Vp), len(Vp) + 1, len(Vp) + 2]]])
    Vd = np.vstack([2.0 * Vp.mean(axis=0) - Vp, tri])
    tips = [(-8, 0, 10), (-8, 0, 0), (-8, 0, 20), (0, 0, 20), (8, 0, 20), (8, 0, 0)]
    prog = program(tips, [0, 1, 0, 0, 0, 1])
    assert rapid_clearance(prog, [MeshQuery(V, F)], clearance_mm=0.0)[3] < -5.0
    fixed, _ = safe_links(prog, V, F, deposited_V=Vd)
    np.testing.assert_allclose(fixed.tip[:6], prog.tip)
    assert sweep_verify(fixed, V, F).links_inside == ()
