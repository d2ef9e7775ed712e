"""Toolpath strategies programmed once on the nominal blade mesh.

The reconstructed blade keeps the nominal topology (Su et al., Section 4.2), so a strategy
is generated on the nominal and bound to its triangles; :mod:`blade_cam.cam.transfer` then
evaluates it on every deformed blade. Su et al. (Section 4.3) machine with "the
isoparametric machining strategy with the ball-end cutter": here the iso-parameter curves
are the constant-span sections of the airfoil (the span being one parameter of a lofted
blade surface), computed by slicing the mesh with planes normal to the span axis.

* :func:`isoparametric_finishing` — closed loops around the airfoil at constant span; the
  span step between loops follows from the target scallop height for a ball on a surface of
  the local curvature in the cross-feed direction (:func:`stepover_for_scallop`) and from the
  inclination of the surface to the span axis; the tool axis is the surface normal tilted
  by ``tilt_deg`` towards the blade tip (so that the shank leans away from the platform)
  and optionally by ``lead_deg`` in the feed direction.
* :func:`tip_finishing` — zig-zag passes across the tip top surface, sections normal to the
  chord, tool axis along the span.
* :func:`roughing_layers` — the finishing loops (and the tip passes) lifted by
  ``allowance + k · depth_of_cut`` along the normal, outermost layer first, removing the
  deposit down to the allowance; :func:`blade_cam.cam.clipping.clip_to_region` keeps each
  layer only where the scanned deposit stands above it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from blade_cam.cam.gouge import settle
from blade_cam.cam.program import Motion
from blade_cam.cam.toolpath import (
    BoundToolpath,
    MeshFingerprint,
    concatenate_toolpaths,
    evaluate,
    face_frames,
)
from blade_cam.cam.tools import BallEndMill
from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery, interpolate
from blade_cam.geometry.mesh_ops import face_normals, vertex_normals
from blade_cam.io.validation import as_mesh
from blade_cam.regions import Region
from blade_cam.tolerances import TOOLPATH

__all__ = [
    "AIRFOIL_REGIONS",
    "isoparametric_finishing",
    "roughing_layers",
    "scallop_for_stepover",
    "stepover_for_scallop",
    "tip_finishing",
]

#: Regions making up the airfoil flank (the surface the finishing loops run on).
AIRFOIL_REGIONS: tuple[Region, ...] = (
    Region.SUCTION,
    Region.PRESSURE,
    Region.LEADING_EDGE,
    Region.TRAILING_EDGE,
)

#: Below this the cross-feed curvature counts as flat (1/mm).
_FLAT_CURVATURE = 1e-9
#: Smallest factor |sin(surface, span)| used in the span step (steeper parts are capped).
_MIN_INCLINATION = 0.1
#: Smallest span step as a fraction of the flat-surface stepover.
_MIN_STEP_FRACTION = 0.05
#: Penetration of a programmed ball into its own nominal left as it is (mm).
_CLEARANCE_TOLERANCE_MM = 1e-4
#: Tip cap triangles face within this angle of the span axis (degrees).
_TIP_CAP_ANGLE_DEG = 45.0
#: Finishing loops end this far inside the span extent of the sliced triangles (mm): a
#: plane through a flat tip rim's vertices meets the flank triangles along their top
#: edges only (fragments; on an isotropic remesh the last loop was a 19-point piece and
#: the flank's top 0.38 mm was left 0.023 mm high).
_SECTION_END_INSET_MM = 1e-3


# ---- scallop and stepover -------------------------------------------------------------


def stepover_for_scallop(
    radius_mm: float, scallop_mm: float, curvature_per_mm: float | np.ndarray = 0.0
) -> float | np.ndarray:
    """Stepover (arc length on the surface) between ball passes leaving a given scallop.

    Flat surface: ``s = 2 √(2 r h − h²)``. Convex surface of radius ``R = 1/κ`` in the
    cross-feed direction: the ball centres lie on the circle of radius ``R + r``; two
    neighbours ``θ`` apart meet at the cusp at distance ``R + h`` from the axis, so
    ``cos(θ/2) = ((R+h)² + (R+r)² − r²) / (2 (R+h)(R+r))`` and ``s = R θ``. Concave
    curvature (``κ < 0``) uses the flat value, which is conservative.

    Parameters
    ----------
    radius_mm : float
        Ball radius ``r``.
    scallop_mm : float
        Scallop height ``h``, ``0 < h < r``.
    curvature_per_mm : float or (k,) float
        Normal curvature of the surface across the passes (positive convex).

    Returns
    -------
    float or (k,) float
        Stepover (mm).
    """
    r, h = float(radius_mm), float(scallop_mm)
    if not (np.isfinite(r) and r > 0):
        raise BladeCamInputError(f"radius_mm: expected a positive radius, got {radius_mm}")
    if not (np.isfinite(h) and 0 < h < r):
        raise BladeCamInputError(
            f"scallop_mm: expected a height in (0, {r:g}) (the tool radius), got {scallop_mm}"
        )
    k = np.asarray(curvature_per_mm, dtype=np.float64)
    flat = 2.0 * np.sqrt(2.0 * r * h - h * h)
    convex = k > _FLAT_CURVATURE
    kc = np.where(convex, k, 1.0)
    # Stable form: 1 − cos(θ/2) = (2rh − h²) / (2 (R+h)(R+r)), so with R = 1/κ
    # s = R θ = (4/κ) asin(κ √((2rh − h²) / (4 (1+κh)(1+κr)))) → the flat value as κ → 0.
    arg = kc * np.sqrt((2.0 * r * h - h * h) / (4.0 * (1.0 + kc * h) * (1.0 + kc * r)))
    arc = 4.0 / kc * np.arcsin(np.clip(arg, 0.0, 1.0))
    out = np.where(convex, arc, flat)
    return float(out) if out.ndim == 0 else out


def scallop_for_stepover(
    radius_mm: float, stepover_mm: float | np.ndarray, curvature_per_mm: float = 0.0
) -> float | np.ndarray:
    """Scallop height left by ball passes a given stepover apart (inverse of the above).

    Parameters
    ----------
    radius_mm : float
        Ball radius ``r``.
    stepover_mm : float or (k,) float
        Arc length between passes, ``0 < s < 2 r`` on a flat surface.
    curvature_per_mm : float
        Convex curvature ``1/R`` across the passes (``<= 0``: flat).

    Returns
    -------
    float or (k,) float
        Scallop height (mm); flat: ``r − √(r² − s²/4)``.
    """
    r = float(radius_mm)
    if not (np.isfinite(r) and r > 0):
        raise BladeCamInputError(f"radius_mm: expected a positive radius, got {radius_mm}")
    s = np.asarray(stepover_mm, dtype=np.float64)
    if np.any(~np.isfinite(s)) or np.any(s <= 0):
        raise BladeCamInputError(f"stepover_mm: expected positive lengths, got {stepover_mm}")
    k = float(curvature_per_mm)
    if k > _FLAT_CURVATURE:
        R = 1.0 / k
        half = 0.5 * s / R
        disc = r * r - ((R + r) * np.sin(half)) ** 2
        if np.any(disc < 0):
            raise BladeCamInputError("stepover_mm: passes too far apart for the ball to overlap")
        # The two spheres meet at the cusp near the surface (the smaller root).
        out = (R + r) * np.cos(half) - np.sqrt(disc) - R
    else:
        if np.any(s >= 2 * r):
            raise BladeCamInputError(
                f"stepover_mm: expected less than the tool diameter {2 * r:g}, got {stepover_mm}"
            )
        out = r - np.sqrt(r * r - 0.25 * s * s)
    return float(out) if out.ndim == 0 else out


# ---- mesh slicing ---------------------------------------------------------------------


@dataclass(frozen=True)
class _Polyline:
    """A section curve: segments in faces, nodes on edges."""

    face: np.ndarray  # (p,) face of each segment
    bary_start: np.ndarray  # (p, 3) start node in that face
    bary_end: np.ndarray  # (p, 3) end node in that face
    nodes: np.ndarray  # (p + 1, 3) positions
    closed: bool

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.nodes, axis=0), axis=1).sum())


def _slice(
    V: np.ndarray, F: np.ndarray, faces: np.ndarray, axis: np.ndarray, level: float
) -> list[_Polyline]:
    """Intersection of the faces ``faces`` with the plane ``x · axis = level``.

    Segments are oriented along ``axis × face normal`` (counter-clockwise about ``axis``
    on an outward-oriented surface) and chained through shared edges.
    """
    d = V @ axis - level
    used = np.unique(F[faces])
    near = np.abs(d[used]) < 1e-10
    if np.any(near):  # move the plane off the vertices (inwards) so crossings are on edges
        d = d + (1e-9 if level > np.median(V[used] @ axis) else -1e-9)
    sub = F[faces]
    pos = d[sub] > 0
    mixed = pos.any(axis=1) & ~pos.all(axis=1)
    if not np.any(mixed):
        return []
    fidx = faces[mixed]
    tri = sub[mixed]
    pf = pos[mixed]
    li = np.array([0, 1, 2])
    lj = np.array([1, 2, 0])
    crossed = pf[:, li] != pf[:, lj]  # (q, 3): exactly two per face
    order = np.argsort(~crossed, axis=1, kind="stable")[:, :2]  # the two crossed edges
    q = len(fidx)
    rows = np.arange(q)
    bary = np.zeros((q, 2, 3))
    keys = np.zeros((q, 2), dtype=np.int64)
    pts = np.zeros((q, 2, 3))
    n_v = len(V)
    for c in range(2):
        e = order[:, c]
        i, j = li[e], lj[e]
        vi, vj = tri[rows, i], tri[rows, j]
        di, dj = d[vi], d[vj]
        t = di / (di - dj)
        bary[rows, c, i] = 1.0 - t
        bary[rows, c, j] = t
        keys[:, c] = np.minimum(vi, vj) * n_v + np.maximum(vi, vj)
        pts[:, c] = V[vi] + t[:, None] * (V[vj] - V[vi])
    fn = np.cross(V[tri[:, 1]] - V[tri[:, 0]], V[tri[:, 2]] - V[tri[:, 0]])
    forward = np.cross(axis, fn)
    flip = np.einsum("ij,ij->i", pts[:, 1] - pts[:, 0], forward) < 0
    bary[flip] = bary[flip][:, ::-1]
    keys[flip] = keys[flip][:, ::-1]
    pts[flip] = pts[flip][:, ::-1]

    start_of = {int(k): s for s, k in enumerate(keys[:, 0])}
    ends = set(int(k) for k in keys[:, 1])
    visited = np.zeros(q, dtype=bool)
    heads = [s for s in range(q) if int(keys[s, 0]) not in ends]
    out: list[_Polyline] = []

    def walk(s0: int) -> tuple[list[int], bool]:
        chain = [s0]
        visited[s0] = True
        s = s0
        while True:
            nxt = start_of.get(int(keys[s, 1]))
            if nxt is None:
                return chain, False
            if nxt == s0:
                return chain, True
            if visited[nxt]:
                return chain, False
            chain.append(nxt)
            visited[nxt] = True
            s = nxt

    for h in heads:
        if not visited[h]:
            chain, closed = walk(h)
            out.append(_make_polyline(chain, fidx, bary, pts, closed))
    for s in range(q):
        if not visited[s]:
            chain, closed = walk(s)
            out.append(_make_polyline(chain, fidx, bary, pts, closed))
    return out


def _make_polyline(chain, fidx, bary, pts, closed) -> _Polyline:
    c = np.asarray(chain)
    nodes = np.vstack([pts[c, 0], pts[c[-1], 1][None, :]])
    return _Polyline(fidx[c], bary[c, 0], bary[c, 1], nodes, closed)


def _rotate(poly: _Polyline, start: int) -> _Polyline:
    """Closed polyline starting at segment ``start``."""
    if not poly.closed or start == 0:
        return poly
    idx = np.r_[start : len(poly.face), 0:start]
    nodes = np.vstack([poly.nodes[:-1][idx], poly.nodes[:-1][idx[0]][None, :]])
    return _Polyline(poly.face[idx], poly.bary_start[idx], poly.bary_end[idx], nodes, True)


def _reverse(poly: _Polyline) -> _Polyline:
    return _Polyline(
        poly.face[::-1], poly.bary_end[::-1], poly.bary_start[::-1], poly.nodes[::-1], poly.closed
    )


def _resample(
    poly: _Polyline,
    step: float,
    *,
    F=None,
    N=None,
    radius: float = 0.0,
    chord_tolerance_mm: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Points about ``step`` apart along the polyline, as (face, barycentric).

    With vertex normals ``N`` the spacing is measured along the ball-centre curve (contact
    length + ``radius`` × turning of the normal), so that sharp edges get dense points;
    with ``chord_tolerance_mm`` too, closer where that curve bends: a straight move
    between two centres ``s`` apart on a centre curve of radius ``ρ`` (``r`` + the
    surface's radius) sags ``s² / 8ρ`` towards the surface, so the step there is at
    most ``√(8 ρ tol)``. A fixed-axis (3-axis) ball moves its centre on those chords:
    at 4 points/mm over a tip's leading edge the sag ate 0.0025 mm of the 0.005 mm
    finishing allowance (``benchmarks/results_cam_foreign.md``).
    """
    seg_len = np.linalg.norm(np.diff(poly.nodes, axis=0), axis=1)
    if N is not None and radius > 0:
        n0 = interpolate(N, F, poly.face, poly.bary_start)
        n1 = interpolate(N, F, poly.face, poly.bary_end)
        n0 /= np.maximum(np.linalg.norm(n0, axis=1), 1e-300)[:, None]
        n1 /= np.maximum(np.linalg.norm(n1, axis=1), 1e-300)[:, None]
        turn = np.arccos(np.clip(np.einsum("ij,ij->i", n0, n1), -1.0, 1.0))
        seg_len = seg_len + radius * turn
        if chord_tolerance_mm is not None:
            rho = seg_len / np.maximum(turn, 1e-12)  # >= radius: the centre curve's radius
            allowed = np.sqrt(8.0 * rho * chord_tolerance_mm)
            seg_len = seg_len * np.maximum(1.0, step / allowed)
    cum = np.r_[0.0, np.cumsum(seg_len)]
    total = cum[-1]
    n = max(2, int(np.ceil(total / step)) + 1)
    target = np.linspace(0.0, total, n)
    k = np.clip(np.searchsorted(cum, target, side="right") - 1, 0, len(seg_len) - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(seg_len[k] > 0, (target - cum[k]) / seg_len[k], 0.0)
    u = np.clip(u, 0.0, 1.0)
    bary = (1 - u)[:, None] * poly.bary_start[k] + u[:, None] * poly.bary_end[k]
    return poly.face[k], bary


# ---- curvature across the passes --------------------------------------------------------


def _face_shape_operators(V: np.ndarray, F: np.ndarray, N: np.ndarray) -> np.ndarray:
    """Per-face shape operator (m, 3, 3) from vertex-normal differences (Rusinkiewicz 2004).

    ``t @ S @ t`` is the normal curvature in the unit tangent direction ``t``, positive where
    the surface bends away from its outward normal (convex).
    """
    frames = face_frames(V, F)
    B = frames[:, :2]  # (m, 2, 3)
    tri, nt = V[F], N[F]
    e = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]], axis=1)
    dn = np.stack([nt[:, 1] - nt[:, 0], nt[:, 2] - nt[:, 1], nt[:, 0] - nt[:, 2]], axis=1)
    E = np.einsum("mad,med->mae", B, e)  # (m, 2, 3)
    D = np.einsum("mad,med->mae", B, dn)
    EEt = np.einsum("mae,mbe->mab", E, E)
    DEt = np.einsum("mae,mbe->mab", D, E)
    S2 = DEt @ np.linalg.inv(EEt)
    S2 = 0.5 * (S2 + np.swapaxes(S2, 1, 2))
    return np.einsum("mai,mab,mbj->mij", B, S2, B)


