"""Independent sweep verifier: analytic gouge, scallop and link answers on a box."""

import numpy as np
import pytest
import trimesh

from blade_cam.cam.machines import Setup, get_machine
from blade_cam.cam.posts.gcode import post_gcode_detailed
from blade_cam.cam.program import ClProgram, Motion
from blade_cam.cam.rs274 import find_rs274, run_rs274
from blade_cam.cam.sweep import sweep_verify
from blade_cam.cam.tools import BallEndMill
from blade_cam.errors import BladeCamInputError

TOOL = BallEndMill(diameter_mm=6.0, flute_length_mm=12.0, shank_diameter_mm=6.0)


def box():
    """A 40 x 40 x 10 mm box, top face at z = 0, finely triangulated."""
    m = trimesh.creation.box(extents=(40.0, 40.0, 10.0))
    m.apply_translation((0.0, 0.0, -5.0))
    for _ in range(3):
        m = m.subdivide()
    return np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)


def vertical_program(tips, motion, feed_mm_per_min=1000.0):
    """A program of ``tips`` (k, 3) with a vertical tool axis and the given motions."""
    k = len(tips)
    return ClProgram(
        tip=np.array(tips, dtype=float),
        axis=np.tile([0.0, 0.0, 1.0], (k, 1)),
        motion=np.array(motion, dtype=np.int8),
        feed_mm_per_min=np.full(k, feed_mm_per_min),
        tool=TOOL,
    )


def raster(z_tip, stepover=1.0, half=8.0):
    """Parallel x passes over the top, tip at ``z_tip``, rapid over the part between."""
    tips, motion = [], []
    for y in np.arange(-half, half + 1e-9, stepover):
        tips += [(-half, y, 20.0), (-half, y, 2.0), (-half, y, z_tip), (half, y, z_tip)]
        tips += [(half, y, 2.0), (half, y, 20.0)]
        motion += [Motion.RAPID, Motion.RAPID, Motion.FEED, Motion.FEED, Motion.FEED]
        motion += [Motion.RAPID]
    return vertical_program(tips, motion)


def top_region(V, half=6.0):
    return (np.abs(V[:, 2]) < 1e-9) & (np.abs(V[:, 0]) <= half) & (np.abs(V[:, 1]) <= half)


def test_a_tip_below_the_plate_is_a_gouge_of_that_depth_at_that_move():
    V, F = box()
    rep = sweep_verify(raster(-0.05), V, F)
    assert rep.gouge_mm == pytest.approx(0.05, abs=1e-6)
    assert raster(-0.05).motion[rep.gouge_move] == Motion.FEED
    assert rep.links_inside == ()
    assert rep.min_link_clearance_mm == pytest.approx(2.0, abs=1e-6)


def test_material_left_between_passes_is_the_scallop():
    V, F = box()
    r, s = TOOL.radius_mm, 1.0
    scallop = r - np.sqrt(r * r - (s / 2) ** 2)
    rep = sweep_verify(raster(0.0, stepover=s), V, F, region_mask=top_region(V))
    assert rep.gouge_mm == pytest.approx(0.0, abs=1e-6)
    assert rep.material_left_mm == pytest.approx(scallop, abs=2e-3)
    assert rep.region_samples > 1000
    # Lifted by 0.03 mm, everything rises by exactly that.
    rep2 = sweep_verify(raster(0.03, stepover=s), V, F, region_mask=top_region(V))
    assert rep2.material_left_mm == pytest.approx(scallop + 0.03, abs=2e-3)
    assert rep2.gouge_mm == 0.0


def test_a_region_the_passes_do_not_reach_is_reported_uncut():
    V, F = box()
    rep = sweep_verify(raster(0.0, half=3.0), V, F, region_mask=top_region(V, half=10.0))
    assert rep.material_left_mm == np.inf
    assert 0.3 < rep.uncut_fraction < 1.0


def test_a_rapid_through_the_part_is_listed():
    V, F = box()
    p = raster(0.0)
    tips = np.vstack([p.tip, [[-30.0, 0.0, -5.0], [30.0, 0.0, -5.0]]])
    k = len(tips)
    bad = ClProgram(
        tip=tips,
        axis=np.tile([0.0, 0.0, 1.0], (k, 1)),
        motion=np.r_[p.motion, [Motion.RAPID, Motion.RAPID]].astype(np.int8),
        feed_mm_per_min=np.full(k, 1000.0),
        tool=TOOL,
    )
    rep = sweep_verify(bad, V, F)
    assert rep.links_inside == (k - 1,)
    assert rep.min_link_clearance_mm == pytest.approx(-5.0, abs=1e-6)
    # A rapid passing 1 mm over the top is fine without, listed with a 2 mm clearance.
    over = ClProgram(
        tip=np.array([[-30.0, 0.0, 1.0], [30.0, 0.0, 1.0]]),
        axis=np.tile([0.0, 0.0, 1.0], (2, 1)),
        motion=np.array([Motion.RAPID, Motion.RAPID], dtype=np.int8),
        feed_mm_per_min=np.full(2, 1000.0),
        tool=TOOL,
    )
    assert sweep_verify(over, V, F).links_inside == ()
    assert sweep_verify(over, V, F, clearance_mm=2.0).links_inside == (1,)


