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
from blade_cam.tolerances import TOOLPATH

__all__ = [
    "GougeReport",
    "body_clearance",
    "body_heights",
    "check_gouge",
    "sample_segments",
    "settle",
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


def _body_poses(tip, axis, motion, *, spacing_mm: float, max_turn_deg: float = 2.0) -> np.ndarray:
    """Indices of the poses whose tool body is checked.

    The body (flutes, shank) is long and moves slowly compared with the ball, so a pose is
    checked when the tip has travelled ``spacing_mm`` or the axis has turned
    ``max_turn_deg`` since the last checked pose, at every rapid end and at the last pose.
    """
    k = len(tip)
    step = np.r_[0.0, np.linalg.norm(np.diff(tip, axis=0), axis=1)]
    turn = np.r_[
        0.0, np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", axis[1:], axis[:-1]), -1, 1)))
    ]
    travel = np.cumsum(step + spacing_mm / max_turn_deg * turn)
    bucket = np.floor(travel / spacing_mm).astype(np.int64)
    pick = np.r_[True, bucket[1:] != bucket[:-1]]
    pick |= motion == Motion.RAPID
    pick[-1] = True
    return np.flatnonzero(pick[:k])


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
    """Smallest clearance of the tool body (:func:`body_heights`) per pose, and its height.

    Coarse to fine: one sphere per block of heights (:func:`_body_blocks`) is measured
    first; the signed distance is 1-Lipschitz, so a centre farther than its block's margin
    proves every body point of the block clear (its clearance is then the lower bound
    ``distance − margin``, >= 0). Only the blocks not proven clear are measured point by
    point (exact below the bound): on the tiny capless case's 5-axis program (6447 poses)
    0.6 s CPU instead of 4.2 s for the point-by-point check, the same values wherever the
    body touches.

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
        Smallest ``distance − radius`` over the body's spheres: exact where a block is
        not proven clear (always where negative), otherwise a lower bound >= 0.
    height : (k,) float
        Height above the tip where it occurs.
    """
    h, rad = body_heights(tool)
    block, h_c, margin = _body_blocks(h, rad, tool.radius_mm)
    n = len(tips)
    coarse = tips[:, None, :] + h_c[None, :, None] * axes[:, None, :]
    d_c = query.signed_distance(coarse.reshape(-1, 3), upper_bound=float(margin.max()) + 1.0)
    lower = d_c.reshape(n, -1) - margin[None, :]
    clear = lower[:, block]  # lower bounds; exact values replace them where not >= 0
    fine = clear < 0.0
    if np.any(fine):
        row, col = np.nonzero(fine)
        pts_f = tips[row] + h[col, None] * axes[row]
        d = query.signed_distance(pts_f, upper_bound=float(rad.max()) + 1.0)
        clear[row, col] = d - rad[col]
    j = np.argmin(clear, axis=1)
    return clear[np.arange(n), j], h[j]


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
        touching = feed & (clearance <= tolerance_mm)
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
        # A quarter of the smaller radius: flutes beside a steep wall touch between poses
        # half a shank radius apart (0.058 mm missed on the tiny case's 3-axis set-ups).
        poses = _body_poses(tip, axis, motion, spacing_mm=0.25 * min(r, tool.shank_radius_mm))
        body, height = body_clearance(tip[poses], axis[poses], tool, q)
        bad = body < -tolerance_mm
        if np.any(bad):
            j = int(np.flatnonzero(bad)[0])
            i = int(poses[j])
            fail(i, f"the tool body {height[j]:.2f} mm above the tip touches the part", -body[j])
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