# ---- helpers ----------------------------------------------------------------------------


def _unit_vector(v, *, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-12:
        raise BladeCamInputError(f"{name}: expected a non-zero (3,) vector, got {v!r}")
    return a / np.linalg.norm(a)


def _labels(labels, n: int) -> np.ndarray:
    lab = np.asarray(labels)
    if lab.shape != (n,):
        raise BladeCamInputError(f"labels: expected ({n},) one Region per vertex, got {lab.shape}")
    return lab.astype(np.int64)


def _span_axis(V, F, lab, frame, span_axis) -> np.ndarray:
    if span_axis is not None:
        a = _unit_vector(span_axis, name="span_axis")
    else:
        if frame is None:
            from blade_cam.geometry.blade_frame import estimate_blade_frame

            frame = estimate_blade_frame(V, F)
        a = _unit_vector(frame.span_axis, name="frame.span_axis")
    platform = lab == int(Region.PLATFORM)
    blade = ~platform
    if np.any(platform) and np.any(blade) and (V[platform] @ a).mean() > (V[blade] @ a).mean():
        a = -a  # point from the root (platform) to the tip
    return a


def _region_faces(V, F, lab, a, regions) -> np.ndarray:
    """Triangles whose face region (:func:`~blade_cam.segmentation.face_regions`) is wanted.

    Per face, not per vertex: a triangle of the tip cap or the platform that only touches
    an airfoil vertex (a cap strip joining the flanks' last ring, long thin CAD triangles)
    is not sliced with the airfoil.
    """
    from blade_cam.segmentation.nominal_regions import face_regions

    wanted = np.isin(face_regions(V, F, lab, span_axis=a), [int(x) for x in regions])
    return np.flatnonzero(wanted)


def _flank_faces(V, F, lab, a, regions) -> np.ndarray:
    """Triangles the finishing loops slice: ``regions``' faces and the tip's steep ones.

    With the airfoil flank among ``regions`` (not the tip), the TIP triangles that
    :func:`_tip_faces` leaves to the cap passes (facing more than ``_TIP_CAP_ANGLE_DEG``
    away from the span) are flank too, where they share a shell with the airfoil: the
    segmentation labels a band of flank below a sloped or rounded tip TIP (Rotor 37's
    tip, on the casing cone, climbs 7 mm along the chord), and those triangles belonged to
    neither strategy — the loops stopped below them in fragments and the band was left
    0.1 mm high. So the two strategies cover the airfoil and its tip between them.
    """
    faces = _region_faces(V, F, lab, a, regions)
    if int(Region.TIP) in [int(x) for x in regions] or not faces.size:
        return faces
    if not np.isin([int(x) for x in regions], [int(x) for x in AIRFOIL_REGIONS]).any():
        return faces
    from blade_cam.segmentation.nominal_regions import face_regions

    tip = face_regions(V, F, lab, span_axis=a) == int(Region.TIP)
    steep = face_normals(V, F) @ a <= np.cos(np.radians(_TIP_CAP_ANGLE_DEG))
    extra = np.flatnonzero(tip & steep)
    if not extra.size:
        return faces
    shell = _vertex_shells(len(V), F)
    extra = extra[np.isin(shell[F[extra, 0]], np.unique(shell[F[faces, 0]]))]
    return np.union1d(faces, extra)


def _vertex_shells(n: int, F) -> np.ndarray:
    """Connected component (shell) of every vertex through the triangles' edges."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    graph = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def _group_normals(V, F, faces) -> np.ndarray:
    """Unit vertex normals from the triangles ``faces`` only (all triangles elsewhere).

    A vertex on a crease between the machined surface and another one (the tip rim between
    the flank and the cap, the airfoil root) gets the normal of the machined side, not the
    average across the crease, which would tilt the ball into the surface (by up to
    ``r (1 − cos 45°)`` on a 90° rim); the tip cap's interpolated normals stay its own.
    """
    N = vertex_normals(V, F)
    sub = vertex_normals(V, F[faces])
    own = np.linalg.norm(sub, axis=1) > 0.5
    N[own] = sub[own]
    return N


def _clear_of_nominal(path: BoundToolpath, V, F, *, iterations: int = 6) -> BoundToolpath:
    """Lift the balls that still cut the nominal anywhere, out to a ball radius.

    :func:`blade_cam.cam.gouge.settle` searches the triangles around each contact (one
    vertex ring); a long thin CAD triangle, or a ball that reaches over a crease, can cut
    a triangle beyond it (measured 0.007 mm on a CadQuery tessellation). Here every centre
    closer than ``r`` (less ``_CLEARANCE_TOLERANCE_MM``) to the whole mesh
    (:class:`~blade_cam.geometry.closest_point.MeshQuery`, signed) is pushed out from its
    closest point, a few times over (concave corners); the correction is stored as
    :func:`settle` stores its own (``centre_local`` and ``offset_mm``).
    """
    if len(path) == 0:
        return path
    query = MeshQuery(V, F)
    r = path.tool.radius_mm
    g = evaluate(path, V, F)
    c = g.centre.copy()
    moved = np.zeros(len(c), dtype=bool)
    for _ in range(iterations):
        cp = query.closest(c, signed=True)
        bad = cp.distance < r - _CLEARANCE_TOLERANCE_MM
        if not np.any(bad):
            break
        v = c[bad] - cp.points[bad]
        lv = np.maximum(np.linalg.norm(v, axis=1), 1e-300)[:, None]
        outward = np.where((cp.distance[bad] >= 0)[:, None], v / lv, -v / lv)
        c[bad] = cp.points[bad] + (r + 0.5 * _CLEARANCE_TOLERANCE_MM) * outward
        moved |= bad
    if not np.any(moved):
        return path
    surface = interpolate(V, F, path.face, path.barycentric)
    v = c - surface
    length = np.linalg.norm(v, axis=1)
    frames = face_frames(V, F, path.face)
    centre_local = np.einsum("kjd,kd->kj", frames, v / length[:, None])
    return replace(
        path,
        centre_local=centre_local,
        offset_mm=np.where(moved, length - r, path.offset_mm),
    )


def _resampled_passes(polys, spacing_mm, F, N, radius_mm, chord_tol):
    """Every pass resampled (:func:`_resample`), one after another.

    Returns
    -------
    face : (k,) int
    bary : (k, 3) float
    pass_id : (k,) int
        Index of each point's pass in ``polys``.
    """
    faces, barys, pids = [], [], []
    for k, poly in enumerate(polys):
        f, b = _resample(poly, spacing_mm, F=F, N=N, radius=radius_mm, chord_tolerance_mm=chord_tol)
        faces.append(f)
        barys.append(b)
        pids.append(np.full(len(f), k, np.int64))
    return np.concatenate(faces), np.concatenate(barys), np.concatenate(pids)


def _chord_tolerance(value, scallop_mm: float) -> float | None:
    """The centre chords' sag allowed: ``value``, or by default a share of the scallop."""
    if value is None:
        return TOOLPATH.centre_chord_scallop_fraction * float(scallop_mm)
    if value == np.inf:
        return None
    return _positive("chord_tolerance_mm", value)


def _check_tool(tool) -> BallEndMill:
    if not isinstance(tool, BallEndMill):
        raise BladeCamInputError(f"tool: expected a BallEndMill, got {type(tool).__name__}")
    return tool


def _positive(name: str, value: float) -> float:
    if not (np.isfinite(value) and value > 0):
        raise BladeCamInputError(f"{name}: expected a positive value, got {value}")
    return float(value)


class _Slicer:
    """Sections of a face set along one axis with the per-point step to the next one."""

    def __init__(self, V, F, faces, axis, N, S, radius, scallop, step):
        self.V, self.F, self.faces, self.axis = V, F, faces, axis
        self.N, self.S, self.r, self.h, self.step = N, S, radius, scallop, step

    def section(self, level: float) -> _Polyline | None:
        polys = [p for p in _slice(self.V, self.F, self.faces, self.axis, level) if len(p.face)]
        if not polys:
            return None
        return max(polys, key=lambda p: p.length)

    def points(self, poly: _Polyline) -> tuple[np.ndarray, np.ndarray]:
        return _resample(poly, self.step)

    def level_step(self, face: np.ndarray, bary: np.ndarray) -> float:
        """Largest move of the plane keeping the scallop at every point of a section."""
        n = interpolate(self.N, self.F, face, bary)
        n /= np.linalg.norm(n, axis=1)[:, None]
        a = self.axis
        cross = a[None, :] - (n @ a)[:, None] * n
        incl = np.linalg.norm(cross, axis=1)
        c = cross / np.maximum(incl, 1e-12)[:, None]
        kappa = np.einsum("ki,kij,kj->k", c, self.S[face], c)
        s = stepover_for_scallop(self.r, self.h, np.maximum(kappa, 0.0))
        step = float(np.min(s * np.maximum(incl, _MIN_INCLINATION)))
        # The curvature correction is capped (a bad normal must not stall the march).
        return max(step, _MIN_STEP_FRACTION * stepover_for_scallop(self.r, self.h))


def _march(slicer: _Slicer, lo: float, hi: float, max_sections: int) -> list[tuple[float, tuple]]:
    """Sections from ``lo`` to ``hi`` spaced by the scallop-limited step."""
    out = []
    level = lo
    while True:
        poly = slicer.section(level)
        if poly is None:
            raise BladeCamInputError(
                f"span_range: no section of the surface at level {level:.4f} mm along the "
                "slicing axis"
            )
        fb = slicer.points(poly)
        out.append((level, poly, fb))
        if level >= hi - 1e-9:
            return out
        if len(out) >= max_sections:
            raise BladeCamInputError(
                f"scallop_mm: more than {max_sections} passes needed; raise the scallop or "
                "narrow the range"
            )
        dh = slicer.level_step(*fb)
        nxt = min(level + dh, hi)
        poly2 = slicer.section(nxt)
        if poly2 is not None:
            dh2 = slicer.level_step(*slicer.points(poly2))
            if dh2 < dh:
                nxt = min(level + dh2, hi)
        level = nxt


def _fingerprinted(
    V, F, face, bary, axes, pass_id, tool, name, offset=None, normals=None
) -> BoundToolpath:
    """A bound path; with vertex ``normals`` (n, 3) its ball centres lie along them."""
    frames = face_frames(V, F, face)
    local = np.einsum("kjd,kd->kj", frames, axes)
    local /= np.linalg.norm(local, axis=1)[:, None]
    centre_local = None
    if normals is not None:
        n = interpolate(normals, F, face, bary)
        centre_local = np.einsum("kjd,kd->kj", frames, n)
        centre_local /= np.linalg.norm(centre_local, axis=1)[:, None]
    motion = np.full(len(face), int(Motion.FEED), np.int8)
    first = np.r_[True, pass_id[1:] != pass_id[:-1]]
    motion[first] = int(Motion.RAPID)
    return BoundToolpath(
        face=face,
        barycentric=bary,
        axis_local=local,
        motion=motion,
        feed_mm_per_min=np.full(len(face), tool.feed_mm_per_min),
        pass_id=pass_id,
        tool=tool,
        name=name,
        offset_mm=offset,
        topology=MeshFingerprint.of(len(V), F),
        centre_local=centre_local,
    )


def _range(values, span_range, span_units, lo_all, hi_all) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in span_range)
    except (TypeError, ValueError):
        raise BladeCamInputError(
            f"span_range: expected two numbers (lo, hi), got {span_range!r}"
        ) from None
    if span_units == "fraction":
        if not (0.0 <= lo < hi <= 1.0):
            raise BladeCamInputError(
                f"span_range: expected 0 <= lo < hi <= 1 as span fractions, got {span_range!r}"
            )
        length = hi_all - lo_all
        return lo_all + lo * length, lo_all + hi * length
    if span_units == "mm":
        if not (0.0 <= lo < hi <= hi_all - lo_all + 1e-9):
            raise BladeCamInputError(
                f"span_range: expected 0 <= lo < hi <= {hi_all - lo_all:.3f} mm above the "
                f"airfoil root, got {span_range!r}"
            )
        return lo_all + lo, lo_all + hi
    raise BladeCamInputError(f"span_units: expected 'fraction' or 'mm', got {span_units!r}")


