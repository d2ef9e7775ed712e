"""Automatic set-ups of a 3-axis machine: which set-up machines which toolpath point.

A 3-axis machine holds the tool vertical (+Z of the set-up). A ball-end mill tilted about
its ball centre cuts the same surface (:func:`blade_cam.cam.kinematics.fit_axes_to_machine`),
but only while the contact stays on the ball: a programmed tool axis more than
``machine.vertical_reach_deg`` (90°, the ball's equator) from the spindle needs the part
turned over. :func:`assign_setups` gives every point of a transferred path to the set-up of
:func:`blade_cam.cam.machines.machine_setups` whose spindle is nearest its programmed axis,
keeping a run of points in the same set-up while it stays within the reach plus the small
angle where the flute cylinder stands out of the ball by less than the gouge tolerance (so
a pass along the equator, e.g. over the tip, is not cut into many pieces).
:func:`vertical_geometry` then turns the path's axes into that set-up's spindle before
clipping, so that leads, retracts and rapids are computed for the vertical tool.
"""

from __future__ import annotations

import math

import numpy as np

from blade_cam.cam.machines import Machine, Setup
from blade_cam.cam.toolpath import PathGeometry
from blade_cam.cam.tools import BallEndMill
from blade_cam.errors import BladeCamInputError, MachineLimitError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.tolerances import TOOLPATH

__all__ = ["assign_setups", "clear_columns", "spindle_direction", "vertical_geometry"]

#: Column check spheres are this fraction of their radius apart (covers the cylinder to 3 %).
_COLUMN_SPACING = 0.5


def spindle_direction(setup: Setup) -> np.ndarray:
    """Unit spindle direction (machine +Z) of a set-up, in the workpiece frame.

    Parameters
    ----------
    setup : Setup

    Returns
    -------
    (3,) float
    """
    return setup.machine_axis(2)


def clear_columns(
    centres: np.ndarray,
    setups: tuple[Setup, ...],
    V: np.ndarray,
    F: np.ndarray,
    tool: BallEndMill,
    *,
    clearance_mm: float = TOOLPATH.clearance_mm,
    tolerance_mm: float = TOOLPATH.gouge_tolerance_mm,
    candidates: np.ndarray | None = None,
) -> np.ndarray:
    """Whether a vertical tool can come down onto each ball centre in each set-up.

    The column above the ball centre, from the centre up to ``clearance_mm`` above the
    highest point of the part along the spindle (the retract plane of
    :func:`blade_cam.cam.clipping.clip_to_region`), is swept by spheres of the larger of the
    ball and shank radii, half a radius apart; it is clear when none cuts into the part by
    more than ``tolerance_mm``. This is the descending ball and the tool body at the cut.

    Parameters
    ----------
    centres : (k, 3) float
        Ball centres, workpiece frame.
    setups : tuple of Setup
    V : (n, 3) float
    F : (m, 3) int
        The part (target model), workpiece frame.
    tool : BallEndMill
    clearance_mm : float
    tolerance_mm : float
    candidates : (k,) bool, optional
        Points to test (default all); the others are reported clear.

    Returns
    -------
    (k, s) bool
    """
    C = np.asarray(centres, dtype=np.float64)
    k = len(C)
    cand = np.ones(k, bool) if candidates is None else np.asarray(candidates, dtype=bool)
    out = np.ones((k, len(setups)), dtype=bool)
    idx = np.flatnonzero(cand)
    if idx.size == 0:
        return out
    rho = max(tool.radius_mm, tool.shank_radius_mm)
    step = _COLUMN_SPACING * rho
    sc = MeshQuery(V, F)
    for j, setup in enumerate(setups):
        up = spindle_direction(setup)
        top = float((V @ up).max()) + clearance_mm + tool.radius_mm
        need = np.maximum(top - C[idx] @ up, step)
        count = np.ceil(need / step).astype(np.int64)
        row = np.repeat(np.arange(idx.size), count)
        first = np.r_[0, np.cumsum(count)[:-1]]
        h = (np.arange(int(count.sum())) - np.repeat(first, count) + 1) * step
        pts = C[idx][row] + h[:, None] * up
        ok = sc.clearance(pts, rho) >= -tolerance_mm
        good = np.ones(idx.size, dtype=bool)
        np.logical_and.at(good, row, ok)
        out[idx, j] = good
    return out


