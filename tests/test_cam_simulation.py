"""Tests of the ball-sweep machining simulation (analytic scallops and gouges)."""

import numpy as np
import pytest

from blade_cam.cam.program import ClProgram, Motion
from blade_cam.cam.simulation import ball_centres, simulate
from blade_cam.cam.strategies import scallop_for_stepover, stepover_for_scallop
from blade_cam.cam.tools import default_tool
from blade_cam.errors import BladeCamInputError


def plate(nx, ny, lx, ly):
    x, y = np.linspace(0, lx, nx), np.linspace(0, ly, ny)
    X, Y = np.meshgrid(x, y, indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return V, np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])


def passes(ys, *, x0=1.0, x1=11.0, z=0.0):
    """Parallel feed passes along x at the given y, tip on the plane z, axis +z."""
    tips, motion = [], []
    for y in ys:
        tips += [[x0, y, z + 5], [x0, y, z], [x1, y, z], [x1, y, z + 5]]
        motion += [0, 0, 1, 0]
    tips = np.asarray(tips, dtype=float)
    motion = np.asarray(motion, np.int8)
    return ClProgram(
        tip=tips,
        axis=np.tile([0, 0, 1.0], (len(tips), 1)),
        motion=motion,
        feed_mm_per_min=np.where(motion == Motion.FEED, 1000.0, 0.0),
        tool=default_tool(),
    )


def test_scallop_of_parallel_passes_on_a_plate_matches_the_formula():
    r, s = 3.0, 0.68  # the passes and the cusps midway fall on sample rows 0.02 mm apart
    ys = 2.0 + s * np.arange(8)
    V, F = plate(25, 601, 12.0, 12.0)
    dep = V + [0, 0, 0.5]
    region = (V[:, 0] > 2) & (V[:, 0] < 10) & (V[:, 1] > ys[0]) & (V[:, 1] < ys[-1])
    rep = simulate(passes(ys), V, F, deposited_V=dep, region_mask=region, edge_exclusion_mm=0.5)
    expected = r - np.sqrt(r * r - (s / 2) ** 2)
    assert expected == pytest.approx(scallop_for_stepover(r, s))
    # Ball centres 0.06 mm apart along the feed leave at most 0.06² / (8 r) more.
    assert expected - 1e-9 <= rep.scallop_mm <= expected + 2e-4
    assert rep.gouge_mm == 0.0
    assert rep.uncut_deposit_mm == pytest.approx(0.5)
    assert rep.max_remaining_mm <= expected + 2e-4
    assert np.all(rep.remaining[~rep.cut] == pytest.approx(0.5))
    # The stepover formula gives the target scallop back.
    s2 = stepover_for_scallop(r, 0.02)
    ys2 = 2.0 + s2 * np.arange(6)
    region2 = (V[:, 0] > 2) & (V[:, 0] < 10) & (V[:, 1] > ys2[0]) & (V[:, 1] < ys2[-1])
    rep2 = simulate(passes(ys2), V, F, deposited_V=dep, region_mask=region2, edge_exclusion_mm=0.5)
    assert rep2.scallop_mm == pytest.approx(0.02, abs=5e-4)


def test_stepover_and_scallop_formulas_are_inverse():
    for k in (0.0, 0.01, 0.2, 2.0):
        s = stepover_for_scallop(3.0, 0.01, k)
        assert scallop_for_stepover(3.0, s, k) == pytest.approx(0.01, rel=1e-6)
    assert stepover_for_scallop(3.0, 0.01) == pytest.approx(2 * np.sqrt(2 * 3 * 0.01 - 1e-4))
    # Convex surface of radius R: the cusp of balls whose centres are s/R apart on the circle
    # of radius R + r lies at R + h (circle intersection, computed directly).
    R, r = 100.0, 3.0
    s = stepover_for_scallop(r, 0.01, 1 / R)
    half = 0.5 * s / R
    rho = (R + r) * np.cos(half) - np.sqrt(r * r - ((R + r) * np.sin(half)) ** 2)
    assert rho - R == pytest.approx(0.01, rel=1e-6)
    assert s < stepover_for_scallop(r, 0.01)
    with pytest.raises(BladeCamInputError, match=r"scallop_mm: expected a height in \(0, 3\)"):
        stepover_for_scallop(3.0, 3.5)
    with pytest.raises(
        BladeCamInputError, match="stepover_mm: expected less than the tool diameter"
    ):
        scallop_for_stepover(3.0, 7.0)


