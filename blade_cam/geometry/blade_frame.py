"""Blade coordinate frame (span, chord, thickness axes; root and tip levels) from geometry.

:func:`estimate_blade_frame` uses no labels and no file-frame convention:

1. Candidate span directions are the principal axes of the surface and the normals of its
   largest planar regions (platform faces, tip cap).
2. For each candidate the cross-section area profile ``A(s)`` of the solid is computed by
   slicing (oriented segments, shoelace formula). The span axis of a blade with a platform
   shows a jump of ``A`` at one end (the platform, many times the airfoil section) above a
   steady airfoil part; without a platform the span axis is the one along which ``A``
   varies most monotonically (taper), while along the chord or the thickness it rises and
   falls; the root is then the end with the larger section.
3. The axis is refined with the normals of the platform top or the end caps, the root level
   is the platform top (or the root end), the chord axis is the principal direction of the
   mid-span section pointing from the leading edge (the thicker end) to the trailing edge,
   and ``thickness = span × chord``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.mesh_ops import _mesh, _unit, face_areas, mesh_components
from blade_cam.tolerances import GEOMETRY

#: Levels sampled along a candidate axis.
_LEVELS = 60
#: Platform detected when an end section is this many times the mid-span section.
_PLATFORM_RATIO = 4.0
#: ... provided the airfoil sections between 30 % and 70 % of the length vary less than this.
_STEADY_RATIO = 2.5
#: Fewest levels (fraction of all) of the airfoil part beyond a platform.
_AIRFOIL_MIN_FRACTION = 0.4
#: End faces refine the axis only if they are planar: mean resultant of their normals.
_PLANAR_RESULTANT = 0.999


@dataclass(frozen=True)
class BladeFrame:
    """Blade coordinate frame.

    Attributes
    ----------
    origin : (3,) float
        Centroid of the mid-span section.
    span_axis : (3,) float
        Unit stacking axis pointing from root to tip.
    chord_axis : (3,) float
        Unit principal direction of the mid-span section, pointing from its thicker end
        (taken as the leading edge) to its thinner end. Right for round-nosed profiles
        (NACA, circular arc); for transonic profiles with two thin edges (Rotor 37) the
        sign may point trailing → leading edge.
    thickness_axis : (3,) float
        ``span_axis × chord_axis``; ``(chord, thickness, span)`` is right-handed.
    span_length_mm : float
        ``tip_level - root_level``: airfoil height above the platform (or whole length).
    root_level : float
        Span coordinate (relative to ``origin``) of the blade root: the platform top when
        there is a platform, else the root end.
    tip_level : float
        Span coordinate of the tip (largest span coordinate of the mesh).
    has_platform : bool
        Whether a platform was detected at the root.
    base_level : float
        Smallest span coordinate of the mesh (underside of the platform, or the root end).
    """

    origin: np.ndarray
    span_axis: np.ndarray
    chord_axis: np.ndarray
    thickness_axis: np.ndarray
    span_length_mm: float
    root_level: float
    tip_level: float
    has_platform: bool
    base_level: float

    @property
    def root_side(self) -> float:
        """Side of ``span_axis`` where the root lies: always ``-1.0``.

        The axis points root → tip; kept for the contract's ``root_side`` field.
        """
        return -1.0

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) matrix whose columns are the chord, thickness and span axes."""
        return np.column_stack([self.chord_axis, self.thickness_axis, self.span_axis])

    def to_local(self, P: np.ndarray) -> np.ndarray:
        """Coordinates ``(chord, thickness, span)`` of points, relative to ``origin``.

        Parameters
        ----------
        P : (k, 3) float

        Returns
        -------
        (k, 3) float
        """
        return (np.asarray(P, dtype=np.float64) - self.origin) @ self.rotation

    def span_coordinate(self, P: np.ndarray) -> np.ndarray:
        """Span coordinate of points relative to ``origin``.

        Parameters
        ----------
        P : (k, 3) float

        Returns
        -------
        (k,) float
        """
        return (np.asarray(P, dtype=np.float64) - self.origin) @ self.span_axis

    def span_fraction(self, P: np.ndarray) -> np.ndarray:
        """0 at the root level, 1 at the tip (negative inside the platform).

        Parameters
        ----------
        P : (k, 3) float

        Returns
        -------
        (k,) float
        """
        return (self.span_coordinate(P) - self.root_level) / self.span_length_mm

    def to_dict(self) -> dict:
        """Plain-dict form for reports."""
        return {
            "origin": self.origin.tolist(),
            "span_axis": self.span_axis.tolist(),
            "chord_axis": self.chord_axis.tolist(),
            "thickness_axis": self.thickness_axis.tolist(),
            "span_length_mm": self.span_length_mm,
            "root_level": self.root_level,
            "tip_level": self.tip_level,
            "has_platform": self.has_platform,
            "base_level": self.base_level,
        }


