"""Inverse and forward kinematics of the machine kinds, done by blade_cam itself.

LinuxCNC has no tool-centre-point mode for a plain (trivkins) machine, so the post computes
the joint values. Conventions (see :mod:`blade_cam.cam.machines`): positions are in the
machine frame at zero rotary angles (a :class:`~blade_cam.cam.machines.Setup` maps the
workpiece there), the spindle axis is +Z, and positive A / C turn the table (and the part)
by the right-hand rule about +X / +Z.

- ``"xyz"``: joints ``(x, y, z)`` = the tip; the tool axis must be +Z.
- ``"xyza"``: a part point ``q`` goes to ``p + Rx(a) (q - p)`` (``p`` the pivot); the tool
  axis must be normal to X, and A turns it to +Z.
- ``"xyzac-trt"``: ``q`` goes to ``p + Rx(a) (d + Rz(c) (q - p - d))`` (``d`` the C offset);
  the axis ``u = (sin a sin c, sin a cos c, cos a)``, with two solutions ``(a, c)`` and
  ``(-a, c + 180°)``; the branch nearest the previous move (within the limits) is taken,
  C is unwrapped, and at the A = 0 singularity C keeps its previous value.
- ``"xyzbc-trt"``: the same with ``Ry(b)`` for ``Rx(a)``; ``u = (-sin b cos c, sin b sin c,
  cos b)``.

These are the conventions of LinuxCNC's ``xyzac-trt-kins`` / ``xyzbc-trt-kins`` (checked in
its simulator by :mod:`blade_cam.cam.linuxcnc_sim`).

Joint arrays are ``(k, 3|4|5)``: X, Y, Z in mm, then A, C in **degrees** (what the G-code
prints).
"""

from __future__ import annotations

import math

import numpy as np

from blade_cam.cam.machines import Machine, MachineKind
from blade_cam.errors import BladeCamInputError, MachineLimitError
from blade_cam.tolerances import POST

__all__ = [
    "NEAR_A_AXIS_DEG",
    "check_joint_limits",
    "fit_axes_to_machine",
    "forward",
    "inverse",
    "joints_at",
    "plane_axes",
]


