"""Tests of the repair flow helpers and the toolpaths / transfer / repair commands."""

import argparse

import numpy as np
import pytest

from blade_cam.cam.deposit import deposit_excess
from blade_cam.cam.import_paths import read_cldata
from blade_cam.cam.program import Motion
from blade_cam.cam.toolpath import bind, concatenate_toolpaths, evaluate, save_toolpath
from blade_cam.cam.tools import BallEndMill, default_tool
from blade_cam.cli import cmd_repair, cmd_toolpaths, cmd_transfer
from blade_cam.errors import BladeCamInputError
from blade_cam.io import write_mesh, write_points
from blade_cam.tolerances import TOOLPATH


def box(size=(40.0, 30.0, 10.0), n=9):
    """Closed, outward-oriented box surface centred at the origin (triangulated faces)."""
    import trimesh

    m = trimesh.creation.box(extents=size)
    for _ in range(4):
        m = m.subdivide()
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


def top_path(V, F, tool, *, z=5.0, passes=3):
    """Raster passes on the top face (z = 5) with the axis +Z."""
    x = np.linspace(-15, 15, 31)
    pts, pid = [], []
    for j, y in enumerate(np.linspace(-10, 10, passes)):
        pts.append(np.column_stack([x, np.full_like(x, y), np.full_like(x, z)]))
        pid.append(np.full(len(x), j))
    P = np.concatenate(pts)
    pass_id = np.concatenate(pid)
    motion = np.ones(len(P), np.int8)
    motion[np.r_[True, np.diff(pass_id) != 0]] = Motion.RAPID
    return bind(
        P,
        np.tile([0, 0, 1.0], (len(P), 1)),
        V,
        F,
        tool=tool,
        motion=motion,
        pass_id=pass_id,
        name="top",
    )


def test_join_paths_renumbers_passes_and_keeps_order():
    V, F = box()
    tool = default_tool()
    a, b = top_path(V, F, tool, passes=2), top_path(V, F, tool, passes=3)
    j = concatenate_toolpaths([a, b])
    assert len(j) == len(a) + len(b) and j.n_passes == 5
    np.testing.assert_array_equal(np.unique(j.pass_id), np.arange(5))
    np.testing.assert_array_equal(j.face[len(a) :], b.face)
    other = BallEndMill(diameter_mm=4.0, flute_length_mm=8.0, shank_diameter_mm=4.0)
    with pytest.raises(BladeCamInputError, match=r"paths\[1\]: uses another tool"):
        concatenate_toolpaths([a, top_path(V, F, other)])
    with pytest.raises(BladeCamInputError, match="no toolpath"):
        concatenate_toolpaths([])


def test_deposit_excess_measures_height_above_the_model():
    V, F = box()
    rng = np.random.default_rng(2)
    P = np.column_stack([rng.uniform(-5, 5, 4000), rng.uniform(-5, 5, 4000), np.full(4000, 5.4)])
    h = deposit_excess(P, V, F, max_distance_mm=2.0)
    top_centre = (np.abs(V[:, 0]) < 4) & (np.abs(V[:, 1]) < 4) & (V[:, 2] > 4.9)
    np.testing.assert_allclose(h[top_centre], 0.4, atol=1e-9)
    assert np.all(h[V[:, 2] < 4.9] == 0.0)


def _parser():
    p = argparse.ArgumentParser(prog="blade-cam")
    sub = p.add_subparsers(dest="command")
    for mod in (cmd_toolpaths, cmd_transfer, cmd_repair):
        mod.register(sub)
    return p


