"""The finishing allowance: finishing balls stand exactly ``a`` off the model, checked so."""

from dataclasses import replace

import numpy as np
import pytest
import trimesh

from blade_cam.cam.correction import correct_program
from blade_cam.cam.gouge import check_gouge, settle
from blade_cam.cam.program import ClProgram, Motion
from blade_cam.cam.repair import PreparedNominal, RepairOptions, run_repair, transfer_paths
from blade_cam.cam.toolpath import bind
from blade_cam.cam.tools import BallEndMill
from blade_cam.errors import BladeCamInputError, ToolpathGougeError
from blade_cam.geometry.closest_point import MeshQuery

TOOL = BallEndMill(diameter_mm=6.0, flute_length_mm=12.0, shank_diameter_mm=6.0)


def plate():
    """40 x 40 x 10 mm box, top at z = 0, finely triangulated (closed, outward)."""
    m = trimesh.creation.box(extents=(40.0, 40.0, 10.0))
    m.apply_translation((0.0, 0.0, -5.0))
    for _ in range(3):
        m = m.subdivide()
    return np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)


def plate_path(V, F):
    """Two passes along x on the top: a finishing one (offset 0), a roughing layer (0.6)."""
    x = np.linspace(-8.0, 8.0, 17)
    cc = np.vstack([np.c_[x, np.full_like(x, -2.0), 0 * x], np.c_[x, np.full_like(x, 2.0), 0 * x]])
    axes = np.tile([0.2, 0.0, 1.0], (len(cc), 1))  # tilted: the shift is along the normal
    pid = np.repeat([0, 1], len(x))
    motion = np.where(np.r_[True, pid[1:] != pid[:-1]], Motion.RAPID, Motion.FEED)
    offset = np.where(pid == 1, 0.6, 0.0)
    return bind(cc, axes, V, F, tool=TOOL, motion=motion, pass_id=pid, offset_mm=offset)


@pytest.mark.parametrize("a", [0.0, 0.004, 0.0125])
def test_the_allowance_shifts_a_plates_finishing_pass_by_exactly_a(a):
    V, F = plate()
    path = plate_path(V, F)
    prepared = PreparedNominal(V, F, path, TOOL, "test")
    base, g0 = transfer_paths(prepared, V, F)
    shifted, g = transfer_paths(prepared, V, F, allowance_mm=a)
    fin = path.pass_id == 0
    r = TOOL.radius_mm
    # The finishing balls rise by exactly a along the plate normal, the roughing layer stays.
    assert np.allclose(g.centre[fin] - g0.centre[fin], [0.0, 0.0, a], atol=1e-12)
    assert np.array_equal(g.centre[~fin], g0.centre[~fin])
    assert np.allclose(g.centre[fin, 2], r + a, atol=1e-12)
    assert np.array_equal(shifted.offset_mm[~fin], base.offset_mm[~fin])
    # Their distance to the model is r + a: the allowance, measured by the one query.
    d = MeshQuery(V, F).signed_distance(g.centre[fin], upper_bound=r + 1.0)
    assert np.allclose(d, r + a, atol=1e-9)


def pass_on_top(z_tip):
    """A feed pass along x with its tips at height ``z_tip`` (rapid in and out above)."""
    x = np.linspace(-8.0, 8.0, 33)
    tips = [(-8.0, 0.0, 10.0)] + [(xi, 0.0, z_tip) for xi in x] + [(8.0, 0.0, 10.0)]
    motion = [Motion.RAPID] + [Motion.FEED] * len(x) + [Motion.RAPID]
    return ClProgram(
        tip=np.asarray(tips),
        axis=np.tile([0.0, 0.0, 1.0], (len(tips), 1)),
        motion=np.asarray(motion, dtype=np.int8),
        feed_mm_per_min=np.full(len(tips), 1000.0),
        tool=TOOL,
    )