def _rx(a: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotations about +X by angles ``a`` (rad)."""
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((a.shape[0], 3, 3))
    R[:, 0, 0] = 1.0
    R[:, 1, 1] = c
    R[:, 1, 2] = -s
    R[:, 2, 1] = s
    R[:, 2, 2] = c
    return R


def _ry(b: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotations about +Y by angles ``b`` (rad)."""
    c, s = np.cos(b), np.sin(b)
    R = np.zeros((b.shape[0], 3, 3))
    R[:, 0, 0] = c
    R[:, 0, 2] = s
    R[:, 1, 1] = 1.0
    R[:, 2, 0] = -s
    R[:, 2, 2] = c
    return R


def _tilt(machine: Machine, t: np.ndarray) -> np.ndarray:
    """Rotations of the tilting table (A about X, or B about Y) by angles ``t`` (rad)."""
    return _ry(t) if machine.kind == MachineKind.XYZBC_TRT else _rx(t)


def _rz(c_ang: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotations about +Z by angles ``c_ang`` (rad)."""
    c, s = np.cos(c_ang), np.sin(c_ang)
    R = np.zeros((c_ang.shape[0], 3, 3))
    R[:, 0, 0] = c
    R[:, 0, 1] = -s
    R[:, 1, 0] = s
    R[:, 1, 1] = c
    R[:, 2, 2] = 1.0
    return R


def _mv(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("kij,kj->ki", R, v)


def _check_points(arr, *, name: str) -> np.ndarray:
    arr = np.asarray(arr, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise BladeCamInputError(f"{name}: expected (k, 3) array, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise BladeCamInputError(f"{name}: contains NaN or infinite values")
    return arr


def _nearest_turn(angle: float, reference: float) -> float:
    """``angle + 2πn`` nearest to ``reference``."""
    return angle + 2.0 * math.pi * round((reference - angle) / (2.0 * math.pi))


def _shift_into(angle: float, lo: float, hi: float) -> float | None:
    """``angle + 2πn`` inside ``[lo, hi]`` nearest to ``angle``, or None."""
    if lo <= angle <= hi:
        return angle
    two_pi = 2.0 * math.pi
    if angle < lo:
        cand = angle + two_pi * math.ceil((lo - angle) / two_pi)
    else:
        cand = angle - two_pi * math.ceil((angle - hi) / two_pi)
    return cand if lo <= cand <= hi else None


def _limits_rad(limits_deg: tuple[float, float], slack: float = 1e-12) -> tuple[float, float]:
    return (math.radians(limits_deg[0]) - slack, math.radians(limits_deg[1]) + slack)


def _inverse_xyza(machine: Machine, axis: np.ndarray, start_deg: float) -> np.ndarray:
    tol = math.sin(math.radians(POST.axis_alignment_deg))
    off = np.abs(axis[:, 0]) > tol
    if np.any(off):
        i = int(np.flatnonzero(off)[0])
        ang = math.degrees(math.asin(min(1.0, abs(float(axis[i, 0])))))
        raise MachineLimitError(
            f"move {i}: tool axis {np.round(axis[i], 6).tolist()} leans {ang:.4g} deg out of "
            f"the plane normal to the A axis; machine {machine.name!r} (xyza) cannot tilt it"
        )
    a = np.arctan2(axis[:, 1], axis[:, 2])
    if a.size:
        # Hold A where the axis is undefined would never happen (|axis| = 1, axis_x = 0).
        a = np.unwrap(a)
        a += 2.0 * math.pi * round((math.radians(start_deg) - a[0]) / (2.0 * math.pi))
        lo, hi = _limits_rad(machine.a_limits_deg)
        if a[0] < lo or a[0] > hi:
            shifted = _shift_into(float(a[0]), lo, hi)
            if shifted is not None:
                a += shifted - a[0]
    return a


def _inverse_trt(
    machine: Machine, axis: np.ndarray, start_deg: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    k = axis.shape[0]
    a1 = np.arccos(np.clip(axis[:, 2], -1.0, 1.0))
    if machine.kind == MachineKind.XYZBC_TRT:
        c1 = np.arctan2(axis[:, 1], -axis[:, 0])
    else:
        c1 = np.arctan2(axis[:, 0], axis[:, 1])
    tilt_name = machine.axis_names[3]
    tilt_limits = machine.tilt_limits_deg
    tilt_tol = math.radians(POST.singular_tilt_deg)
    a_lo, a_hi = _limits_rad(tilt_limits)
    c_lo, c_hi = _limits_rad(machine.c_limits_deg)
    a_out = np.empty(k)
    c_out = np.empty(k)
    a_prev, c_prev = math.radians(start_deg[0]), math.radians(start_deg[1])
    a1l = a1.tolist()
    c1l = c1.tolist()
    for i in range(k):
        ai = a1l[i]
        if ai < tilt_tol:
            cands = [(0.0, c_prev)]
        else:
            cands = [(ai, c1l[i]), (-ai, c1l[i] + math.pi)]
        best = None
        best_cost = math.inf
        reason = ""
        for a_c, c_c in cands:
            if not a_lo <= a_c <= a_hi:
                reason = f"{tilt_name} = {math.degrees(a_c):.4f} deg outside {tilt_limits}"
                continue
            c_c = _nearest_turn(c_c, c_prev)
            if not c_lo <= c_c <= c_hi:
                shifted = _shift_into(c_c, c_lo, c_hi)
                if shifted is None:
                    reason = f"C = {math.degrees(c_c):.4f} deg outside {machine.c_limits_deg}"
                    continue
                c_c = shifted
            cost = abs(a_c - a_prev) + abs(c_c - c_prev)
            if cost < best_cost - 1e-12:
                best, best_cost = (a_c, c_c), cost
        if best is None:
            axis_letter = "C" if reason.startswith("C") else tilt_name
            raise MachineLimitError(
                f"move {i}: axis {axis_letter}: no rotary solution for tool axis "
                f"{np.round(axis[i], 6).tolist()} within the limits of machine "
                f"{machine.name!r} ({reason})"
            )
        a_out[i], c_out[i] = best
        a_prev, c_prev = best
    return a_out, c_out


def inverse(machine: Machine, tip, axis, *, start_deg=None) -> np.ndarray:
    """Joint values that put the tool tip at ``tip`` with the tool along ``axis``.

    Parameters
    ----------
    machine : Machine
    tip : (k, 3) float
        Tool tip in the machine frame at zero rotary angles (mm).
    axis : (k, 3) float
        Unit tool axis (tip towards spindle) in the same frame.
    start_deg : sequence of float, optional
        Rotary angles (A[, C], degrees) the machine stands at before the first move; the
        branch and the 360° turn nearest to them are chosen. Default zeros.

    Returns
    -------
    (k, 3|4|5) float
        X, Y, Z (mm) and A, C (degrees) per move.

    Raises
    ------
    MachineLimitError
        A 3-axis move whose tool axis is not +Z, a 4-axis move whose axis is not normal
        to X, or no rotary solution within the limits (names the move and the axis).
    """
    tip = _check_points(tip, name="tip")
    axis = _check_points(axis, name="axis")
    if axis.shape != tip.shape:
        raise BladeCamInputError(f"axis: expected the shape of tip {tip.shape}, got {axis.shape}")
    norms = np.linalg.norm(axis, axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-6):
        i = int(np.flatnonzero(np.abs(norms - 1.0) > 1e-6)[0])
        raise BladeCamInputError(f"axis: move {i} is not a unit vector (|axis| = {norms[i]})")
    axis = axis / norms[:, None] if axis.size else axis
    k = tip.shape[0]
    pivot = np.asarray(machine.pivot_mm)
    if machine.kind == "xyz":
        cos_tol = math.cos(math.radians(POST.axis_alignment_deg))
        off = axis[:, 2] < cos_tol
        if np.any(off):
            i = int(np.flatnonzero(off)[0])
            ang = math.degrees(math.acos(max(-1.0, min(1.0, float(axis[i, 2])))))
            raise MachineLimitError(
                f"move {i}: tool axis {np.round(axis[i], 6).tolist()} is tilted {ang:.4g} deg "
                f"from +Z; machine {machine.name!r} is 3-axis (use a 3-axis strategy or a "
                "fixed tilt set-up)"
            )
        return tip.copy()
    if machine.kind == "xyza":
        start = 0.0 if start_deg is None else float(np.ravel(start_deg)[0])
        a = _inverse_xyza(machine, axis, start)
        xyz = pivot + _mv(_rx(a), tip - pivot)
        return np.column_stack([xyz, np.degrees(a)])
    start = (0.0, 0.0) if start_deg is None else tuple(float(v) for v in np.ravel(start_deg)[:2])
    if len(start) != 2:
        raise BladeCamInputError(f"start_deg: expected (A, C) in degrees, got {start_deg!r}")
    a, c = _inverse_trt(machine, axis, start)
    d = np.asarray(machine.c_offset_mm)
    xyz = pivot + _mv(_tilt(machine, a), d + _mv(_rz(c), tip - pivot - d))
    if k == 0:
        return np.zeros((0, 5))
    return np.column_stack([xyz, np.degrees(a), np.degrees(c)])


def joints_at(machine: Machine, tip, rotary_deg) -> np.ndarray:
    """Joint values that put the tool tip at ``tip`` with the rotaries at given angles.

    Parameters
    ----------
    machine : Machine
        A trunnion (5 joints).
    tip : (k, 3) float
        Tool tip in the table frame (machine frame at zero rotary angles, mm).
    rotary_deg : (k, 2) float
        Tilt (A or B) and C angles (degrees).

    Returns
    -------
    (k, 5) float
    """
    if machine.n_joints != 5:
        raise BladeCamInputError(f"joints_at: machine {machine.name!r} is not a trunnion")
    tip = _check_points(tip, name="tip")
    rot = np.asarray(rotary_deg, dtype=np.float64).reshape(-1, 2)
    a, c = np.radians(rot[:, 0]), np.radians(rot[:, 1])
    pivot = np.asarray(machine.pivot_mm)
    d = np.asarray(machine.c_offset_mm)
    xyz = pivot + _mv(_tilt(machine, a), d + _mv(_rz(c), tip - pivot - d))
    return np.column_stack([xyz, rot])


def forward(machine: Machine, joints) -> tuple[np.ndarray, np.ndarray]:
    """Tool tip and tool axis, in the machine frame at zero rotary angles, from joints.

    Parameters
    ----------
    machine : Machine
    joints : (k, 3|4|5) float
        X, Y, Z (mm) and A, C (degrees); extra columns are ignored.

    Returns
    -------
    tip : (k, 3) float
    axis : (k, 3) float
        Unit tool axis, tip towards spindle.
    """
    J = np.asarray(joints, dtype=np.float64)
    n = machine.n_joints
    if J.ndim != 2 or J.shape[1] < n:
        raise BladeCamInputError(
            f"joints: expected (k, {n}) array for a {machine.kind} machine, got {J.shape}"
        )
    if not np.all(np.isfinite(J[:, :n])):
        raise BladeCamInputError("joints: contains NaN or infinite values")
    k = J.shape[0]
    xyz = J[:, :3]
    z = np.tile([0.0, 0.0, 1.0], (k, 1))
    pivot = np.asarray(machine.pivot_mm)
    if machine.kind == "xyz":
        return xyz.copy(), z
    a = np.radians(J[:, 3])
    RxT = np.transpose(_tilt(machine, a), (0, 2, 1))
    if machine.kind == "xyza":
        return pivot + _mv(RxT, xyz - pivot), _mv(RxT, z)
    c = np.radians(J[:, 4])
    RzT = np.transpose(_rz(c), (0, 2, 1))
    d = np.asarray(machine.c_offset_mm)
    tip = pivot + d + _mv(RzT, _mv(RxT, xyz - pivot) - d)
    return tip, _mv(RzT, _mv(RxT, z))


def check_joint_limits(machine: Machine, joints, *, move_index=None) -> None:
    """Raise :class:`MachineLimitError` naming the first move and axis outside the limits.

    Parameters
    ----------
    machine : Machine
    joints : (k, n_joints) float
    move_index : (k,) int, optional
        Program move number reported for each row (default the row number).
    """
    J = np.asarray(joints, dtype=np.float64)
    lim = machine.joint_limits
    n = lim.shape[0]
    if J.ndim != 2 or J.shape[1] < n:
        raise BladeCamInputError(f"joints: expected (k, {n}) array, got {J.shape}")
    eps = 10.0 ** (-POST.gcode_decimals) / 2.0
    bad = (J[:, :n] < lim[:, 0] - eps) | (J[:, :n] > lim[:, 1] + eps)
    if np.any(bad):
        row, col = np.argwhere(bad)[0]
        idx = int(row) if move_index is None else int(np.asarray(move_index)[row])
        unit = "mm" if col < 3 else "deg"
        name = machine.axis_names[col]
        raise MachineLimitError(
            f"move {idx}: axis {name} = {J[row, col]:.4f} {unit} is outside the travel "
            f"[{lim[col, 0]}, {lim[col, 1]}] {unit} of machine {machine.name!r}"
        )


#: Tool axes closer than this to the A axis have no stable projection (degrees).
NEAR_A_AXIS_DEG = 10.0


def plane_axes(axis, a_dir, *, near_deg: float = NEAR_A_AXIS_DEG, default=None):
    """Tool axes projected into the plane normal to a 4th (A) axis: the one projection.

    Parameters
    ----------
    axis : (k, 3) float
        Programmed unit tool axes.
    a_dir : (3,) float
        Unit A-axis direction, same frame
        (:meth:`blade_cam.cam.machines.Setup.machine_axis` ``(0)`` in the workpiece frame).
    near_deg : float
        An axis within this angle of ±A has no stable projection: it takes the projected
        axis of the previous point (``default`` before the first one), so that the ball
        cuts with its side.
    default : (3,) float, optional
        Axis before the first usable one, made normal to ``a_dir`` (default: +Z made
        normal, or +Y when ``a_dir`` is near Z); pass the spindle axis (machine +Z).

    Returns
    -------
    axes : (k, 3) float
        Unit axes normal to ``a_dir``.
    near : (k,) bool
        Axes that were within ``near_deg`` of the A axis.
    """
    A = np.asarray(axis, dtype=np.float64)
    if A.ndim != 2 or A.shape[1] != 3:
        raise BladeCamInputError(f"axis: expected (k, 3) tool axes, got {A.shape}")
    a = np.asarray(a_dir, dtype=np.float64)
    a = a / np.linalg.norm(a)
    P = A - np.outer(A @ a, a)
    norm = np.linalg.norm(P, axis=1)
    near = norm < math.sin(math.radians(near_deg))
    P[~near] /= norm[~near, None]
    if np.any(near):
        good = np.flatnonzero(~near)
        prev = np.searchsorted(good, np.flatnonzero(near)) - 1
        fill = np.tile(_normal_to(a, default), (int(near.sum()), 1))
        fill[prev >= 0] = P[good[prev[prev >= 0]]]
        P[near] = fill
    return P, near


def _normal_to(a: np.ndarray, default) -> np.ndarray:
    """Unit vector normal to unit ``a``: ``default`` (or +Z, +Y near Z) made normal."""
    e = None if default is None else np.asarray(default, dtype=np.float64)
    if e is None or np.linalg.norm(e - (e @ a) * a) < 1e-6:
        e = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    v = e - (e @ a) * a
    return v / np.linalg.norm(v)


def fit_axes_to_machine(program, machine: Machine, setup=None):
    """Turn each tool axis into one the machine can hold, keeping every ball centre.

    A ball-end mill cuts with a sphere: tilting the tool about the ball centre leaves the
    cut surface unchanged, only the tip moves (``tip = centre − r · axis``). This makes a
    5-axis program usable on fewer axes:

    - ``"xyz"``: every axis becomes the machine's +Z;
    - ``"xyza"``: every axis loses its component along the A axis (machine X);
    - trunnions (``"xyzac-trt"``, ``"xyzbc-trt"``): the program is returned unchanged.

    The tool body (flutes, shank) sits elsewhere afterwards: run
    :func:`blade_cam.cam.gouge.check_gouge` on the result. On a 4-axis machine the bare
    projection can lay the flutes on the tip cap or the shank against the part; use
    :func:`blade_cam.cam.fouraxis.fourth_axis_geometry` before clipping (it tilts the axes
    within the A plane until the tool clears) and this function only for the links.

    Parameters
    ----------
    program : ClProgram
        Workpiece frame.
    machine : Machine
    setup : Setup, optional
        Workpiece to machine placement (default identity).

    Returns
    -------
    ClProgram

    Notes
    -----
    On a 4-axis machine a tool axis within 10° of the A axis (e.g. a tip-finishing pass on a
    blade whose span lies along A) has no stable projection: it takes the previous move's
    axis (or +Z), so that the ball cuts with its side.
    """
    from blade_cam.cam.machines import Setup
    from blade_cam.cam.program import ClProgram

    if machine.n_joints == 5:
        return program
    if setup is None:
        setup = Setup.identity()
    r = program.tool.radius_mm
    centre = program.tip + r * program.axis
    spindle = setup.machine_axis(2)  # machine +Z in the workpiece frame
    if machine.kind == "xyz":
        new_axis = np.tile(spindle, (len(program), 1))
    else:
        new_axis, _ = plane_axes(program.axis, setup.machine_axis(0), default=spindle)
    return ClProgram(
        tip=centre - r * new_axis,
        axis=new_axis,
        motion=program.motion,
        feed_mm_per_min=program.feed_mm_per_min,
        tool=program.tool,
        name=program.name,
    )
