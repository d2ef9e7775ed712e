"""Tool axes of a 4-axis (XYZA) machine: the programmed axis in the plane A can turn.

A 4-axis machine holds the blade's stacking axis on its rotary A axis (machine X) and
can only tilt the tool within the plane normal to it. A ball-end mill tilted about its
ball centre cuts the same surface (:func:`blade_cam.cam.kinematics.fit_axes_to_machine`)
while the contact stays on the ball's lower half, so :func:`plane_axes` projects each
programmed axis into that plane (:func:`blade_cam.cam.kinematics.plane_axes`, the one
projection the posts' :func:`~blade_cam.cam.kinematics.fit_axes_to_machine` uses too),
keeping the ball centres. The flutes and shank then sit
elsewhere: over the tip cap (where the programmed axis runs along A and the ball cuts with
its side), near the leading and trailing edges or at the platform fillet they can touch the
part. :func:`fourth_axis_geometry` tests the tool body of every point to be cut and, where
it touches, turns the axis within the allowed plane (a lead / lag angle about the A axis)
to the smallest angle that clears it; the angles are then spread along each pass at a
bounded rate so that the A axis turns smoothly, and a point no angle clears is left uncut
and reported, never handed on as a gouge. Clip the returned geometry with
:func:`blade_cam.cam.clipping.clip_to_region` (``point_mask`` the points kept), so that the
leads, retracts and links are computed for the 4-axis tool, and gouge-check the result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from blade_cam.cam.gouge import body_heights, swept_body_clearance
from blade_cam.cam.kinematics import plane_axes
from blade_cam.cam.machines import Setup
from blade_cam.cam.toolpath import PathGeometry
from blade_cam.cam.tools import BallEndMill
from blade_cam.errors import BladeCamInputError
from blade_cam.geometry import MeshQuery
from blade_cam.tolerances import GEOMETRY, TOOLPATH

__all__ = [
    "FourAxisFit",
    "a_axis_direction",
    "body_clear",
    "fourth_axis_geometry",
    "plane_axes",
]

#: Spacing of the lead / lag angles tried, all round the plane (degrees; divides 360).
_TILT_STEP_DEG = 10.0
#: Points each side of a point whose tool touches that are tried at every angle too (the
#: pass turns away and back over them).
_WINDOW_POINTS = 24
#: Cost of a lead / lag angle, per degree, against one degree of turn between points;
#: near the A axis (no meaningful projection) it only keeps the previous pass's axis.
_TILT_WEIGHT = 0.2
_TILT_WEIGHT_NEAR_A = 0.01
#: Rounds of the dynamic programme with the chosen moves judged whole (each round forbids
#: the moves whose tool body crossed the part between two clear points, then picks again).
_MOVE_ROUNDS = 8


@dataclass(frozen=True, eq=False)
class FourAxisFit:
    """Result of :func:`fourth_axis_geometry`.

    Attributes
    ----------
    geometry : PathGeometry
        The path with 4-axis tool axes (same contacts, normals and ball centres;
        ``tip = centre − r · axis``), workpiece frame.
    candidates : (k,) bool
        Points that were tested (to be cut).
    keep : (k,) bool
        Candidate points whose tool clears the part (the others are left uncut); False
        for non-candidates.
    tilt_deg : (k,) float
        Lead / lag angle of each axis from the projected one, about the A axis (degrees);
        0 where untilted and for non-candidates.
    near_a_axis : (k,) bool
        Points whose programmed axis lies within ``kinematics.NEAR_A_AXIS_DEG`` of A (their
        projection is taken from the previous point of the path).
    """

    geometry: PathGeometry
    candidates: np.ndarray
    keep: np.ndarray
    tilt_deg: np.ndarray
    near_a_axis: np.ndarray

    @property
    def n_candidates(self) -> int:
        """Points tested."""
        return int(np.count_nonzero(self.candidates))

    @property
    def n_uncut(self) -> int:
        """Candidate points left uncut (no lead / lag angle clears the tool)."""
        return int(self.n_candidates - np.count_nonzero(self.keep))

    def to_dict(self, contact: np.ndarray | None = None) -> dict:
        """Plain-dict summary; ``contact`` (k, 3) adds the first uncut contacts."""
        tilted = self.keep & (np.abs(self.tilt_deg) > 1e-9)
        out = {
            "n_candidates": int(self.n_candidates),
            "n_near_a_axis": int(np.count_nonzero(self.near_a_axis & self.keep)),
            "n_tilted": int(np.count_nonzero(tilted)),
            "max_tilt_deg": float(np.abs(self.tilt_deg[self.keep]).max(initial=0.0)),
            "n_uncut": self.n_uncut,
        }
        if contact is not None:
            uncut = np.flatnonzero(self.candidates & ~self.keep)[:5]
            out["first_uncut_contacts"] = np.round(np.asarray(contact)[uncut], 4).tolist()
        return out


def a_axis_direction(setup: Setup) -> np.ndarray:
    """Unit direction of the A axis (machine +X) in the workpiece frame.

    Parameters
    ----------
    setup : Setup

    Returns
    -------
    (3,) float
    """
    return setup.machine_axis(0)


class _BodyTest:
    """Whether the tool body (flutes, shank) at ball centres along axes clears a mesh.

    Check spheres of :func:`blade_cam.cam.gouge.body_heights` (those of
    :func:`blade_cam.cam.gouge.check_gouge`), each clear when its centre's signed distance
    (:class:`blade_cam.geometry.MeshQuery`) keeps its radius plus ``margin_mm`` (a tangent
    sphere, e.g. the flutes on a flat tip cap, is clear).
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, tool: BallEndMill, margin_mm: float):
        self.query = MeshQuery(V, F)
        self.h, self.rad = body_heights(tool)
        self.r = tool.radius_mm
        self.margin = float(margin_mm)

    def __call__(self, centre: np.ndarray, axis: np.ndarray) -> np.ndarray:
        k = len(centre)
        if k == 0:
            return np.ones(0, dtype=bool)
        tip = centre - self.r * axis
        pts = (tip[:, None, :] + self.h[None, :, None] * axis[:, None, :]).reshape(-1, 3)
        need = np.tile(self.rad + self.margin, k)
        bad = self.query.signed_distance(pts) - need < -GEOMETRY.coincident_mm
        return ~bad.reshape(k, -1).any(axis=1)