def test_a_pass_below_the_surface_shows_as_gouge_and_against_the_truth():
    V, F = plate(61, 61, 12.0, 12.0)
    prog = passes([6.0], z=-0.05)
    truth = V + [0, 0, 0.02]  # the true surface is 0.02 mm above the target
    rep = simulate(prog, V, F, truth_V=truth, stock_mm=0.3)
    assert rep.gouge_mm == pytest.approx(0.05, abs=1e-9)
    assert rep.gouge_truth_mm == pytest.approx(0.07, abs=1e-9)
    assert rep.truth_rms_mm > 0
    # Material left where the ball did not reach is the stock.
    assert rep.uncut_deposit_mm == pytest.approx(0.3)
    # The edge of the cut against the untouched stock is a step.
    assert rep.interface_step_mm > 0.0


def test_subdivision_gives_denser_samples_and_a_png(tmp_path):
    V, F = plate(13, 13, 12.0, 12.0)
    prog = passes([4.0, 5.0, 6.0, 7.0, 8.0])
    rep0 = simulate(prog, V, F, stock_mm=0.3)
    rep2 = simulate(prog, V, F, stock_mm=0.3, subdivide=2, png_path=tmp_path / "sim.png")
    assert len(rep2.remaining) > 10 * len(rep0.remaining)
    assert (tmp_path / "sim.png").is_file()
    d = rep2.to_dict()
    assert d["n_samples"] == len(rep2.remaining) and d["n_cut"] == int(rep2.cut.sum())


def test_ball_centres_follow_the_feed_moves_only():
    prog = passes([5.0], x0=0.0, x1=1.0)
    c = ball_centres(prog, step_mm=0.1)
    assert np.all(np.abs(c[:, 2] - 3.0) < 1e-12)  # no rapid (z = 5 + 3) centre
    assert c[:, 0].min() == 0.0 and c[:, 0].max() == 1.0 and len(c) >= 11


def test_simulate_rejects_bad_input():
    V, F = plate(5, 5, 4.0, 4.0)
    prog = passes([2.0], x0=0.5, x1=3.5)
    with pytest.raises(BladeCamInputError, match="program: expected a ClProgram"):
        simulate("p", V, F)
    with pytest.raises(BladeCamInputError, match=r"deposited_V: expected \(25, 3\)"):
        simulate(prog, V, F, deposited_V=V[:3])
    with pytest.raises(BladeCamInputError, match="region_mask: expected"):
        simulate(prog, V, F, region_mask=np.ones(3, bool))
    with pytest.raises(BladeCamInputError, match="subdivide"):
        simulate(prog, V, F, subdivide=9)
    with pytest.raises(BladeCamInputError, match="step_fraction"):
        simulate(prog, V, F, step_fraction=0.0)


def test_scallop_is_measured_on_a_patchy_deposit_and_none_when_it_cannot_be():
    """Zero-deposit samples inside the region do not hide the scallop (it was NaN)."""
    import json

    s = 0.68
    ys = 2.0 + s * np.arange(8)
    V, F = plate(25, 301, 12.0, 12.0)
    # Deposit in stripes: every other 0.5 mm band along y has none.
    dep = V + np.where((np.floor(V[:, 1] / 0.5) % 2 == 0), 0.5, 0.0)[:, None] * [0, 0, 1.0]
    region = (V[:, 0] > 2) & (V[:, 0] < 10) & (V[:, 1] > ys[0]) & (V[:, 1] < ys[-1])
    rep = simulate(passes(ys), V, F, deposited_V=dep, region_mask=region, edge_exclusion_mm=0.5)
    expected = 3.0 - np.sqrt(9.0 - (s / 2) ** 2)
    assert rep.scallop_mm is not None
    assert rep.scallop_mm <= expected + 2e-4
    # Exclusion wider than the cut patch: nothing to measure, said as None (valid JSON).
    small = simulate(passes(ys[:2]), V, F, deposited_V=dep, region_mask=region)
    assert small.scallop_mm is None
    json.dumps(small.to_dict(), allow_nan=False)
