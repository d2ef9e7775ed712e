"""Gouge and collision check of a cutter-location program against the target surface.

Every move is sampled along its segment (tip moving linearly, axis blended) at a fraction
of the tool radius. At each sample the ball centre ``tip + r · axis`` must keep a signed
distance of at least ``r − tolerance`` from the target (a negative signed distance means the
centre is inside the part, so deep penetrations are caught too); a rapid move must not
touch the part at all; the tool body (flutes up to ``flute_length_mm``, then the shank up to
``overall_length_mm``) must not touch the model; and, when a protected mask is given (the
undamaged surface), no cutting sample may touch the target where it is protected.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix

from blade_cam.cam.program import ClProgram, Motion
from blade_cam.cam.toolpath import BoundToolpath, evaluate, face_frames, pass_floor
from blade_cam.cam.tools import BallEndMill
from blade_cam.errors import BladeCamInputError, ToolpathGougeError
from blade_cam.geometry.closest_point import MeshQuery, closest_point_on_triangles
from blade_cam.geometry.mesh_ops import edges
from blade_cam.io.validation import as_mesh
from blade_cam.tolerances import CORRECTION, TOOLPATH

__all__ = [
    "GougeReport",
    "body_clearance",
    "body_heights",
    "check_gouge",
    "sample_segments",
    "settle",
    "slerp_axes",
    "swept_body_clearance",
]


@dataclass(frozen=True)
class GougeReport:
    """Result of a clean :func:`check_gouge`.

    Attributes
    ----------
    moves_checked : int
        Number of moves of the program.
    samples_checked : int
        Ball positions tested.
    min_clearance_mm : float
        Smallest (signed distance of the ball centre − r) over cutting samples; negative is
        a penetration within the tolerance. ``inf`` without cutting moves.
    max_penetration_mm : float
        ``max(0, −min_clearance_mm)``.
    min_rapid_clearance_mm : float
        Smallest ball clearance over rapid samples (``inf`` without rapids).
    min_body_clearance_mm : float
        Smallest clearance of the tool body (flutes and shank) over the checked poses
        (``inf`` when not checked); exact near the part, a lower bound >= 0 where
        :func:`body_clearance` proves a pose clear from afar.
    region_checked : bool
        Whether the cutting moves were checked against a protected mask.
    allowance_mm : float
        Finishing allowance the cutting moves were held to: ``max_penetration_mm`` is
        ``max(0, allowance − min_clearance)``, the cut into the model + allowance.
    """

    moves_checked: int
    samples_checked: int
    min_clearance_mm: float
    max_penetration_mm: float
    min_rapid_clearance_mm: float
    min_body_clearance_mm: float
    region_checked: bool
    allowance_mm: float = 0.0

    def to_dict(self) -> dict:
        """Plain-dict form."""
        return dict(self.__dict__)


def sample_segments(
    p0: np.ndarray, p1: np.ndarray, a0: np.ndarray, a1: np.ndarray, step: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample straight moves with blended tool axes.

    Parameters
    ----------
    p0, p1 : (s, 3) float
        Start and end tips of each move.
    a0, a1 : (s, 3) float
        Unit axes at the start and end.
    step : float
        Largest spacing of the samples (mm); both ends and the midpoint are always sampled.

    Returns
    -------
    segment : (q,) int
        Move of each sample.
    tips : (q, 3) float
    axes : (q, 3) float
        Normalised linear blend of ``a0`` and ``a1``.
    """
    p0 = np.asarray(p0, dtype=np.float64)
    p1 = np.asarray(p1, dtype=np.float64)
    length = np.linalg.norm(p1 - p0, axis=1)
    turn = np.linalg.norm(np.asarray(a1) - np.asarray(a0), axis=1)
    count = np.maximum(3, np.ceil(np.maximum(length, 3.0 * turn) / step).astype(np.int64) + 1)
    seg = np.repeat(np.arange(len(p0)), count)
    first = np.r_[0, np.cumsum(count)[:-1]]
    u = (np.arange(int(count.sum())) - np.repeat(first, count)) / np.repeat(count - 1, count)
    tips = p0[seg] + u[:, None] * (p1[seg] - p0[seg])
    ax = (1 - u)[:, None] * np.asarray(a0)[seg] + u[:, None] * np.asarray(a1)[seg]
    n = np.linalg.norm(ax, axis=1)
    degenerate = n < 1e-9
    if np.any(degenerate):
        ax[degenerate] = np.asarray(a0)[seg[degenerate]]
        n[degenerate] = 1.0
    return seg, tips, ax / n[:, None]