def test_cli_parsers_and_tool_options():
    p = _parser()
    args = p.parse_args(
        [
            "repair",
            "n.step",
            "s.ply",
            "-o",
            "out",
            "--tool-diameter",
            "4",
            "--machine",
            "generic-4axis-a",
            "--dialect",
            "fanuc",
        ]
    )
    assert args.machine == "generic-4axis-a" and args.dialect == "fanuc"
    tool = cmd_toolpaths.tool_from_args(args)
    assert tool.diameter_mm == 4.0
    assert tool.flute_length_mm == pytest.approx(default_tool().flute_length_mm * 4 / 6)
    args = p.parse_args(["toolpaths", "n.ply", "-o", "p.npz", "--scallop", "0.01"])
    assert cmd_toolpaths.tool_from_args(args) == default_tool() and args.scallop == 0.01
    with pytest.raises(SystemExit):
        p.parse_args(["repair", "n.ply", "s.ply", "-o", "o", "--dialect", "nonsense"])


def test_transfer_command_moves_paths_with_the_model(tmp_path, capsys):
    V, F = box()
    tool = default_tool()
    path = top_path(V, F, tool)
    save_toolpath(path, tmp_path / "p.npz")
    # The "deformed" model: the box lifted by 1 mm and its top bent up by 0.2 x^2/225.
    Vd = V + [0.0, 0.0, 1.0]
    Vd[:, 2] += np.where(V[:, 2] > 4.9, 0.2 * V[:, 0] ** 2 / 225.0, 0.0)
    write_mesh(tmp_path / "deformed.ply", Vd, F)
    args = _parser().parse_args(
        [
            "transfer",
            str(tmp_path / "p.npz"),
            str(tmp_path / "deformed.ply"),
            "-o",
            str(tmp_path / "out.cl"),
        ]
    )
    assert args.run(args) == 0
    prog = read_cldata(tmp_path / "out.cl")
    geo = evaluate(path, Vd, F)
    np.testing.assert_allclose(prog.tip, geo.tip, atol=1e-6)
    nominal_tip = evaluate(path, V, F).tip
    assert np.abs(prog.tip[:, 2] - nominal_tip[:, 2]).max() == pytest.approx(1.2, abs=0.01)
    assert "wrote 93 moves" in capsys.readouterr().out


def test_transfer_clip_needs_scan(tmp_path):
    V, F = box()
    save_toolpath(top_path(V, F, default_tool()), tmp_path / "p.npz")
    write_mesh(tmp_path / "d.ply", V, F)
    args = _parser().parse_args(
        [
            "transfer",
            str(tmp_path / "p.npz"),
            str(tmp_path / "d.ply"),
            "-o",
            str(tmp_path / "o.cl"),
            "--clip",
        ]
    )
    with pytest.raises(BladeCamInputError, match="--clip: needs --scan"):
        args.run(args)


def test_transfer_clip_keeps_moves_over_the_deposit(tmp_path):
    V, F = box()
    path = top_path(V, F, default_tool(), passes=5)
    save_toolpath(path, tmp_path / "p.npz")
    write_mesh(tmp_path / "d.ply", V, F)
    rng = np.random.default_rng(5)
    # Deposit 0.5 mm high over x > 5 on the top face; the rest of the top scanned flat.
    top = np.column_stack([rng.uniform(-20, 20, 20000), rng.uniform(-15, 15, 20000)])
    z = np.where(top[:, 0] > 5, 5.5, 5.0)
    write_points(tmp_path / "scan.ply", np.column_stack([top, z]))
    out = tmp_path / "o.cl"
    args = _parser().parse_args(
        [
            "transfer",
            str(tmp_path / "p.npz"),
            str(tmp_path / "d.ply"),
            "-o",
            str(out),
            "--scan",
            str(tmp_path / "scan.ply"),
            "--clip",
        ]
    )
    assert args.run(args) == 0
    prog = read_cldata(out)
    feed_tips = prog.tip[prog.motion == Motion.FEED]
    on_top = feed_tips[np.abs(feed_tips[:, 2] - 5.0) < 1e-6]
    assert len(on_top) > 0
    # Cutting moves on the surface stay in the deposit grown by the blend margin.
    assert on_top[:, 0].min() > 5 - 2.0 - 1.0 - 1e-6


