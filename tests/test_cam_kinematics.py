"""Tests of blade_cam.cam.machines and blade_cam.cam.kinematics."""

import json
import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from blade_cam.cam.kinematics import check_joint_limits, forward, inverse
from blade_cam.cam.machines import (
    Machine,
    Setup,
    builtin_machine_names,
    default_setup,
    get_machine,
    load_machine,
)
from blade_cam.errors import BladeCamInputError, MachineLimitError

TRT = replace(
    get_machine("generic-5axis-ac-trt"), pivot_mm=(12.0, -7.0, 25.0), c_offset_mm=(3.0, -4.0, -60.0)
)


def _unit(v):
    return v / np.linalg.norm(v, axis=1)[:, None]


def _random_axes(rng, k, *, min_z=0.05):
    a = rng.normal(size=(k, 3))
    a[:, 2] = np.abs(a[:, 2]) + min_z
    return _unit(a)


def test_builtin_machines_and_lookup():
    names = builtin_machine_names()
    assert {"generic-3axis", "generic-4axis-a", "generic-5axis-ac-trt"} <= set(names)
    kinds = {get_machine(n).kind for n in names}
    assert kinds == {"xyz", "xyza", "xyzac-trt", "xyzbc-trt"}
    assert get_machine("generic-3axis", dialect="fanuc").dialect == "fanuc"


def test_unknown_machine_and_dialect_list_valid_names():
    with pytest.raises(BladeCamInputError, match="unknown machine 'mill'.*generic-3axis"):
        get_machine("mill")
    with pytest.raises(
        BladeCamInputError, match="unknown dialect 'mazatrol'.*linuxcnc, fanuc, siemens, heidenhain"
    ):
        get_machine("generic-3axis", dialect="mazatrol")
    with pytest.raises(BladeCamInputError, match="unknown kind 'xyzbc'"):
        Machine(name="m", kind="xyzbc")
    with pytest.raises(BladeCamInputError, match="safe_z_mm"):
        Machine(name="m", kind="xyz", z_limits_mm=(-10, 10), safe_z_mm=50)


def test_machine_json_round_trip(tmp_path):
    path = tmp_path / "m.json"
    path.write_text(json.dumps(TRT.to_dict()))
    m = load_machine(path)
    assert m == TRT
    assert math.isinf(m.c_limits_deg[1])
    assert get_machine(str(path)) == TRT
    path.write_text(json.dumps({"name": "x", "kind": "xyz", "spindle": 3}))
    with pytest.raises(BladeCamInputError, match="unknown machine field.*spindle"):
        load_machine(path)
    path.write_text("{not json")
    with pytest.raises(BladeCamInputError, match="not valid JSON"):
        load_machine(path)
    path.write_text(json.dumps({"name": "x", "kind": "xyz", "dialect": "okuma"}))
    with pytest.raises(BladeCamInputError, match="m.json: .*unknown dialect 'okuma'"):
        load_machine(path)
    path.write_text(json.dumps({"name": "x", "kind": "xyza", "kinematics": "tcp"}))
    with pytest.raises(BladeCamInputError, match="m.json: .*'tcp' needs a trunnion"):
        load_machine(path)


@pytest.mark.parametrize("kind", ["xyzac-trt", "xyzbc-trt"])
def test_linuxcnc_pins_describe_the_same_trunnion(tmp_path, kind):
    """A machine given by LinuxCNC's kinematics pins moves the part as its pivot form."""
    pins = {"x-rot-point": 12.0, "y-rot-point": -7.0, "z-rot-point": -25.0, "z-offset": 40.0}
    pins["y-offset" if kind == "xyzac-trt" else "x-offset"] = 6.5
    path = tmp_path / "own.json"
    path.write_text(
        json.dumps({"name": "own", "kind": kind, "kinematics": "tcp", "linuxcnc": pins})
    )
    m = load_machine(path)
    assert m.is_tcp and m.kind == kind
    got = m.linuxcnc_pins()
    for key, v in pins.items():
        assert got[key] == pytest.approx(v, abs=1e-12)
    # The C axis passes through the rot-point; the tilt axis through rot-point + offsets.
    rng = np.random.default_rng(3)
    tip = rng.normal(size=(50, 3)) * 40
    J = inverse(m, tip, _random_axes(rng, 50))
    r = np.array([pins["x-rot-point"], pins["y-rot-point"], pins["z-rot-point"]])
    c_point = r + [0.0, 0.0, 5.0]
    assert forward(m, [[*c_point, 0.0, 90.0]])[0][0] == pytest.approx(c_point, abs=1e-12)
    o = np.array([pins.get("x-offset", 0.0), pins.get("y-offset", 0.0), pins["z-offset"]])
    assert forward(m, [[*(r + o), 30.0, 0.0]])[0][0] == pytest.approx(r + o, abs=1e-12)
    np.testing.assert_allclose(forward(m, J)[0], tip, atol=1e-9)
    # to_dict carries both forms; loading it back is the same machine.
    path.write_text(json.dumps(m.to_dict()))
    assert load_machine(path) == m
    bad = dict(pins, **{"x-offset" if kind == "xyzac-trt" else "y-offset": 1.0})
    path.write_text(json.dumps({"name": "own", "kind": kind, "linuxcnc": bad}))
    with pytest.raises(BladeCamInputError, match="has no '[xy]-offset'"):
        load_machine(path)
    path.write_text(json.dumps({"name": "own", "kind": kind, "linuxcnc": {"x-rotpoint": 1}}))
    with pytest.raises(BladeCamInputError, match="unknown 'linuxcnc' pin"):
        load_machine(path)