def body_heights(
    tool: BallEndMill,
    *,
    spacing: float = 0.5,
    flute_sliver_mm: float | None = TOOLPATH.gouge_tolerance_mm,
) -> tuple[np.ndarray, np.ndarray]:
    """Heights above the tip (mm) and radii of the tool-body check spheres.

    Spheres of the body radius centred on the axis. Between two spheres of radius ``R``
    ``s`` apart, the cylinder they stand for is covered to within the sliver
    ``R − √(R² − s²/4) ≈ s² / (8 R)``. The flutes cut: their spheres are spaced so that the
    sliver stays below ``flute_sliver_mm`` (0.35 mm apart for r = 3 mm and 5 µm: a vertical
    tool beside a steep wall touches it with the flutes just above the ball, where spheres
    1.5 mm apart missed 0.08 mm); ``None`` uses ``spacing`` there too. The shank (it must
    not touch at all) has spheres ``spacing`` × the smaller radius apart, a sphere exactly
    at the step from flutes to shank of the larger radius, and one at the holder face.
    """
    r = tool.radius_mm
    rs = tool.shank_radius_mm
    fl = tool.flute_length_mm
    step = max(spacing * min(r, rs), 0.25)
    flute_step = step if flute_sliver_mm is None else min(step, np.sqrt(8.0 * r * flute_sliver_mm))
    h_flute = np.arange(r + flute_step, fl, flute_step)
    h_shank = np.arange(fl + step, tool.overall_length_mm + 1e-9, step)
    # The step from flutes to shank: the spheres either side cover the shank's bottom rim
    # only to about half a step (a wall beside a Ø10 shank above Ø6 flutes went 0.03 mm
    # into it while the spheres cleared 0.14 mm).
    h = np.unique(np.r_[h_flute, fl, h_shank, tool.overall_length_mm])
    h = h[h > r]
    rad = np.where(h < fl, r, rs)
    rad = np.where(np.isclose(h, fl), max(r, rs), rad)
    return h, rad