@pytest.fixture(scope="module")
def tiny_case(tmp_path_factory):
    """A tiny synthetic repair case written as nominal.ply, reference.ply and scan.ply."""
    from blade_cam.synth.case import make_case

    case = make_case("paper", seed=0, size="tiny")
    d = tmp_path_factory.mktemp("tiny_case")
    write_mesh(d / "nominal.ply", case.nominal_vertices, case.nominal_faces)
    write_mesh(d / "reference.ply", case.reference_vertices, case.nominal_faces)
    write_points(d / "scan.ply", case.scan_points)
    return case, d


def test_run_repair_rejects_bad_machine_and_topology(tiny_case, tmp_path):
    from blade_cam.cam.repair import run_repair

    case, d = tiny_case
    with pytest.raises(BladeCamInputError, match="unknown machine 'mill'"):
        run_repair(d / "nominal.ply", d / "scan.ply", tmp_path, machine="mill")
    bad = (case.reference_vertices, np.roll(case.nominal_faces, 1, axis=0))
    with pytest.raises(BladeCamInputError, match="deformed: expected the nominal's"):
        run_repair(d / "nominal.ply", d / "scan.ply", tmp_path / "o", deformed=bad)


def test_run_repair_without_deposit_says_nothing_to_machine(tiny_case, tmp_path):
    from blade_cam.cam.repair import run_repair

    case, d = tiny_case
    # A "scan" of the deformed blade itself: its vertices, no weld deposit.
    write_points(tmp_path / "clean.ply", case.reference_vertices)
    with pytest.raises(BladeCamInputError, match="no deposit above the reconstructed blade"):
        run_repair(
            d / "nominal.ply",
            tmp_path / "clean.ply",
            tmp_path / "out",
            deformed=str(d / "reference.ply"),
            scallop_mm=0.05,
        )
    # The outputs are one set: nothing is left after an error.
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clean.ply"]


def test_repair_outputs_are_one_set_a_failed_rerun_leaves_the_previous_one(
    tiny_case, tmp_path, monkeypatch
):
    """A rerun interrupted in the post stage (as by SIGINT) leaves the first set whole."""
    import blade_cam.cam.repair as repair
    from blade_cam.cam.tools import tool_for_diameter

    case, d = tiny_case
    out = tmp_path / "out"
    kw = {"deformed": str(d / "reference.ply"), "strategies": ("finishing",), "scallop_mm": 0.05}
    first = repair.run_repair(d / "nominal.ply", d / "scan.ply", out, **kw)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert set(before) >= {"deformed.ply", "repair.cl", "repair.ngc", "simulation.json"}
    assert first.files["cldata"] == out / "repair.cl"

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(repair, "post_programs", interrupted)
    with pytest.raises(KeyboardInterrupt):
        repair.run_repair(d / "nominal.ply", d / "scan.ply", out, tool=tool_for_diameter(4.0), **kw)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary folder left
    # A folder holding anything else is refused before any work.
    (out / "notes.txt").write_text("mine", encoding="utf-8")
    with pytest.raises(BladeCamInputError, match="not a repair set .*notes.txt"):
        repair.run_repair(d / "nominal.ply", d / "scan.ply", out, **kw)
    assert (out / "notes.txt").read_text(encoding="utf-8") == "mine"


def test_prepared_nominal_is_computed_once_and_shared(tiny_case, tmp_path):
    import blade_cam.cam.repair as repair

    case, d = tiny_case
    prepared = repair.prepare_nominal(d / "nominal.ply", strategies=("finishing",), scallop_mm=0.05)
    kw = {"deformed": str(d / "reference.ply"), "prepared": prepared}
    a = repair.run_repair(d / "nominal.ply", d / "scan.ply", tmp_path / "a", **kw)
    assert a.report["toolpaths"]["n_points"] == len(prepared.toolpath)
    assert a.report["toolpaths"]["source"] == "strategies: finishing"
    with pytest.raises(BladeCamInputError, match="prepared: expected a PreparedNominal"):
        repair.run_repair(d / "nominal.ply", d / "scan.ply", tmp_path / "b", prepared=object())