# ---- strategies ---------------------------------------------------------------------------


def isoparametric_finishing(
    V: np.ndarray,
    F: np.ndarray,
    labels: np.ndarray,
    tool: BallEndMill,
    *,
    scallop_mm: float = TOOLPATH.finishing_scallop_mm,
    span_range: tuple[float, float] = (0.1, 1.0),
    span_units: str = "fraction",
    frame=None,
    span_axis: np.ndarray | None = None,
    points_per_mm: float = TOOLPATH.points_per_mm,
    tilt_deg: float = TOOLPATH.tilt_deg,
    lead_deg: float = 0.0,
    direction: str = "ccw",
    regions: tuple[Region, ...] = AIRFOIL_REGIONS,
    max_passes: int = 5000,
    settle_balls: bool = True,
    chord_tolerance_mm: float | None = None,
    name: str = "isoparametric_finishing",
) -> BoundToolpath:
    """Closed finishing loops around the airfoil at constant span (Su et al., Sec. 4.3).

    Parameters
    ----------
    V : (n, 3) float
        Nominal mesh (closed, outward-oriented: blade and platform).
    F : (m, 3) int
    labels : (n,) int
        :class:`~blade_cam.regions.Region` per vertex.
    tool : BallEndMill
    scallop_mm : float
        Target scallop height; the span step between loops is the stepover for this
        height at the worst point of the loop (:func:`stepover_for_scallop` with the
        cross-feed curvature, times the sine of the surface's angle to the span axis).
    span_range : (float, float)
        Span interval of the loops, measured from the airfoil root (lowest airfoil vertex)
        along the span axis, as fractions of the airfoil span or in mm (``span_units``).
        Keep the lower end a ball radius above the platform fillet: the ball is not
        checked against the platform here (use :func:`blade_cam.cam.gouge.check_gouge`).
        The default runs up to the tip edge, where tip repairs need the flanks machined.
    span_units : {"fraction", "mm"}
    frame : BladeFrame, optional
        Blade frame (its ``span_axis``); default
        :func:`blade_cam.geometry.blade_frame.estimate_blade_frame`.
    span_axis : (3,) float, optional
        Span direction, overriding ``frame``; turned to point from platform to tip.
    points_per_mm : float
        Sampling density along the loops (chordal step ``1 / points_per_mm``).
    tilt_deg : float
        Tool axis = surface normal tilted by this towards the tip (cross-feed direction),
        in [0, 60].
    lead_deg : float
        Additional tilt in the feed direction, in [-60, 60].
    direction : {"ccw", "cw"}
        Loop direction about the span axis (climb vs conventional milling).
    regions : tuple of Region
        Labels of the surface to slice (default the airfoil flank).
    max_passes : int
        Refuse settings needing more loops.
    settle_balls : bool
        Push the balls out of the facets they would cut into
        (:func:`blade_cam.cam.gouge.settle`); the path then stays gouge-free on the mesh.
    chord_tolerance_mm : float, optional
        Largest sag of a straight move between two ball centres towards the surface
        (denser points where the centre curve bends: edges, rims); default
        ``TOOLPATH.centre_chord_scallop_fraction`` × ``scallop_mm``; ``inf``: the step
        alone (roughing).
    name : str

    Returns
    -------
    BoundToolpath
        One pass per loop (``pass_id`` 0, 1, … from root to tip), each closed (its last
        point repeats the first); the first point of each pass is a RAPID approach.
    """
    V, F = as_mesh(V, F, name="nominal mesh")
    tool = _check_tool(tool)
    lab = _labels(labels, len(V))
    _positive("points_per_mm", points_per_mm)
    chord_tol = _chord_tolerance(chord_tolerance_mm, scallop_mm)
    if not (0.0 <= tilt_deg <= 60.0):
        raise BladeCamInputError(f"tilt_deg: expected an angle in [0, 60], got {tilt_deg}")
    if not (-60.0 <= lead_deg <= 60.0):
        raise BladeCamInputError(f"lead_deg: expected an angle in [-60, 60], got {lead_deg}")
    if direction not in ("ccw", "cw"):
        raise BladeCamInputError(f"direction: expected 'ccw' or 'cw', got {direction!r}")
    stepover_for_scallop(tool.radius_mm, scallop_mm)  # validates the scallop
    a = _span_axis(V, F, lab, frame, span_axis)
    blade_v = np.isin(lab, [int(x) for x in regions])
    if not np.any(blade_v):
        raise BladeCamInputError(
            f"labels: no vertex carries the regions {[Region(x).name for x in regions]}"
        )
    h = V @ a
    faces = _flank_faces(V, F, lab, a, regions)
    top = max(h[blade_v].max(), h[F[faces]].max()) if faces.size else h[blade_v].max()
    lo, hi = _range(h, span_range, span_units, h[blade_v].min(), top)
    if faces.size:
        h_faces = h[F[faces]]
        lo = max(lo, float(h_faces.min()) + _SECTION_END_INSET_MM)
        hi = min(hi, float(h_faces.max()) - _SECTION_END_INSET_MM)
    N = _group_normals(V, F, faces)
    S = _face_shape_operators(V, F, N)
    slicer = _Slicer(V, F, faces, a, N, S, tool.radius_mm, scallop_mm, 1.0 / points_per_mm)
    sections = _march(slicer, lo, hi, max_passes)

    polys = []
    prev_start = None
    for _, poly, _ in sections:
        if direction == "cw":
            poly = _reverse(poly)
        if poly.closed:
            starts = poly.nodes[:-1]
            if prev_start is None:
                centroid = starts.mean(axis=0)
                j = int(np.argmax(np.linalg.norm(starts - centroid, axis=1)))
            else:
                j = int(np.argmin(np.linalg.norm(starts - prev_start, axis=1)))
            poly = _rotate(poly, j)
            prev_start = poly.nodes[0]
        polys.append(poly)
    face, bary, pass_id = _resampled_passes(
        polys, 1.0 / points_per_mm, F, N, tool.radius_mm, chord_tol
    )
    axes = _iso_axes(N, V, F, face, bary, pass_id, a, tilt_deg, lead_deg)
    path = _fingerprinted(V, F, face, bary, axes, pass_id, tool, name, normals=N)
    return _clear_of_nominal(settle(path, V, F), V, F) if settle_balls else path