def assign_setups(
    axis: np.ndarray,
    setups: tuple[Setup, ...],
    machine: Machine,
    tool: BallEndMill,
    *,
    pass_id: np.ndarray | None = None,
    candidates: np.ndarray | None = None,
    contact: np.ndarray | None = None,
    clear: np.ndarray | None = None,
    gouge_tolerance_mm: float = TOOLPATH.gouge_tolerance_mm,
    refuse_unreachable: bool = True,
) -> np.ndarray:
    """Set-up that machines each point of a path with a vertical tool.

    Parameters
    ----------
    axis : (k, 3) float
        Programmed unit tool axes, workpiece frame.
    setups : tuple of Setup
        Candidate set-ups, in order of preference on ties.
    machine : Machine
        Its ``vertical_reach_deg`` is the reach of a set-up.
    tool : BallEndMill
    pass_id : (k,) int, optional
        Pass of each point; a point keeps the set-up of the previous point of its pass
        while within the reach plus the ball slack ``acos(1 − tolerance / r)``.
    candidates : (k,) bool, optional
        Points to assign (default all); the others get -1.
    contact : (k, 3) float, optional
        Contact points, only to name an unreachable point in the error.
    clear : (k, s) bool, optional
        Whether the vertical tool can reach each point in each set-up without touching the
        part (:func:`clear_columns`); default everywhere.
    gouge_tolerance_mm : float
        Allowed penetration; sets the ball slack beyond the reach.
    refuse_unreachable : bool
        Raise for a candidate no set-up reaches; ``False`` gives it -1 (left uncut).

    Returns
    -------
    (k,) int
        Index into ``setups`` (-1 for non-candidates and, with ``refuse_unreachable``
        false, for the unreachable ones).

    Raises
    ------
    MachineLimitError
        A candidate point no set-up reaches (names the point, its axis and the angles).
    """
    A = np.asarray(axis, dtype=np.float64)
    if A.ndim != 2 or A.shape[1] != 3:
        raise BladeCamInputError(f"axis: expected (k, 3) tool axes, got {A.shape}")
    if not setups:
        raise BladeCamInputError("setups: expected at least one Setup")
    k = len(A)
    cand = np.ones(k, bool) if candidates is None else np.asarray(candidates, dtype=bool)
    pid = np.zeros(k, np.int64) if pass_id is None else np.asarray(pass_id)
    if cand.shape != (k,) or pid.shape != (k,):
        raise BladeCamInputError(f"candidates, pass_id: expected ({k},) arrays")
    Z = np.stack([spindle_direction(s) for s in setups])  # (s, 3)
    cosines = A @ Z.T  # (k, s)
    angle = np.degrees(np.arccos(np.clip(cosines, -1.0, 1.0)))
    reach = machine.vertical_reach_deg
    ratio = min(1.0, gouge_tolerance_mm / tool.radius_mm)
    slack = math.degrees(math.acos(1.0 - ratio)) if reach >= 90.0 else 0.0
    ok_stay = angle <= reach + slack + 1e-9
    blocked = np.zeros_like(ok_stay)
    if clear is not None:
        cl = np.asarray(clear, dtype=bool)
        if cl.shape != ok_stay.shape:
            raise BladeCamInputError(f"clear: expected {ok_stay.shape}, got {cl.shape}")
        blocked = ok_stay & ~cl
        ok_stay = ok_stay & cl
    bad = cand & ~ok_stay.any(axis=1)
    if np.any(bad) and not refuse_unreachable:
        cand = cand & ~bad
    elif np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        where = ""
        if contact is not None:
            x, y, z = np.asarray(contact)[i]
            where = f" at contact ({x:.4f}, {y:.4f}, {z:.4f})"
        angles = ", ".join(
            f"{a:.1f} deg" + (" (tool collides)" if b else "")
            for a, b in zip(angle[i], blocked[i], strict=True)
        )
        raise MachineLimitError(
            f"toolpath point {i} (pass {int(pid[i])}){where} is reachable in no set-up: "
            f"tool axis {np.round(A[i], 6).tolist()} from the spindle of set-ups "
            f"1..{len(setups)}: {angles}; machine {machine.name!r} (xyz) reaches "
            f"{reach:g} deg (+{slack:.1f} deg ball slack)"
        )
    best = np.argmax(np.where(ok_stay, cosines, -np.inf), axis=1)
    out = np.full(k, -1, np.int64)
    idx = np.flatnonzero(cand)
    best_l, pid_l = best.tolist(), pid.tolist()
    prev_i, prev_s = -2, -1
    for i in idx.tolist():
        s = best_l[i]
        if prev_i == i - 1 and pid_l[prev_i] == pid_l[i] and ok_stay[i, prev_s]:
            s = prev_s
        out[i] = s
        prev_i, prev_s = i, s
    return out


def vertical_geometry(geometry: PathGeometry, setup: Setup, tool: BallEndMill) -> PathGeometry:
    """The path with its tool axes turned into a set-up's spindle about the ball centres.

    Parameters
    ----------
    geometry : PathGeometry
        Workpiece frame.
    setup : Setup
    tool : BallEndMill

    Returns
    -------
    PathGeometry
        Same contacts, normals and centres; ``axis`` = the spindle direction,
        ``tip = centre − r · axis``.
    """
    z = spindle_direction(setup)
    axis = np.broadcast_to(z, geometry.centre.shape).copy()
    return PathGeometry(
        contact=geometry.contact,
        normal=geometry.normal,
        axis=axis,
        centre=geometry.centre,
        tip=geometry.centre - tool.radius_mm * axis,
    )