def test_a_rapid_grazing_only_the_deposit_points_is_listed():
    V, F = box()
    over = ClProgram(
        tip=np.array([[-30.0, 0.0, 0.5], [30.0, 0.0, 0.5]]),
        axis=np.tile([0.0, 0.0, 1.0], (2, 1)),
        motion=np.array([Motion.RAPID, Motion.RAPID], dtype=np.int8),
        feed_mm_per_min=np.full(2, 1000.0),
        tool=TOOL,
    )
    bump = np.array([[0.0, 0.0, 0.8], [0.5, 0.0, 0.7]])
    assert sweep_verify(over, V, F).links_inside == ()
    assert sweep_verify(over, V, F, deposit_points=bump).links_inside == (1,)


def test_a_shank_sweeping_through_a_wall_is_a_body_hit():
    V, F = box()
    # Tool lying nearly flat: the ball is above the top, the shank dives into the box.
    axis = np.array([1.0, 0.0, -0.3]) / np.linalg.norm([1.0, 0.0, -0.3])
    prog = ClProgram(
        tip=np.array([[-25.0, 0.0, 4.0], [-25.0, 5.0, 4.0]]),
        axis=np.tile(axis, (2, 1)),
        motion=np.array([Motion.FEED, Motion.FEED], dtype=np.int8),
        feed_mm_per_min=np.full(2, 1000.0),
        tool=TOOL,
    )
    rep = sweep_verify(prog, V, F)
    assert rep.body_hits == (0, 1)
    assert rep.min_body_clearance_mm < 0.0


@pytest.mark.skipif(find_rs274() is None, reason="rs274 (LinuxCNC) is not installed")
def test_the_posted_gcode_sweeps_like_its_program(tmp_path):
    V, F = box()
    prog = raster(-0.02, stepover=2.0)
    mach = get_machine("generic-3axis")
    setup = Setup.identity()
    posted = post_gcode_detailed(prog, mach, setup=setup)
    path = tmp_path / "p.ngc"
    path.write_text(posted.text, encoding="utf-8")
    res = run_rs274(path)
    rep = sweep_verify(res, V, F, tool=TOOL, machine=mach, setup=setup)
    assert rep.gouge_mm == pytest.approx(0.02, abs=1e-4)
    assert rep.links_inside == ()


def test_sweep_verify_rejects_bad_input():
    V, F = box()
    with pytest.raises(BladeCamInputError, match="step_fraction"):
        sweep_verify(raster(0.0), V, F, step_fraction=0.0)
    with pytest.raises(BladeCamInputError, match="region_mask"):
        sweep_verify(raster(0.0), V, F, region_mask=np.ones(3, bool))
    with pytest.raises(BladeCamInputError, match="source"):
        sweep_verify(42, V, F)


def test_a_rapid_through_deposit_an_earlier_feed_cut_away_is_not_listed():
    V, F = box()
    bump = np.array([[0.0, 0.0, 0.8], [0.5, 0.0, 0.7]])
    over = [(-30.0, 0.0, 0.5), (30.0, 0.0, 0.5)]  # the ball passes through the bump
    cut = [(0.0, 0.0, 10.0), (0.0, 0.0, 0.0), (0.0, 0.0, 10.0)]  # a plunge whose ball cuts it

    R, Fe = Motion.RAPID, Motion.FEED
    after = vertical_program(cut + over, [R, Fe, R, R, R])
    assert sweep_verify(after, V, F, deposit_points=bump).links_inside == ()
    before = vertical_program(over + cut, [R, R, R, Fe, R])
    assert sweep_verify(before, V, F, deposit_points=bump).links_inside == (1,)


def test_setups_swept_as_a_sequence_do_not_travel_between_them():
    from blade_cam.cam.program import concatenate

    V, F = box()

    def prog(tips):  # rapids only
        return vertical_program(tips, [Motion.RAPID] * len(tips), feed_mm_per_min=0.0)

    # Each set-up keeps beside the box; the straight way from one to the other crosses it.
    a, b = prog([(-30.0, 0.0, 20.0), (-30.0, 0.0, -3.0)]), prog([(30.0, 0.0, -3.0), (30, 0, 20)])
    assert sweep_verify(concatenate([a, b]), V, F).links_inside == (2,)
    rep = sweep_verify([a, b], V, F)
    assert rep.links_inside == () and rep.n_moves == 4


def test_an_axis_turning_half_a_circle_is_swept_without_nan():
    from blade_cam.cam.gouge import slerp_axes as _slerp

    a0 = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.6, 0.8]])
    a1 = -a0
    for u in (0.25, 0.5, 1.0):
        a = _slerp(a0, a1, np.full(3, u))
        assert np.all(np.isfinite(a))
        np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0, atol=1e-12)
        # a quarter, half and whole turn away from a0
        np.testing.assert_allclose(np.einsum("ij,ij->i", a, a0), np.cos(np.pi * u), atol=1e-12)
    np.testing.assert_allclose(_slerp(a0, a1, np.ones(3)), a1, atol=1e-12)