def _iso_axes(N, V, F, face, bary, pass_id, a, tilt_deg, lead_deg) -> np.ndarray:
    """Tool axes: the interpolated vertex normals ``N`` tilted towards ``a`` (and led)."""
    n = interpolate(N, F, face, bary)
    n /= np.linalg.norm(n, axis=1)[:, None]
    cross = a[None, :] - (n @ a)[:, None] * n
    c = cross / np.maximum(np.linalg.norm(cross, axis=1), 1e-12)[:, None]
    axes = n + np.tan(np.radians(tilt_deg)) * c
    if lead_deg:
        p = interpolate(V, F, face, bary)
        t = np.zeros_like(p)
        same_next = np.r_[pass_id[1:] == pass_id[:-1], False]
        same_prev = np.r_[False, pass_id[1:] == pass_id[:-1]]
        nxt = np.where(same_next[:, None], np.roll(p, -1, axis=0), p)
        prv = np.where(same_prev[:, None], np.roll(p, 1, axis=0), p)
        t = nxt - prv
        t -= np.einsum("ij,ij->i", t, n)[:, None] * n
        t /= np.maximum(np.linalg.norm(t, axis=1), 1e-12)[:, None]
        axes = axes + np.tan(np.radians(lead_deg)) * t
    return axes / np.linalg.norm(axes, axis=1)[:, None]