def slerp_axes(a0: np.ndarray, a1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Great-circle interpolation of unit vectors row by row (linear when nearly equal).

    Opposite vectors have no one great circle: they turn about an axis perpendicular to
    ``a0`` (the linear blend would pass through zero and give NaN, which no check sees).

    Parameters
    ----------
    a0, a1 : (k, 3) float
        Unit vectors.
    u : (k,) float
        Parameters in [0, 1].

    Returns
    -------
    (k, 3) float
    """
    cos = np.clip(np.einsum("ij,ij->i", a0, a1), -1.0, 1.0)
    ang = np.arccos(cos)
    s = np.sin(ang)
    small = s < 1e-9
    w0 = np.where(small, 1.0 - u, np.sin((1.0 - u) * ang) / np.where(small, 1.0, s))
    w1 = np.where(small, u, np.sin(u * ang) / np.where(small, 1.0, s))
    a = w0[:, None] * a0 + w1[:, None] * a1
    flip = small & (cos < 0.0)
    if np.any(flip):
        p = a0[flip]
        ref = np.where((np.abs(p[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
        e = np.cross(p, ref)
        e /= np.linalg.norm(e, axis=1)[:, None]
        t = np.pi * u[flip]
        a[flip] = p * np.cos(t)[:, None] + np.cross(e, p) * np.sin(t)[:, None]
    return a / np.linalg.norm(a, axis=1)[:, None]


@dataclass(frozen=True)
class _BodySpheres:
    """Spheres on the tool axis whose union covers the tool body (flutes, shank).

    Attributes
    ----------
    h : (s,) float
        Heights above the tip, increasing.
    rho : (s,) float
        Covering radii: the body radius there grown by the sliver between neighbours.
    start, stop : (b,) int
        Sphere range of each block (:func:`_body_blocks`: short near the ball, doubling
        above); ``top`` (b,) the block's highest sphere.
    """

    h: np.ndarray
    rho: np.ndarray
    start: np.ndarray
    stop: np.ndarray
    top: np.ndarray


#: Sphere ranges up to this size are measured sphere by sphere (else halved).
_LEAF_SPHERES = 6


def _body_spheres(tool: BallEndMill, sliver_mm: float = CORRECTION.body_sliver_mm) -> _BodySpheres:
    """Spheres covering the flutes (radius r, above the ball) and the shank (to the holder).

    Spheres of radius ``R`` ``s`` apart cover the cylinder of radius ``R`` when
    grown to ``√(R² + s²/4)``, so ``s = √(8 R · sliver)`` keeps them within ``sliver`` of it
    (the check is then a lower bound of the cylinder's clearance, at most ``sliver`` low).
    """
    r, rs = tool.radius_mm, tool.shank_radius_mm
    fl, top = tool.flute_length_mm, tool.overall_length_mm
    parts_h, parts_rho = [], []
    for lo, hi, R, first in ((r, fl, r, 1), (fl, top, rs, 0)):
        if hi <= lo + 1e-12:
            continue
        n = max(1, int(np.ceil((hi - lo) / np.sqrt(8.0 * R * sliver_mm))))
        gap = (hi - lo) / n
        parts_h.append(lo + gap * np.arange(first, n + 1))
        parts_rho.append(np.full(n + 1 - first, np.sqrt(R * R + 0.25 * gap * gap)))
    h, rho = np.concatenate(parts_h), np.concatenate(parts_rho)
    block, _, _ = _body_blocks(h, rho, r)
    start = np.flatnonzero(np.r_[True, block[1:] != block[:-1]])
    stop = np.r_[start[1:], len(h)]
    return _BodySpheres(h, rho, start, stop, h[stop - 1])


def _block_bounds(tips, axes, sph: _BodySpheres, query: MeshQuery, fine_below: float):
    """Per pose and block: a lower bound of the block's smallest sphere clearance.

    Coarse to fine: a range of spheres is proven from its middle point (the signed
    distance is 1-Lipschitz: distance − half its length − its largest radius); ranges
    whose bound is below ``fine_below`` are halved, and ranges of a few spheres measured
    sphere by sphere (exact, minus each covering radius).

    Returns
    -------
    low : (n, b) float
    height : (n, b) float
        Height of the sphere (or range middle) giving each bound.
    """
    n, nb = len(tips), len(sph.start)
    low = np.full((n, nb), np.inf)
    height = np.zeros((n, nb))
    row = np.repeat(np.arange(n), nb)
    blk = np.tile(np.arange(nb), n)
    a, b = sph.start[blk], sph.stop[blk]
    bound = float(sph.rho.max()) + fine_below + 1.0

    def keep(rr, bb, value, hh):
        np.minimum.at(low, (rr, bb), value)
        hit = value <= low[rr, bb]
        height[rr[hit], bb[hit]] = hh[hit]

    while row.size:
        leaf = (b - a) <= _LEAF_SPHERES
        if np.any(leaf):
            cnt = b[leaf] - a[leaf]
            pr = np.repeat(row[leaf], cnt)
            first = np.repeat(a[leaf], cnt)
            sphere = first + np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            pts = tips[pr] + sph.h[sphere, None] * axes[pr]
            d = query.signed_distance(pts, upper_bound=bound)
            # No surface within a sphere whose centre reads deeper inside than its radius:
            # the sign's (open tip, crack, debris); a body going into the part crosses the
            # surface, where the neighbouring spheres (0.16 mm apart) see it.
            c = np.where(d < -sph.rho[sphere], -d, d) - sph.rho[sphere]
            keep(pr, np.repeat(blk[leaf], cnt), c, sph.h[sphere])
        row, blk, a, b = row[~leaf], blk[~leaf], a[~leaf], b[~leaf]
        if row.size == 0:
            break
        hc = 0.5 * (sph.h[a] + sph.h[b - 1])
        margin = 0.5 * (sph.h[b - 1] - sph.h[a]) + np.maximum(sph.rho[a], sph.rho[b - 1])
        d = query.signed_distance(
            tips[row] + hc[:, None] * axes[row], upper_bound=float(margin.max()) + bound
        )
        lb = d - margin
        ok = lb >= fine_below
        if np.any(ok):
            keep(row[ok], blk[ok], lb[ok], hc[ok])
        row, blk, a, b = row[~ok], blk[~ok], a[~ok], b[~ok]
        mid = (a + b) // 2
        row, blk = np.r_[row, row], np.r_[blk, blk]
        a, b = np.r_[a, mid], np.r_[mid, b]
    return low, height


def swept_body_clearance(
    tip: np.ndarray,
    axis: np.ndarray,
    moves: np.ndarray,
    tool: BallEndMill,
    query: MeshQuery,
    *,
    floor: float,
    resolution_mm: float = CORRECTION.body_resolution_mm,
) -> tuple[np.ndarray, np.ndarray]:
    """Lower bound of the tool body's clearance over whole moves (not only at the points).

    Move ``i`` goes from point ``i − 1`` to point ``i`` (tip linear, axis along the great
    circle, as :func:`blade_cam.cam.sweep.sweep_poses`; move 0 is the start pose). The body
    is a chain of covering spheres (:func:`_body_spheres`). Between two poses a body point
    at height ``h`` travels at most ``δ = |Δtip| + h · Δangle`` (whatever the
    interpolation), and the signed distance is 1-Lipschitz, so over the interval its
    clearance is at least ``min(c₀, c₁, (c₀ + c₁ − δ) / 2)``. Intervals whose bound is below
    ``floor`` are halved (a pose measured at the middle) until the bound clears, a
    measured pose fails (the move's value is then that pose's, a depth the tool reaches),
    or ``δ ≤ resolution_mm``: above ``floor`` the result is a proven lower bound, exact to
    ``sliver + resolution / 2`` near the floor; below it, a failing pose's clearance.
    The sweep's body check (:mod:`blade_cam.cam.sweep`) samples poses a quarter radius
    apart and can only find less.

    Parameters
    ----------
    tip, axis : (k, 3) float
        Program points.
    moves : (s,) int
        Moves to check (indices into the points).
    tool : BallEndMill
    query : MeshQuery
        The part.
    floor : float
        Clearance below which an interval is refined (the caller's failure level).
    resolution_mm : float

    Returns
    -------
    clearance : (s,) float
        Per move: a lower bound of the body clearance where it is >= ``floor``; below it
        the clearance of the lowest measured pose (the tool reaches that deep).
    worst_u : (s,) float
        Parameter along the move of the lowest measured pose of its lowest interval.
    """
    moves = np.asarray(moves, dtype=np.int64)
    s = len(moves)
    out, worst_u = np.full(s, np.inf), np.zeros(s)
    if s == 0:
        return out, worst_u
    sph = _body_spheres(tool)
    fine = 0.25  # measured sphere by sphere below this (mm): tight bounds where δ is small
    i0 = np.maximum(moves - 1, 0)
    P0, P1, A0, A1 = tip[i0], tip[moves], axis[i0], axis[moves]
    pts, inv = np.unique(np.r_[i0, moves], return_inverse=True)
    Lp, _ = _block_bounds(tip[pts], axis[pts], sph, query, fine)
    mv, u0, u1 = np.arange(s), np.zeros(s), np.ones(s)
    L0, L1 = Lp[inv[:s]], Lp[inv[s:]]
    while mv.size:
        t0 = P0[mv] + u0[:, None] * (P1[mv] - P0[mv])
        t1 = P0[mv] + u1[:, None] * (P1[mv] - P0[mv])
        a0, a1 = slerp_axes(A0[mv], A1[mv], u0), slerp_axes(A0[mv], A1[mv], u1)
        ang = np.arccos(np.clip(np.einsum("ij,ij->i", a0, a1), -1.0, 1.0))
        delta = np.linalg.norm(t1 - t0, axis=1)[:, None] + sph.top[None, :] * ang[:, None]
        bound = np.minimum(np.minimum(L0, L1), 0.5 * (L0 + L1 - delta)).min(axis=1)
        m0, m1 = L0.min(axis=1), L1.min(axis=1)
        # Settled: proven, fine enough, or failing at a measured pose (then that pose's
        # value, a real depth: exact depths between poses cost a split per µm).
        failed = np.minimum(m0, m1) < floor
        bound = np.where(failed, np.minimum(m0, m1), bound)
        settled = (bound >= floor) | failed | (delta.max(axis=1) <= resolution_mm)
        idx = np.flatnonzero(settled)
        if idx.size:
            # Each move's lowest settled interval so far gives its bound and worst pose.
            order = idx[np.lexsort((bound[idx], mv[idx]))]
            j = order[np.r_[True, mv[order][1:] != mv[order][:-1]]]
            lower = bound[j] < out[mv[j]]
            j = j[lower]
            out[mv[j]] = bound[j]
            worst_u[mv[j]] = np.where(m0[j] <= m1[j], u0[j], u1[j])
        go = ~settled
        if not np.any(go):
            break
        mv, u0, u1, L0, L1 = mv[go], u0[go], u1[go], L0[go], L1[go]
        um = 0.5 * (u0 + u1)
        tm = P0[mv] + um[:, None] * (P1[mv] - P0[mv])
        Lm, _ = _block_bounds(tm, slerp_axes(A0[mv], A1[mv], um), sph, query, fine)
        mv, u0, u1 = np.r_[mv, mv], np.r_[u0, um], np.r_[um, u1]
        L0, L1 = np.vstack([L0, Lm]), np.vstack([Lm, L1])
    return out, worst_u


def _body_blocks(h: np.ndarray, rad: np.ndarray, r: float):
    """Blocks of body heights for the coarse test of :func:`body_clearance`.

    Block edges at ``r (1 + 0.5 · {0, 1, 2, 4, 8, ...})`` above the tip: near the ball (where
    the part is close) the blocks are short, higher up they double.

    Returns the block of every height, each block's centre height, and the margin a
    centre's distance must exceed for the whole block to clear (half its length plus its
    largest radius).
    """
    edges = r * (1.0 + 0.5 * np.r_[0.0, 2.0 ** np.arange(12)])
    block = np.searchsorted(edges, h, side="right")
    ids, block = np.unique(block, return_inverse=True)
    lo = np.full(len(ids), np.inf)
    hi = np.full(len(ids), -np.inf)
    big = np.zeros(len(ids))
    np.minimum.at(lo, block, h)
    np.maximum.at(hi, block, h)
    np.maximum.at(big, block, rad)
    return block, 0.5 * (lo + hi), 0.5 * (hi - lo) + big


def body_clearance(
    tips: np.ndarray, axes: np.ndarray, tool: BallEndMill, query: MeshQuery
) -> tuple[np.ndarray, np.ndarray]:
    """Smallest clearance of the tool body per pose, and its height.

    The body is the chain of covering spheres of :func:`_body_spheres` (a lower bound of the
    flutes' and shank's clearance, at most ``CORRECTION.body_sliver_mm`` low), measured
    coarse to fine (:func:`_block_bounds`): ranges of spheres proven clear from afar give
    a lower bound >= 0, the others are measured sphere by sphere (exact where negative).
    The same spheres as :func:`swept_body_clearance`, which bounds whole moves.

    Parameters
    ----------
    tips, axes : (k, 3) float
        Tool poses.
    tool : BallEndMill
    query : MeshQuery
        The part.

    Returns
    -------
    clearance : (k,) float
        Exact where negative (to the sliver), otherwise a lower bound >= 0.
    height : (k,) float
        Height above the tip where it occurs.
    """
    low, height = _block_bounds(np.asarray(tips), np.asarray(axes), _body_spheres(tool), query, 0.0)
    if len(low) == 0:
        return np.zeros(0), np.zeros(0)
    j = np.argmin(low, axis=1)
    n = np.arange(len(low))
    return low[n, j], height[n, j]


def _face_rings(F: np.ndarray, n: int) -> csr_matrix:
    """Faces sharing a vertex with each face (CSR rows, the face itself included)."""
    m = len(F)
    FV = csr_matrix((np.ones(3 * m), (np.repeat(np.arange(m), 3), F.ravel())), shape=(m, n))
    return (FV @ FV.T).tocsr()


def _nearest_in_ring(c: np.ndarray, face: np.ndarray, ring: csr_matrix, tri: np.ndarray):
    """Nearest point of each ``c`` on the faces around ``face`` (unsigned)."""
    start, stop = ring.indptr[face], ring.indptr[face + 1]
    counts = stop - start
    pi = np.repeat(np.arange(len(c)), counts)
    offs = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
    fi = ring.indices[np.repeat(start, counts) + offs]
    q, b = closest_point_on_triangles(c[pi], tri[fi, 0], tri[fi, 1], tri[fi, 2])
    d2 = np.sum((c[pi] - q) ** 2, axis=1)
    order = np.lexsort((d2, pi))
    first = order[np.r_[0, np.flatnonzero(np.diff(pi[order])) + 1]]
    return np.sqrt(d2[first]), q[first], fi[first], b[first]


def settle(
    path: BoundToolpath,
    V: np.ndarray,
    F: np.ndarray,
    *,
    iterations: int = 4,
    tolerance_mm: float = 1e-5,
) -> BoundToolpath:
    """Move the balls of a bound path out of the facets they cut into.

    The ball centre ``contact + r · interpolated normal`` of a smooth-normal path cuts into
    the flat facets of a curved mesh by ``r (1 − cos α)`` (α the angle between the
    interpolated and the face normal; about 0.02 mm at a coarse trailing edge). Each centre
    closer than ``r + offset`` to the faces around its contact (those sharing a vertex with
    the contact face) is pushed out from its nearest point there to that distance, a few
    times over (concave corners); ``offset`` is the pass's design offset
    (:func:`~blade_cam.cam.toolpath.pass_floor`), so a ball of a path settled before (on the
    nominal) is not lifted a second time by the lift it already has. The search is local, so
    use :func:`check_gouge` to verify a whole program. The contacts (face, barycentric) and
    axes stay; the corrected centre is stored as ``centre_local`` (unit direction from the
    surface point to the centre, in the face frame) and ``offset_mm`` (the extra lift,
    ``|centre − point| − r``). Evaluated on a deformed mesh of the same topology the ball
    then sits on the deformed facets the same way; a path that drops ``centre_local`` (and
    keeps ``offset_mm``) falls back to the interpolated normals, lifted by the small
    correction.

    Parameters
    ----------
    path : BoundToolpath
    V : (n, 3) float
        Mesh the path is bound on.
    F : (m, 3) int
    iterations : int
        Push-out passes, >= 1.
    tolerance_mm : float
        Penetration left untouched.

    Returns
    -------
    BoundToolpath
    """
    if not isinstance(path, BoundToolpath):
        raise BladeCamInputError(f"path: expected a BoundToolpath, got {type(path).__name__}")
    if not (isinstance(iterations, int) and iterations >= 1):
        raise BladeCamInputError(f"iterations: expected an integer >= 1, got {iterations!r}")
    V, F = as_mesh(V, F, name="mesh")
    g = evaluate(path, V, F)
    if len(path) == 0:
        return path
    r = path.tool.radius_mm
    # Each ball keeps its pass's design offset (a roughing layer's, 0 for finishing) off
    # the facets, not its whole offset: a path settled on the nominal carries the lifts
    # made there, which on the deformed model's facets would count again (a second lift).
    need = r + pass_floor(path.offset_mm, path.pass_id)
    ring = _face_rings(F, len(V))
    tri = V[F]
    c = g.centre.copy()
    cur_face = path.face.copy()
    for _ in range(iterations):
        d, q_pt, q_face, _ = _nearest_in_ring(c, cur_face, ring, tri)
        cur_face = q_face
        bad = d < need - tolerance_mm
        if not np.any(bad):
            break
        v = c[bad] - q_pt[bad]
        lv = np.linalg.norm(v, axis=1)
        direction = np.where(
            (lv > 1e-9)[:, None], v / np.maximum(lv, 1e-300)[:, None], g.normal[bad]
        )
        c[bad] = q_pt[bad] + need[bad][:, None] * direction
    moved = np.linalg.norm(c - g.centre, axis=1) > 0
    # Keep the contacts where they are (smooth on the surface, and a path that loses its
    # centre_local falls back to the interpolated normals without jumps): the corrected
    # centre is encoded as a direction and a small extra lift from the contact.
    surface = g.contact - path.offset_mm[:, None] * g.normal
    u = g.normal.copy()
    offset = path.offset_mm.copy()
    if np.any(moved):
        v = c[moved] - surface[moved]
        length = np.linalg.norm(v, axis=1)
        u[moved] = v / length[:, None]
        offset[moved] = length - r
    frames = face_frames(V, F, path.face)
    centre_local = np.einsum("kjd,kd->kj", frames, u)
    centre_local /= np.linalg.norm(centre_local, axis=1)[:, None]
    return BoundToolpath(
        face=path.face,
        barycentric=path.barycentric,
        axis_local=path.axis_local,
        motion=path.motion,
        feed_mm_per_min=path.feed_mm_per_min,
        pass_id=path.pass_id,
        tool=path.tool,
        name=path.name,
        offset_mm=offset,
        topology=path.topology,
        centre_local=centre_local,
    )


def check_gouge(
    program: ClProgram,
    V: np.ndarray,
    F: np.ndarray,
    tool: BallEndMill | None = None,
    *,
    tolerance_mm: float = TOOLPATH.gouge_tolerance_mm,
    protected_mask: np.ndarray | None = None,
    sample_fraction: float = TOOLPATH.gouge_sample_fraction,
    check_body: bool = True,
    query: MeshQuery | None = None,
    allowance_mm: float = 0.0,
) -> GougeReport:
    """Refuse a program whose ball gouges the target or whose tool touches the part.

    Parameters
    ----------
    program : ClProgram
        Moves in the frame of ``V``.
    V : (n, 3) float
        Target surface (the deformed blade the cut must not go below), closed and
        outward-oriented so that signed distances are meaningful.
    F : (m, 3) int
    tool : BallEndMill, optional
        Default the program's tool.
    tolerance_mm : float
        Allowed penetration of a cutting ball.
    protected_mask : (n,) bool, optional
        Vertices that must not be cut (the undamaged surface outside the machining region):
        a cutting sample touching the target (within ``tolerance_mm``) on a face whose three
        vertices are protected one edge deep is refused (the ball may touch the neighbours
        of its contact face at the region boundary).
    sample_fraction : float
        Sample spacing along the moves as a fraction of the tool radius.
    check_body : bool
        Also check the flutes and shank: at every rapid end and wherever the tip has moved
        a quarter of the smaller tool radius (or the axis 2°) since the last checked pose.
    query : MeshQuery, optional
        Precomputed query of ``(V, F)`` (built here otherwise).
    allowance_mm : float
        Finishing allowance, >= 0: a cutting ball must keep this far off the target
        (within ``tolerance_mm``); rapids, the protected surface and the body are checked
        against the target itself.

    Returns
    -------
    GougeReport

    Raises
    ------
    ToolpathGougeError
        Naming the first offending move index, what touches (ball, rapid, body, protected
        surface), the depth and the tip position.
    BladeCamInputError
        Bad arguments.
    """
    if not isinstance(program, ClProgram):
        raise BladeCamInputError(f"program: expected a ClProgram, got {type(program).__name__}")
    tool = program.tool if tool is None else tool
    if not isinstance(tool, BallEndMill):
        raise BladeCamInputError(f"tool: expected a BallEndMill, got {type(tool).__name__}")
    V, F = as_mesh(V, F, name="target")
    if not (np.isfinite(tolerance_mm) and tolerance_mm >= 0):
        raise BladeCamInputError(f"tolerance_mm: expected a length >= 0, got {tolerance_mm}")
    if not (np.isfinite(allowance_mm) and allowance_mm >= 0):
        raise BladeCamInputError(f"allowance_mm: expected a length >= 0, got {allowance_mm}")
    if not (np.isfinite(sample_fraction) and 0 < sample_fraction <= 1):
        raise BladeCamInputError(
            f"sample_fraction: expected a value in (0, 1], got {sample_fraction}"
        )
    prot = None
    if protected_mask is not None:
        prot = np.asarray(protected_mask, dtype=np.float64)
        if prot.shape != (len(V),):
            raise BladeCamInputError(
                f"protected_mask: expected ({len(V)},) one value per vertex, got {prot.shape}"
            )
    k = len(program)
    inf = float("inf")
    if k == 0:
        return GougeReport(0, 0, inf, 0.0, inf, inf, prot is not None, float(allowance_mm))
    r = tool.radius_mm
    q = MeshQuery(V, F) if query is None else query
    tip, axis, motion = program.tip, program.axis, program.motion

    # Move i goes from point i-1 to point i (move 0 is the start pose alone).
    p0 = np.vstack([tip[:1], tip[:-1]])
    a0 = np.vstack([axis[:1], axis[:-1]])
    seg, st, sa = sample_segments(p0, tip, a0, axis, sample_fraction * r)
    centre = st + r * sa
    near = q.closest(centre, signed=True)  # exact, deep penetrations included
    clearance = near.distance - r
    feed = motion[seg] == Motion.FEED

    def fail(i: int, what: str, depth: float) -> None:
        x, y, z = tip[i]
        raise ToolpathGougeError(
            f"move {i} ({'feed' if motion[i] == Motion.FEED else 'rapid'}): {what} by "
            f"{depth:.4f} mm (tolerance {tolerance_mm:g} mm), tip at ({x:.4f}, {y:.4f}, {z:.4f})"
        )

    floor = np.where(feed, float(allowance_mm), 0.0)  # cutting balls keep the allowance
    bad = clearance < floor - tolerance_mm
    # A ball is in the part only where the surface cuts it (unsigned): a path in from
    # outside crosses the surface there, samples 0.1 r apart. A reading 'inside' with no
    # surface within the ball is the sign's (behind an open tip, a crack, debris).
    fake = np.flatnonzero(bad & (near.distance < -r))
    if fake.size:
        bad[fake] = False
    if np.any(bad):
        s = int(np.flatnonzero(bad)[0])
        i = int(seg[s])
        worst = float((floor - clearance)[seg == i].max())
        if motion[i] == Motion.FEED:
            what = "the ball gouges the target surface"
            if allowance_mm > 0:
                what += f" + its finishing allowance {allowance_mm:g} mm"
            fail(i, what, worst)
        fail(i, "a rapid move runs the ball into the part", worst)
    if prot is not None:
        touching = feed & (clearance <= tolerance_mm) & (near.distance >= -r)  # not the sign's
        if np.any(touching):
            cp_face = near.face[touching]
            cp_points = near.points[touching]
            # A touch counts on faces whose vertices are protected one edge deep: the ball
            # may touch a neighbour of its contact face at the region boundary.
            deep = prot > 0.5
            E = edges(F)
            open_v = np.zeros(len(V), dtype=bool)
            open_v[E[~deep[E[:, 0]], 1]] = True
            open_v[E[~deep[E[:, 1]], 0]] = True
            deep &= ~open_v
            bad_t = np.all(deep[F[cp_face]], axis=1)
            if np.any(bad_t):
                j = int(np.flatnonzero(bad_t)[0])
                s = int(np.flatnonzero(touching)[j])
                x, y, z = tip[seg[s]]
                raise ToolpathGougeError(
                    f"move {int(seg[s])} (feed): cuts protected (undamaged) surface outside "
                    f"the machining region, contact at ({cp_points[j][0]:.4f}, "
                    f"{cp_points[j][1]:.4f}, {cp_points[j][2]:.4f}), tip at "
                    f"({x:.4f}, {y:.4f}, {z:.4f})"
                )
    min_body = inf
    if check_body:
        # The whole of every move, not only its points (the sweep's poses between two
        # points found a shank 0.049 mm into a tip shroud that the points, a quarter
        # radius apart, passed at -0.002 mm): a proven lower bound, exact where it fails.
        body, u = swept_body_clearance(tip, axis, np.arange(k), tool, q, floor=-tolerance_mm)
        bad = body < -tolerance_mm
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            j = max(i - 1, 0)
            t = tip[j] + u[i] * (tip[i] - tip[j])
            a = slerp_axes(axis[j : j + 1], axis[i : i + 1], u[i : i + 1])
            _, height = body_clearance(t[None], a, tool, q)
            fail(i, f"the tool body {height[0]:.2f} mm above the tip touches the part", -body[i])
        min_body = float(body.min())
    min_clear = float(clearance[feed].min()) if np.any(feed) else inf
    min_rapid = float(clearance[~feed].min()) if np.any(~feed) else inf
    return GougeReport(
        moves_checked=k,
        samples_checked=int(len(seg)),
        min_clearance_mm=min_clear,
        max_penetration_mm=max(0.0, allowance_mm - min_clear) if np.isfinite(min_clear) else 0.0,
        min_rapid_clearance_mm=min_rapid,
        min_body_clearance_mm=min_body,
        region_checked=prot is not None,
        allowance_mm=float(allowance_mm),
    )