def body_clear(
    centre: np.ndarray,
    axis: np.ndarray,
    normal: np.ndarray,
    V: np.ndarray,
    F: np.ndarray,
    tool: BallEndMill,
    *,
    margin_mm: float = 0.0,
    gouge_tolerance_mm: float = TOOLPATH.gouge_tolerance_mm,
) -> np.ndarray:
    """Whether a tool with its ball at ``centre`` along ``axis`` cuts only with its ball.

    The contact (``centre − r · normal``) must lie on the ball's lower half, up to the ball
    slack ``acos(1 − tolerance / r)`` past the equator, and the flutes and shank (the check
    spheres of :func:`blade_cam.cam.gouge.check_gouge`) must keep ``margin_mm`` from the
    part.

    Parameters
    ----------
    centre : (k, 3) float
    axis : (k, 3) float
        Unit tool axes.
    normal : (k, 3) float
        Unit directions from the contacts to the ball centres.
    V : (n, 3) float
    F : (m, 3) int
        The part (target model), same frame.
    tool : BallEndMill
    margin_mm : float
    gouge_tolerance_mm : float

    Returns
    -------
    (k,) bool
    """
    test = _BodyTest(np.asarray(V, np.float64), np.asarray(F, np.int64), tool, margin_mm)
    return _on_ball(axis, normal, tool, gouge_tolerance_mm) & test(
        np.asarray(centre, np.float64), np.asarray(axis, np.float64)
    )


def _on_ball(axis, normal, tool: BallEndMill, tolerance_mm: float) -> np.ndarray:
    ratio = min(1.0, tolerance_mm / tool.radius_mm)
    return np.einsum("ij,ij->i", axis, normal) >= -math.sin(math.acos(1.0 - ratio))


