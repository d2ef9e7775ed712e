"""Regions of the clean nominal blade mesh: SF, PF, LE, TE, tip cap and platform.

Su et al., Section 3.2 (Fig. 3): on the nominal model only the flat patches (suction and
pressure faces, mean curvature near 0) must be told from the sharp edges (leading and
trailing edge, large mean curvature). This module does that on the clean nominal mesh with
the cotangent mean curvature and the blade frame:

1. **caps** — vertices all of whose triangles face within ``nominal_cap_angle_deg`` of the
   span axis, grouped in connected patches. Patches below the first third of the airfoil
   (the frame's root and tip levels) are platform, beyond its last third tip cap; every
   vertex on or below the plane of the platform's top patch is platform too (its sides,
   underside, a fir-tree root, shells ending inside the platform and the airfoil's root
   ring), every vertex strictly beyond the tip patch's plane is tip (the tip rim stays
   airfoil, as in the synthetic cases). Nothing assumes one connected shell;
2. **sections** — the airfoil vertices are cut into up to ``nominal_sections`` slabs along
   the span; in each slab the local chord direction is the principal axis of the vertices
   (this follows the twist of the blade, not only the frame's mid-span chord axis);
3. **edge bands** — walking in from each end of a section along the local chord, the band
   runs to the last vertex whose ``|H|`` exceeds ``max(nominal_edge_curvature_ratio *
   median mid-chord |H|, nominal_edge_min_curvature_chord / chord)`` before a run of flank
   vertices, plus ``nominal_edge_margin_chord * chord``, and is never narrower than
   ``nominal_edge_min_band_chord * chord`` (a band too narrow leaves noisy edge points in
   the fit). The widths are median-filtered along the span and interpolated between the
   section centres, so each band is one strip along its edge; stray pieces (not the
   largest connected piece on the mesh) go back to the flanks;
4. **LE vs TE** — the leading edge is the end towards ``-frame.chord_axis`` (the frame's
   chord axis points from the leading to the trailing edge); pass a ``frame`` to choose;
5. **SF vs PF** — the side of each flank vertex is the sign of its normal along the local
   thickness direction; the suction face is the convex side (larger mean curvature,
   majority over the vertices).

Everything is expressed in the blade frame, so a blade that is not z-up, or whose mesh is
irregular, is handled the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.ndimage import median_filter
from scipy.sparse.csgraph import connected_components

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.blade_frame import BladeFrame, estimate_blade_frame
from blade_cam.geometry.curvature import mesh_mean_curvature
from blade_cam.geometry.mesh_ops import (
    face_areas,
    face_normals,
    vertex_adjacency,
    vertex_normals,
)
from blade_cam.io.validation import as_mesh
from blade_cam.regions import Region
from blade_cam.tolerances import SEGMENTATION

#: Fraction of the chord from an end within which the edge curvature peak is searched.
_EDGE_SEARCH_CHORD = 0.25
#: Distance from a cap plane, as a fraction of the span, within which a vertex is on it.
_PLANE_TOLERANCE = 1e-3
#: Fewest vertices of a span section.
_MIN_SECTION_VERTICES = 8


@dataclass(frozen=True)
class NominalSegmentation:
    """Regions of the nominal mesh.

    Attributes
    ----------
    labels : (n,) int8
        :class:`~blade_cam.regions.Region` per vertex.
    mean_curvature : (n,) float
        Cotangent mean curvature per vertex (1/mm, positive on convex parts).
    frame : BladeFrame
        Blade frame used.
    face_labels : (m,) int8
        :class:`~blade_cam.regions.Region` per triangle (:func:`face_regions`): the tip
        cap's triangles are TIP even where the cap has no vertex of its own (a strip of
        triangles joining the flanks' last ring, long thin CAD triangles).
    """

    labels: np.ndarray
    mean_curvature: np.ndarray
    frame: BladeFrame
    face_labels: np.ndarray | None = None


def segment_nominal(V, F, *, frame: BladeFrame | None = None) -> NominalSegmentation:
    """Label the vertices of a clean nominal blade mesh (Su et al., Section 3.2, Fig. 3).

    Parameters
    ----------
    V : (n, 3) float
        Vertices of the nominal mesh (mm).
    F : (m, 3) int
        Triangles, consistently oriented with outward normals.
    frame : BladeFrame, optional
        Blade frame; estimated from the mesh with
        :func:`blade_cam.geometry.blade_frame.estimate_blade_frame` if omitted.

    Returns
    -------
    NominalSegmentation

    Raises
    ------
    BladeCamInputError
        Invalid mesh or frame, or a mesh on which no airfoil section can be found.
    """
    V, F = as_mesh(V, F, name="nominal mesh")
    n = len(V)
    if frame is None:
        frame = estimate_blade_frame(V, F)
    elif not all(hasattr(frame, a) for a in ("origin", "span_axis", "chord_axis", "root_side")):
        raise BladeCamInputError(f"frame: expected a BladeFrame, got {type(frame).__name__}")
    H = mesh_mean_curvature(V, F)
    normals = vertex_normals(V, F)
    adjacency = vertex_adjacency(F, n)
    fn = face_normals(V, F)

    span = _unit(np.asarray(frame.span_axis, dtype=np.float64))
    origin = np.asarray(frame.origin, dtype=np.float64)
    up = span * _root_sign(frame)  # root -> tip
    s = (V - origin) @ up
    cos_cap = np.cos(np.radians(SEGMENTATION.nominal_cap_angle_deg))
    cap_face = np.abs(fn @ span) > cos_cap
    labels = np.full(n, -1, dtype=np.int8)
    span_range = _span_range(frame, s)
    _refuse_several_airfoils(V, F, s, span_range, frame)
    airfoil = _label_caps(labels, V, F, fn, s, cap_face, up, span_range)
    if airfoil.sum() < 10:
        raise BladeCamInputError("nominal mesh: no airfoil surface found between root and tip")
    _label_airfoil(labels, airfoil, V, H, normals, s, span, frame, adjacency)
    face_labels = face_regions(V, F, labels, span_axis=up)
    return NominalSegmentation(
        labels=labels, mean_curvature=H, frame=frame, face_labels=face_labels
    )


def _refuse_several_airfoils(V, F, s, span_range, frame) -> None:
    """Refuse a mesh holding more than one blade (a blisk sector, a blade pair).

    The mesh is cut at ``SEGMENTATION.airfoil_count_levels`` of the airfoil's span; a cut
    whose loops (chains of crossing triangles joined through the edges they cross) do not
    lie inside another loop's box (a cooling cavity does) counts its airfoils. A snubber
    or a hole changes the count of one cut only: the fewest over the cuts is the count.
    """
    lo, hi = span_range
    counts = [
        _outer_loops(V, F, s, lo + f * (hi - lo), frame) for f in SEGMENTATION.airfoil_count_levels
    ]
    n = min(counts)
    if n > 1:
        raise BladeCamInputError(
            f"nominal mesh: {n} separate airfoils in every cut across the span (expected "
            "one blade); split a blisk sector or blade pair into one mesh per blade"
        )


def _outer_loops(V, F, s, level: float, frame) -> int:
    """Loops of the cut ``s = level`` that are not inside another loop's box."""
    above = s[F] > level
    cross = np.flatnonzero(above.any(axis=1) & ~above.all(axis=1))
    if len(cross) == 0:
        return 0
    Fc = F[cross]
    edges = np.concatenate([Fc[:, [0, 1]], Fc[:, [1, 2]], Fc[:, [2, 0]]])
    owner = np.tile(np.arange(len(cross)), 3)
    straddle = above[cross][:, [0, 1, 2]]
    cut = np.concatenate(
        [straddle[:, 0] != straddle[:, 1], straddle[:, 1] != straddle[:, 2],
         straddle[:, 2] != straddle[:, 0]]
    )  # fmt: skip
    edges, owner = np.sort(edges[cut], axis=1), owner[cut]
    _, key = np.unique(edges, axis=0, return_inverse=True)
    key = key.reshape(-1)
    graph = sp.coo_matrix(
        (np.ones(len(key)), (owner, key)), shape=(len(cross), int(key.max()) + 1)
    ).tocsr()
    count, comp = connected_components(graph @ graph.T, directed=False)
    if count == 1:
        return 1
    axes = np.column_stack([frame.chord_axis, frame.thickness_axis])
    xy = V[F[cross]].mean(axis=1) @ axes
    lo = np.array([xy[comp == c].min(axis=0) for c in range(count)])
    hi = np.array([xy[comp == c].max(axis=0) for c in range(count)])
    inside = (lo[:, None] >= lo[None]).all(-1) & (hi[:, None] <= hi[None]).all(-1)
    first = np.arange(count)[:, None] < np.arange(count)[None]
    inside &= ~(inside.T & first)  # of two equal boxes the first one is outside
    np.fill_diagonal(inside, False)
    return int(np.count_nonzero(~inside.any(axis=1)))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _root_sign(frame: BladeFrame) -> float:
    """+1 if the root lies towards -span_axis (``frame.root_side < 0``), else -1."""
    return -1.0 if float(frame.root_side) > 0 else 1.0


