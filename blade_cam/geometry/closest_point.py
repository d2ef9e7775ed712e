"""Exact closest points on a triangle mesh and ray casting, for many queries at once.

:meth:`MeshQuery.closest` has two search paths with the same exact answer:

- **libigl** (when the optional ``igl`` wheel, libigl 2.6, is installed): its C++ AABB
  tree picks each query's closest triangle; our exact point-triangle routine then
  re-evaluates that triangle, so barycentric conventions (exact zeros outside the face
  region, used by the sign test) are the same on both paths.
- **NumPy/SciPy** otherwise: a KD-tree over sample points on the triangles (each
  triangle's centroid, plus a grid of sub-triangle centroids on triangles much larger than
  the median), so that every point of every triangle lies within one covering radius
  ``cover`` of a sample of that triangle. A query

  1. evaluates the exact point-triangle distance (Ericson, *Real-Time Collision
     Detection*, 5.1.5) to the triangles of its nearest samples, cheapest lower bound
     first, giving an upper bound ``d`` (or starts from ``hint_faces``);
  2. if the distance of the last sample minus ``cover`` does not already prove ``d``
     optimal, collects every sample within ``d + cover`` (any closer triangle has one),
     drops the triangles whose bounding sphere, then whose plane-and-edges lower bound,
     is farther than ``d``, and evaluates the rest.

Queries are processed in a spatially coherent order (leaf order of a KD-tree on them),
which makes both trees' walks cache-friendly. Ray casting marches each ray in intervals of
``2 cover`` with the same covering argument and Möller–Trumbore tests.
Measured (``benchmarks/bench_geometry.py``, 28.7k-vertex blade, CPU seconds on a shared
2-core machine): 200k queries within 0.05 mm of the surface 0.4 s with libigl, 1.9 s
without; 20k queries 5–20 mm away 0.3 s / 2.5 s; 28.7k rays of up to 10 mm 1.0 s.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.mesh_ops import _mesh, _pair_keys, _unit
from blade_cam.tolerances import GEOMETRY

#: Largest number of (query, triangle) pairs evaluated at once (memory bound).
_PAIR_CHUNK = 1_500_000
#: Triangles larger than this many median centroid radii get extra samples.
_COVER_FACTOR = 1.5
#: Nearest samples evaluated for every query before the ball query.
_FIRST_K = 2
#: Queries per ball-query chunk near the surface.
_NEAR_CHUNK = 5_000
#: Use libigl's AABB tree (C++) for closest points when the ``igl`` package is installed.
_USE_LIBIGL = True
#: Barycentric coordinates this small count as zero in the sign test.
_BARY_ZERO = 1e-12
#: Queries per chunk of the first pass.
_QUERY_CHUNK = 20_000
#: Above this many queries, they are processed in a spatially coherent order.
_SORT_MIN = 4_096


@dataclass(frozen=True)
class ClosestPoints:
    """Closest points on a mesh for a batch of queries.

    Attributes
    ----------
    points : (k, 3) float
        Closest point on the surface.
    distance : (k,) float
        Distance in mm from the query to ``points``; negative inside when ``signed=True``.
    face : (k,) int64
        Triangle containing the closest point.
    barycentric : (k, 3) float
        Barycentric coordinates of ``points`` in ``face``.
    """

    points: np.ndarray
    distance: np.ndarray
    face: np.ndarray
    barycentric: np.ndarray


@dataclass(frozen=True)
class RayHits:
    """First intersections of rays with a mesh.

    Attributes
    ----------
    hit : (k,) bool
        Whether the ray meets the mesh within ``max_distance``.
    face : (k,) int64
        Triangle hit (``-1`` where no hit).
    barycentric : (k, 3) float
        Barycentric coordinates of the hit point (zeros where no hit).
    t : (k,) float
        Signed distance in mm along the unit direction (``inf`` where no hit).
    points : (k, 3) float
        Hit points (NaN where no hit).
    """

    hit: np.ndarray
    face: np.ndarray
    barycentric: np.ndarray
    t: np.ndarray
    points: np.ndarray


@functools.cache
def _libigl():
    """The ``igl`` module (libigl's wheel) if it is installed, else ``None``."""
    try:
        import igl
    except ImportError:
        return None
    return igl


def _coherent_order(P: np.ndarray) -> np.ndarray:
    """A spatially coherent order of the points: the leaf order of a KD-tree on them."""
    tree = cKDTree(P, leafsize=32, balanced_tree=False, compact_nodes=False)
    return np.asarray(tree.indices, dtype=np.int64)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def closest_point_on_triangles(
    p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact closest point of each point ``p[i]`` on triangle ``(a[i], b[i], c[i])``.

    Parameters
    ----------
    p, a, b, c : (k, 3) float
        Query points and triangle corners, row by row.

    Returns
    -------
    points : (k, 3) float
        Closest points.
    barycentric : (k, 3) float
        Their barycentric coordinates; exactly zero on the coordinates of the corners a
        vertex or edge region does not involve.
    """
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = _dot(ab, ap)
    d2 = _dot(ac, ap)
    bp = p - b
    d3 = _dot(ab, bp)
    d4 = _dot(ac, bp)
    cp = p - c
    d5 = _dot(ab, cp)
    d6 = _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        # Interior first, then the Voronoi regions in reverse order of Ericson's tests so
        # that the earlier (higher-priority) test overrides.
        denom = va + vb + vc
        v = vb / denom
        w = vc / denom
        d43 = d4 - d3
        d56 = d5 - d6
        m = (va <= 0) & (d43 >= 0) & (d56 >= 0)
        t = d43 / (d43 + d56)
        v = np.where(m, 1.0 - t, v)
        w = np.where(m, t, w)
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        t = d2 / (d2 - d6)
        v = np.where(m, 0.0, v)
        w = np.where(m, t, w)
        m = (d6 >= 0) & (d5 <= d6)
        v = np.where(m, 0.0, v)
        w = np.where(m, 1.0, w)
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        t = d1 / (d1 - d3)
        v = np.where(m, t, v)
        w = np.where(m, 0.0, w)
        m = (d3 >= 0) & (d4 <= d3)
        v = np.where(m, 1.0, v)
        w = np.where(m, 0.0, w)
        m = (d1 <= 0) & (d2 <= 0)
        v = np.where(m, 0.0, v)
        w = np.where(m, 0.0, w)
    bary = np.stack([1.0 - v - w, v, w], axis=1)
    # A degenerate triangle can leave NaN in the interior formula: fall back to its edges.
    bad = ~(np.isfinite(v) & np.isfinite(w))
    if np.any(bad):
        bary[bad] = _degenerate_fallback(p[bad], a[bad], b[bad], c[bad])
        v = bary[:, 1]
        w = bary[:, 2]
    points = a + v[:, None] * ab + w[:, None] * ac
    return points, bary


def _degenerate_fallback(p, a, b, c) -> np.ndarray:
    """Closest point on the three edges of (near-)degenerate triangles, as barycentrics."""
    best = np.full(len(p), np.inf)
    bary = np.zeros((len(p), 3))
    corners = (a, b, c)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        e = corners[j] - corners[i]
        ee = _dot(e, e)
        s = np.where(ee > 0, _dot(p - corners[i], e) / np.where(ee > 0, ee, 1.0), 0.0)
        s = np.clip(s, 0.0, 1.0)
        q = corners[i] + s[:, None] * e
        d = np.linalg.norm(p - q, axis=1)
        better = d < best
        best[better] = d[better]
        row = np.zeros((int(better.sum()), 3))
        row[:, i] = 1 - s[better]
        row[:, j] = s[better]
        bary[better] = row
    return bary


def barycentric_coordinates(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Barycentric coordinates of points with respect to their triangles.

    Parameters
    ----------
    points : (k, 3) float
        Points, ideally in the plane of their triangle (otherwise of their projection).
    triangles : (k, 3, 3) float
        Corners of each triangle.

    Returns
    -------
    (k, 3) float
        Coordinates summing to 1 (not clipped to the triangle).
    """
    points = np.asarray(points, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise BladeCamInputError(f"points: expected (k, 3), got {points.shape}")
    if triangles.shape != (len(points), 3, 3):
        raise BladeCamInputError(
            f"triangles: expected ({len(points)}, 3, 3), got {triangles.shape}"
        )
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    v0, v1, v2 = b - a, c - a, points - a
    d00 = _dot(v0, v0)
    d01 = _dot(v0, v1)
    d11 = _dot(v1, v1)
    d20 = _dot(v2, v0)
    d21 = _dot(v2, v1)
    denom = d00 * d11 - d01 * d01
    safe = np.abs(denom) > GEOMETRY.degenerate_area_mm2**2
    denom = np.where(safe, denom, 1.0)
    v = np.where(safe, (d11 * d20 - d01 * d21) / denom, 1.0 / 3.0)
    w = np.where(safe, (d00 * d21 - d01 * d20) / denom, 1.0 / 3.0)
    return np.stack([1.0 - v - w, v, w], axis=1)


def interpolate(V: np.ndarray, F: np.ndarray, face: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Points (or any per-vertex quantity) at barycentric positions on faces.

    Parameters
    ----------
    V : (n, d) float
        Per-vertex values, e.g. vertex positions ``(n, 3)``.
    F : (m, 3) int
        Triangles.
    face : (k,) int
        Face of each sample.
    bary : (k, 3) float
        Barycentric coordinates of each sample.

    Returns
    -------
    (k, d) float
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    face = np.asarray(face, dtype=np.int64)
    bary = np.asarray(bary, dtype=np.float64)
    if bary.shape != (len(face), 3):
        raise BladeCamInputError(f"bary: expected ({len(face)}, 3), got {bary.shape}")
    if face.size and (face.min() < 0 or face.max() >= len(F)):
        raise BladeCamInputError(f"face: indices must lie in [0, {len(F)})")
    vals = V[F[face]]  # (k, 3, d)
    if vals.ndim == 2:
        return np.einsum("kc,kc->k", vals, bary)
    return np.einsum("kcd,kc->kd", vals, bary)


class MeshQuery:
    """Precomputed closest-point and ray queries on one triangle mesh.

    Parameters
    ----------
    V : (n, 3) float
        Vertices.
    F : (m, 3) int
        Triangles, at least one.
    """

    def __init__(self, V: np.ndarray, F: np.ndarray) -> None:
        V, F = _mesh(V, F)
        if len(F) == 0:
            raise BladeCamInputError("faces: MeshQuery needs at least one triangle, got 0")
        self.vertices = V.copy()
        self.faces = F.copy()
        self.vertices.setflags(write=False)
        self.faces.setflags(write=False)
        tri = V[F]
        self._a = tri[:, 0].copy()
        self._b = tri[:, 1].copy()
        self._c = tri[:, 2].copy()
        centroid = tri.mean(axis=1)
        radius = np.linalg.norm(tri - centroid[:, None, :], axis=2).max(axis=1)
        self._centroid = centroid
        self._centroid_radius = radius
        self._sample_index: tuple[cKDTree, np.ndarray, float] | None = None
        self._face_normals: np.ndarray | None = None
        self._pseudo: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._planes: np.ndarray | None = None
        self._aabb = None

    # ---- surface samples (NumPy search paths) ----------------------------------------
    def _samples(self) -> tuple[cKDTree, np.ndarray, float]:
        """k-d tree of surface samples, their faces, and the cover radius; built on first use.

        Only the NumPy closest-point search and the ray queries need them: with libigl's
        AABB tree a query mesh costs no sampling (2 s saved per 100k-face model).
        """
        if self._sample_index is None:
            tri = np.stack([self._a, self._b, self._c], axis=1)
            samples, sample_face, cover = _face_samples(tri, self._centroid, self._centroid_radius)
            self._sample_index = (cKDTree(samples), sample_face, cover)
        return self._sample_index

    @property
    def _tree(self) -> cKDTree:
        return self._samples()[0]

    @property
    def _sample_face(self) -> np.ndarray:
        return self._samples()[1]

    @property
    def _cover(self) -> float:
        return self._samples()[2]

    # ---- closest points -------------------------------------------------------------
    def closest(
        self,
        points: np.ndarray,
        *,
        signed: bool = False,
        hint_faces: np.ndarray | None = None,
    ) -> ClosestPoints:
        """Exact closest point on the mesh surface for every query point.

        Parameters
        ----------
        points : (k, 3) float
            Query points.
        signed : bool, optional
            Give ``distance`` the sign of the side of the surface (negative behind the
            outward normals, i.e. inside a closed outward-oriented mesh), decided with
            angle-weighted pseudo-normals at vertices and edges (Bærentzen & Aanæs 2005).
        hint_faces : (k,) int, optional
            A guess of each query's closest face (e.g. the answer of the previous ICP
            iteration). It only seeds the upper bound of the NumPy search: the answer
            stays exact whatever the hint, and a good hint makes the query faster. The
            libigl path does not need it.

        Returns
        -------
        ClosestPoints
        """
        P = np.asarray(points, dtype=np.float64)
        if P.ndim != 2 or P.shape[1] != 3:
            raise BladeCamInputError(f"points: expected (k, 3) query points, got {P.shape}")
        if not np.all(np.isfinite(P)):
            raise BladeCamInputError("points: query points contain NaN or inf")
        k_total = len(P)
        hint = None
        if hint_faces is not None:
            hint = np.asarray(hint_faces)
            if hint.shape != (k_total,) or not np.issubdtype(hint.dtype, np.integer):
                raise BladeCamInputError(
                    f"hint_faces: expected ({k_total},) integer face indices, got "
                    f"{hint.shape} {hint.dtype}"
                )
            if hint.size and (hint.min() < 0 or hint.max() >= len(self.faces)):
                raise BladeCamInputError(f"hint_faces: indices must lie in [0, {len(self.faces)})")
        aabb = self._aabb_tree()
        if aabb is not None and k_total:
            best_face, best_bary, best_d2 = self._closest_aabb(aabb, P)
        else:
            best_face, best_bary, best_d2 = self._closest_numpy(P, hint)
        closest_pts = (
            best_bary[:, :1] * self._a[best_face]
            + best_bary[:, 1:2] * self._b[best_face]
            + best_bary[:, 2:] * self._c[best_face]
        )
        distance = np.sqrt(best_d2)
        if signed:
            distance = distance * self._side(P, closest_pts, best_face, best_bary)
        return ClosestPoints(
            points=closest_pts, distance=distance, face=best_face, barycentric=best_bary
        )

    def _aabb_tree(self):
        """The mesh's libigl AABB tree, built on first use; ``None`` without libigl."""
        if not _USE_LIBIGL:
            return None
        if self._aabb is None:
            igl = _libigl()
            if igl is None:
                return None
            tree = igl.AABB()
            tree.init(self.vertices, self.faces)
            self._aabb = tree
        return self._aabb

    def _closest_aabb(self, aabb, P):
        """Closest face from libigl's AABB tree, then our exact point-triangle evaluation.

        Re-evaluating the face libigl picked gives the same barycentric conventions as the
        NumPy path (exact zeros outside the Voronoi region), which the sign test needs.
        """
        # A spatially coherent query order makes the tree walk cache-friendly (~2x).
        order = _coherent_order(P) if len(P) > _SORT_MIN else None
        Q = P if order is None else P[order]
        _, found, _ = aabb.squared_distance(self.vertices, self.faces, Q)
        face = np.empty(len(P), dtype=np.int64)
        if order is None:
            face[:] = found
        else:
            face[order] = found
        pts, bary = closest_point_on_triangles(P, self._a[face], self._b[face], self._c[face])
        d2 = np.sum((P - pts) ** 2, axis=1)
        return face, bary, d2

    def _closest_numpy(self, P, hint):
        """Sample-tree search in NumPy/SciPy (see the module docstring)."""
        k_total = len(P)
        best_d2 = np.full(k_total, np.inf)
        best_face = np.zeros(k_total, dtype=np.int64)
        best_bary = np.zeros((k_total, 3))
        # Spatially coherent query order (leaf order of a KD-tree on the queries) makes the
        # tree searches cache-friendly; results are scattered back by index.
        if k_total > _SORT_MIN:
            order = _coherent_order(P)
        else:
            order = np.arange(k_total)
        skip = np.zeros(0, np.int64)
        if hint is not None:
            self._update(P, order, hint.astype(np.int64)[order], best_d2, best_face, best_bary)
            # A hint already near its query goes straight to the complete ball pass.
            near = best_d2[order] <= (2.0 * self._cover) ** 2
            skip, order = order[near], order[~near]
        n_samples = len(self._sample_face)
        kk = min(_FIRST_K, n_samples)
        unresolved = [skip]
        for start in range(0, order.size, _QUERY_CHUNK):
            idx = order[start : start + _QUERY_CHUNK]
            sd, si = self._tree.query(P[idx], k=kk)
            sd = sd.reshape(len(idx), kk)
            si = si.reshape(len(idx), kk)
            self._candidates(P, idx, self._sample_face[si], best_d2, best_face, best_bary)
            if kk < n_samples:
                proven = np.sqrt(best_d2[idx]) <= sd[:, -1] - self._cover
                unresolved.append(idx[~proven])
        rest = np.concatenate(unresolved)
        # Second pass: every triangle closer than the current best has a sample within
        # best + cover, so a ball query of that radius gives a complete candidate set.
        if rest.size:
            self._ball_pass(P, rest, best_d2, best_face, best_bary)
        return best_face, best_bary, best_d2

    def _lower_bound2(self, Q: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """Squared lower bound of the distance from ``Q[..., :]`` to triangles ``faces``.

        With ``h`` the distance to the triangle's plane and ``g`` the largest signed
        distance of the query to the three edge lines in that plane (zero inside), every
        point of the triangle is at least ``sqrt(h² + g²)`` away: exact in the face and
        edge regions, a little low in the corner regions. Degenerate triangles get 0. A
        relative slack of 1e-9 keeps rounding from discarding the true closest triangle.
        """
        G = self._face_planes()[faces]  # (..., 18)
        dv = Q - G[..., 0:3]
        h = np.einsum("...i,...i->...", dv, G[..., 3:6])
        g = np.einsum("...i,...i->...", dv, G[..., 6:9]) - G[..., 15]
        np.maximum(g, np.einsum("...i,...i->...", dv, G[..., 9:12]) - G[..., 16], out=g)
        np.maximum(g, np.einsum("...i,...i->...", dv, G[..., 12:15]) - G[..., 17], out=g)
        np.maximum(g, 0.0, out=g)
        return (h * h + g * g) * (1.0 - 1e-9)

    def _face_planes(self) -> np.ndarray:
        """Per face: centroid, unit normal, three in-plane outward edge normals, offsets."""
        if self._planes is None:
            n = self._normals()
            corners = (self._a, self._b, self._c)
            G = np.zeros((len(n), 18))
            G[:, 0:3] = self._centroid
            G[:, 3:6] = n
            ok = np.linalg.norm(n, axis=1) > 0.5
            for e in range(3):
                p0, p1 = corners[e], corners[(e + 1) % 3]
                m = _unit(np.cross(p1 - p0, n))  # outward for a counter-clockwise face
                m[~ok] = 0.0
                G[:, 6 + 3 * e : 9 + 3 * e] = m
                G[:, 15 + e] = _dot(m, p0 - self._centroid)
            G[~ok, 3:6] = 0.0
            self._planes = G
        return self._planes

    def _candidates(self, P, idx, faces, best_d2, best_face, best_bary) -> None:
        """Evaluate candidate faces ``faces[i, :]`` of queries ``idx[i]``, cheapest first.

        The candidate with the smallest lower bound is evaluated first; the others only
        where their lower bound beats the distance found.
        """
        lb2 = self._lower_bound2(P[idx, None, :], faces)
        lb2 = np.where(lb2 < best_d2[idx, None], lb2, np.inf)
        rows = np.arange(len(idx))
        j = np.argmin(lb2, axis=1)
        first = np.isfinite(lb2[rows, j])
        self._update(P, idx[first], faces[rows, j][first], best_d2, best_face, best_bary)
        lb2[rows, j] = np.inf
        keep = lb2 < best_d2[idx, None]
        r, c = np.nonzero(keep)
        if r.size:
            self._update(P, idx[r], faces[r, c], best_d2, best_face, best_bary)

    def _ball_pass(self, P, rest, best_d2, best_face, best_bary) -> None:
        """Ball query of radius ``best + cover``: the complete candidate set."""
        radius = np.sqrt(best_d2[rest]) + self._cover + 1e-12
        for idx, rad in self._ball_chunks(P, rest, radius):
            lists = self._tree.query_ball_point(P[idx], r=rad, return_sorted=False)
            lengths = np.fromiter(map(len, lists), dtype=np.int64, count=len(lists))
            if lengths.sum() == 0:
                continue
            samples = np.fromiter(
                itertools.chain.from_iterable(lists), dtype=np.int64, count=lengths.sum()
            )
            q_rep = np.repeat(idx, lengths)
            f_rep = self._sample_face[samples]
            # Cheap bounding-sphere test first, then the tight plane-and-edges bound.
            lower = (
                np.linalg.norm(P[q_rep] - self._centroid[f_rep], axis=1)
                - self._centroid_radius[f_rep]
            )
            near = lower * np.abs(lower) < best_d2[q_rep]
            q_rep, f_rep = q_rep[near], f_rep[near]
            keep = self._lower_bound2(P[q_rep], f_rep) < best_d2[q_rep]
            if np.any(keep):
                self._update(P, q_rep[keep], f_rep[keep], best_d2, best_face, best_bary)

    def _ball_chunks(self, P, rest, radius):
        """Chunks of queries whose ball-query candidate lists have a bounded total size.

        Queries with a ball of at most four cover radii (the usual case near the surface)
        go in fixed chunks; the others are counted first and chunked by their counts.
        """
        near = radius <= 4.0 * self._cover
        idx_near = np.flatnonzero(near)
        for start in range(0, idx_near.size, _NEAR_CHUNK):
            sel = idx_near[start : start + _NEAR_CHUNK]
            yield rest[sel], radius[sel]
        idx_far = np.flatnonzero(~near)
        if idx_far.size == 0:
            return
        counts = self._tree.query_ball_point(
            P[rest[idx_far]], r=radius[idx_far], return_length=True
        )
        cum = np.cumsum(counts)
        start = 0
        while start < idx_far.size:
            base = cum[start - 1] if start else 0
            stop = max(start + 1, int(np.searchsorted(cum, base + _PAIR_CHUNK, side="right")))
            sel = idx_far[start:stop]
            yield rest[sel], radius[sel]
            start = stop

    def _update(self, P, q_rep, f_rep, best_d2, best_face, best_bary) -> None:
        """Evaluate (query, triangle) pairs and keep each query's nearest."""
        pts, bary = closest_point_on_triangles(
            P[q_rep], self._a[f_rep], self._b[f_rep], self._c[f_rep]
        )
        d2 = np.sum((P[q_rep] - pts) ** 2, axis=1)
        # q_rep is grouped by query (runs of equal values): take each run's minimum.
        starts = np.flatnonzero(np.r_[True, q_rep[1:] != q_rep[:-1]])
        run_min = np.minimum.reduceat(d2, starts)
        run_id = np.cumsum(np.r_[False, q_rep[1:] != q_rep[:-1]])
        is_min = d2 == run_min[run_id]
        # First minimum of each run.
        cand = np.flatnonzero(is_min)
        keep = np.r_[True, run_id[cand[1:]] != run_id[cand[:-1]]]
        sel = cand[keep]
        q = q_rep[sel]
        better = d2[sel] < best_d2[q]
        q = q[better]
        sel = sel[better]
        best_d2[q] = d2[sel]
        best_face[q] = f_rep[sel]
        best_bary[q] = bary[sel]

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance to the surface (negative behind the outward normals).

        Parameters
        ----------
        points : (k, 3) float
            Query points.

        Returns
        -------
        (k,) float
        """
        return self.closest(points, signed=True).distance

    def _normals(self) -> np.ndarray:
        if self._face_normals is None:
            self._face_normals = _unit(np.cross(self._b - self._a, self._c - self._a))
        return self._face_normals

    def _pseudo_normals(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Angle-weighted vertex normals, per-face-edge normals (edge opposite corner k)."""
        if self._pseudo is None:
            F = self.faces
            fn = self._normals()
            tri = self.vertices[F]
            vn = np.zeros_like(self.vertices)
            for k in range(3):
                e1 = _unit(tri[:, (k + 1) % 3] - tri[:, k])
                e2 = _unit(tri[:, (k + 2) % 3] - tri[:, k])
                ang = np.arccos(np.clip(_dot(e1, e2), -1.0, 1.0))
                np.add.at(vn, F[:, k], fn * ang[:, None])
            vn = _unit(vn)
            fe = np.stack([F[:, [1, 2]], F[:, [2, 0]], F[:, [0, 1]]], axis=1)  # (m, 3, 2)
            keys, _ = _pair_keys(np.sort(fe.reshape(-1, 2), axis=1))
            _, inverse = np.unique(keys, return_inverse=True)
            inverse = inverse.ravel()
            en = np.zeros((inverse.max() + 1, 3))
            np.add.at(en, inverse, np.repeat(fn, 3, axis=0))
            edge_normal = _unit(en)[inverse].reshape(-1, 3, 3)
            self._pseudo = (vn, edge_normal, fn)
        return self._pseudo

    def _side(self, P, closest_pts, face, bary) -> np.ndarray:
        vn, edge_normal, fn = self._pseudo_normals()
        # Coordinates within rounding of zero count as zero: a closest point on an edge
        # or corner, evaluated from either adjacent face, then gets the same
        # pseudo-normal (inside a face, ~1e-17 from an edge, the edge normal has the
        # face normal's sign anyway).
        zero = np.abs(bary) <= _BARY_ZERO
        nz = zero.sum(axis=1)
        normal = fn[face].copy()
        on_edge = nz == 1
        if np.any(on_edge):
            corner = np.argmax(zero[on_edge], axis=1)
            normal[on_edge] = edge_normal[face[on_edge], corner]
        on_vertex = nz >= 2
        if np.any(on_vertex):
            corner = np.argmax(~zero[on_vertex], axis=1)
            normal[on_vertex] = vn[self.faces[face[on_vertex], corner]]
        side = _dot(P - closest_pts, normal)
        return np.where(side < 0.0, -1.0, 1.0)

    # ---- rays -------------------------------------------------------------------------
    def ray_hits(
        self,
        origins: np.ndarray,
        directions: np.ndarray,
        *,
        max_distance: float,
        both_directions: bool = False,
    ) -> RayHits:
        """Nearest intersection of each ray with the mesh (Möller–Trumbore, exact).

        Rays are marched outwards from the origin in intervals; in each interval the
        candidate triangles are those with a sample point within the interval's half length
        plus the covering radius of its midpoint (then those whose bounding sphere meets the
        segment), so no hit is missed.

        Parameters
        ----------
        origins : (k, 3) float
            Ray origins.
        directions : (k, 3) float
            Ray directions, normalised here (zero vectors are rejected).
        max_distance : float
            Largest distance (mm) along the ray that counts as a hit.
        both_directions : bool, optional
            Also look backwards (negative ``t``); the hit with the smallest ``|t|`` wins.

        Returns
        -------
        RayHits
        """
        orig = np.asarray(origins, dtype=np.float64)
        D = np.asarray(directions, dtype=np.float64)
        if orig.ndim != 2 or orig.shape[1] != 3:
            raise BladeCamInputError(f"origins: expected (k, 3), got {orig.shape}")
        if D.shape != orig.shape:
            raise BladeCamInputError(f"directions: expected {orig.shape}, got {D.shape}")
        if not (np.isfinite(max_distance) and max_distance > 0):
            raise BladeCamInputError(
                f"max_distance: expected a positive finite length, got {max_distance}"
            )
        norm = np.linalg.norm(D, axis=1)
        if np.any(~np.isfinite(norm)) or np.any(norm < GEOMETRY.degenerate_length_mm):
            raise BladeCamInputError("directions: expected finite non-zero vectors")
        D = D / norm[:, None]
        k_total = len(orig)
        best_t = np.full(k_total, np.inf)
        best_face = np.full(k_total, -1, dtype=np.int64)
        best_bary = np.zeros((k_total, 3))
        # A hit point lies within ``cover`` of a sample of its triangle: a ball of radius
        # half-interval + cover around the interval midpoint finds every candidate.
        step = 2.0 * self._cover if self._cover > 0 else max_distance
        active = np.arange(k_total)
        t0 = 0.0
        while active.size and t0 < max_distance:
            t1 = min(t0 + step, max_distance)
            intervals = [(t0, t1)]
            if both_directions:
                intervals.append((-t1, -t0))
            for ta, tb in intervals:
                if not active.size:
                    break
                centres = orig[active] + 0.5 * (ta + tb) * D[active]
                lists = self._tree.query_ball_point(
                    centres, r=0.5 * (tb - ta) + self._cover + 1e-12, return_sorted=False
                )
                counts = np.fromiter(map(len, lists), dtype=np.int64, count=len(lists))
                if counts.sum() == 0:
                    continue
                samples = np.fromiter(
                    itertools.chain.from_iterable(lists), dtype=np.int64, count=counts.sum()
                )
                rays = np.repeat(active, counts)
                faces = self._sample_face[samples]
                # Keep the triangles whose bounding sphere meets the ray segment.
                rel = self._centroid[faces] - orig[rays]
                tc = np.clip(np.einsum("ij,ij->i", rel, D[rays]), ta, tb)
                gap = np.linalg.norm(rel - tc[:, None] * D[rays], axis=1)
                near = gap <= self._centroid_radius[faces] + 1e-12
                rays, faces = rays[near], faces[near]
                for s in range(0, len(rays), _PAIR_CHUNK):
                    r = rays[s : s + _PAIR_CHUNK]
                    f = faces[s : s + _PAIR_CHUNK]
                    hit, t, bary = self._moller_trumbore(orig[r], D[r], f)
                    ok = hit & (np.abs(t) <= max_distance)
                    if not both_directions:
                        ok &= t >= 0.0
                    r, t, f, bary = r[ok], t[ok], f[ok], bary[ok]
                    order = np.lexsort((np.abs(t), r))
                    r, t, f, bary = r[order], t[order], f[order], bary[order]
                    first = np.ones(len(r), dtype=bool)
                    first[1:] = r[1:] != r[:-1]
                    r, t, f, bary = r[first], t[first], f[first], bary[first]
                    better = np.abs(t) < np.abs(best_t[r])
                    best_t[r[better]] = t[better]
                    best_face[r[better]] = f[better]
                    best_bary[r[better]] = bary[better]
            # Every hit with |t| <= t1 has been found: such rays are finished.
            active = active[~(np.abs(best_t[active]) <= t1)]
            t0 = t1
        hit = best_face >= 0
        pts = np.full((k_total, 3), np.nan)
        pts[hit] = orig[hit] + best_t[hit, None] * D[hit]
        return RayHits(hit=hit, face=best_face, barycentric=best_bary, t=best_t, points=pts)

    def _moller_trumbore(self, orig, D, f):
        a = self._a[f]
        e1 = self._b[f] - a
        e2 = self._c[f] - a
        pvec = np.cross(D, e2)
        det = _dot(e1, pvec)
        valid = np.abs(det) > GEOMETRY.degenerate_area_mm2
        inv = np.where(valid, 1.0 / np.where(valid, det, 1.0), 0.0)
        tvec = orig - a
        u = _dot(tvec, pvec) * inv
        qvec = np.cross(tvec, e1)
        v = _dot(D, qvec) * inv
        t = _dot(e2, qvec) * inv
        eps = 1e-12
        hit = valid & (u >= -eps) & (v >= -eps) & (u + v <= 1.0 + eps)
        bary = np.stack([1.0 - u - v, u, v], axis=1)
        return hit, t, bary


def _face_samples(
    tri: np.ndarray, centroid: np.ndarray, radius: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Sample points on the triangles with a common covering radius.

    Triangles whose centroid radius exceeds twice the median are subdivided (regular
    barycentric grid of level ``s``, whose sub-triangle centroids cover the triangle within
    ``radius / s``), so that large triangles do not inflate the bound for everyone.
    """
    target = max(_COVER_FACTOR * float(np.median(radius)), 1e-12)
    levels = np.maximum(1, np.ceil(radius / target)).astype(np.int64)
    levels = np.minimum(levels, 64)
    samples = [centroid[levels == 1]]
    sample_face = [np.flatnonzero(levels == 1)]
    cover = float(radius[levels == 1].max()) if np.any(levels == 1) else 0.0
    for s in np.unique(levels[levels > 1]):
        idx = np.flatnonzero(levels == s)
        # Sub-triangle centroids of the level-s subdivision, upward and downward ones.
        grid = []
        for i in range(s):
            for j in range(s - i):
                grid.append(((i + 1 / 3) / s, (j + 1 / 3) / s))
                if i + j < s - 1:
                    grid.append(((i + 2 / 3) / s, (j + 2 / 3) / s))
        uv = np.asarray(grid)
        bary = np.stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)  # (g, 3)
        pts = np.einsum("gc,fcd->fgd", bary, tri[idx])  # (f, g, 3)
        samples.append(pts.reshape(-1, 3))
        sample_face.append(np.repeat(idx, len(uv)))
        # Each sub-triangle is the triangle scaled by 1/s: its centroid radius is radius/s.
        cover = max(cover, float(radius[idx].max()) / s)
    return np.concatenate(samples), np.concatenate(sample_face), cover
