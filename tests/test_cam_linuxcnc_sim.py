"""Tool-centre-point repair programs, proven on LinuxCNC's own trt kinematics.

One ``blade-cam repair`` run (tiny case, ``generic-5axis-ac-trt-tcp``, Fanuc ``G43.4``);
its ``repair.cl`` is posted again for the other dialects and machines, and a part of it is
run in LinuxCNC's simulator (xyzac-trt / xyzbc-trt, joint and TCP kinematics, and a user's
own trunnion from a machine JSON), sampled every servo period and compared with the
cutter locations (1 µm) and the deformed model (gouge).
"""

import json

import numpy as np
import pytest

from blade_cam.cam.import_paths import read_cldata
from blade_cam.cam.linuxcnc_sim import (
    controller_forward,
    find_linuxcnc,
    prove_program,
    run_simulation,
)
from blade_cam.cam.machines import Setup, get_machine, load_machine
from blade_cam.cam.posts.gcode import post_gcode_detailed
from blade_cam.cam.posts.readback import read_motion
from blade_cam.cam.rs274 import check_readback, check_rs274, find_rs274, run_rs274
from blade_cam.io import read_json, read_mesh, write_mesh, write_points

#: Cutter locations of repair.cl run in the simulator (the program's first ones).
SIM_MOVES = 40

needs_linuxcnc = pytest.mark.skipif(
    find_linuxcnc() is None, reason="LinuxCNC simulator (linuxcnc-uspace) not installed"
)


@pytest.fixture(scope="module")
def repaired(tmp_path_factory):
    """``blade-cam repair`` of the tiny case for the AC trunnion under Fanuc G43.4."""
    from blade_cam.cli.main import main
    from blade_cam.synth.case import make_case

    case = make_case("paper", seed=0, size="tiny")
    d = tmp_path_factory.mktemp("tcp_case")
    write_mesh(d / "nominal.ply", case.nominal_vertices, case.nominal_faces)
    write_points(d / "scan.ply", case.scan_points)
    out = d / "out"
    args = ["repair", str(d / "nominal.ply"), str(d / "scan.ply"), "-o", str(out)]
    args += ["--scallop", "0.01"]  # the post and the controller are tested, not the scallop
    code = main(args + ["--machine", "generic-5axis-ac-trt-tcp", "--dialect", "fanuc"])
    assert code == 0
    report = read_json(out / "simulation.json")
    setup = Setup(np.asarray(report["setup"]["scan_to_machine"]))
    return out, read_cldata(out / "repair.cl"), setup, read_mesh(out / "deformed.ply")


def _table_tips_to_scan(setup, xyz):
    T = setup.workpiece_to_machine
    return (xyz - T[:3, 3]) @ T[:3, :3]


@pytest.mark.slow
def test_repair_writes_a_g43_4_program_through_the_cl_tips(repaired):
    out, cl, setup, _ = repaired
    text = (out / "repair.ngc").read_text()
    assert "G43.4 H1" in text and text.rstrip().endswith("%") and "G49" in text
    assert text.index("G43.4") < text.rindex("G49")
    rb = read_motion(text, "fanuc")
    # Under G43.4: the approach and retracts the post adds, and one line per GOTO, in
    # order; each GOTO's tip is the end point of a line, within 1 µm.
    xyz = _table_tips_to_scan(setup, rb.columns("XYZ")[rb.tcp])
    d = np.linalg.norm(xyz[:, None, :] - cl.tip[None, :200, :], axis=2)
    assert d.min(axis=0).max() < 1e-3
    posted = post_gcode_detailed(
        cl,
        get_machine("generic-5axis-ac-trt-tcp", dialect="fanuc"),
        setup=setup,
        comment="blade_cam repair of nominal.ply",
    )
    # The same post of repair.cl (6 decimals) reproduces repair.ngc's lines.
    assert posted.text.count("\n") == text.count("\n")
    ends = xyz[posted.move_line]
    assert np.linalg.norm(ends - cl.tip, axis=1).max() < 1e-3
    assert check_readback(text, posted, cl).ok
    report = read_json(out / "simulation.json")
    assert report["rs274"]["checked"] and report["rs274"]["ok"]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "dialect"),
    [
        ("generic-5axis-ac-trt-tcp", "siemens"),
        ("generic-5axis-ac-trt-tcp", "heidenhain"),
        ("generic-5axis-bc-trt-tcp", "fanuc"),
        ("generic-5axis-bc-trt-tcp", "linuxcnc"),
    ],
)
def test_repair_cl_posted_for_each_tcp_dialect(repaired, tmp_path, name, dialect):
    _, cl, setup, _ = repaired
    m = get_machine(name, dialect=dialect)
    posted = post_gcode_detailed(cl, m, setup=setup)
    rb = read_motion(posted.text, dialect)
    sel = rb.tcp if dialect != "linuxcnc" else np.ones(len(rb.rapid), bool)
    ends = _table_tips_to_scan(setup, rb.columns("XYZ")[sel][posted.move_line])
    assert np.linalg.norm(ends - cl.tip, axis=1).max() < 1e-3
    assert check_readback(posted.text, posted, cl).ok
    if dialect == "linuxcnc" and find_rs274() is not None:
        path = tmp_path / "repair.ngc"
        path.write_text(posted.text)
        check = check_rs274(run_rs274(path), posted, cl)
        assert check.ok, check.message


