"""Correct, then check: gouging moves of a repair program are corrected locally, not refused.

A repair program that gouges the deformed model by 0.016 mm at one point used to be
refused whole ("no G-code at all"). Here every feed move is measured against the model
(ball centres sampled along the moves, exact signed distance with
:class:`~blade_cam.geometry.closest_point.MeshQuery`) and corrected where it fails:

1. **lift** (re-settle on the facets): a ball centre closer than ``r`` to the model, or
   touching the protected (undamaged) surface, is pushed out along the direction from its
   closest point on the model to the centre (the local normal of the facets it cuts) by
   the missing distance; a move whose inside samples still cut in lifts its two ends.
   The lift leaves at most that much material; above ``max_lift_mm`` the point is refused.
2. **tilt**: where the tool body (flutes, shank up to the holder) touches the part, the
   axis turns about the ball centre, away from the touching point, in steps up to
   ``max_tilt_deg`` — within what the machine can do (no tilt on a 3-axis machine; on a
   4-axis one only about A; on a 5-axis one only where the joints stay in their limits).
3. **check again**: the corrected program is measured again; after ``rounds`` rounds the
   points that still fail are **dropped** (the pass is cut there: retract along the axis,
   rapid, approach), each named in the report with its move, position and amount, and the
   region they leave uncut is said.

:func:`blade_cam.cam.gouge.check_gouge` finally checks the result as it always did: a
program that still gouges is never returned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blade_cam.cam.gouge import (
    GougeReport,
    body_clearance,
    check_gouge,
    sample_segments,
    slerp_axes,
    swept_body_clearance,
)
from blade_cam.cam.links import safe_links
from blade_cam.cam.program import ClProgram, Motion
from blade_cam.cam.tools import BallEndMill
from blade_cam.errors import BladeCamInputError, MachineLimitError, ToolpathGougeError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import edges
from blade_cam.io.validation import as_mesh
from blade_cam.tolerances import CORRECTION, TOOLPATH

__all__ = ["CorrectionReport", "correct_program"]

#: Refusals named in the report (the rest are counted).
_NAMED = 20


@dataclass(frozen=True)
class CorrectionReport:
    """What :func:`correct_program` changed.

    Attributes
    ----------
    n_lifted : int
        Points whose ball was lifted out of the model.
    max_lift_mm : float
        Largest lift (the most material a correction leaves there).
    n_tilted : int
        Points whose axis was tilted to clear the tool body.
    max_tilt_deg : float
    n_dropped : int
        Points that could not be corrected and are not cut.
    dropped : tuple of dict
        The first refusals: ``move`` (index in the input program), ``tip`` (mm),
        ``amount_mm`` (penetration it would make) and ``why``.
    uncut_length_mm : float
        Feed travel left out with the dropped points.
    n_links_rerouted : int
        Rapid links re-routed because the tool would pass too close to the part.
    gouge : GougeReport
        The final check of the corrected program.
    """

    n_lifted: int
    max_lift_mm: float
    n_tilted: int
    max_tilt_deg: float
    n_dropped: int
    dropped: tuple
    uncut_length_mm: float
    n_links_rerouted: int
    gouge: GougeReport

    def to_dict(self) -> dict:
        """Plain-dict form (the ``gouge`` entry is its own dict)."""
        d = dict(self.__dict__)
        d["dropped"] = [dict(x) for x in self.dropped]
        d["gouge"] = self.gouge.to_dict()
        return d


def _protected_faces(F: np.ndarray, protected: np.ndarray) -> np.ndarray:
    """Faces whose vertices are protected one edge deep (the ball may touch the rest)."""
    deep = protected.copy()
    E = edges(F)
    open_v = np.zeros(len(protected), dtype=bool)
    open_v[E[~deep[E[:, 0]], 1]] = True
    open_v[E[~deep[E[:, 1]], 0]] = True
    deep &= ~open_v
    return np.all(deep[F], axis=1)


def _ball_need(tip, axis, motion, r, query, prot_face, tol, step, allowance=0.0):
    """Per point: the lift its ball needs (mm, 0 if none) and the unit push-out direction.

    Samples of move i (from point i-1 to point i) that cut into the model + ``allowance``
    by more than ``tol``, or touch protected faces, ask both ends of the move for the
    missing distance (to exact contact with the allowance; off the protected faces by
    ``tol``).
    """
    k = len(tip)
    p0 = np.vstack([tip[:1], tip[:-1]])
    a0 = np.vstack([axis[:1], axis[:-1]])
    seg, st, sa = sample_segments(p0, tip, a0, axis, step)
    centre = st + r * sa
    cp = query.closest(centre, signed=True)
    cut = r - cp.distance  # > 0: the ball cuts into the model by that much
    need = cut + allowance  # > 0: ... into the model + allowance
    bad = need > tol
    if prot_face is not None:
        touch = prot_face[cp.face] & (cut >= -tol)
        need = np.where(touch & ~bad, np.maximum(need, cut + tol), need)
        bad |= touch
    bad &= motion[seg] == Motion.FEED
    lift = np.zeros(k)
    direction = np.zeros((k, 3))
    if not np.any(bad):
        return lift, direction
    v = centre[bad] - cp.points[bad]
    n = np.linalg.norm(v, axis=1)
    u = np.where((n > 1e-9)[:, None], v / np.maximum(n, 1e-300)[:, None], sa[bad])
    # A centre inside the model leaves through the surface: the other way.
    u = np.where((cp.distance[bad] < 0)[:, None], -u, u)
    amount = need[bad] + CORRECTION.lift_margin_mm
    s = seg[bad]
    ends = np.r_[s, np.maximum(s - 1, 0)]
    amount = np.r_[amount, amount]
    u = np.vstack([u, u])
    order = np.lexsort((amount, ends))  # by point, largest request last
    last = np.r_[ends[order][1:] != ends[order][:-1], True]
    pick = order[last]
    lift[ends[pick]] = amount[pick]
    direction[ends[pick]] = u[pick]
    return lift, direction


def _body_touch(tip, axis, poses, tool, query, *, always=False):
    """Per pose (index into tip): body clearance and the touching point's push direction.

    :func:`~blade_cam.cam.gouge.body_clearance` (coarse to fine, exact where the body
    touches); the closest point, for the direction, is found only where it touches (with
    ``always``: at every pose, from its closest body point — a move's bound can fail
    between poses that each clear).
    """
    worst, height = body_clearance(tip[poses], axis[poses], tool, query)
    away = np.zeros((len(poses), 3))
    touch = np.arange(len(poses)) if always else np.flatnonzero(worst < 0)
    if touch.size:
        body_pt = tip[poses[touch]] + height[touch, None] * axis[poses[touch]]
        cp = query.closest(body_pt, signed=True)
        v = body_pt - cp.points
        v[cp.distance < 0] *= -1.0
        away[touch] = v
    return worst, away


def _body_need(tip, axis, motion, tool, query, tol, moves):
    """Per point: how far the tool body cuts into the part along the moves, and which way.

    The feed moves in ``moves`` (move i from point i-1 to point i) are bounded whole
    (:func:`~blade_cam.cam.gouge.swept_body_clearance`, the final check's own measure). A
    point whose own pose cuts in by more than ``tol`` asks for that depth; a move that cuts
    in between two points that clear asks the nearer end of its worst pose (both when it
    is midway); the direction is from the part's closest point to the touching body point.
    """
    k = len(tip)
    need = np.zeros(k)
    away = np.zeros((k, 3))
    idx = np.flatnonzero(moves & (motion == Motion.FEED))
    idx = idx[idx > 0]
    if idx.size == 0:
        return need, away
    clear, u = swept_body_clearance(tip, axis, idx, tool, query, floor=-tol)
    bad = clear < -tol
    if not np.any(bad):
        return need, away
    ends_all = np.unique(np.r_[idx[bad] - 1, idx[bad]])
    own, push_own = _body_touch(tip, axis, ends_all, tool, query)
    hit = own < -tol
    need[ends_all[hit]] = -own[hit]
    away[ends_all[hit]] = push_own[hit]
    between = bad.copy()
    between[bad] = (need[idx[bad] - 1] == 0) & (need[idx[bad]] == 0)
    if not np.any(between):
        return need, away
    moves_of, u = idx[between], u[between]
    depth = -clear[between]
    t = tip[moves_of - 1] + u[:, None] * (tip[moves_of] - tip[moves_of - 1])
    a = slerp_axes(axis[moves_of - 1], axis[moves_of], u)
    _, push = _body_touch(t, a, np.arange(len(t)), tool, query, always=True)
    near_end, near_start = u >= 0.5 - 1e-9, u <= 0.5 + 1e-9
    ends = np.r_[moves_of[near_end], moves_of[near_start] - 1]
    depth = np.r_[depth[near_end], depth[near_start]]
    push = np.vstack([push[near_end], push[near_start]])
    order = np.lexsort((depth, ends))
    last = np.r_[ends[order][1:] != ends[order][:-1], True]
    pick = order[last]
    need[ends[pick]] = depth[pick]
    away[ends[pick]] = push[pick]
    return need, away


def _rotate(v, k, ang):
    """Rotate unit vectors ``v`` about unit axes ``k`` by ``ang`` radians (Rodrigues)."""
    c, s = np.cos(ang), np.sin(ang)
    kv = np.einsum("ij,ij->i", k, v)
    return v * c[:, None] + np.cross(k, v) * s[:, None] + k * (kv * (1 - c))[:, None]


def _reachable(machine, setup, tip, axis) -> np.ndarray:
    """Which poses the machine's joints can take (all when no machine is given)."""
    if machine is None:
        return np.ones(len(tip), dtype=bool)
    from blade_cam.cam.kinematics import check_joint_limits, inverse

    T = setup.workpiece_to_machine
    R, t = T[:3, :3], T[:3, 3]
    ok = np.ones(len(tip), dtype=bool)
    for i in range(len(tip)):
        try:
            J = inverse(machine, (tip[i : i + 1] @ R.T) + t, axis[i : i + 1] @ R.T)
            check_joint_limits(machine, J)
        except (MachineLimitError, BladeCamInputError):
            ok[i] = False
    return ok


def _tilt(tip, axis, idx, away, tool, query, machine, setup, max_tilt_deg):
    """Tilt the axes of points ``idx`` about their ball centres until the body clears."""
    r = tool.radius_mm
    if machine is not None and str(machine.kind) == "xyz":
        return np.zeros(len(idx), bool), np.zeros(len(idx))
    a = axis[idx]
    w = away - np.einsum("ij,ij->i", away, a)[:, None] * a  # away, across the axis
    if machine is not None and str(machine.kind) == "xyza":
        k = np.tile(setup.machine_axis(0), (len(idx), 1))  # only about A
        sign = np.sign(np.einsum("ij,ij->i", np.cross(k, a), w))
        sign[sign == 0] = 1.0
    else:
        k = np.cross(a, w)
        nk = np.linalg.norm(k, axis=1)
        k = np.where((nk > 1e-12)[:, None], k / np.maximum(nk, 1e-300)[:, None], 0.0)
        sign = np.ones(len(idx))
    done = np.zeros(len(idx), dtype=bool)
    tilt = np.zeros(len(idx))
    centre = tip[idx] + r * a
    valid = np.linalg.norm(k, axis=1) > 0.5
    steps = np.arange(CORRECTION.tilt_step_deg, max_tilt_deg + 1e-9, CORRECTION.tilt_step_deg)
    for deg in steps:
        todo = np.flatnonzero(~done & valid)
        if todo.size == 0:
            break
        new_a = _rotate(a[todo], k[todo], sign[todo] * np.radians(deg))
        new_t = centre[todo] - r * new_a
        clear, _ = _body_touch(new_t, new_a, np.arange(todo.size), tool, query)
        ok = clear >= 0.0
        ok[ok] = _reachable(machine, setup, new_t[ok], new_a[ok])
        sel = todo[ok]
        axis[idx[sel]] = new_a[ok]
        tip[idx[sel]] = new_t[ok]
        done[sel] = True
        tilt[sel] = deg
    return done, tilt


def _rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) taking unit vector ``a`` to unit vector ``b`` (shortest arc)."""
    v, c = np.cross(a, b), float(np.clip(a @ b, -1.0, 1.0))
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3)
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def _carry_to_links(program: ClProgram, tip, axis, tilted, r: float):
    """The approach and retract rapids of a tilted feed point move with it.

    The lead and clearance points clipping put before a piece's first cut and after its
    last (along the normal, then along the axis) would otherwise keep the old axis and
    position: a rapid down the old axis into a point whose tool was tilted away from the
    part (a shrouded tip: the first approach ran 0.28 mm into the shroud). Each such rapid
    point (at most two either side, within lead + clearance + r of the feed point) gets
    the feed point's rigid motion: its ball centre turned about the feed point's old
    centre by the tilt and moved with it, its axis turned by the tilt.
    """
    if not np.any(tilted):
        return tip, axis
    tip0, axis0, motion = program.tip, program.axis, program.motion
    reach = TOOLPATH.lead_mm + TOOLPATH.clearance_mm + r
    k = len(tip0)
    for j in np.flatnonzero(tilted):
        R = _rotation(axis0[j], axis[j])
        c0, c1 = tip0[j] + r * axis0[j], tip[j] + r * axis[j]
        for step in (-1, 1):
            m = j + step
            for _ in range(2):
                if not (0 <= m < k) or motion[m] != Motion.RAPID:
                    break
                if np.linalg.norm(tip0[m] - tip0[j]) > reach:
                    break
                a = R @ axis0[m]
                tip[m] = c1 + R @ (tip0[m] + r * axis0[m] - c0) - r * a
                axis[m] = a
                m += step
    return tip, axis


def _drop(prog: ClProgram, drop: np.ndarray, clearance_mm: float) -> ClProgram:
    """Remove feed points; each gap becomes retract (feed), rapid, approach (feed).

    An approach (rapids) that led only to dropped points is removed with them: the retract
    starts where the tool last cut (or at the start pose), not at a lead point next to
    what could not be cut (a shrouded tip's first approach ran into the shroud).
    """
    keep = ~drop
    tip, axis, motion, feed = prog.tip, prog.axis, prog.motion, prog.feed_mm_per_min
    plunge = prog.tool.plunge_feed_mm_per_min
    T, A, M, Fd = [], [], [], []
    prev_kept = None
    gap = False
    for i in range(len(prog)):
        if not keep[i]:
            gap = gap or prev_kept is not None
            continue
        if gap and motion[i] == Motion.FEED and prev_kept is not None:
            # An approach whose cut was dropped is not made: back to where the tool was
            # before it (the last cut's end, or the start pose), then over to point i.
            while len(M) > 1 and M[-1] == Motion.RAPID:
                del T[-1], A[-1], M[-1], Fd[-1]
            last_t, last_a = T[-1], A[-1]
            T += [last_t + clearance_mm * last_a, tip[i] + clearance_mm * axis[i]]
            A += [last_a, axis[i]]
            M += [Motion.FEED, Motion.RAPID]
            Fd += [plunge, 0.0]
            T.append(tip[i])
            A.append(axis[i])
            M.append(Motion.FEED)
            Fd.append(plunge)
        else:
            T.append(tip[i])
            A.append(axis[i])
            M.append(motion[i])
            Fd.append(feed[i])
        gap = False
        prev_kept = i
    return ClProgram(
        tip=np.asarray(T),
        axis=np.asarray(A),
        motion=np.asarray(M, dtype=np.int8),
        feed_mm_per_min=np.asarray(Fd, dtype=np.float64),
        tool=prog.tool,
        name=prog.name,
    )


def correct_program(
    program: ClProgram,
    V: np.ndarray,
    F: np.ndarray,
    tool: BallEndMill | None = None,
    *,
    protected_mask: np.ndarray | None = None,
    query: MeshQuery | None = None,
    deposited_V: np.ndarray | None = None,
    stock_points: np.ndarray | None = None,
    machine=None,
    setup=None,
    tolerance_mm: float = TOOLPATH.gouge_tolerance_mm,
    max_lift_mm: float = CORRECTION.max_lift_mm,
    max_tilt_deg: float = CORRECTION.max_tilt_deg,
    check_body: bool = True,
    allowance_mm: float = 0.0,
) -> tuple[ClProgram, CorrectionReport]:
    """Correct the moves of a program that would gouge, check again, drop the rest.

    Parameters
    ----------
    program : ClProgram
        Moves in the frame of ``V``.
    V : (n, 3) float
        Target (deformed model), closed and outward oriented.
    F : (m, 3) int
    tool : BallEndMill, optional
        Default the program's tool.
    protected_mask : (n,) bool, optional
        Vertices that must not be cut (the sound surface outside the deposit region).
    query : MeshQuery, optional
        Precomputed query of ``(V, F)``.
    deposited_V : (n, 3) float, optional
        The part before machining (same faces): re-routed links keep clear of it too.
    stock_points : (p, 3) float, optional
        The scan before machining: rapids keep clear of the stock still there
        (:func:`~blade_cam.cam.links.safe_links`).
    machine : Machine, optional
        Limits the tilt (none on 3-axis, about A on 4-axis, joint limits on 5-axis).
    setup : Setup, optional
        Workpiece-to-machine transform (with ``machine``; default identity).
    tolerance_mm : float
        Allowed penetration.
    max_lift_mm : float
        Largest lift of a ball; beyond it the point is dropped.
    max_tilt_deg : float
        Largest tilt of the axis to clear the tool body.
    check_body : bool
        Also correct (tilt) and check the tool body.
    allowance_mm : float
        Finishing allowance: feed moves are corrected and checked against the model
        offset by it (their balls held ``allowance_mm`` off it); rapids, the protected
        surface and the tool body against the model itself.

    Returns
    -------
    program : ClProgram
        Corrected; :func:`~blade_cam.cam.gouge.check_gouge` passes on it.
    report : CorrectionReport

    Raises
    ------
    ToolpathGougeError
        Nothing of the program can be corrected (every feed point dropped).
    """
    from blade_cam.cam.machines import Setup

    if not isinstance(program, ClProgram):
        raise BladeCamInputError(f"program: expected a ClProgram, got {type(program).__name__}")
    tool = program.tool if tool is None else tool
    V, F = as_mesh(V, F, name="target")
    q = MeshQuery(V, F) if query is None else query
    setup = Setup.identity() if setup is None else setup
    prot_face = None
    if protected_mask is not None:
        pm = np.asarray(protected_mask, dtype=bool)
        if pm.shape != (len(V),):
            raise BladeCamInputError(
                f"protected_mask: expected ({len(V)},) one value per vertex, got {pm.shape}"
            )
        prot_face = _protected_faces(F, pm)
    r = tool.radius_mm
    step = TOOLPATH.gouge_sample_fraction * r
    tip = program.tip.copy()
    axis = program.axis.copy()
    motion = program.motion
    feed = motion == Motion.FEED
    lifted = np.zeros(len(tip))
    tilted = np.zeros(len(tip))
    dropped = np.zeros(len(tip), dtype=bool)
    amount = np.zeros(len(tip))
    why: dict[int, str] = {}
    dirty = feed.copy()  # points whose body is (re-)checked: all, then the changed ones
    for _ in range(CORRECTION.rounds):
        lift, direction = _ball_need(
            tip, axis, motion, r, q, prot_face, tolerance_mm, step, allowance_mm
        )
        lift[~feed | dropped] = 0.0
        todo = np.flatnonzero(lift > 0)
        body_bad = np.zeros(0, np.int64)
        if check_body:
            moves = dirty | np.r_[False, dirty[:-1]]  # moves into and out of changed points
            dirty[:] = False
            need_b, away_b = _body_need(tip, axis, motion, tool, q, tolerance_mm, moves)
            body_bad = np.flatnonzero((need_b > 0) & feed & ~dropped)
            if body_bad.size:
                ok, deg = _tilt(
                    tip, axis, body_bad, away_b[body_bad], tool, q, machine, setup, max_tilt_deg
                )
                tilted[body_bad[ok]] = np.maximum(tilted[body_bad[ok]], deg[ok])
                # No tilt (3-axis, limits): the tool moves away across its axis instead.
                rest = body_bad[~ok]
                a = axis[rest]
                w = away_b[rest] - np.einsum("ij,ij->i", away_b[rest], a)[:, None] * a
                nw = np.linalg.norm(w, axis=1)
                w = np.where((nw > 1e-9)[:, None], w / np.maximum(nw, 1e-300)[:, None], 0.0)
                shift = need_b[rest] + CORRECTION.lift_margin_mm
                far = (lifted[rest] + shift > max_lift_mm) | (nw <= 1e-9)
                for i, sh in zip(rest[far], shift[far], strict=True):
                    dropped[i] = True
                    amount[i] = float(sh)
                    why[int(i)] = "tool body touches the part, no tilt or shift within limits"
                move = rest[~far]
                tip[move] += shift[~far, None] * w[~far]
                lifted[move] += shift[~far]
        if todo.size == 0 and body_bad.size == 0:
            break
        total = lifted[todo] + lift[todo]
        too_far = total > max_lift_mm
        for i in todo[too_far]:
            dropped[i] = True
            amount[i] = float(total[np.flatnonzero(todo == i)[0]])
            why[int(i)] = f"the ball would have to lift more than {max_lift_mm:g} mm"
        ok = todo[~too_far]
        tip[ok] += lift[ok, None] * direction[ok]
        lifted[ok] += lift[ok]
        dirty[ok] = True
        dirty[body_bad] = True
    else:
        # Still failing after the last round: refuse those points.
        lift, _ = _ball_need(tip, axis, motion, r, q, prot_face, tolerance_mm, step, allowance_mm)
        for i in np.flatnonzero((lift > 0) & feed & ~dropped):
            dropped[i] = True
            amount[i] = float(lift[i])
            why[int(i)] = "still gouging after the corrections"
        if check_body:  # the moves changed in the last round (the others were checked)
            moves = dirty | np.r_[False, dirty[:-1]]
            need_b, _ = _body_need(tip, axis, motion, tool, q, tolerance_mm, moves)
            for i in np.flatnonzero((need_b > 0) & feed & ~dropped):
                dropped[i] = True
                amount[i] = float(need_b[i])
                why[int(i)] = "the tool body still touches the part after the corrections"
    if np.all(dropped[feed]) and np.any(feed):
        i = int(np.flatnonzero(dropped)[0])
        raise ToolpathGougeError(
            f"move {i} (feed): {why.get(i, 'gouges')} by {amount[i]:.4f} mm, tip at "
            f"({tip[i][0]:.4f}, {tip[i][1]:.4f}, {tip[i][2]:.4f}); no move of the program "
            "can be corrected"
        )
    tip, axis = _carry_to_links(program, tip, axis, tilted > 0, r)
    fixed = ClProgram(
        tip=tip,
        axis=axis,
        motion=motion,
        feed_mm_per_min=program.feed_mm_per_min,
        tool=program.tool,
        name=program.name,
    )
    uncut = _uncut_length(program, dropped)
    if np.any(dropped):
        fixed = _drop(fixed, dropped, TOOLPATH.clearance_mm)
    fixed, n_rerouted = safe_links(
        fixed,
        V,
        F,
        deposited_V=deposited_V,
        stock_points=stock_points,
        query=q,
        machine=machine,
        setup=setup,
    )
    gouge = check_gouge(
        fixed,
        V,
        F,
        tool,
        tolerance_mm=tolerance_mm,
        protected_mask=protected_mask,
        check_body=check_body,
        query=q,
        allowance_mm=allowance_mm,
    )
    named = tuple(
        {
            "move": int(i),
            "tip": [float(x) for x in program.tip[i]],
            "amount_mm": float(amount[i]),
            "why": why.get(int(i), ""),
        }
        for i in np.flatnonzero(dropped)[:_NAMED]
    )
    return fixed, CorrectionReport(
        n_lifted=int(np.count_nonzero(lifted > 0)),
        max_lift_mm=float(lifted.max()) if len(lifted) else 0.0,
        n_tilted=int(np.count_nonzero(tilted > 0)),
        max_tilt_deg=float(tilted.max()) if len(tilted) else 0.0,
        n_dropped=int(dropped.sum()),
        dropped=named,
        uncut_length_mm=uncut,
        n_links_rerouted=int(n_rerouted),
        gouge=gouge,
    )


def _uncut_length(program: ClProgram, dropped: np.ndarray) -> float:
    """Feed travel of the moves into and out of dropped points."""
    if not np.any(dropped):
        return 0.0
    step = np.r_[0.0, np.linalg.norm(np.diff(program.tip, axis=0), axis=1)]
    into = dropped & (program.motion == Motion.FEED)
    out = np.r_[dropped[:-1], False] & (np.r_[program.motion[1:], 0] == Motion.FEED)
    return float(step[into].sum() + np.r_[step[1:], 0.0][out].sum())
