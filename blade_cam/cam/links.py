"""Safe links: no rapid of a program passes near the part with any part of the tool.

:func:`safe_links` checks every rapid move of a cutter-location program — the ball and
the whole tool body (flutes, then shank up to the holder face, :func:`body_heights`) swept
along it — against the target model and, when given, the deposited part (the scan's
deposit on the model). A rapid passes when the ball centre keeps ``r + clearance`` and
each body point its radius ``+ clearance`` from both (exact signed distances,
:class:`~blade_cam.geometry.closest_point.MeshQuery`, so a tool inside the part is never
taken for one far outside). What fails is corrected:

- an approach or retract (the rapid next to a feed point) that comes close to the target
  without touching it, or runs into the stock (the deposited part: a roughing layer's
  approach ends inside the weld it is about to cut), is slowed to the plunge feed: it is
  then a feed move, checked for gouges like the cut itself;
- a link that touches the target, or whose middle is not clear, is re-routed from the last
  point before it to its end: out along that point's axis (at the plunge feed) to a
  clearance sphere around the part (a fixed-axis program, 3-axis: up to the plane above
  the part), around it as rapids, and in along the end point's axis at the plunge feed;
  larger spheres are tried when that is not clear either. The route's first and last
  moves are feed moves: they may cut the stock, they must not touch the target;
- a link that no route clears and that does not touch the target is slowed to the plunge
  feed where it fails (it cuts the stock it runs into).

A link that touches the target (the surface cuts the tool: an unsigned test, so that
an open or loose piece of the mesh whose sign reads 'inside' far from it is not taken for
a touch) and that no route clears is refused
(:class:`~blade_cam.errors.ToolpathGougeError` naming the move, the depth and the tip): it
used to be left as it was for the gouge check, which measures a rapid's ball only (not its
body along the move, not the stock), so the scaled 180 mm blade's program kept a rapid
0.032 mm into the scanned weld: far samples of its link read inside the model (a wrong
sign of the bounded query, fixed in :class:`~blade_cam.geometry.closest_point.MeshQuery`),
the link counted as touching, no route was found, and its approach into the stock stayed a
rapid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from blade_cam.cam.gouge import body_heights, sample_segments
from blade_cam.cam.program import ClProgram, Motion
from blade_cam.errors import ToolpathGougeError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.tolerances import CORRECTION, TOOLPATH

__all__ = ["rapid_clearance", "safe_links", "stock_clearance"]


def _clearance(tips, axes, tool, queries, clearance_mm) -> np.ndarray:
    """Smallest (distance − radius − clearance) of the ball and body at each pose."""
    r = tool.radius_mm
    h, rad = body_heights(tool, spacing=0.5, flute_sliver_mm=None)  # within the margin
    body = (tips[:, None, :] + h[None, :, None] * axes[:, None, :]).reshape(-1, 3)
    worst = np.full(len(tips), np.inf)
    cap = clearance_mm + 1.0  # exact below it; links far from the part need no more
    for q in queries:
        ball = q.clearance(tips + r * axes, r, cap_mm=cap)
        b = q.clearance(body, np.tile(rad, len(tips)), cap_mm=cap).reshape(len(tips), -1)
        worst = np.minimum(worst, np.minimum(ball, b.min(axis=1)))
    return worst - clearance_mm


def rapid_clearance(
    program: ClProgram, queries, *, clearance_mm: float = TOOLPATH.rapid_clearance_mm
) -> np.ndarray:
    """Clearance of every move's swept tool (``inf`` for feed moves).

    Parameters
    ----------
    program : ClProgram
    queries : sequence of MeshQuery
        The part (model, deposited part).
    clearance_mm : float
        Required gap; negative results are unsafe.

    Returns
    -------
    (k,) float
        Per move (from point i-1 to point i): smallest gap minus ``clearance_mm``.
    """
    k = len(program)
    out = np.full(k, np.inf)
    rapid = np.flatnonzero(program.motion == Motion.RAPID)
    rapid = rapid[rapid > 0]
    if rapid.size == 0:
        return out
    tool = program.tool
    tip, axis = program.tip, program.axis
    step = 0.5 * min(tool.radius_mm, tool.shank_radius_mm)
    seg, st, sa = sample_segments(tip[rapid - 1], tip[rapid], axis[rapid - 1], axis[rapid], step)
    c = _clearance(st, sa, tool, queries, clearance_mm)
    worst = np.full(rapid.size, np.inf)
    np.minimum.at(worst, seg, c)
    out[rapid] = worst
    return out


def stock_clearance(
    program: ClProgram, points: np.ndarray, *, clearance_mm: float = TOOLPATH.rapid_clearance_mm
) -> np.ndarray:
    """Clearance of every rapid's swept tool from the stock still there when it runs.

    The stock is the scan of the part before machining (points): a point is gone once a
    feed move before the rapid has had it inside its ball (the flutes are ignored: the
    stock is kept longer, the answer stricter). A k-d tree over the points (not
    :class:`~blade_cam.geometry.closest_point.MeshQuery`: the stock is a point set, and
    the reconstructed deposit surface lies up to millimetres below the scanned weld where
    its heights are averaged).

    Parameters
    ----------
    program : ClProgram
    points : (p, 3) float
        Scanned stock, the program's frame.
    clearance_mm : float

    Returns
    -------
    (k,) float
        Per move: smallest gap minus ``clearance_mm`` (``inf`` for feed moves and where no
        stock point is within reach).
    """
    k = len(program)
    out = np.full(k, np.inf)
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    motion = program.motion
    rapid = np.flatnonzero(motion == Motion.RAPID)
    rapid = rapid[rapid > 0]
    if rapid.size == 0 or len(P) == 0:
        return out
    tool = program.tool
    r = tool.radius_mm
    tip, axis = program.tip, program.axis
    step = 0.5 * min(r, tool.shank_radius_mm)
    seg, st, sa = sample_segments(tip[rapid - 1], tip[rapid], axis[rapid - 1], axis[rapid], step)
    h, rad = body_heights(tool, spacing=0.5, flute_sliver_mm=None)
    q = np.vstack(
        [st + r * sa, (st[:, None, :] + h[None, :, None] * sa[:, None, :]).reshape(-1, 3)]
    )
    q_rad = np.r_[np.full(len(st), r), np.tile(rad, len(st))]
    q_move = rapid[np.r_[seg, np.repeat(seg, len(h))]]
    reach = float(q_rad.max()) + clearance_mm + 1.0
    near, _ = cKDTree(q).query(P, distance_upper_bound=reach)
    cand = P[np.isfinite(near)]
    if len(cand) == 0:
        return out
    # The move that cuts each candidate away: the first feed move whose ball contains it.
    feed = np.flatnonzero(motion == Motion.FEED)
    feed = feed[feed > 0]
    removed = np.full(len(cand), k)
    if feed.size:
        fs, ft, fa = sample_segments(tip[feed - 1], tip[feed], axis[feed - 1], axis[feed], 0.25 * r)
        hits = cKDTree(cand).query_ball_tree(cKDTree(ft + r * fa), r)
        for i, hit in enumerate(hits):
            if hit:
                removed[i] = feed[fs[min(hit)]]
    # Between two feed moves the stock does not change: one tree per run of rapids.
    epoch = np.cumsum(motion == Motion.FEED)[q_move]
    gap = np.full(len(q), np.inf)
    for e in np.unique(epoch):
        sel = np.flatnonzero(epoch == e)
        present = cand[removed > q_move[sel[0]]]
        if len(present):
            d, _ = cKDTree(present).query(q[sel], distance_upper_bound=reach)
            gap[sel] = d - q_rad[sel]
    np.minimum.at(out, q_move, gap - clearance_mm)
    return out


def _chains(motion: np.ndarray) -> list[tuple[int, int]]:
    """Runs of rapid moves ``(first, last)`` (move i goes from point i-1 to point i)."""
    rapid = motion == Motion.RAPID
    rapid[0] = False
    d = np.diff(np.r_[0, rapid.astype(np.int8), 0])
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1, strict=True))


def _sphere_route(p, ap, q, aq, centre, radius, max_angle):
    """Points (tips, axes) from p out along ap to the sphere, around, in along aq to q."""

    def exit_point(x, a):
        d = x - centre
        b = d @ a
        c = d @ d - radius**2
        if c >= 0:
            return x.copy()
        return x + (-b + np.sqrt(b * b - c)) * a

    p1, q1 = exit_point(p, ap), exit_point(q, aq)
    u1 = (p1 - centre) / np.linalg.norm(p1 - centre)
    u2 = (q1 - centre) / np.linalg.norm(q1 - centre)
    big = max(np.linalg.norm(p1 - centre), np.linalg.norm(q1 - centre))
    cosang = float(np.clip(u1 @ u2, -1.0, 1.0))
    ang = float(np.arccos(cosang))
    w = u2 - cosang * u1
    if np.linalg.norm(w) < 1e-9:
        w = np.cross(u1, [1.0, 0.0, 0.0])
        if np.linalg.norm(w) < 1e-6:
            w = np.cross(u1, [0.0, 1.0, 0.0])
    w /= np.linalg.norm(w)
    n = max(1, int(np.ceil(ang / max_angle)))
    t = ang * np.arange(0, n + 1) / n
    dirs = np.cos(t)[:, None] * u1 + np.sin(t)[:, None] * w
    dirs[-1] = u2
    tips = [p1, *(centre + big * dirs), q1, q]
    axes = [ap, *dirs, aq, aq]
    return np.asarray(tips), np.asarray(axes)


def _plane_route(p, q, up, plane):
    """Up along ``up`` to the plane ``x · up = plane``, across, down to q."""
    p1 = p + max(0.0, plane - p @ up) * up
    q1 = q + max(0.0, plane - q @ up) * up
    return np.asarray([p1, q1, q]), np.asarray([up, up, up])


def safe_links(
    program: ClProgram,
    V: np.ndarray,
    F: np.ndarray,
    *,
    deposited_V: np.ndarray | None = None,
    stock_points: np.ndarray | None = None,
    query: MeshQuery | None = None,
    machine=None,
    setup=None,
    clearance_mm: float = TOOLPATH.rapid_clearance_mm,
) -> tuple[ClProgram, int]:
    """Make every rapid of a program keep the tool ``clearance_mm`` from the part.

    Parameters
    ----------
    program : ClProgram
    V : (n, 3) float
    F : (m, 3) int
        Target model.
    deposited_V : (n, 3) float, optional
        The part before machining (same faces).
    stock_points : (p, 3) float, optional
        The scan of the part before machining: rapids keep clear of the points still
        there when they run (:func:`stock_clearance`).
    query : MeshQuery, optional
        Precomputed query of ``(V, F)``.
    machine, setup : optional
        The routes' tool axes are made ones the machine can hold
        (:func:`~blade_cam.cam.kinematics.fit_axes_to_machine`: radial axes round the
        sphere lose their component along a 4-axis machine's A) before they are checked,
        so the program's later fit to the machine leaves them as checked.
    clearance_mm : float

    Returns
    -------
    program : ClProgram
    n_changed : int
        Rapids slowed to feed plus links re-routed.

    Raises
    ------
    ToolpathGougeError
        A link whose tool runs into the target and that no route clears (move, depth, tip).
    """
    k = len(program)
    if k < 2 or not np.any(program.motion[1:] == Motion.RAPID):
        return program, 0
    queries = [MeshQuery(V, F) if query is None else query]
    parts = [np.asarray(V, dtype=np.float64)]
    if deposited_V is not None:
        queries.append(MeshQuery(deposited_V, F))
        parts.append(np.asarray(deposited_V, dtype=np.float64))
    clear_target = rapid_clearance(program, queries[:1], clearance_mm=clearance_mm)
    other = np.full(len(program), np.inf)  # the deposited part and the stock
    if len(queries) > 1:
        other = rapid_clearance(program, queries[1:], clearance_mm=clearance_mm)
    if stock_points is not None and len(stock_points):
        other = np.minimum(other, stock_clearance(program, stock_points, clearance_mm=clearance_mm))
        parts.append(np.asarray(stock_points, dtype=np.float64).reshape(-1, 3))
    clear = np.minimum(clear_target, other)
    if np.all(clear >= 0):
        return program, 0
    tool = program.tool
    tip, axis, motion = program.tip, program.axis, program.motion.copy()
    feed = program.feed_mm_per_min.copy()
    plunge = tool.plunge_feed_mm_per_min
    everything = np.vstack(parts)
    centre = 0.5 * (everything.min(axis=0) + everything.max(axis=0))
    ctx = _LinkContext(
        tool=tool,
        queries=tuple(queries),
        clearance_mm=clearance_mm,
        fixed_axis=bool(np.allclose(axis, axis[0], atol=1e-9)),
        part_points=everything,
        centre=centre,
        radius_mm=float(np.linalg.norm(everything - centre, axis=1).max()),
        machine=machine,
        setup=setup,
    )
    changed = 0
    inserts: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for first, last in _chains(program.motion):
        bad = np.flatnonzero(clear[first : last + 1] < 0) + first
        if bad.size == 0:
            continue
        # Approach / retract moves that only come near the target (the tool does not
        # touch it) or run into the stock: slowed down to the plunge feed (they cut).
        touching = clear_target[bad] + clearance_mm < -TOOLPATH.gouge_tolerance_mm
        if not np.any(touching) and np.all((bad == first) | (bad == last)):
            motion[bad] = Motion.FEED
            feed[bad] = plunge
            changed += int(bad.size)
            continue
        # Otherwise the whole link goes another way, from the last point before it to its
        # end (a retract end / approach start, or the feed points themselves).
        route = _reroute(tip, axis, first - 1, last, ctx)
        if route is not None:
            inserts[first - 1] = route
            changed += 1
        elif not np.any(touching):
            # No route clears, but the tool does not touch the target: the moves that come
            # near it or run into the stock are cut at the plunge feed (feed moves, checked
            # for gouges like the cut) rather than left as rapids into the part.
            motion[bad] = Motion.FEED
            feed[bad] = plunge
            changed += int(bad.size)
        else:
            # A touch is real where the part's surface comes within the tool: an unsigned
            # gap (a path into the part crosses the surface, where that gap is ~0). Deep
            # 'inside' readings with no surface near are the sign's (an open tip, a crack,
            # a loose triangle of debris): those moves stay as they were.
            gap = _surface_gap(tip, axis, bad, tool, queries[0])
            real = gap < -TOOLPATH.gouge_tolerance_mm
            if np.any(real):
                _refuse(tip, bad[real], gap[real])
            near = (gap < clearance_mm) | (other[bad] < 0)
            motion[bad[near]] = Motion.FEED
            feed[bad[near]] = plunge
            changed += int(np.count_nonzero(near))
    if not inserts:
        out = ClProgram(tip, axis, motion, feed, tool, program.name)
        return out, changed
    T, A, M, Fd = [], [], [], []
    skip_to = -1
    for i in range(k):
        if i <= skip_to:
            continue
        T.append(tip[i : i + 1])
        A.append(axis[i : i + 1])
        M.append(motion[i : i + 1])
        Fd.append(feed[i : i + 1])
        if i in inserts:
            rt, ra, end = inserts[i]
            m = np.full(len(rt), Motion.RAPID, np.int8)
            m[[0, -1]] = Motion.FEED  # off the part and back onto it at the plunge feed
            T.append(rt)
            A.append(ra)
            M.append(m)
            Fd.append(np.where(m == Motion.FEED, plunge, 0.0))
            skip_to = end
    return (
        ClProgram(
            tip=np.concatenate(T),
            axis=np.concatenate(A),
            motion=np.concatenate(M).astype(np.int8),
            feed_mm_per_min=np.concatenate(Fd),
            tool=tool,
            name=program.name,
        ),
        changed,
    )


def _surface_gap(tip, axis, moves, tool, query) -> np.ndarray:
    """Per move (i-1 -> i): the tool's smallest unsigned gap to the surface.

    Unsigned distance of the ball and body spheres minus their radii: negative only where
    the surface cuts the tool, whatever the sign rule says.
    """
    r = tool.radius_mm
    step = 0.5 * min(r, tool.shank_radius_mm)
    seg, st, sa = sample_segments(tip[moves - 1], tip[moves], axis[moves - 1], axis[moves], step)
    h, rad = body_heights(tool, spacing=0.5, flute_sliver_mm=None)
    pts = np.vstack(
        [st + r * sa, (st[:, None, :] + h[None, :, None] * sa[:, None, :]).reshape(-1, 3)]
    )
    need = np.r_[np.full(len(st), r), np.tile(rad, len(st))]
    which = np.r_[seg, np.repeat(seg, len(h))]
    g = query.closest(pts).distance - need
    out = np.full(len(moves), np.inf)
    np.minimum.at(out, which, g)
    return out


def _refuse(tip, moves, clearance) -> None:
    """Raise for the deepest of ``moves`` (rapids into the target that no route avoids)."""
    j = int(np.argmin(clearance))
    i = int(moves[j])
    x, y, z = tip[i]
    raise ToolpathGougeError(
        f"move {i} (rapid): the tool runs {-float(clearance[j]):.4f} mm into the part on a "
        f"link that no route round the part clears, tip at ({x:.4f}, {y:.4f}, {z:.4f})"
    )


def _holdable(tips, axes, tool, machine, setup):
    """Route poses with axes the machine can hold (ball centres kept), as its fit does."""
    if machine is None:
        return tips, axes
    from blade_cam.cam.kinematics import fit_axes_to_machine

    k = len(tips)
    route = ClProgram(tips, axes, np.zeros(k, np.int8), np.zeros(k), tool, "route")
    fitted = fit_axes_to_machine(route, machine, setup)
    return fitted.tip, fitted.axis


@dataclass(frozen=True, eq=False)
class _LinkContext:
    """What every re-route of one program shares.

    Parameters
    ----------
    tool : BallEndMill
    queries : tuple of MeshQuery
        The target model first, then the deposited part.
    clearance_mm : float
        Required gap between the tool and the part.
    fixed_axis : bool
        The program never turns its tool axis (3-axis): routes go over a plane.
    part_points : (p, 3) float
        Everything the routes keep clear of (model, deposited part, stock).
    centre : (3,) float
        Centre of the clearance spheres.
    radius_mm : float
        Radius of the smallest sphere about ``centre`` holding ``part_points``.
    machine, setup : optional
        The routes' axes are fitted to the machine (:func:`_holdable`).
    """

    tool: object
    queries: tuple
    clearance_mm: float
    fixed_axis: bool
    part_points: np.ndarray
    centre: np.ndarray
    radius_mm: float
    machine: object = None
    setup: object = None


def _reroute(tip, axis, p: int, q: int, ctx: _LinkContext):
    """A clear route from point p to point q (both kept): ``(tips, axes, q)`` or None.

    The route's points replace points p+1 .. q-1 and end at q (inclusive in ``tips``).
    """
    tool, queries, clearance_mm = ctx.tool, ctx.queries, ctx.clearance_mm
    r = tool.radius_mm
    for grow in CORRECTION.link_sphere_growth:
        margin = (TOOLPATH.clearance_mm + r) * grow
        if ctx.fixed_axis:
            up = axis[p]
            plane = float((ctx.part_points @ up).max()) + margin
            rt, ra = _plane_route(tip[p], tip[q], up, plane)
        else:
            radius = ctx.radius_mm + margin + tool.overall_length_mm * (grow - 1.0)
            max_angle = 2.0 * np.arccos(max(0.0, 1.0 - 0.5 * TOOLPATH.clearance_mm / radius))
            rt, ra = _sphere_route(tip[p], axis[p], tip[q], axis[q], ctx.centre, radius, max_angle)
            rt, ra = _holdable(rt, ra, tool, ctx.machine, ctx.setup)
        seq_t = np.vstack([tip[p], rt])
        seq_a = np.vstack([axis[p], ra])
        seg, st, sa = sample_segments(
            seq_t[:-1], seq_t[1:], seq_a[:-1], seq_a[1:], 0.5 * min(r, tool.shank_radius_mm)
        )
        c = _clearance(st, sa, tool, queries, clearance_mm)
        # Leaving p and arriving at q are feed moves: they may cut the stock, they must
        # not touch the target.
        ends = (seg == 0) | (seg == len(rt) - 1)
        c_end = _clearance(st[ends], sa[ends], tool, queries[:1], clearance_mm) + clearance_mm
        if np.all(c[~ends] >= 0) and np.all(c_end >= 0):
            return rt, ra, q
    return None