def test_trt_inverse_forward_round_trip_1e9():
    rng = np.random.default_rng(0)
    tip = rng.normal(size=(500, 3)) * 60
    axis = _random_axes(rng, 500)
    J = inverse(TRT, tip, axis)
    assert J.shape == (500, 5)
    t, a = forward(TRT, J)
    np.testing.assert_allclose(t, tip, atol=1e-9)
    np.testing.assert_allclose(a, axis, atol=1e-9)
    # The tool axis in the machine is +Z: machine tip = R(a, c) (part tip) with the pivots.
    assert np.all(np.abs(J[:, 3]) <= 120.0)


def test_trt_analytic_case():
    m = replace(TRT, pivot_mm=(0.0, 0.0, 0.0), c_offset_mm=(0.0, 0.0, 0.0))
    s30 = math.sin(math.radians(30))
    axis = np.array([[0.0, s30, math.cos(math.radians(30))]])
    J = inverse(m, np.array([[0.0, 0.0, 10.0]]), axis)
    # u = (sin a sin c, sin a cos c, cos a) -> a = 30, c = 0; Rx(30°) (0, 0, 10).
    np.testing.assert_allclose(
        J[0], [0.0, -10 * s30, 10 * math.cos(math.radians(30)), 30, 0], atol=1e-12
    )
    # A pure C turn: axis along +X tilted 90 deg -> c = 90.
    J = inverse(m, np.array([[1.0, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]))
    np.testing.assert_allclose(J[0, 3:], [90.0, 90.0], atol=1e-12)


def test_trt_singularity_keeps_c_and_path_through_pole_has_no_flip():
    m = TRT
    # Exactly +Z: A = 0, C stays where it was.
    J = inverse(m, np.zeros((1, 3)), np.array([[0.0, 0, 1]]), start_deg=(0.0, 37.0))
    np.testing.assert_allclose(J[0, 3:], [0.0, 37.0])
    # A tool axis sweeping through the pole in the YZ plane: A goes through zero with the
    # same C instead of C flipping by 180 degrees.
    th = np.radians(np.linspace(-30, 30, 61))
    axis = np.column_stack([np.zeros_like(th), np.sin(th), np.cos(th)])
    J = inverse(m, np.zeros((61, 3)), axis)
    assert np.max(np.abs(np.diff(J[:, 4]))) < 1e-9
    assert np.max(np.abs(np.diff(J[:, 3]))) < 1.0 + 1e-9
    t, a = forward(m, J)
    np.testing.assert_allclose(a, axis, atol=1e-12)


def test_trt_c_is_unwrapped_continuously():
    m = TRT
    phi = np.radians(np.linspace(0, 3 * 360, 721))
    tilt = math.radians(20)
    axis = np.column_stack(
        [
            math.sin(tilt) * np.cos(phi),
            math.sin(tilt) * np.sin(phi),
            np.full_like(phi, math.cos(tilt)),
        ]
    )
    J = inverse(m, np.zeros((721, 3)), axis)
    assert np.max(np.abs(np.diff(J[:, 4]))) < 2.0  # steps of 1.5 deg, no 360 jumps
    assert abs(J[-1, 4] - J[0, 4]) == pytest.approx(3 * 360, abs=1e-6)


def test_trt_rotary_limit_names_move_and_axis():
    axis = np.array([[0.0, 0, 1], [0.0, 0.0, 1.0], [0.0, -math.sin(2.5), math.cos(2.5)]])
    with pytest.raises(MachineLimitError, match=r"move 2: axis A: .*outside \(-120.0, 120.0\)"):
        inverse(TRT, np.zeros((3, 3)), axis)
    limited_c = replace(TRT, c_limits_deg=(-10.0, 10.0))
    axis = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0] / np.sqrt(2)])
    # Axis along +X needs C = +-90 deg with A = +-45: outside the C limits on both branches.
    with pytest.raises(MachineLimitError, match="move 1: axis C"):
        inverse(limited_c, np.zeros((2, 3)), axis)