@pytest.mark.slow
def test_repair_command_end_to_end(tiny_case, tmp_path):
    """``blade-cam repair NOMINAL SCAN -o OUT`` with no options on a tiny case.

    Everything runs: reconstruction, strategies, transfer, clipping, gouge check,
    simulation, posts and the rs274 verification.
    """
    from blade_cam.cam.rs274 import find_rs274
    from blade_cam.cli.main import main
    from blade_cam.geometry.closest_point import MeshQuery
    from blade_cam.io import read_json, read_mesh

    case, d = tiny_case
    out = tmp_path / "out"
    code = main(
        [
            "repair",
            str(d / "nominal.ply"),
            str(d / "scan.ply"),
            "-o",
            str(out),
        ]
    )
    assert code == 0
    for name in ("deformed.ply", "repair.cl", "repair.ngc", "simulation.json", "simulation.png"):
        assert (out / name).is_file(), name
    assert not list(out.glob("*.tmp*"))
    V, F = read_mesh(out / "deformed.ply")
    np.testing.assert_array_equal(F, case.nominal_faces)
    # deposited.ply: the part as welded, the same faces, within the scan noise of the true
    # deposited blade where the weld is, on the deformed model elsewhere
    Vd, Fd = read_mesh(out / "deposited.ply")
    np.testing.assert_array_equal(Fd, F)
    weld = case.deposit_excess_mm > 0.3
    err = MeshQuery(case.deposited_vertices, F).closest(Vd[weld]).distance
    assert np.median(err) < 0.05
    moved = np.linalg.norm(Vd - V, axis=1) > 0
    assert moved[weld].all() and not moved[case.deposit_excess_mm == 0].all()
    # The reconstruction is close to the true deformed blade (same vertex order).
    assert np.median(np.linalg.norm(V - case.reference_vertices, axis=1)) < 0.2
    report = read_json(out / "simulation.json")
    assert report["program"]["n_moves"] > 0 and report["deposit"]["n_vertices"] > 0
    assert report["gouge"]["max_penetration_mm"] <= 0.005 and report["gouge"]["region_checked"]
    assert report["correction"]["n_dropped"] == len(report["correction"]["dropped"]) or (
        report["correction"]["n_dropped"] > 20
    )
    assert report["simulation"]["gouge_mm"] < 0.05
    prog = read_cldata(out / "repair.cl")
    assert len(prog) == report["program"]["n_moves"]
    # The finishing allowance is said (simulation.json, CLDATA THICK) and held by the check.
    a = TOOLPATH.finish_allowance_mm
    assert report["program"]["finish_allowance_mm"] == a == report["gouge"]["allowance_mm"]
    assert f"THICK/{a:.6f}" in (out / "repair.cl").read_text()
    assert report["gouge"]["min_clearance_mm"] >= a - 0.005
    # Cutting moves stay on the deposit side: the ball centres lie outside the blade.
    r = prog.tool.radius_mm
    feed = prog.motion == Motion.FEED
    d_centre = MeshQuery(V, F).closest(prog.tip[feed] + r * prog.axis[feed], signed=True)
    assert np.percentile(d_centre.distance, 5) > r - 0.1
    if find_rs274() is not None:
        assert report["rs274"]["checked"] and report["rs274"]["ok"]
        assert report["rs274"]["max_tip_error_mm"] < 1e-3