def _tip_faces(V, F, lab, a) -> np.ndarray:
    """Tip cap triangles: TIP faces (:func:`~blade_cam.segmentation.face_regions`) facing ``a``.

    Found from faces, so a cap without a vertex of its own (a strip of triangles joining
    the flanks' last ring, long thin CAD triangles) is found too.
    """
    from blade_cam.segmentation.nominal_regions import face_regions

    up = face_normals(V, F) @ a > np.cos(np.radians(_TIP_CAP_ANGLE_DEG))
    faces = np.flatnonzero((face_regions(V, F, lab, span_axis=a) == int(Region.TIP)) & up)
    if faces.size == 0:
        raise BladeCamInputError(
            "labels: no tip cap found (no triangle facing the span direction at the tip "
            "end of the airfoil, nor touching a TIP vertex)"
        )
    return faces


def _has_tip(V, F, labels, options) -> bool:
    """Whether the mesh has a tip cap for :func:`tip_finishing` (see :func:`_tip_faces`)."""
    V, F = as_mesh(V, F, name="nominal mesh")
    lab = _labels(labels, len(V))
    a = _span_axis(V, F, lab, options.get("frame"), options.get("span_axis"))
    try:
        _tip_faces(V, F, lab, a)
    except BladeCamInputError:
        return False
    return True