def _turn(u: np.ndarray, a: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
    """Axes ``u`` (normal to ``a``) turned by ``angle_rad`` about ``a``."""
    w = np.cross(a, u)
    return np.cos(angle_rad)[:, None] * u + np.sin(angle_rad)[:, None] * w


def _runs(pass_id: np.ndarray, idx: np.ndarray) -> list[np.ndarray]:
    """Runs of consecutive candidate indices of the same pass."""
    if idx.size == 0:
        return []
    brk = np.r_[True, (np.diff(idx) != 1) | (pass_id[idx[1:]] != pass_id[idx[:-1]])]
    starts = np.flatnonzero(brk)
    return np.split(idx, starts[1:])


def _circular(j: np.ndarray, n: int) -> np.ndarray:
    """Circular distance of grid indices ``j`` from 0 on a grid of ``n`` states."""
    j = np.mod(j, n)
    return np.minimum(j, n - j)


def _smooth_states(
    feasible: np.ndarray, cost: np.ndarray, moves_ok: np.ndarray | None = None
) -> np.ndarray:
    """Grid states along a run with the least turning plus angle cost (dynamic programme).

    Consecutive points may differ by one grid step at most (cost one step each). A point
    with no feasible state is left out (-1) and the run restarts after it; a point that no
    feasible state of the previous point leads to restarts the run there (the axis jumps
    there; the gouge check judges the move).

    Parameters
    ----------
    feasible : (n, S) bool
    cost : (n, S) float
        Cost of each state (the angle cost), in grid steps.
    moves_ok : (n − 1, S, 3) bool, optional
        Whether the move from point ``i`` in state ``s`` to point ``i + 1`` keeping the
        state, one step up or one step down (in that order) is allowed (default all).

    Returns
    -------
    (n,) int
        State per point, -1 where none is feasible.
    """
    n, S = feasible.shape
    out = np.full(n, -1, np.int64)
    D = np.full(S, np.inf)
    moves = (0, 1, -1)
    back = np.zeros((n, S), np.int8)
    totals = np.full((n, S), np.inf)
    start = np.zeros(n, dtype=bool)
    for i in range(n):
        allowed = None if moves_ok is None or i == 0 else moves_ok[i - 1]
        best = D.copy() if allowed is None else np.where(allowed[:, 0], D, np.inf)
        arg = np.zeros(S, np.int8)
        for m, j in enumerate(moves[1:], start=1):
            src = D if allowed is None else np.where(allowed[:, m], D, np.inf)
            cand = np.roll(src, j) + 1.0
            better = cand < best
            best[better] = cand[better]
            arg[better] = j
        new = np.where(feasible[i], best + cost[i], np.inf)
        if not np.isfinite(new).any():
            start[i] = True
            new = np.where(feasible[i], cost[i], np.inf)
        back[i] = arg
        totals[i] = new
        D = new
    # Backtrack each segment from its end (the point before the next start, or the last).
    ends = [i - 1 for i in np.flatnonzero(start)[1:]] + [n - 1]
    starts = np.flatnonzero(start)
    for a, b in zip(starts, ends, strict=True):
        if not np.isfinite(totals[b]).any():
            continue
        st = int(np.argmin(totals[b]))
        for i in range(b, a - 1, -1):
            if not np.isfinite(totals[i, st]):
                break
            out[i] = st
            st = (st - int(back[i, st])) % S
    return out


def _states_with_whole_moves(feasible, cost, run, wide, axis_of, centre, tool, query, margin):
    """:func:`_smooth_states`, the chosen moves next to the window judged whole.

    Two clear poses a grid step apart can still have the shank cross a wall between them
    (a 10° step swings a point 30 mm up the shank by 5 mm). Only the moves the programme
    picks are judged (:func:`~blade_cam.cam.gouge.swept_body_clearance`: tip linear, axis
    along the great circle, the independent sweep's motion); a failing one is forbidden and
    the programme picks again, at most ``_MOVE_ROUNDS`` times. Judging every feasible
    state pair instead cost a tiny 4-axis repair 600 s against 67 s (measured).
    """
    n, S = feasible.shape
    moves_ok = None
    state = _smooth_states(feasible, cost)
    r = tool.radius_mm
    for _ in range(_MOVE_ROUNDS):
        s0, s1 = state[:-1], state[1:]
        d = np.mod(s1 - s0, S)
        step = (s0 >= 0) & (s1 >= 0) & ((d == 0) | (d == 1) | (d == S - 1))
        p = np.flatnonzero(step & (wide[:-1] | wide[1:]) & ((s0 != 0) | (s1 != 0)))
        if p.size == 0:
            break
        a0, a1 = axis_of(run[p], s0[p]), axis_of(run[p + 1], s1[p])
        tip = np.stack([centre[run[p]] - r * a0, centre[run[p + 1]] - r * a1], axis=1)
        axis = np.stack([a0, a1], axis=1)
        clear, _ = swept_body_clearance(
            tip.reshape(-1, 3),
            axis.reshape(-1, 3),
            np.arange(1, 2 * p.size, 2),
            tool,
            query,
            floor=margin,
        )
        bad = clear < margin - GEOMETRY.coincident_mm
        if not bad.any():
            break
        if moves_ok is None:
            moves_ok = np.ones((n - 1, S, 3), dtype=bool)
        m = np.select([d[p] == 0, d[p] == 1], [0, 1], 2)
        moves_ok[p[bad], s0[p[bad]], m[bad]] = False
        state = _smooth_states(feasible, cost, moves_ok)
    return state


def fourth_axis_geometry(
    geometry: PathGeometry,
    setup: Setup,
    tool: BallEndMill,
    V: np.ndarray,
    F: np.ndarray,
    *,
    pass_id: np.ndarray | None = None,
    candidates: np.ndarray | None = None,
    tilt_step_deg: float = _TILT_STEP_DEG,
    window_points: int = _WINDOW_POINTS,
    margin_mm: float = 0.0,
    gouge_tolerance_mm: float = TOOLPATH.gouge_tolerance_mm,
) -> FourAxisFit:
    """The path with tool axes a 4-axis machine holds and whose tool body clears the part.

    1. Every axis is projected into the plane normal to the A axis (:func:`plane_axes`)
       and the tool of every candidate point is tested there (:func:`body_clear`).
    2. Where it touches (and wherever the programmed axis lies along A), the point and the
       ``window_points`` points each side of it along its pass are tested at every lead /
       lag angle of a ``tilt_step_deg`` grid about the A axis (the ball centre fixed); the
       other points keep the projected axis.
    3. Along each run of candidate points of a pass a dynamic programme picks one angle
       per point among those that clear, turning at most one grid step between
       consecutive points and as little as possible in total, with a small cost per
       degree away from the projected axis.
    4. A candidate no angle clears is not kept (``keep`` False): leave it uncut.

    Parameters
    ----------
    geometry : PathGeometry
        Transferred path, workpiece frame.
    setup : Setup
        Workpiece to machine placement (its machine X is the A axis).
    tool : BallEndMill
    V : (n, 3) float
    F : (m, 3) int
        The part (target model), workpiece frame.
    pass_id : (k,) int, optional
        Pass of each point (default one pass).
    candidates : (k,) bool, optional
        Points to fit (default all); the others get the projected axis, untested.
    tilt_step_deg : float
        Spacing of the lead / lag angles (degrees), dividing 360 (e.g. 5, 10, 15).
    window_points : int
        Points each side of a touching point tried at every angle, >= 0.
    margin_mm : float
        Clearance the tool body keeps from the part.
    gouge_tolerance_mm : float
        Sets the ball slack past the equator.

    Returns
    -------
    FourAxisFit
    """
    if not isinstance(geometry, PathGeometry):
        raise BladeCamInputError(
            f"geometry: expected a PathGeometry, got {type(geometry).__name__}"
        )
    if not isinstance(tool, BallEndMill):
        raise BladeCamInputError(f"tool: expected a BallEndMill, got {type(tool).__name__}")
    n_states = round(360.0 / tilt_step_deg) if tilt_step_deg > 0 else 0
    if n_states < 4 or abs(n_states * tilt_step_deg - 360.0) > 1e-9:
        raise BladeCamInputError(
            f"tilt_step_deg: expected an angle dividing 360 degrees into at least 4 steps, "
            f"got {tilt_step_deg}"
        )
    if not (isinstance(window_points, int) and window_points >= 0):
        raise BladeCamInputError(f"window_points: expected an integer >= 0, got {window_points!r}")
    k = len(geometry)
    cand = np.ones(k, bool) if candidates is None else np.asarray(candidates, dtype=bool)
    pid = np.zeros(k, np.int64) if pass_id is None else np.asarray(pass_id)
    if cand.shape != (k,) or pid.shape != (k,):
        raise BladeCamInputError(f"candidates, pass_id: expected ({k},) arrays")
    a = a_axis_direction(setup)
    axes, near = plane_axes(geometry.axis, a, default=setup.machine_axis(2))
    centre, normal = geometry.centre, geometry.normal
    test = _BodyTest(np.asarray(V, np.float64), np.asarray(F, np.int64), tool, margin_mm)

    def fits(i: np.ndarray, u: np.ndarray) -> np.ndarray:
        ok = _on_ball(u, normal[i], tool, gouge_tolerance_mm)
        ok[ok] = test(centre[i[ok]], u[ok])
        return ok

    idx = np.flatnonzero(cand)
    ok0 = np.zeros(k, dtype=bool)
    ok0[idx] = fits(idx, axes[idx])
    tilt = np.zeros(k)
    keep = cand & ok0
    grid = np.arange(n_states)
    step = math.radians(tilt_step_deg)
    # Runs with a hard point (touching, or programmed along A): those points and a window
    # around them are tried at every angle, all runs at once.
    runs, wides = [], []
    kernel = np.ones(2 * window_points + 1)
    for run in _runs(pid, idx):
        hard = ~ok0[run] | near[run]
        if hard.any():
            runs.append(run)
            wides.append(np.convolve(hard, kernel)[window_points : window_points + run.size] > 0)
    w_idx = np.concatenate([r[w] for r, w in zip(runs, wides, strict=True)]) if runs else idx[:0]
    table = np.zeros((w_idx.size, n_states), dtype=bool)
    table[:, 0] = ok0[w_idx]
    for j in grid[1:]:
        table[:, j] = fits(w_idx, _turn(axes[w_idx], a, np.full(w_idx.size, j * step)))
    row = 0
    for run, wide in zip(runs, wides, strict=True):
        feasible = np.zeros((run.size, n_states), dtype=bool)
        feasible[:, 0] = ok0[run]
        n_w = int(wide.sum())
        feasible[wide] = table[row : row + n_w]
        row += n_w
        weight = np.where(near[run], _TILT_WEIGHT_NEAR_A, _TILT_WEIGHT)
        cost = weight[:, None] * _circular(grid, n_states)[None, :]
        state = _states_with_whole_moves(
            feasible,
            cost,
            run,
            wide,
            lambda i, st: _turn(axes[i], a, st * step),
            centre,
            tool,
            test.query,
            margin_mm,
        )
        keep[run] = state >= 0
        deg = np.mod(state, n_states) * tilt_step_deg
        tilt[run] = np.where(state >= 0, np.where(deg > 180.0, deg - 360.0, deg), 0.0)
    tilted = np.flatnonzero(keep & (tilt != 0))
    axes[tilted] = _turn(axes[tilted], a, np.radians(tilt[tilted]))
    return FourAxisFit(
        geometry=PathGeometry(
            contact=geometry.contact,
            normal=normal,
            axis=axes,
            centre=centre,
            tip=centre - tool.radius_mm * axes,
        ),
        candidates=cand.copy(),
        keep=keep,
        tilt_deg=np.where(keep, tilt, 0.0),
        near_a_axis=near,
    )