def test_toolpaths_then_transfer_to_gcode(tiny_case, tmp_path):
    from blade_cam.cam.rs274 import find_rs274, run_rs274
    from blade_cam.cam.toolpath import load_toolpath
    from blade_cam.cli.main import main

    case, d = tiny_case
    npz, cl = tmp_path / "paths.npz", tmp_path / "nominal.cl"
    assert (
        main(
            [
                "toolpaths",
                str(d / "nominal.ply"),
                "-o",
                str(npz),
                "--strategy",
                "finishing",
                "--scallop",
                "0.05",
                "--cldata",
                str(cl),
            ]
        )
        == 0
    )
    path = load_toolpath(npz)
    assert path.n_passes > 1 and path.tool == default_tool()
    nominal_cl = read_cldata(cl)
    assert len(nominal_cl) == len(path)
    ngc = tmp_path / "deformed.ngc"
    assert (
        main(
            [
                "transfer",
                str(npz),
                str(d / "reference.ply"),
                "-o",
                str(ngc),
                "--machine",
                "generic-5axis-ac-trt",
                "--dialect",
                "fanuc",
            ]
        )
        == 0
    )
    text = ngc.read_text()
    assert text.startswith("%\nO1000") and "G93" in text
    if find_rs274() is not None:
        result = run_rs274(ngc)
        assert result.ok, result.stderr
        assert len(result.moves) >= len(path)


def test_transfer_to_3axis_gcode_points_to_repair_setups(tiny_case, tmp_path, capsys):
    from blade_cam.cli.main import main

    case, d = tiny_case
    npz = tmp_path / "paths.npz"
    args = ["toolpaths", str(d / "nominal.ply"), "-o", str(npz), "--strategy", "finishing"]
    assert main(args + ["--scallop", "0.05"]) == 0
    ngc = tmp_path / "deformed.ngc"
    code = main(
        ["transfer", str(npz), str(d / "reference.ply"), "-o", str(ngc)]
        + ["--machine", "generic-3axis"]
    )
    assert code == 2 and not ngc.exists()
    err = capsys.readouterr().err
    assert "move" in err and "blade-cam repair --machine generic-3axis" in err


def test_run_repair_with_imported_cldata(tiny_case, tmp_path):
    from blade_cam.cam.repair import run_repair
    from blade_cam.cli.main import main

    case, d = tiny_case
    cl = tmp_path / "nominal.cl"
    assert (
        main(
            [
                "toolpaths",
                str(d / "nominal.ply"),
                "-o",
                str(tmp_path / "p.npz"),
                "--strategy",
                "finishing",
                "--scallop",
                "0.05",
                "--cldata",
                str(cl),
            ]
        )
        == 0
    )
    result = run_repair(
        d / "nominal.ply",
        d / "scan.ply",
        tmp_path / "out",
        toolpaths=cl,
        deformed=str(d / "reference.ply"),
        gouge_check=False,
        verify_rs274=True,
        machine="generic-5axis-ac-trt",
        dialect="fanuc",
    )
    rep = result.report
    assert rep["toolpaths"]["source"] == str(cl)
    assert rep["toolpaths"]["n_passes"] > 1 and len(result.program) > 0
    assert (tmp_path / "out" / "repair.ngc").read_text().startswith("%\nO1000")
    if rep["rs274"]["checked"]:
        assert rep["rs274"]["ok"]