def section_segments(
    V: np.ndarray, F: np.ndarray, axis: np.ndarray, level: float, *, normals: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Intersection segments of a mesh with the plane ``x · axis = level``.

    Each segment is oriented counter-clockwise about ``axis`` for an outward-oriented mesh
    (its direction is ``axis × face normal``).

    Parameters
    ----------
    V : (n, 3) float
        Vertices.
    F : (m, 3) int
        Triangles.
    axis : (3,) float
        Unit plane normal.
    level : float
        Plane offset.
    normals : (m, 3) float
        Face normals.

    Returns
    -------
    start, end : (s, 3) float
        Segment end points.
    """
    fc = np.asarray(F)
    coord = V @ axis
    cf = coord[fc]
    cut = (cf.min(axis=1) <= level) & (cf.max(axis=1) > level)
    return _segments(V, fc[cut], normals[cut], axis, np.full(int(cut.sum()), float(level)))


def _segments(
    V: np.ndarray, F: np.ndarray, normals: np.ndarray, axis: np.ndarray, level: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Segments cut from triangles ``F[i]`` by the planes ``x · axis = level[i]``.

    Triangles not cut (all vertices on one side; a vertex on the plane counts as below)
    give no segment.
    """
    if len(F) == 0:
        return np.empty((0, 3)), np.empty((0, 3))
    dc = V[F] @ axis - level[:, None]
    above = dc > 0
    count = above.sum(axis=1)
    ok = (count == 1) | (count == 2)
    F, dc, above, count, normals = F[ok], dc[ok], above[ok], count[ok], normals[ok]
    # The lone vertex (the one on the minority side) of each cut triangle.
    lone_mask = np.where((count == 1)[:, None], above, ~above)
    lone = np.argmax(lone_mask, axis=1)
    rows = np.arange(len(F))
    i0 = F[rows, lone]
    i1 = F[rows, (lone + 1) % 3]
    i2 = F[rows, (lone + 2) % 3]
    d0 = dc[rows, lone]
    d1 = dc[rows, (lone + 1) % 3]
    d2 = dc[rows, (lone + 2) % 3]
    t1 = d0 / (d0 - d1)
    t2 = d0 / (d0 - d2)
    p = V[i0] + t1[:, None] * (V[i1] - V[i0])
    q = V[i0] + t2[:, None] * (V[i2] - V[i0])
    direction = np.cross(axis, normals)
    flip = np.einsum("ij,ij->i", q - p, direction) < 0
    p[flip], q[flip] = q[flip].copy(), p[flip].copy()
    return p, q


def _section_area(p: np.ndarray, q: np.ndarray, axis: np.ndarray) -> float:
    if len(p) == 0:
        return 0.0
    o = p.mean(axis=0)
    return 0.5 * float(np.sum(np.cross(p - o, q - o) @ axis))


def _profile(V, F, normals, axis, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Absolute section areas at ``_LEVELS`` evenly spaced levels (all levels at once)."""
    step = (hi - lo) / _LEVELS
    levels = lo + (np.arange(_LEVELS) + 0.5) * step
    cf = (V @ axis)[F]
    # Level j cuts a face when fmin <= levels[j] < fmax (a vertex on the plane is below).
    first = np.ceil((cf.min(axis=1) - lo) / step - 0.5).astype(np.int64)
    last = np.ceil((cf.max(axis=1) - lo) / step - 0.5).astype(np.int64) - 1
    first = np.clip(first, 0, _LEVELS)
    last = np.clip(last, -1, _LEVELS - 1)
    n_cross = np.maximum(last - first + 1, 0)
    face = np.repeat(np.arange(len(F)), n_cross)
    offset = np.arange(len(face)) - np.repeat(np.cumsum(n_cross) - n_cross, n_cross)
    level_idx = np.repeat(first, n_cross) + offset
    p, q = _segments(V, F[face], normals[face], axis, levels[level_idx])
    # Keep the level of every surviving segment (faces touching a level only are dropped).
    dc = V[F[face]] @ axis - levels[level_idx][:, None]
    count = (dc > 0).sum(axis=1)
    level_idx = level_idx[(count == 1) | (count == 2)]
    o = V.mean(axis=0)
    contrib = 0.5 * (np.cross(p - o, q - o) @ axis)
    areas = np.bincount(level_idx, weights=contrib, minlength=_LEVELS)
    return levels, np.abs(areas)


def _planar_directions(normals: np.ndarray, areas: np.ndarray, *, count: int = 3) -> list:
    """Normal directions (sign-folded) carrying the most area within ~5°.

    Estimated on an area-weighted sample of the faces, then averaged over all faces.
    """
    n = normals.copy()
    n[n @ np.array([0.577, 0.578, 0.576]) < 0] *= -1.0  # fold onto one hemisphere
    remaining = areas.copy()
    rng = np.random.default_rng(0)
    out = []
    for _ in range(count):
        total = remaining.sum()
        if total <= 0:
            break
        sample = rng.choice(len(n), size=3000, replace=True, p=remaining / total)
        probe = sample[:200]
        mass = (np.abs(n[probe] @ n[sample].T) > 0.996).sum(axis=1)
        best = n[probe[int(np.argmax(mass))]]
        members = np.abs(n @ best) > 0.996
        d = _unit((n[members] * remaining[members, None]).sum(axis=0)[None])[0]
        out.append(d)
        remaining[np.abs(n @ d) > 0.98] = 0.0
    return out


def _refine_with_caps(axis, lo, hi, normals, areas, centroid_coord, *, root_limit):
    """Area-weighted mean of the normals nearly parallel to ``axis`` near the ends.

    The root end reaches up to ``root_limit`` (just beyond the platform top, or a quarter
    of the length without a platform); the tip end is the last 10 % of the length.
    """
    length = hi - lo
    aligned = np.abs(normals @ axis) > 0.95
    sel = aligned & ((centroid_coord < root_limit) | (centroid_coord > hi - 0.1 * length))
    if areas[sel].sum() <= 0:
        return axis
    signed = normals[sel] * np.sign(normals[sel] @ axis)[:, None]
    mean = (signed * areas[sel, None]).sum(axis=0) / areas[sel].sum()
    if np.linalg.norm(mean) < _PLANAR_RESULTANT:  # curved end faces: keep the axis
        return axis
    return _unit(mean[None])[0]


def _platform_jump(A: np.ndarray) -> tuple[float, int]:
    """Platform at the start of an area profile: (jump ratio, index of its last level).

    The platform is the largest section in the first half; it ends at the first level
    beyond it whose area falls below half of it. The airfoil is the rest (at least
    ``_AIRFOIL_MIN_FRACTION`` of the levels): the jump is the platform area over the
    airfoil's median area between 25 % and 75 % of its length, and 0 when that part is
    not steady (varies more than ``_STEADY_RATIO``) or the area does not drop abruptly
    to it, i.e. when the profile does not look like a platform followed by an airfoil.
    Anything before the platform (a fir-tree root, a shank) is ignored.
    """
    n = len(A)
    half = A[: n // 2]
    ip = int(np.argmax(half))
    plat = A[ip]
    below = np.flatnonzero(A[ip:] < 0.5 * plat)
    if plat <= 0 or len(below) == 0:
        return 0.0, ip
    edge = ip + int(below[0])  # first airfoil level
    rest = A[edge:]
    if len(rest) < _AIRFOIL_MIN_FRACTION * n:
        return 0.0, edge - 1
    middle = rest[int(0.25 * len(rest)) : int(0.75 * len(rest))]
    level = max(float(np.median(middle)), 1e-300)
    steady = middle.max() <= _STEADY_RATIO * max(middle.min(), 1e-300)
    # a platform ends abruptly: the first level past it is already airfoil-sized (a
    # section that thins gradually, e.g. along the thickness, does not)
    abrupt = A[edge] <= _STEADY_RATIO * level
    if not (steady and abrupt):
        return 0.0, edge - 1
    return float(plat / level), edge - 1


def estimate_blade_frame(V: np.ndarray, F: np.ndarray) -> BladeFrame:
    """Estimate the blade frame of a blade mesh from its geometry alone.

    Parameters
    ----------
    V : (n, 3) float
        Vertices of a closed (or nearly closed), outward-oriented blade mesh, with or
        without a platform, in any position and orientation.
    F : (m, 3) int
        Triangles.

    Returns
    -------
    BladeFrame

    Raises
    ------
    BladeCamInputError
        If the mesh has no faces, non-finite vertices, no area, or is degenerate (all its
        points on a line or in a plane).
    """
    V, F = _mesh(V, F)
    if len(F) == 0:
        raise BladeCamInputError("faces: a blade mesh needs triangles, got 0")
    if not np.all(np.isfinite(V)):
        raise BladeCamInputError("vertices: contain NaN or inf")
    F = main_shells(V, F)
    tri = V[F]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    areas = 0.5 * np.linalg.norm(cross, axis=1)
    total = areas.sum()
    extent = np.ptp(V[np.unique(F)], axis=0).max()
    if total <= 0 or extent <= 0:
        raise BladeCamInputError("vertices: degenerate blade mesh (zero area)")
    normals = _unit(cross)
    centroids = tri.mean(axis=1)
    c0 = (centroids * areas[:, None]).sum(axis=0) / total
    X = centroids - c0
    cov = (X * areas[:, None]).T @ X / total
    evals, evecs = np.linalg.eigh(cov)
    if evals[1] <= 1e-10 * evals[2] or evals[0] <= 1e-12 * evals[2]:
        raise BladeCamInputError(
            "vertices: degenerate blade mesh (its points lie on a line or in a plane)"
        )

    # planar directions first: exact for CAD-like meshes, where the principal axes tilt
    # (a root or a platform off the stacking axis pulls them)
    candidates = _planar_directions(normals, areas) + [evecs[:, i] for i in range(3)]
    # Drop near-duplicate directions.
    unique: list[np.ndarray] = []
    for c in candidates:
        if all(abs(c @ u) < 0.995 for u in unique):
            unique.append(c)

    used_idx = np.unique(F)
    candidates_scored = []
    for axis in unique:
        coord = V[used_idx] @ axis
        lo, hi = coord.min(), coord.max()
        levels, A = _profile(V, F, normals, axis, lo, hi)
        jump_lo, top_lo = _platform_jump(A)
        jump_hi, top_hi = _platform_jump(A[::-1])
        # Along the span the section area stays non-zero and varies monotonically (taper);
        # along the chord or the thickness it rises and falls and vanishes at the edges.
        # Score in [0, 1]: (smaller end / peak) * (larger end / peak), ends at 10 % / 90 %.
        i10, i90 = int(0.1 * _LEVELS), int(0.9 * _LEVELS) - 1
        peak = max(A[i10 : i90 + 1].max(), 1e-300)
        monotone = A[i10] * A[i90] / peak**2
        step = (hi - lo) / _LEVELS
        entry = {
            "axis": axis,
            "jump": max(jump_lo, jump_hi),
            "root_low": jump_lo >= jump_hi,
            # coordinate (along +axis) just beyond the platform, towards the airfoil
            "beyond": float(levels[top_lo] + step) if jump_lo >= jump_hi else None,
            "beyond_hi": float(levels[_LEVELS - 1 - top_hi] - step),
            "monotone": monotone,
        }
        candidates_scored.append(entry)
    platform_entries = [e for e in candidates_scored if e["jump"] >= _PLATFORM_RATIO]
    if platform_entries:
        chosen = max(platform_entries, key=lambda e: e["jump"])
        has_platform = True
        if chosen["root_low"]:
            span, beyond = chosen["axis"], chosen["beyond"]
        else:
            span, beyond = -chosen["axis"], -chosen["beyond_hi"]
    else:
        chosen = max(candidates_scored, key=lambda e: e["monotone"])
        has_platform = False
        span = chosen["axis"]

    coord = V @ span
    lo, hi = coord[used_idx].min(), coord[used_idx].max()
    limit = beyond if has_platform else lo + 0.25 * (hi - lo)
    span = _refine_with_caps(span, lo, hi, normals, areas, centroids @ span, root_limit=limit)
    coord = V @ span
    lo, hi = coord[used_idx].min(), coord[used_idx].max()

    if has_platform:
        root_abs = _platform_top(span, lo, hi, normals, areas, centroids @ span, beyond)
    else:
        # Root = the end with the larger cross-section (blades thin towards the tip).
        area_lo = abs(_section_area_at(V, F, normals, span, lo + 0.15 * (hi - lo)))
        area_hi = abs(_section_area_at(V, F, normals, span, hi - 0.15 * (hi - lo)))
        if area_hi > area_lo:
            span = -span
            coord = -coord
            lo, hi = -hi, -lo
        root_abs = lo

    mid_level = 0.5 * (root_abs + hi)
    p, q = section_segments(V, F, span, mid_level, normals=normals)
    if len(p) < 3:
        raise BladeCamInputError("vertices: no mid-span section found; is the mesh a blade?")
    chord, origin = _chord_direction(p, q, span)
    thickness = np.cross(span, chord)
    origin_level = float(origin @ span)
    return BladeFrame(
        origin=origin,
        span_axis=span,
        chord_axis=chord,
        thickness_axis=thickness,
        span_length_mm=float(hi - root_abs),
        root_level=float(root_abs - origin_level),
        tip_level=float(hi - origin_level),
        has_platform=has_platform,
        base_level=float(lo - origin_level),
    )


def main_shells(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """The triangles of the mesh without its loose debris.

    A connected piece holding less than ``GEOMETRY.debris_area_fraction`` of the mesh's
    area (a few stray triangles an exporter or a cleaning step left far from the part)
    says nothing of the blade's axes or extent; a tip shroud, a separate platform or a
    second blade are far larger and stay.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int

    Returns
    -------
    (q, 3) int64 ndarray
        The rows of ``F`` on pieces of at least that share of the area (``F`` itself when
        none is smaller).
    """
    V, F = _mesh(V, F)
    if len(F) == 0:
        return F
    piece = mesh_components(F, len(V))[F[:, 0]]
    areas = face_areas(V, F)
    if not areas.sum() > 0:
        return F  # no area at all: the caller's own check names it
    share = np.bincount(piece, weights=areas) / areas.sum()
    keep = share[piece] >= GEOMETRY.debris_area_fraction
    return F if keep.all() else F[keep]


def _platform_top(span, lo, hi, normals, areas, centroid_coord, beyond) -> float:
    """Span coordinate of the platform top: the up-facing flat faces near the root.

    Up-facing faces below ``beyond`` (just past the platform in the area profile) are
    grouped by level; the platform top is the highest group carrying at least a fifth of
    their area (a root below the platform, or a shell ending inside it, has lower
    up-facing faces).
    """
    length = hi - lo
    up = (normals @ span > 0.95) & (centroid_coord < beyond + 0.02 * length)
    if areas[up].sum() <= 0:
        return float(lo)
    c, a = centroid_coord[up], areas[up]
    order = np.argsort(c)
    c, a = c[order], a[order]
    group = np.concatenate([[0], np.cumsum(np.diff(c) > 1e-3 * length)])
    g_area = np.bincount(group, weights=a)
    best = int(np.flatnonzero(g_area >= 0.2 * a.sum()).max())
    members = group == best
    cum = np.cumsum(a[members])
    return float(c[members][np.searchsorted(cum, 0.5 * cum[-1])])


def _in_plane_basis(span: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0, 0]) if abs(span[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = _unit(np.cross(span, helper)[None])[0]
    return e1, np.cross(span, e1)


def _section_area_at(V, F, normals, span, level) -> float:
    p, q = section_segments(V, F, span, level, normals=normals)
    return _section_area(p, q, span)


def _chord_direction(p, q, span) -> tuple[np.ndarray, np.ndarray]:
    """Principal direction of a section (LE → TE) and its length-weighted centroid."""
    length = np.linalg.norm(q - p, axis=1)
    mids = 0.5 * (p + q)
    centre = (mids * length[:, None]).sum(axis=0) / length.sum()
    e1, e2 = _in_plane_basis(span)
    X = np.c_[(mids - centre) @ e1, (mids - centre) @ e2]
    cov = (X * length[:, None]).T @ X
    _, vecs = np.linalg.eigh(cov)
    major = vecs[:, 1]
    chord = _unit((major[0] * e1 + major[1] * e2)[None])[0]
    other = np.cross(span, chord)
    c = (mids - centre) @ chord
    t = (mids - centre) @ other
    lo, hi = c.min(), c.max()
    band = 0.1 * (hi - lo)
    near_lo = c < lo + band
    near_hi = c > hi - band
    thick_lo = np.ptp(t[near_lo]) if near_lo.sum() > 1 else 0.0
    thick_hi = np.ptp(t[near_hi]) if near_hi.sum() > 1 else 0.0
    if thick_hi > thick_lo:  # the thicker end is the leading edge: chord points away
        chord = -chord
    return chord, centre
