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
from blade_cam.geometry.mesh_ops import face_normals, vertex_adjacency, vertex_normals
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
    """

    labels: np.ndarray
    mean_curvature: np.ndarray
    frame: BladeFrame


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
    ns = normals @ up
    # a cap vertex has every incident face facing along the span (the rim between the
    # airfoil wall and a cap is not a cap vertex)
    cos_cap = np.cos(np.radians(SEGMENTATION.nominal_cap_angle_deg))
    wall_face = np.abs(fn @ span) <= cos_cap
    wall_count = np.bincount(F[wall_face].ravel(), minlength=n)
    used = np.bincount(F.ravel(), minlength=n) > 0
    cap = (wall_count == 0) & used

    labels = np.full(n, -1, dtype=np.int8)
    airfoil = _label_caps(labels, V, normals, s, ns, cap, adjacency, up, _span_range(frame, s))
    if airfoil.sum() < 10:
        raise BladeCamInputError("nominal mesh: no airfoil surface found between root and tip")
    _label_airfoil(labels, airfoil, V, H, normals, s, span, frame, adjacency)
    return NominalSegmentation(labels=labels, mean_curvature=H, frame=frame)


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


def _label_caps(labels, V, normals, s, ns, cap, adjacency, up, span_range) -> np.ndarray:
    """Label platform and tip cap in place; return the mask of airfoil vertices.

    A cap patch below the first third of the airfoil (``span_range``: root and tip span
    coordinates) is platform, one beyond its last third tip cap. The platform's top face
    is the root patch facing the tip nearest the root level (the largest without a frame
    level); every vertex on or below its plane (the platform's sides, underside, a root
    below it, shells ending inside it, and the airfoil's root ring) is platform. Vertices
    strictly beyond the plane of the largest tip patch are tip (the tip rim stays airfoil).
    """
    count, comp = _components(cap, adjacency)
    s_lo, s_hi = span_range
    length = s_hi - s_lo
    tol = _PLANE_TOLERANCE * length
    if count == 0:
        return labels < 0
    sizes = np.bincount(comp[cap], minlength=count)
    mean_s = np.bincount(comp[cap], weights=s[cap], minlength=count) / np.maximum(sizes, 1)
    facing = np.bincount(comp[cap], weights=ns[cap], minlength=count) / np.maximum(sizes, 1)
    root = np.flatnonzero(mean_s < s_lo + length / 3)
    tip = np.flatnonzero(mean_s > s_hi - length / 3)
    labels[np.isin(comp, root) & cap] = Region.PLATFORM
    labels[np.isin(comp, tip) & cap] = Region.TIP
    top = root[facing[root] > 0]
    if len(top):
        # nearest the root level; among patches as near (within 2 % of the span), the largest
        gap = np.abs(mean_s[top] - s_lo)
        near = top[gap <= gap.min() + 0.02 * length]
        c, normal = _patch_plane(V, normals, comp == near[np.argmax(sizes[near])], up)
        labels[((V - c) @ normal < tol) & (labels < 0)] = Region.PLATFORM
    out = tip[facing[tip] > 0]
    if len(out):
        c, normal = _patch_plane(V, normals, comp == out[np.argmax(sizes[out])], up)
        labels[((V - c) @ normal > tol) & (labels < 0)] = Region.TIP
    return labels < 0


def _patch_plane(V: np.ndarray, normals: np.ndarray, members: np.ndarray, up: np.ndarray):
    """Centroid and mean unit normal (pointing along ``up``, root to tip) of a flat patch."""
    c = V[members].mean(axis=0)
    normal = _unit(normals[members].sum(axis=0))
    return c, normal if normal @ up >= 0 else -normal


def _label_airfoil(labels, airfoil, V, H, normals, s, span, frame, adjacency) -> None:
    """Label LE, TE, SF and PF on the airfoil vertices in place."""
    chord_axis = np.asarray(frame.chord_axis, dtype=np.float64)
    chord_axis = _unit(chord_axis - (chord_axis @ span) * span)
    idx = np.flatnonzero(airfoil)
    sa = s[idx]
    n_sec = int(max(2, min(SEGMENTATION.nominal_sections, len(idx) // 40)))
    edges = np.linspace(sa.min(), sa.max(), n_sec + 1)
    sec = np.clip(np.searchsorted(edges, sa, side="right") - 1, 0, n_sec - 1)
    # a section with too few vertices joins its nearest populated neighbour
    counts = np.bincount(sec, minlength=n_sec)
    populated = np.flatnonzero(counts >= _MIN_SECTION_VERTICES)
    if len(populated) == 0:
        raise BladeCamInputError("nominal mesh: no airfoil section with enough vertices")
    nearest = populated[np.abs(np.arange(n_sec)[:, None] - populated[None, :]).argmin(axis=1)]
    sec = nearest[sec]
    centres = np.bincount(sec, weights=sa, minlength=n_sec) / np.maximum(
        np.bincount(sec, minlength=n_sec), 1
    )

    u = np.zeros(len(idx))  # local chord coordinate, oriented along chord_axis
    w_dir = np.zeros((len(idx), 3))
    u_lo = np.full(n_sec, np.nan)
    u_hi = np.full(n_sec, np.nan)
    width_lo = np.full(n_sec, np.nan)
    width_hi = np.full(n_sec, np.nan)
    absH = np.abs(H[idx])
    # walk from the mid-span section (where the frame's chord axis is measured) to each
    # end, keeping each section's chord direction close to its neighbour's (twist)
    mid_sec = int(np.argmin(np.abs(centres - np.median(sa))))
    order = list(range(mid_sec, n_sec)) + list(range(mid_sec - 1, -1, -1))
    prev_dir = mid_dir = chord_axis
    for k in order:
        if k == mid_sec - 1:
            prev_dir = mid_dir
        m = np.flatnonzero(sec == k)
        if len(m) < _MIN_SECTION_VERTICES:
            continue
        X = V[idx[m]]
        X = X - X.mean(axis=0)
        X = X - np.outer(X @ span, span)
        _, _, vt = np.linalg.svd(X, full_matrices=False)
        d = vt[0] - (vt[0] @ span) * span
        d = _unit(d)
        if d @ prev_dir < 0:
            d = -d
        prev_dir = d
        if k == mid_sec:
            mid_dir = d
        wd = np.cross(span, d)
        uk = X @ d
        u[m] = uk
        w_dir[m] = wd
        lo, hi = uk.min(), uk.max()
        chord = hi - lo
        u_lo[k], u_hi[k] = lo, hi
        frac = (uk - lo) / chord
        mid = (frac > 0.3) & (frac < 0.7)
        flank_level = np.median(absH[m][mid]) if mid.any() else np.median(absH[m])
        thr = max(
            SEGMENTATION.nominal_edge_curvature_ratio * flank_level,
            SEGMENTATION.nominal_edge_min_curvature_chord / chord,
        )
        sharp = absH[m] > thr
        margin = SEGMENTATION.nominal_edge_margin_chord * chord
        least = SEGMENTATION.nominal_edge_min_band_chord * chord
        for dist, out in ((uk - lo, width_lo), (hi - uk, width_hi)):
            reach = _band_reach(dist, sharp, _EDGE_SEARCH_CHORD * chord) + margin
            out[k] = max(reach, least)

    valid = np.isfinite(u_lo)
    width_lo = _smooth_along_span(width_lo, valid)
    width_hi = _smooth_along_span(width_hi, valid)
    lo_v = u_lo[sec]
    hi_v = u_hi[sec]
    band_lo = (u - lo_v) <= np.interp(sa, centres[valid], width_lo[valid])
    band_hi = (hi_v - u) <= np.interp(sa, centres[valid], width_hi[valid])

    # the leading edge is the end towards -chord_axis (the frame's LE -> TE convention)
    le_band, te_band = band_lo, band_hi & ~band_lo

    # flanks: side of the local thickness direction; SF is the convex side
    side = np.einsum("ij,ij->i", normals[idx], w_dir) >= 0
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