def test_repair_on_a_3axis_machine_posts_one_verified_program_per_setup(tiny_case, tmp_path):
    """``blade-cam repair --machine generic-3axis``: two set-ups, each its own G-code."""
    from blade_cam.cam.rs274 import find_rs274, run_rs274
    from blade_cam.cli.main import main
    from blade_cam.io import read_json

    case, d = tiny_case
    out = tmp_path / "out3"
    args = [str(d / "nominal.ply"), str(d / "scan.ply"), "-o", str(out)]
    args += ["--machine", "generic-3axis", "--deformed", str(d / "reference.ply")]
    args += ["--scallop", "0.01"]  # the set-ups are tested, not the repair's fine scallop
    assert main(["repair", *args]) == 0
    assert not (out / "repair.ngc").exists() and (out / "repair.cl").is_file()
    report = read_json(out / "simulation.json")
    assert [e["number"] for e in report["setups"]] == [1, 2]
    T1, T2 = (np.asarray(e["scan_to_machine"]) for e in report["setups"])
    # Set-up 2 is set-up 1 turned 180 deg about machine X (the span axis).
    flip = T2 @ np.linalg.inv(T1)
    np.testing.assert_allclose(flip[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-9)
    whole = read_cldata(out / "repair.cl")
    assert len(whole) == sum(e["n_moves"] for e in report["setups"])
    for e, T in zip(report["setups"], (T1, T2), strict=True):
        n = e["number"]
        text = (out / f"repair_setup{n}.ngc").read_text()
        assert f"(set-up {n} of 2: " in text
        row = " ".join(f"{v:.6f}" for v in T[0, :3])
        assert row in text
        prog = read_cldata(out / f"repair_setup{n}.cl")
        assert len(prog) == e["n_moves"]
        # CLDATA in the set-up's machine frame: the tool is vertical.
        np.testing.assert_allclose(prog.axis, np.tile([0, 0, 1.0], (len(prog), 1)), atol=1e-9)
        assert e["gouge"]["max_penetration_mm"] <= 0.005 and e["gouge"]["region_checked"]
        if find_rs274() is not None:
            assert e["rs274"]["checked"] and e["rs274"]["ok"]
            assert e["rs274"]["max_tip_error_mm"] < 1e-3
            assert run_rs274(out / f"repair_setup{n}.ngc").ok
    assert report["simulation"]["gouge_mm"] < 0.05
    assert 0.0 <= report["program"]["air_cut_fraction"] < 1.0


def test_repair_on_a_4axis_machine_keeps_the_axes_in_the_a_plane(tiny_case, tmp_path, capsys):
    """``blade-cam repair --machine generic-4axis-a``: verified, tool axes normal to A."""
    from blade_cam.cam.gouge import check_gouge
    from blade_cam.cam.rs274 import find_rs274
    from blade_cam.cli.main import main
    from blade_cam.io import read_json, read_mesh

    case, d = tiny_case
    out = tmp_path / "out4"
    args = [str(d / "nominal.ply"), str(d / "scan.ply"), "-o", str(out)]
    args += ["--machine", "generic-4axis-a", "--deformed", str(d / "reference.ply")]
    args += ["--scallop", "0.01"]  # the set-ups are tested, not the repair's fine scallop
    assert main(["repair", *args]) == 0
    assert "4-axis: " in capsys.readouterr().out
    report = read_json(out / "simulation.json")
    four = report["four_axis"]
    assert four["n_candidates"] > 0 and four["n_uncut"] + four["n_tilted"] <= four["n_candidates"]
    T = np.asarray(report["setup"]["scan_to_machine"])
    prog = read_cldata(out / "repair.cl")
    # Every tool axis lies in the plane normal to the A axis (machine X).
    np.testing.assert_allclose(prog.axis @ T[0, :3], 0.0, atol=1e-9)
    V, F = read_mesh(d / "reference.ply")
    assert check_gouge(prog, V, F).min_body_clearance_mm >= -0.005
    if find_rs274() is not None:
        assert report["rs274"]["checked"] and report["rs274"]["ok"]
        assert report["rs274"]["max_tip_error_mm"] < 1e-3


def test_repair_options_take_keyword_overrides_and_refuse_unknown_ones(tmp_path):
    from dataclasses import FrozenInstanceError

    from blade_cam.cam.repair import RepairOptions, run_repair

    base = RepairOptions(machine="generic-3axis", coolant=True)
    with pytest.raises(FrozenInstanceError):
        base.coolant = False
    # an override replaces the option's field (checked before any file is read: the
    # machine name is refused first)
    with pytest.raises(BladeCamInputError, match="no-such-mill"):
        run_repair("n.ply", "s.ply", tmp_path / "o", base, machine="no-such-mill")
    with pytest.raises(TypeError, match="machin"):
        run_repair("n.ply", "s.ply", tmp_path / "o", machin="generic-3axis")
    with pytest.raises(BladeCamInputError, match="options: expected a RepairOptions"):
        run_repair("n.ply", "s.ply", tmp_path / "o", {"machine": "generic-3axis"})
    assert not (tmp_path / "o").exists()