def tip_finishing(
    V: np.ndarray,
    F: np.ndarray,
    labels: np.ndarray,
    tool: BallEndMill,
    *,
    scallop_mm: float = TOOLPATH.finishing_scallop_mm,
    frame=None,
    span_axis: np.ndarray | None = None,
    chord_axis: np.ndarray | None = None,
    points_per_mm: float = TOOLPATH.tip_points_per_mm,
    max_passes: int = 5000,
    settle_balls: bool = True,
    chord_tolerance_mm: float | None = None,
    name: str = "tip_finishing",
) -> BoundToolpath:
    """Zig-zag passes across the blade tip top surface, tool axis along the span.

    The tip cap (TIP triangles of :func:`blade_cam.segmentation.nominal_regions.face_regions`
    whose normal is within 45° of the span axis; found from faces, so a cap without
    interior vertices counts) is sliced with planes normal to the chord direction, spaced by the
    scallop-limited stepover; consecutive passes run in opposite directions.

    Parameters
    ----------
    V, F, labels, tool, scallop_mm, frame, span_axis, points_per_mm, max_passes,
    settle_balls, chord_tolerance_mm, name
        As in :func:`isoparametric_finishing`.
    chord_axis : (3,) float, optional
        Chord direction; default ``frame.chord_axis`` when a frame is given, else the main
        direction of the tip vertices across the span.

    Returns
    -------
    BoundToolpath
    """
    V, F = as_mesh(V, F, name="nominal mesh")
    tool = _check_tool(tool)
    lab = _labels(labels, len(V))
    _positive("points_per_mm", points_per_mm)
    chord_tol = _chord_tolerance(chord_tolerance_mm, scallop_mm)
    stepover_for_scallop(tool.radius_mm, scallop_mm)
    a = _span_axis(V, F, lab, frame, span_axis)
    faces = _tip_faces(V, F, lab, a)
    if chord_axis is not None:
        c = _unit_vector(chord_axis, name="chord_axis")
    elif frame is not None and getattr(frame, "chord_axis", None) is not None:
        c = _unit_vector(frame.chord_axis, name="frame.chord_axis")
    else:
        P = V[np.unique(F[faces])]
        P = P - P.mean(axis=0)
        P = P - np.outer(P @ a, a)
        c = np.linalg.svd(P, full_matrices=False)[2][0]
    c = c - (c @ a) * a
    c = _unit_vector(c, name="chord_axis")
    proj = V[np.unique(F[faces])] @ c
    s_flat = stepover_for_scallop(tool.radius_mm, scallop_mm)
    lo = proj.min() + min(0.5 * s_flat, 0.25 * np.ptp(proj))
    hi = proj.max() - min(0.5 * s_flat, 0.25 * np.ptp(proj))
    N = _group_normals(V, F, faces)
    S = _face_shape_operators(V, F, N)
    slicer = _Slicer(V, F, faces, c, N, S, tool.radius_mm, scallop_mm, 1.0 / points_per_mm)
    sections = _march(slicer, lo, hi, max_passes)
    polys = []
    for k, (_, poly, _) in enumerate(sections):
        # Make pass 0 run along +a×c, then alternate.
        if (poly.nodes[-1] - poly.nodes[0]) @ np.cross(a, c) < 0:
            poly = _reverse(poly)
        if k % 2:
            poly = _reverse(poly)
        polys.append(poly)
    face, bary, pass_id = _resampled_passes(
        polys, 1.0 / points_per_mm, F, N, tool.radius_mm, chord_tol
    )
    axes = np.tile(a, (len(face), 1))
    path = _fingerprinted(V, F, face, bary, axes, pass_id, tool, name, normals=N)
    return _clear_of_nominal(settle(path, V, F), V, F) if settle_balls else path