def test_four_axis_rotation_and_round_trip():
    m = replace(get_machine("generic-4axis-a"), pivot_mm=(0.0, 5.0, -3.0))
    th = np.radians(np.linspace(0, 400, 81))  # past 360: A keeps increasing
    axis = np.column_stack([np.zeros_like(th), np.sin(th), np.cos(th)])
    rng = np.random.default_rng(4)
    tip = rng.normal(size=(81, 3)) * 20
    J = inverse(m, tip, axis)
    np.testing.assert_allclose(J[:, 3], np.degrees(th), atol=1e-9)
    t, a = forward(m, J)
    np.testing.assert_allclose(t, tip, atol=1e-9)
    np.testing.assert_allclose(a, axis, atol=1e-12)
    # The machine position is the tip rotated about the A axis line (x unchanged).
    np.testing.assert_allclose(J[:, 0], tip[:, 0])
    r_part = np.linalg.norm(tip[:, 1:] - [5.0, -3.0], axis=1)
    np.testing.assert_allclose(np.linalg.norm(J[:, 1:3] - [5.0, -3.0], axis=1), r_part)


def test_four_axis_refuses_axis_out_of_plane():
    axis = _unit(np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]]))
    with pytest.raises(MachineLimitError, match="move 1: .*out of the plane normal to the A axis"):
        inverse(get_machine("generic-4axis-a"), np.zeros((2, 3)), axis)


def test_three_axis_identity_and_refusal():
    m = get_machine("generic-3axis")
    tip = np.arange(12.0).reshape(4, 3)
    axis = np.tile([0.0, 0, 1], (4, 1))
    np.testing.assert_array_equal(inverse(m, tip, axis), tip)
    t, a = forward(m, tip)
    np.testing.assert_array_equal(t, tip)
    axis[3] = _unit(np.array([[0.0, 0.1, 1.0]]))[0]
    with pytest.raises(MachineLimitError, match=r"move 3: .*tilted 5.711 deg from \+Z.*3-axis"):
        inverse(m, tip, axis)


def test_check_joint_limits_names_move_and_axis():
    m = get_machine("generic-3axis")
    J = np.zeros((5, 3))
    J[3, 1] = 301.0
    with pytest.raises(MachineLimitError, match=r"move 3: axis Y = 301.0000 mm is outside"):
        check_joint_limits(m, J)
    with pytest.raises(MachineLimitError, match="move 43: axis Y"):
        check_joint_limits(m, J, move_index=np.arange(40, 45))