def _span_range(frame, s: np.ndarray) -> tuple[float, float]:
    """Root and tip span coordinates (along root -> tip) of the airfoil.

    From the frame's ``root_level`` / ``tip_level`` when it has them (the platform top and
    the tip: a root or shank below the platform does not count), else the mesh extent.
    """
    root = getattr(frame, "root_level", None)
    tip = getattr(frame, "tip_level", None)
    if root is None or tip is None or not tip > root or _root_sign(frame) < 0:
        return float(s.min()), float(s.max())
    return float(root), float(tip)


def _components(mask: np.ndarray, adjacency: sp.csr_matrix) -> tuple[int, np.ndarray]:
    """Connected components of the vertices in ``mask`` (label -1 outside)."""
    idx = np.flatnonzero(mask)
    comp = np.full(len(mask), -1, dtype=np.int64)
    if len(idx) == 0:
        return 0, comp
    count, sub = connected_components(adjacency[idx][:, idx], directed=False)
    comp[idx] = sub
    return count, comp


def _face_patches(F: np.ndarray, mask: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected patches of the faces in ``mask`` through shared edges (-1 outside)."""
    idx = np.flatnonzero(mask)
    comp = np.full(len(F), -1, dtype=np.int64)
    if len(idx) == 0:
        return 0, comp
    sub = np.sort(F[idx][:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, edge = np.unique(sub, axis=0, return_inverse=True)
    edge = edge.ravel()
    rows = np.repeat(np.arange(len(idx)), 3)
    inc = sp.csr_matrix((np.ones(len(rows)), (rows, edge)), shape=(len(idx), int(edge.max()) + 1))
    count, lab = connected_components(inc @ inc.T, directed=False)
    comp[idx] = lab
    return count, comp


def _patch_stats(V, F, comp, count, s, fn, up):
    """Area, area-weighted span coordinate and facing (mean normal · up) of each patch."""
    sel = comp >= 0
    area = face_areas(V, F[sel])
    c = comp[sel]
    sizes = np.bincount(c, weights=area, minlength=count)
    ms = np.bincount(c, weights=area * s[F[sel]].mean(axis=1), minlength=count)
    facing = np.bincount(c, weights=area * (fn[sel] @ up), minlength=count)
    w = np.maximum(sizes, 1e-300)
    return sizes, ms / w, facing / w


def _label_caps(labels, V, F, fn, s, cap_face, up, span_range) -> np.ndarray:
    """Label platform and tip cap in place; return the mask of airfoil vertices.

    The caps are found from faces, so a cap without a vertex of its own (a strip of
    triangles, long thin CAD triangles) counts as well: faces within the cap angle of the
    span are grouped in edge-connected patches. A patch whose mean level lies below the
    first third of the airfoil (``span_range``: root and tip span coordinates) is platform
    (all its vertices), one beyond its last third tip cap (its vertices that touch no wall
    face; the rim stays airfoil). The platform's top face is the root patch facing the tip
    nearest the root level (among as near ones the largest); every vertex on or below its
    plane (the platform's sides, underside, a root below it, shells ending inside it, and
    the airfoil's root ring) is platform. Vertices strictly beyond the plane of the largest
    tip patch facing the tip are tip.
    """
    n = len(V)
    s_lo, s_hi = span_range
    length = s_hi - s_lo
    tol = _PLANE_TOLERANCE * length
    count, comp = _face_patches(F, cap_face)
    if count == 0:
        return labels < 0
    area, mean_s, facing = _patch_stats(V, F, comp, count, s, fn, up)
    root = np.flatnonzero(mean_s < s_lo + length / 3)
    tip = np.flatnonzero(mean_s > s_hi - length / 3)
    wall_count = np.bincount(F[~cap_face].ravel(), minlength=n)
    labels[np.unique(F[np.isin(comp, root)])] = Region.PLATFORM
    tip_v = np.zeros(n, dtype=bool)
    tip_v[np.unique(F[np.isin(comp, tip)])] = True
    labels[tip_v & (wall_count == 0) & (labels < 0)] = Region.TIP
    top = root[facing[root] > 0]
    if len(top):
        # nearest the root level; among patches as near (within 2 % of the span), the largest
        gap = np.abs(mean_s[top] - s_lo)
        near = top[gap <= gap.min() + 0.02 * length]
        c, normal = _patch_plane(V, F, fn, comp == near[np.argmax(area[near])], up)
        labels[((V - c) @ normal < tol) & (labels < 0)] = Region.PLATFORM
    out = tip[facing[tip] > 0]
    if len(out):
        c, normal = _patch_plane(V, F, fn, comp == out[np.argmax(area[out])], up)
        labels[((V - c) @ normal > tol) & (labels < 0)] = Region.TIP
    return labels < 0


def _patch_plane(V, F, fn, members: np.ndarray, up: np.ndarray):
    """Area-weighted centroid and unit normal (along ``up``, root to tip) of a flat patch."""
    w = face_areas(V, F[members])
    c = (V[F[members]].mean(axis=1) * w[:, None]).sum(axis=0) / w.sum()
    signed = np.sign(fn[members] @ up)[:, None] * fn[members]
    return c, _unit((signed * w[:, None]).sum(axis=0))


#: Tie-break order of the per-face majority vote (edges first, the platform last).
_FACE_VOTE_ORDER = (
    Region.LEADING_EDGE,
    Region.TRAILING_EDGE,
    Region.SUCTION,
    Region.PRESSURE,
    Region.TIP,
    Region.PLATFORM,
)


def face_regions(V, F, labels, *, frame: BladeFrame | None = None, span_axis=None) -> np.ndarray:
    """Region of every triangle of a nominal mesh, from its vertex labels and its faces.

    The tip cap is found from faces, so it is found where the cap has no vertex of its
    own: the edge-connected patches of triangles facing the tip (within
    ``SEGMENTATION.nominal_cap_angle_deg`` of the span axis, no platform vertex) whose mean
    level lies in the last third of the non-platform span, or that touch a TIP vertex, are
    TIP. A triangle with three platform vertices is platform; any other takes the
    majority of its vertex labels (ties: LE, TE, SF, PF, tip, platform). CAM strategies
    call this with the per-vertex labels of any source.

    Parameters
    ----------
    V : (n, 3) float
        Nominal mesh vertices.
    F : (m, 3) int
        Triangles (outward-oriented).
    labels : (n,) int
        :class:`~blade_cam.regions.Region` per vertex.
    frame : BladeFrame, optional
        Its ``span_axis`` (root -> tip); estimated from the mesh if neither it nor
        ``span_axis`` is given.
    span_axis : (3,) float, optional
        Span direction; turned to point from the platform to the tip.

    Returns
    -------
    (m,) int8
        Region per triangle.

    Examples
    --------
    >>> from blade_cam.synth import make_case
    >>> case = make_case("clean", size="tiny")
    >>> seg = segment_nominal(case.nominal_vertices, case.nominal_faces)
    >>> faces = face_regions(case.nominal_vertices, case.nominal_faces, seg.labels)
    >>> bool((faces == Region.TIP).any())
    True
    """
    V, F = as_mesh(V, F, name="nominal mesh")
    lab = np.asarray(labels)
    if lab.shape != (len(V),):
        raise BladeCamInputError(
            f"labels: expected ({len(V)},) one Region per vertex, got {lab.shape}"
        )
    lab = lab.astype(np.int64)
    up = _up_axis(V, F, lab, frame, span_axis)
    fn = face_normals(V, F)
    s = V @ up
    votes = np.stack([(lab[F] == int(r)).sum(axis=1) for r in _FACE_VOTE_ORDER], axis=1)
    out = np.asarray(_FACE_VOTE_ORDER, dtype=np.int8)[np.argmax(votes, axis=1)]
    platform_v = lab == int(Region.PLATFORM)
    out[platform_v[F].all(axis=1)] = Region.PLATFORM
    cos_cap = np.cos(np.radians(SEGMENTATION.nominal_cap_angle_deg))
    facing = (fn @ up > cos_cap) & ~platform_v[F].any(axis=1)
    count, comp = _face_patches(F, facing)
    if count == 0:
        return out
    rest = np.unique(F[~platform_v[F].all(axis=1)])
    s_lo, s_hi = s[rest].min(), s[rest].max()
    _, mean_s, _ = _patch_stats(V, F, comp, count, s, fn, up)
    touch = (lab[F[facing]] == int(Region.TIP)).any(axis=1).astype(np.float64)
    tip_touch = np.bincount(comp[facing], weights=touch, minlength=count)
    tip = np.flatnonzero((mean_s > s_hi - (s_hi - s_lo) / 3) | (tip_touch > 0))
    out[np.isin(comp, tip)] = Region.TIP
    return out


def _up_axis(V, F, lab, frame, span_axis) -> np.ndarray:
    """Unit span axis pointing from the platform (root) to the tip."""
    if span_axis is not None:
        a = np.asarray(span_axis, dtype=np.float64)
        if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-12:
            raise BladeCamInputError(
                f"span_axis: expected a non-zero (3,) vector, got {span_axis!r}"
            )
        a = _unit(a)
    else:
        if frame is None:
            frame = estimate_blade_frame(V, F)
        a = _unit(np.asarray(frame.span_axis, dtype=np.float64)) * _root_sign(frame)
    plat = lab == int(Region.PLATFORM)
    if plat.any() and (~plat).any() and (V[plat] @ a).mean() > (V[~plat] @ a).mean():
        a = -a
    return a


def _span_sections(sa: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Span sections of the airfoil vertices at span coordinates ``sa``.

    Returns
    -------
    sec : (q,) int
        Section of each vertex; a section with too few vertices joins its nearest
        populated neighbour.
    centres : (n_sec,) float
        Mean span coordinate of each section.
    """
    n_sec = int(max(2, min(SEGMENTATION.nominal_sections, len(sa) // 40)))
    edges = np.linspace(sa.min(), sa.max(), n_sec + 1)
    sec = np.clip(np.searchsorted(edges, sa, side="right") - 1, 0, n_sec - 1)
    counts = np.bincount(sec, minlength=n_sec)
    populated = np.flatnonzero(counts >= _MIN_SECTION_VERTICES)
    if len(populated) == 0:
        raise BladeCamInputError("nominal mesh: no airfoil section with enough vertices")
    nearest = populated[np.abs(np.arange(n_sec)[:, None] - populated[None, :]).argmin(axis=1)]
    sec = nearest[sec]
    centres = np.bincount(sec, weights=sa, minlength=n_sec) / np.maximum(
        np.bincount(sec, minlength=n_sec), 1
    )
    return sec, centres


@dataclass(frozen=True, eq=False)
class _SectionChords:
    """Each airfoil vertex's chord coordinate and each section's chord ends and edge bands.

    Parameters
    ----------
    u : (q,) float
        Chord coordinate of each vertex in its section (oriented along the chord axis).
    w_dir : (q, 3) float
        Thickness direction of each vertex's section.
    u_lo, u_hi : (n_sec,) float
        Chord ends of each section (NaN where too few vertices).
    width_lo, width_hi : (n_sec,) float
        Width of the edge band at each end.
    """

    u: np.ndarray
    w_dir: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray
    width_lo: np.ndarray
    width_hi: np.ndarray


def _edge_band_width(uk: np.ndarray, absH: np.ndarray) -> tuple[float, float]:
    """Width of the leading- and trailing-end edge bands of one section.

    A vertex is sharp where its curvature is well above the flank's (the middle 40 % of the
    chord); the band reaches to the last sharp vertex of the run from the end, plus a margin.
    """
    lo, hi = uk.min(), uk.max()
    chord = hi - lo
    frac = (uk - lo) / chord
    mid = (frac > 0.3) & (frac < 0.7)
    flank_level = np.median(absH[mid]) if mid.any() else np.median(absH)
    thr = max(
        SEGMENTATION.nominal_edge_curvature_ratio * flank_level,
        SEGMENTATION.nominal_edge_min_curvature_chord / chord,
    )
    sharp = absH > thr
    margin = SEGMENTATION.nominal_edge_margin_chord * chord
    least = SEGMENTATION.nominal_edge_min_band_chord * chord
    widths = [
        max(_band_reach(dist, sharp, _EDGE_SEARCH_CHORD * chord) + margin, least)
        for dist in (uk - lo, hi - uk)
    ]
    return widths[0], widths[1]


def _section_chords(X_all, absH, sec, centres, sa, span, chord_axis) -> _SectionChords:
    """Chord direction, coordinates and edge bands of every section.

    Walks from the mid-span section (where the frame's chord axis is measured) to each end,
    keeping each section's chord direction close to its neighbour's (twist).
    """
    n_sec = len(centres)
    u = np.zeros(len(sec))
    w_dir = np.zeros((len(sec), 3))
    u_lo, u_hi, width_lo, width_hi = (np.full(n_sec, np.nan) for _ in range(4))
    mid_sec = int(np.argmin(np.abs(centres - np.median(sa))))
    order = list(range(mid_sec, n_sec)) + list(range(mid_sec - 1, -1, -1))
    prev_dir = mid_dir = chord_axis
    for k in order:
        if k == mid_sec - 1:
            prev_dir = mid_dir
        m = np.flatnonzero(sec == k)
        if len(m) < _MIN_SECTION_VERTICES:
            continue
        X = X_all[m] - X_all[m].mean(axis=0)
        X = X - np.outer(X @ span, span)
        _, _, vt = np.linalg.svd(X, full_matrices=False)
        d = _unit(vt[0] - (vt[0] @ span) * span)
        if d @ prev_dir < 0:
            d = -d
        prev_dir = d
        if k == mid_sec:
            mid_dir = d
        uk = X @ d
        u[m] = uk
        w_dir[m] = np.cross(span, d)
        u_lo[k], u_hi[k] = uk.min(), uk.max()
        width_lo[k], width_hi[k] = _edge_band_width(uk, absH[m])
    return _SectionChords(u, w_dir, u_lo, u_hi, width_lo, width_hi)


def _label_airfoil(labels, airfoil, V, H, normals, s, span, frame, adjacency) -> None:
    """Label LE, TE, SF and PF on the airfoil vertices in place."""
    chord_axis = np.asarray(frame.chord_axis, dtype=np.float64)
    chord_axis = _unit(chord_axis - (chord_axis @ span) * span)
    idx = np.flatnonzero(airfoil)
    sa = s[idx]
    sec, centres = _span_sections(sa)
    ch = _section_chords(V[idx], np.abs(H[idx]), sec, centres, sa, span, chord_axis)

    valid = np.isfinite(ch.u_lo)
    width_lo = _smooth_along_span(ch.width_lo, valid)
    width_hi = _smooth_along_span(ch.width_hi, valid)
    band_lo = (ch.u - ch.u_lo[sec]) <= np.interp(sa, centres[valid], width_lo[valid])
    band_hi = (ch.u_hi[sec] - ch.u) <= np.interp(sa, centres[valid], width_hi[valid])

    # the leading edge is the end towards -chord_axis (the frame's LE -> TE convention)
    le_band, te_band = band_lo, band_hi & ~band_lo

    # flanks: side of the local thickness direction; SF is the convex side
    side = np.einsum("ij,ij->i", normals[idx], ch.w_dir) >= 0
    flank = ~(le_band | te_band)
    h_pos = H[idx][flank & side]
    h_neg = H[idx][flank & ~side]
    pos_is_sf = (np.median(h_pos) if h_pos.size else 0.0) >= (
        np.median(h_neg) if h_neg.size else 0.0
    )
    sf = side if pos_is_sf else ~side

    lab = np.where(sf, Region.SUCTION, Region.PRESSURE).astype(np.int8)
    lab[le_band] = Region.LEADING_EDGE
    lab[te_band] = Region.TRAILING_EDGE
    labels[idx] = lab
    _keep_largest_band(labels, Region.LEADING_EDGE, idx, sf, adjacency)
    _keep_largest_band(labels, Region.TRAILING_EDGE, idx, sf, adjacency)


def _band_reach(dist: np.ndarray, sharp: np.ndarray, search: float) -> float:
    """Distance from a section end to the last sharp vertex of the band that starts there.

    Walking inward from the end (vertices sorted by ``dist``), the band stops at the first
    run of consecutive non-sharp vertices long enough (2 % of the section, at least 3) to
    be flank rather than noise; an isolated noisy vertex farther in does not widen it.
    """
    near = dist < search
    order = np.argsort(dist[near], kind="stable")
    d = dist[near][order]
    flag = sharp[near][order]
    if not flag.any():
        return 0.0
    run = max(3, int(0.02 * len(dist)))
    # index of the first vertex of the first long enough run of non-sharp vertices
    csum = np.concatenate([[0], np.cumsum(~flag)])
    window = csum[run:] - csum[:-run] if len(flag) >= run else np.array([], dtype=np.int64)
    stops = np.flatnonzero(window == run)
    end = stops[0] if len(stops) else len(flag)
    inside = np.flatnonzero(flag[:end])
    return float(d[inside[-1]]) if len(inside) else 0.0


def _smooth_along_span(width: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Median filter of the band widths over neighbouring sections."""
    out = width.copy()
    w = width[valid]
    if len(w) >= 3:
        out[valid] = median_filter(w, size=min(5, len(w) | 1), mode="nearest")
    return out


def _keep_largest_band(labels, region, idx, sf, adjacency) -> None:
    """Relabel stray pieces of an edge band (not its largest component) as flank."""
    mask = labels == region
    count, comp = _components(mask, adjacency)
    if count <= 1:
        return
    sizes = np.bincount(comp[mask])
    stray = mask & (comp != np.argmax(sizes))
    sf_full = np.zeros(len(labels), dtype=bool)
    sf_full[idx] = sf
    labels[stray] = np.where(sf_full[stray], Region.SUCTION, Region.PRESSURE)
