"""Separation of the nominal model into its undamaged part and the rest (Su et al. Eq. 8-9).

The matched scan points ``P'`` (the segmented scan after non-rigid matching, lying on the
nominal surface) are triangulated; every suction/pressure-face vertex of the nominal is
projected along its nominal normal onto that triangulated surface. A vertex whose projection
lands inside a matched triangle, close to the vertex, is *undamaged*: its barycentric weights
in the matched triangle (Eq. 8) carried over to the original scan points give its position on
the deformed blade (Eq. 9).

Triangulation. The matched points lie on the two flanks of the nominal, each of which is a
height field over its own section chord: a point's parameters are ``u`` = span coordinate and
``v`` = coordinate along the local section chord (the chord axis turned about the span axis
by the stagger angle measured in span slices). A 2-D Delaunay triangulation per flank in
``(u, v)`` keeps every point, never folds (both coordinates are monotone on a flank), needs
no normals, and runs in a fraction of a second for 10^5 points; triangles longer than a few
point spacings are dropped, which opens the holes left by the removed deposit and edges.
Ball pivoting (pymeshlab) would also keep the points but needs a radius per density and is
an order of magnitude slower; Poisson reconstruction moves the points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay, cKDTree

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import vertex_adjacency, vertex_normals
from blade_cam.io.validation import as_mesh, as_points
from blade_cam.regions import Region
from blade_cam.tolerances import RECONSTRUCTION

#: Regions of the nominal that separation may mark undamaged (the flanks, Sec. 3.4).
FLANK_REGIONS = (int(Region.SUCTION), int(Region.PRESSURE))


@dataclass(frozen=True)
class SeparationConfig:
    """Options of :func:`separate`.

    Attributes
    ----------
    distance_mm : float
        Largest distance along the nominal normal from a vertex to the matched surface for
        the vertex to be undamaged (mm).
    regions : tuple of int
        Nominal regions that can be undamaged (default: suction and pressure faces).
    """

    distance_mm: float = RECONSTRUCTION.separation_distance_mm
    regions: tuple[int, ...] = FLANK_REGIONS


@dataclass(frozen=True)
class Separation:
    """Result of :func:`separate`.

    Attributes
    ----------
    undamaged : (n,) bool
        Nominal vertices whose projection lies in a matched scan triangle.
    targets : (n, 3) float
        Eq. 9 positions on the original scan (valid where ``undamaged``, NaN elsewhere).
    triangle : (n,) int
        Index of the matched triangle hit (-1 where not undamaged).
    barycentric : (n, 3) float
        Eq. 8 weights in that triangle (NaN where not undamaged).
    boundary : (n,) bool
        Undamaged vertices with a neighbour that is not undamaged (the set B of Sec. 3.4).
    """

    undamaged: np.ndarray
    targets: np.ndarray
    triangle: np.ndarray
    barycentric: np.ndarray
    boundary: np.ndarray


def flank_parameters(
    points: np.ndarray,
    *,
    origin: np.ndarray,
    span_axis: np.ndarray,
    chord_axis: np.ndarray,
    thickness_axis: np.ndarray,
    n_slices: int = 24,
) -> np.ndarray:
    """Span and local-chord coordinates of points on one blade flank.

    Parameters
    ----------
    points : (k, 3) float
        Points of one flank (suction or pressure face).
    origin, span_axis, chord_axis, thickness_axis : (3,) float
        Blade frame (unit, orthogonal axes).
    n_slices : int
        Span slices in which the stagger angle (direction of the section chord in the
        chord/thickness plane) is measured by PCA; interpolated linearly in between.

    Returns
    -------
    (k, 2) float
        ``(u, v)``: span coordinate and coordinate along the local chord (mm).
    """
    rel = np.asarray(points, dtype=np.float64) - origin
    u = rel @ span_axis
    c = rel @ chord_axis
    t = rel @ thickness_axis
    if len(u) < 3:
        return np.column_stack([u, c])
    edges = np.linspace(u.min(), u.max(), n_slices + 1)
    centres, angles = [], []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (u >= lo) & (u <= hi)
        if sel.sum() < 8:
            continue
        ct = np.column_stack([c[sel], t[sel]])
        ct = ct - ct.mean(axis=0)
        _, _, vt = np.linalg.svd(ct, full_matrices=False)
        d = vt[0]
        if d[0] < 0:
            d = -d
        centres.append(0.5 * (lo + hi))
        angles.append(np.arctan2(d[1], d[0]))
    if not centres:
        return np.column_stack([u, c])
    theta = np.interp(u, np.asarray(centres), np.unwrap(np.asarray(angles)))
    v = c * np.cos(theta) + t * np.sin(theta)
    return np.column_stack([u, v])


def triangulate_flanks(
    points: np.ndarray,
    flank: np.ndarray,
    *,
    origin: np.ndarray,
    span_axis: np.ndarray,
    chord_axis: np.ndarray,
    thickness_axis: np.ndarray,
    max_edge_mm: float | None = None,
) -> np.ndarray:
    """Triangulate matched scan points flank by flank in the blade's 2-D parametrisation.

    Parameters
    ----------
    points : (k, 3) float
        Matched scan points ``P'`` (on the nominal surface, nominal frame).
    flank : (k,) int
        Region of each point (points of regions other than suction/pressure are left out).
    origin, span_axis, chord_axis, thickness_axis : (3,) float
        Blade frame of the nominal.
    max_edge_mm : float, optional
        Triangles with a longer 3-D edge are dropped (holes). Default:
        ``RECONSTRUCTION.triangle_edge_factor`` times the median nearest-neighbour spacing.

    Returns
    -------
    (t, 3) int64
        Triangles indexing ``points``.
    """
    pts = as_points(points, name="points")
    flank = np.asarray(flank)
    if flank.shape != (len(pts),):
        raise BladeCamInputError(
            f"flank: expected ({len(pts)},) labels, one per point, got shape {flank.shape}"
        )
    if max_edge_mm is None:
        if len(pts) < 2:
            return np.zeros((0, 3), dtype=np.int64)
        dist, _ = cKDTree(pts).query(pts, k=2)
        max_edge_mm = RECONSTRUCTION.triangle_edge_factor * float(np.median(dist[:, 1]))
    tris = []
    for region in FLANK_REGIONS:
        idx = np.flatnonzero(flank == region)
        if len(idx) < 3:
            continue
        uv = flank_parameters(
            pts[idx],
            origin=origin,
            span_axis=span_axis,
            chord_axis=chord_axis,
            thickness_axis=thickness_axis,
        )
        try:
            simplices = Delaunay(uv).simplices
        except Exception:  # scipy.spatial.QhullError: collinear or too few points
            continue
        t = idx[simplices]
        e = np.stack(
            [
                np.linalg.norm(pts[t[:, 0]] - pts[t[:, 1]], axis=1),
                np.linalg.norm(pts[t[:, 1]] - pts[t[:, 2]], axis=1),
                np.linalg.norm(pts[t[:, 2]] - pts[t[:, 0]], axis=1),
            ],
            axis=1,
        )
        tris.append(t[e.max(axis=1) <= max_edge_mm])
    if not tris:
        return np.zeros((0, 3), dtype=np.int64)
    return np.ascontiguousarray(np.concatenate(tris).astype(np.int64))


def separate(
    nominal_V: np.ndarray,
    nominal_F: np.ndarray,
    nominal_labels: np.ndarray,
    matched_points: np.ndarray,
    original_points: np.ndarray,
    scan_triangles: np.ndarray,
    *,
    config: SeparationConfig | None = None,
    nominal_normals: np.ndarray | None = None,
) -> Separation:
    """Mark the undamaged nominal vertices and map them onto the original scan (Eq. 8-9).

    Parameters
    ----------
    nominal_V : (n, 3) float
        Nominal vertices (same frame as ``matched_points``).
    nominal_F : (m, 3) int
        Nominal faces.
    nominal_labels : (n,) int
        :class:`~blade_cam.regions.Region` per nominal vertex.
    matched_points : (k, 3) float
        Matched scan points ``P'`` (deformed onto the nominal).
    original_points : (k, 3) float
        The same scan points before matching, ``P`` (row ``j`` is the original of row ``j``
        of ``matched_points``), in the frame the targets are wanted in.
    scan_triangles : (t, 3) int
        Triangulation of ``matched_points`` (e.g. from :func:`triangulate_flanks`).
    config : SeparationConfig, optional
        Distance threshold and eligible regions.
    nominal_normals : (n, 3) float, optional
        Projection directions; default: area-weighted vertex normals of the nominal.

    Returns
    -------
    Separation

    Raises
    ------
    BladeCamInputError
        Shapes that do not agree.
    """
    cfg = config or SeparationConfig()
    V, F = as_mesh(nominal_V, nominal_F, name="nominal")
    labels = np.asarray(nominal_labels)
    if labels.shape != (len(V),):
        raise BladeCamInputError(
            f"nominal_labels: expected ({len(V)},) labels, got shape {labels.shape}"
        )
    Pm = as_points(matched_points, name="matched_points")
    Po = as_points(original_points, name="original_points")
    if Po.shape != Pm.shape:
        raise BladeCamInputError(
            f"original_points: expected the shape of matched_points {Pm.shape}, got {Po.shape}"
        )
    T = np.asarray(scan_triangles)
    if T.size and (T.ndim != 2 or T.shape[1] != 3 or T.min() < 0 or T.max() >= len(Pm)):
        raise BladeCamInputError(
            f"scan_triangles: expected (t, 3) indices into {len(Pm)} matched points"
        )
    if cfg.distance_mm <= 0:
        raise BladeCamInputError(f"config.distance_mm: expected > 0, got {cfg.distance_mm}")
    n = len(V)
    undamaged = np.zeros(n, dtype=bool)
    targets = np.full((n, 3), np.nan)
    triangle = np.full(n, -1, dtype=np.int64)
    bary = np.full((n, 3), np.nan)
    eligible = np.flatnonzero(np.isin(labels, np.asarray(cfg.regions)))
    if T.size and len(eligible):
        T = T.astype(np.int64)
        if nominal_normals is None:
            normals = vertex_normals(V, F)
        else:
            normals = np.asarray(nominal_normals, dtype=np.float64)
        nrm = normals[eligible]
        nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
        d = cfg.distance_mm
        hits = MeshQuery(Pm, T).ray_hits(V[eligible], nrm, max_distance=d, both_directions=True)
        hit, face, b, t = hits.hit, hits.face, hits.barycentric, hits.t
        ok = hit & (np.abs(t) <= d)
        sel = eligible[ok]
        bs = np.clip(b[ok], 0.0, None)
        bs = bs / bs.sum(axis=1, keepdims=True)
        fs = face[ok].astype(np.int64)
        undamaged[sel] = True
        triangle[sel] = fs
        bary[sel] = bs
        # Eq. 9: the same weights on the original (unmatched) scan points.
        targets[sel] = np.einsum("kj,kjd->kd", bs, Po[T[fs]])
    adj = vertex_adjacency(F, n)
    not_und = (~undamaged).astype(np.float64)
    boundary = undamaged & (np.asarray(adj @ not_und).ravel() > 0)
    return Separation(
        undamaged=undamaged,
        targets=targets,
        triangle=triangle,
        barycentric=bary,
        boundary=boundary,
    )