def test_inverse_rejects_bad_arrays():
    with pytest.raises(BladeCamInputError, match=r"tip: expected \(k, 3\)"):
        inverse(TRT, np.zeros(3), np.zeros(3))
    with pytest.raises(BladeCamInputError, match="axis: move 0 is not a unit vector"):
        inverse(TRT, np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(BladeCamInputError, match=r"joints: expected \(k, 5\)"):
        forward(TRT, np.zeros((2, 3)))


def _slab_blade(rng):
    """A box 60 x 20 x 4 (span x chord x thickness) in a random pose, root at one end."""
    g = np.stack(np.meshgrid([0, 60.0], [-10, 10.0], [-2, 2.0], indexing="ij"), -1).reshape(-1, 3)
    V = g[:, [1, 2, 0]]  # chord x, thickness y, span z; root at z = 0
    F = np.array([[0, 1, 2]])  # faces only for validation
    angle = 0.8
    axis = _unit(rng.normal(size=(1, 3)))[0]
    from blade_cam.geometry.rigid import rotation_about_axis

    R = rotation_about_axis(axis, angle)
    t = np.array([100.0, -40.0, 7.0])
    frame = SimpleNamespace(
        origin=t,
        span_axis=R @ [0, 0, 1.0],
        chord_axis=R @ [1.0, 0, 0],
        thickness_axis=R @ [0, 1.0, 0],
        span_length_mm=60.0,
    )
    return V @ R.T + t, F, frame


def test_default_setup_places_blade_on_each_machine():
    rng = np.random.default_rng(7)
    V, F, frame = _slab_blade(rng)
    trt = get_machine("generic-5axis-ac-trt")
    S = default_setup(trt, V, F, frame=frame)
    W = V @ S.workpiece_to_machine[:3, :3].T + S.workpiece_to_machine[:3, 3]
    table_z = trt.pivot_mm[2] + trt.c_offset_mm[2]
    assert W[:, 2].min() == pytest.approx(table_z + trt.fixture_height_mm)
    assert W[:, 2].max() == pytest.approx(table_z + trt.fixture_height_mm + 60.0)
    np.testing.assert_allclose(W[:, :2].mean(axis=0), np.asarray(trt.c_offset_mm[:2]), atol=1e-9)
    np.testing.assert_allclose(np.ptp(W, axis=0), [20.0, 4.0, 60.0], atol=1e-9)
    four = get_machine("generic-4axis-a")
    S4 = default_setup(four, V, F, frame=frame)
    W4 = V @ S4.workpiece_to_machine[:3, :3].T + S4.workpiece_to_machine[:3, 3]
    assert W4[:, 0].min() == pytest.approx(four.fixture_height_mm)
    np.testing.assert_allclose(np.ptp(W4, axis=0), [60.0, 20.0, 4.0], atol=1e-9)
    np.testing.assert_allclose(W4[:, 1:].mean(axis=0), [0.0, 0.0], atol=1e-9)


def test_setup_rejects_non_rigid():
    with pytest.raises(BladeCamInputError, match="not a rigid transform"):
        Setup(np.diag([1.0, 1.0, -1.0, 1.0]))


def _tilted_program(seed=3, k=50):
    from blade_cam.cam.program import ClProgram
    from blade_cam.cam.tools import default_tool

    rng = np.random.default_rng(seed)
    axis = _random_axes(rng, k, min_z=0.3)
    axis[:, 0] *= 0.3  # keep them away from the A axis (X)
    axis = _unit(axis)
    return ClProgram(
        rng.normal(size=(k, 3)) * 20, axis, np.ones(k, np.int8), np.full(k, 500.0), default_tool()
    )


def test_fit_axes_keeps_ball_centres():
    from blade_cam.cam.kinematics import fit_axes_to_machine

    p = _tilted_program()
    r = p.tool.radius_mm
    three = fit_axes_to_machine(p, get_machine("generic-3axis"))
    np.testing.assert_allclose(three.tip + r * three.axis, p.tip + r * p.axis, atol=1e-12)
    np.testing.assert_allclose(three.axis, np.tile([0, 0, 1.0], (len(p), 1)))
    inverse(get_machine("generic-3axis"), three.tip, three.axis)  # now accepted
    T = np.eye(4)
    from blade_cam.geometry.rigid import rotation_about_axis

    T[:3, :3] = rotation_about_axis(np.array([0.0, 1.0, 0.0]), 0.3)
    four = fit_axes_to_machine(p, get_machine("generic-4axis-a"), Setup(T))
    np.testing.assert_allclose(four.tip + r * four.axis, p.tip + r * p.axis, atol=1e-12)
    np.testing.assert_allclose((four.axis @ T[:3, :3].T)[:, 0], 0.0, atol=1e-12)
    trt = get_machine("generic-5axis-ac-trt")
    assert fit_axes_to_machine(p, trt) is p


def test_fit_axes_along_a_takes_the_previous_axis():
    from blade_cam.cam.kinematics import fit_axes_to_machine
    from blade_cam.cam.program import ClProgram
    from blade_cam.cam.tools import default_tool

    axis = _unit(np.array([[1.0, 0.0, 0.05], [0.0, 0.6, 0.8], [1.0, 0.0, 0.05], [1, 0.1, 0.0]]))
    p = ClProgram(np.zeros((4, 3)), axis, [1, 1, 1, 1], [100.0] * 4, default_tool())
    fit = fit_axes_to_machine(p, get_machine("generic-4axis-a"))
    np.testing.assert_allclose(fit.axis, [[0, 0, 1.0], [0, 0.6, 0.8], [0, 0.6, 0.8], [0, 0.6, 0.8]])
    r = p.tool.radius_mm
    np.testing.assert_allclose(fit.tip + r * fit.axis, p.tip + r * p.axis, atol=1e-12)


def test_default_setup_from_estimated_blade_frame():
    from blade_cam.synth.case import make_case

    case = make_case("clean", seed=1, size="tiny")
    V, F = case.reference_vertices, case.nominal_faces  # scan frame, random pose
    trt = get_machine("generic-5axis-ac-trt")
    S = default_setup(trt, V, F)
    W = V @ S.workpiece_to_machine[:3, :3].T + S.workpiece_to_machine[:3, 3]
    table_z = trt.pivot_mm[2] + trt.c_offset_mm[2]
    assert W[:, 2].min() == pytest.approx(table_z + trt.fixture_height_mm)
    # The blade stands up: its extent along Z is its span (blade frame z, platform at 0).
    Vb = case.nominal_vertices
    assert np.ptp(W[:, 2]) == pytest.approx(np.ptp(Vb[:, 2]), rel=0.02)
    # Root (platform) down: the tip end is the top.
    tip_b = Vb[:, 2] > Vb[:, 2].max() - 1.0
    assert W[tip_b, 2].min() > W[:, 2].max() - 3.0