def _sim_and_prove(tmp_path, machine, cl, setup, mesh, tool_length=0.0):
    posted = post_gcode_detailed(cl, machine, setup=setup)
    path = tmp_path / f"{machine.name}.ngc"
    path.write_text(posted.text)
    lengths = {cl.tool.tool_number: tool_length}
    sim = run_simulation(
        machine, path, mode=machine.kinematics, timeout_s=300, tool_lengths=lengths
    )
    return sim, posted, prove_program(sim, posted, cl, mesh=mesh)


@needs_linuxcnc
@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "tool_length"),
    [
        ("generic-5axis-ac-trt-tcp", 0.0),
        ("generic-5axis-ac-trt", 37.5),
        ("generic-5axis-bc-trt-tcp", 37.5),
        ("generic-5axis-bc-trt", 0.0),
    ],
)
def test_linuxcnc_runs_the_program_through_the_cl_tips(repaired, tmp_path, name, tool_length):
    """A zero and a 37.5 mm tool length (tool table, ``G43 H1``) in each kinematics mode."""
    _, cl, setup, mesh = repaired
    part = cl.subset(np.arange(SIM_MOVES))
    machine = get_machine(name, dialect="linuxcnc")
    sim, posted, proof = _sim_and_prove(tmp_path, machine, part, setup, mesh, tool_length)
    assert proof.ok, proof.message
    assert proof.n_moves == SIM_MOVES and proof.max_endpoint_error_mm < 1e-3
    assert proof.max_kinematics_error_mm < 1e-5
    assert proof.gouge_mm <= 0.005 and proof.between_samples_mm < 1e-3
    assert proof.rapid_clearance_mm > 0.0
    # The tool length was in force while cutting, and the run ends where the program does:
    # the last retract, the spindle nose the tool length above the tip.
    assert sim.tool_offset[sim.motion_type >= 2].min() == tool_length
    end = posted.joints[-1][:3] + np.array([0.0, 0.0, tool_length])
    np.testing.assert_allclose(sim.status["joint_position"][:3], end, atol=1e-3)


@needs_linuxcnc
@pytest.mark.slow
def test_a_wrong_pivot_fails_the_proof(repaired, tmp_path):
    """The proof can fail: the machine LinuxCNC runs has its C axis 0.01 mm off."""
    from dataclasses import replace

    _, cl, setup, mesh = repaired
    part = cl.subset(np.arange(30))
    real = get_machine("generic-5axis-ac-trt", dialect="linuxcnc")
    ours = replace(real, c_offset_mm=(0.0, 0.01, -50.0))
    posted = post_gcode_detailed(part, ours, setup=setup)
    path = tmp_path / "off.ngc"
    path.write_text(posted.text)
    sim = run_simulation(real, path, mode="joint", timeout_s=300)
    proof = prove_program(sim, replace_machine(posted, real), part, mesh=mesh)
    assert not proof.ok and 2e-3 < proof.max_endpoint_error_mm < 0.021


def replace_machine(posted, machine):
    from dataclasses import replace

    return replace(posted, machine=machine)


@needs_linuxcnc
@pytest.mark.slow
def test_users_own_trunnion_json_is_proven_on_linuxcnc(repaired, tmp_path, mode="tcp"):
    """A machine JSON given in LinuxCNC's own pin names, odd offsets, limits and mode."""
    _, cl, setup, mesh = repaired
    spec = {
        "name": "shop-trunnion",
        "kind": "xyzbc-trt",
        "dialect": "linuxcnc",
        "kinematics": mode,
        "linuxcnc": {
            "x-rot-point": 7.5,
            "y-rot-point": -12.25,
            "z-rot-point": -42.0,
            "x-offset": 3.2,
            "z-offset": 61.0,
        },
        "x_limits_mm": [-450, 450],
        "y_limits_mm": [-450, 450],
        "z_limits_mm": [-320, 420],
        "b_limits_deg": [-100, 100],
        "c_limits_deg": [None, None],
        "safe_z_mm": 360.0,
    }
    path = tmp_path / "shop.json"
    path.write_text(json.dumps(spec))
    machine = load_machine(path)
    part = cl.subset(np.arange(SIM_MOVES))
    sim, posted, proof = _sim_and_prove(tmp_path, machine, part, setup, mesh)
    assert proof.ok, proof.message
    tip, _ = controller_forward(machine.kind, machine.linuxcnc_pins(), sim.joints)
    assert np.isfinite(tip).all()