def roughing_layers(
    V: np.ndarray,
    F: np.ndarray,
    labels: np.ndarray,
    tool: BallEndMill,
    *,
    depth_of_cut_mm: float = TOOLPATH.roughing_depth_of_cut_mm,
    allowance_mm: float = TOOLPATH.roughing_allowance_mm,
    stock_mm: float = TOOLPATH.roughing_stock_mm,
    scallop_mm: float = TOOLPATH.roughing_scallop_mm,
    tip: bool = True,
    name: str = "roughing_layers",
    **finishing_options,
) -> BoundToolpath:
    """Roughing passes: the finishing loops lifted by ``allowance + k · depth_of_cut``.

    Layers at offsets ``allowance_mm + k · depth_of_cut_mm`` (k = 0 … K, the last one at or
    above ``stock_mm``) along the surface normal, the outermost first, each a copy of the
    :func:`isoparametric_finishing` loops (followed by the :func:`tip_finishing` passes when
    ``tip`` and the labels have a tip cap) for ``scallop_mm`` bound to the same faces with
    ``offset_mm`` set. Layers above the actual deposit cut air: clipping with the deposited
    surface (:func:`blade_cam.cam.clipping.clip_to_region` with ``deposited_V``) keeps a
    layer only where the deposit stands above it and drops the layers with nothing to cut.

    Parameters
    ----------
    V, F, labels, tool
        As in :func:`isoparametric_finishing`.
    depth_of_cut_mm : float
        Radial depth between layers, > 0.
    allowance_mm : float
        Stock left for finishing, >= 0.
    stock_mm : float
        Largest deposit height to remove (above the nominal surface), > allowance.
    scallop_mm : float
        Scallop target of the roughing loops.
    tip : bool
        Also rough the tip cap (skipped when the mesh has none, see :func:`tip_finishing`).
    name : str
    **finishing_options
        Passed to :func:`isoparametric_finishing` (``span_range``, ``tilt_deg``, …);
        ``frame``, ``span_axis``, ``max_passes`` and ``settle_balls`` also to
        :func:`tip_finishing`.

    Returns
    -------
    BoundToolpath
        ``pass_id`` = layer · n_loops + loop; ``offset_mm`` the layer offset (plus the
        finishing loops' small settle lift).
    """
    doc = _positive("depth_of_cut_mm", depth_of_cut_mm)
    if not (np.isfinite(allowance_mm) and allowance_mm >= 0):
        raise BladeCamInputError(f"allowance_mm: expected a length >= 0, got {allowance_mm}")
    if not (np.isfinite(stock_mm) and stock_mm > allowance_mm):
        raise BladeCamInputError(
            f"stock_mm: expected more than allowance_mm={allowance_mm}, got {stock_mm}"
        )
    # the layers stand the roughing allowance off: a centre chord's sag is no matter there
    finishing_options = {"chord_tolerance_mm": np.inf, **finishing_options}
    base = isoparametric_finishing(
        V, F, labels, tool, scallop_mm=scallop_mm, name=name, **finishing_options
    )
    if tip and _has_tip(V, F, labels, finishing_options):
        shared = ("frame", "span_axis", "max_passes", "settle_balls", "chord_tolerance_mm")
        opts = {key: finishing_options[key] for key in shared if key in finishing_options}
        cap = tip_finishing(V, F, labels, tool, scallop_mm=scallop_mm, name=name, **opts)
        base = concatenate_toolpaths([base, cap], name=name, V=V, F=F)
    n_layers = int(np.ceil((stock_mm - allowance_mm) / doc - 1e-9)) + 1
    offsets = allowance_mm + doc * np.arange(n_layers)[::-1]
    n_loops = int(base.pass_id.max()) + 1
    k = len(base)
    return BoundToolpath(
        face=np.tile(base.face, n_layers),
        barycentric=np.tile(base.barycentric, (n_layers, 1)),
        axis_local=np.tile(base.axis_local, (n_layers, 1)),
        motion=np.tile(base.motion, n_layers),
        feed_mm_per_min=np.tile(base.feed_mm_per_min, n_layers),
        pass_id=np.concatenate([layer * n_loops + base.pass_id for layer in range(n_layers)]),
        tool=tool,
        name=name,
        offset_mm=np.tile(base.offset_mm, n_layers) + np.repeat(offsets, k),
        topology=base.topology,
        centre_local=None
        if base.centre_local is None
        else np.tile(base.centre_local, (n_layers, 1)),
    )