def test_the_gouge_check_holds_feed_moves_off_the_model_by_the_allowance():
    V, F = plate()
    prog = pass_on_top(0.0)  # the balls touch the top: fine without an allowance
    rep = check_gouge(prog, V, F, check_body=False)
    assert rep.max_penetration_mm <= 1e-9 and rep.allowance_mm == 0.0
    with pytest.raises(ToolpathGougeError, match="finishing allowance 0.02 mm"):
        check_gouge(prog, V, F, check_body=False, allowance_mm=0.02)
    rep = check_gouge(pass_on_top(0.02), V, F, check_body=False, allowance_mm=0.02)
    assert rep.max_penetration_mm == pytest.approx(0.0, abs=1e-9)
    assert rep.min_clearance_mm == pytest.approx(0.02, abs=1e-9)
    with pytest.raises(BladeCamInputError, match="allowance_mm"):
        check_gouge(prog, V, F, allowance_mm=-0.01)


def test_the_correction_lifts_a_pass_on_the_model_to_the_allowance():
    V, F = plate()
    a = 0.02
    fixed, rep = correct_program(pass_on_top(0.0), V, F, check_body=False, allowance_mm=a)
    feed = fixed.motion == Motion.FEED
    assert rep.n_dropped == 0 and rep.n_lifted > 0
    assert rep.gouge.allowance_mm == a
    cut = fixed.tip[feed & (np.abs(fixed.tip[:, 0]) < 7.9)]
    # Lifted by the allowance plus the correction's margin, no more.
    assert np.all(cut[:, 2] >= a - 0.005) and np.all(cut[:, 2] <= a + 0.002)


def test_settled_then_allowed_balls_keep_the_allowance_on_the_facets():
    V, F = plate()
    path = settle(plate_path(V, F), V, F)
    prepared = PreparedNominal(V, F, path, TOOL, "test")
    _, g = transfer_paths(prepared, V, F, allowance_mm=0.01)
    fin = path.pass_id == 0
    d = MeshQuery(V, F).signed_distance(g.centre[fin], upper_bound=5.0)
    assert np.allclose(d, TOOL.radius_mm + 0.01, atol=1e-9)


@pytest.mark.parametrize("bad", [-0.001, float("nan"), float("inf"), "0.01", True])
def test_a_bad_allowance_is_refused_before_any_work(tmp_path, bad):
    out = tmp_path / "out"
    with pytest.raises(BladeCamInputError, match="finish_allowance_mm"):
        run_repair(tmp_path / "missing.ply", tmp_path / "missing.ply", out, finish_allowance_mm=bad)
    with pytest.raises(BladeCamInputError, match="finish_allowance_mm"):
        run_repair(
            tmp_path / "missing.ply",
            tmp_path / "missing.ply",
            out,
            RepairOptions(finish_allowance_mm=bad),
        )
    assert not out.exists()


@pytest.mark.parametrize("bad", ["-0.01", "nan", "inf", "2", "abc"])
def test_cli_refuses_a_bad_finish_allowance_with_exit_2_and_no_output(tmp_path, capsys, bad):
    from blade_cam.cli.main import main

    V, F = plate()
    nominal = tmp_path / "nominal.ply"
    trimesh.Trimesh(V, F).export(nominal)
    out = tmp_path / "out"
    argv = ["repair", str(nominal), str(nominal), "-o", str(out), "--finish-allowance", bad]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own exit
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert "--finish-allowance" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_an_allowance_not_below_the_deposit_height_is_refused_before_output(tmp_path):
    from blade_cam.cam.repair import Deposit, _check_allowance

    mask = np.array([True, True, False])
    deposit = Deposit(mask, np.array([0.2, 0.5, 3.0]), np.zeros((3, 3)), {})
    _check_allowance(0.49, deposit, "scan.ply")
    with pytest.raises(BladeCamInputError, match="deposit's height 0.500 mm"):
        _check_allowance(0.5, deposit, "scan.ply")


def test_an_allowance_not_below_the_roughing_layers_stock_is_refused():
    from blade_cam.cam.repair import Deposit, _check_allowance

    V, F = plate()
    path = plate_path(V, F)  # finishing pass at 0, a roughing layer at 0.6 mm
    deposit = Deposit(np.ones(len(V), bool), np.full(len(V), 2.0), V, {})
    _check_allowance(0.59, deposit, "scan.ply", path)
    with pytest.raises(BladeCamInputError, match="roughing layers' 0.600 mm"):
        _check_allowance(0.6, deposit, "scan.ply", path)
    finishing_only = replace(path, offset_mm=np.zeros(len(path)))
    _check_allowance(1.5, deposit, "scan.ply", finishing_only)
