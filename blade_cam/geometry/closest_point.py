"""Exact closest points, signed distances and ray casts on a triangle mesh: one structure.

:class:`MeshQuery` is blade_cam's only spatial query on a mesh, shared by registration,
reconstruction, the gouge check, clipping, links, set-ups and the simulation, so that they
agree on what is inside the part. It stands on libigl's AABB tree (libigl 2.6, a required
dependency):

- :meth:`MeshQuery.closest`: the tree picks each query's closest triangle; our exact
  point-triangle routine (Ericson, *Real-Time Collision Detection*, 5.1.5) re-evaluates it,
  so barycentric coordinates are exactly zero outside the face's Voronoi region, and the
  sign is the angle-weighted pseudo-normal's (Bærentzen & Aanæs 2005) at the face, edge or
  vertex the closest point lies on;
- :meth:`MeshQuery.signed_distance`: the same query, clipped at an optional upper bound
  (libigl's own ``signed_distance`` gave a wrong sign at some crease edges far away);
- :meth:`MeshQuery.clearance`: ``signed distance − need``, capped, for tool checks;
- :meth:`MeshQuery.ray_hits`: libigl's ``AABB.intersect_ray_first`` (both directions on
  request).

The former NumPy/SciPy fallback (a k-d tree over surface samples with a covering-radius
search and a ray march) and the cam's own bounded-distance search are gone: measured on the
tiny repair case (6.7k faces, 49.7k ball centres of ``repair.cl``, CPU seconds on a shared
2-core machine), the bounded k-d search took 2.30 s, this query 0.28 s with the same
distances (within 2e-14 mm) and signs.
"""

from __future__ import annotations

from dataclasses import dataclass

import igl
import numpy as np
from scipy.spatial import cKDTree

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.mesh_ops import _mesh, _pair_keys, _unit, consistent_winding
from blade_cam.tolerances import GEOMETRY

#: Barycentric coordinates this small count as zero in the sign test.
_BARY_ZERO = 1e-12
#: Rays start this far behind their origin, so that libigl finds hits at t = 0 (mm).
_RAY_BACKOFF_MM = 1e-7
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
    """Precomputed closest-point, signed-distance and ray queries on one triangle mesh.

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
        self.vertices = np.ascontiguousarray(V, dtype=np.float64).copy()
        self.faces = np.ascontiguousarray(F, dtype=np.int64).copy()
        self.vertices.setflags(write=False)
        self.faces.setflags(write=False)
        tri = self.vertices[self.faces]
        self._a = tri[:, 0].copy()
        self._b = tri[:, 1].copy()
        self._c = tri[:, 2].copy()
        self._face_normals: np.ndarray | None = None
        self._sign_faces: np.ndarray | None = None
        self._pseudo: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._aabb = None

    def _tree(self):
        """The AABB tree (libigl) of the mesh, built on first use."""
        if self._aabb is None:
            tree = igl.AABB()
            tree.init(self.vertices, self.faces)
            self._aabb = tree
        return self._aabb

    @staticmethod
    def _points(points, name: str = "points") -> np.ndarray:
        P = np.asarray(points, dtype=np.float64)
        if P.ndim != 2 or P.shape[1] != 3:
            raise BladeCamInputError(f"{name}: expected (k, 3) query points, got {P.shape}")
        if not np.all(np.isfinite(P)):
            raise BladeCamInputError(f"{name}: query points contain NaN or inf")
        return np.ascontiguousarray(P)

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
            A guess of each query's closest face. Checked and accepted for the callers that
            have one; the AABB tree does not need it (the answer is exact either way).

        Returns
        -------
        ClosestPoints
        """
        P = self._points(points)
        k_total = len(P)
        if hint_faces is not None:
            hint = np.asarray(hint_faces)
            if hint.shape != (k_total,) or not np.issubdtype(hint.dtype, np.integer):
                raise BladeCamInputError(
                    f"hint_faces: expected ({k_total},) integer face indices, got "
                    f"{hint.shape} {hint.dtype}"
                )
            if hint.size and (hint.min() < 0 or hint.max() >= len(self.faces)):
                raise BladeCamInputError(f"hint_faces: indices must lie in [0, {len(self.faces)})")
        if k_total == 0:
            z = np.zeros((0, 3))
            return ClosestPoints(z, np.zeros(0), np.zeros(0, np.int64), z.copy())
        face = self._closest_faces(P)
        pts, bary = closest_point_on_triangles(P, self._a[face], self._b[face], self._c[face])
        distance = np.sqrt(np.sum((P - pts) ** 2, axis=1))
        if signed:
            distance = distance * self._side(P, pts, face, bary)
        return ClosestPoints(points=pts, distance=distance, face=face, barycentric=bary)

    def closest_on_faces(self, points: np.ndarray, faces: np.ndarray) -> ClosestPoints:
        """Exact closest point of every query on one given triangle each (no tree search).

        For the inner iterations of a fit whose model has moved little since its last
        :meth:`closest` (the faces are those answers): the point on the same face, exact on
        that face, in ~1/5 of the time of a tree query plus the tree's rebuild. A query
        whose true closest face has changed gets a point at a distance at least the true
        one.

        Parameters
        ----------
        points : (k, 3) float
            Query points.
        faces : (k,) int
            Triangle of each query.

        Returns
        -------
        ClosestPoints
            Unsigned distances.
        """
        P = self._points(points)
        face = np.asarray(faces)
        if face.shape != (len(P),) or not np.issubdtype(face.dtype, np.integer):
            raise BladeCamInputError(
                f"faces: expected ({len(P)},) integer face indices, got {face.shape} {face.dtype}"
            )
        if face.size and (face.min() < 0 or face.max() >= len(self.faces)):
            raise BladeCamInputError(f"faces: indices must lie in [0, {len(self.faces)})")
        face = face.astype(np.int64, copy=False)
        pts, bary = closest_point_on_triangles(P, self._a[face], self._b[face], self._c[face])
        distance = np.sqrt(np.sum((P - pts) ** 2, axis=1))
        return ClosestPoints(points=pts, distance=distance, face=face, barycentric=bary)

    def _closest_faces(self, P: np.ndarray) -> np.ndarray:
        """Closest face of every query from libigl's AABB tree."""
        # A spatially coherent query order makes the tree walk cache-friendly (~2x).
        order = _coherent_order(P) if len(P) > _SORT_MIN else None
        Q = P if order is None else np.ascontiguousarray(P[order])
        _, found, _ = self._tree().squared_distance(self.vertices, self.faces, Q)
        face = np.empty(len(P), dtype=np.int64)
        if order is None:
            face[:] = found
        else:
            face[order] = found
        return face

    def signed_distance(
        self, points: np.ndarray, *, upper_bound: float | None = None
    ) -> np.ndarray:
        """Signed distance to the surface (negative behind the outward normals).

        Parameters
        ----------
        points : (k, 3) float
            Query points.
        upper_bound : float, optional
            Only distances up to this are needed: larger ones come back as
            ``± upper_bound``. Same pseudo-normal sign as :meth:`closest` (it is
            :meth:`closest`, clipped).

        Returns
        -------
        (k,) float

        Notes
        -----
        libigl's own ``signed_distance`` (pseudo-normal sign, pruned by the bound) was
        used here before. Its sign is wrong where a far query's closest point lies on a
        crease edge it takes for the inside of one face: three points 50–67 mm outside a
        decimated blade read −4 mm (``tests/data/igl_pseudonormal_sign_patch.npz``, 17
        faces of it), a rapid judged inside the part. It was also slower: it builds its
        own tree on every call (20,000 points, 17k faces: 0.98 s against 0.85 s for the
        cached tree's exact query far from the part, 0.17 s against 0.12 s near it).
        """
        if upper_bound is None:
            return self.closest(points, signed=True).distance
        ub = float(upper_bound)
        if not (np.isfinite(ub) and ub > 0):
            raise BladeCamInputError(f"upper_bound: expected a positive length, got {upper_bound}")
        return np.clip(self.closest(points, signed=True).distance, -ub, ub)

    def clearance(self, points: np.ndarray, need, *, cap_mm: float = 0.25) -> np.ndarray:
        """``signed distance − need`` per point, exact up to ``cap_mm`` and capped there.

        Parameters
        ----------
        points : (k, 3) float
        need : float or (k,) float
            Distance each point must keep (e.g. the ball radius for ball centres).
        cap_mm : float
            Clearances above this are reported as ``cap_mm`` (a lower bound).

        Returns
        -------
        (k,) float
            Negative where the point is closer than ``need`` (or inside the part).
        """
        P = self._points(points)
        need = np.broadcast_to(np.asarray(need, dtype=np.float64), (len(P),))
        if len(P) == 0:
            return np.zeros(0)
        bound = float(np.max(need)) + float(cap_mm)
        d = self.signed_distance(P, upper_bound=max(bound, 1e-9))
        return np.minimum(d - need, cap_mm)

    def _winding(self) -> np.ndarray:
        """The faces the sign rule uses: wound consistently, each patch as most of it is.

        A triangle turned over (mixed winding) would flip the pseudo-normal sign around
        it and cancel its edges' normals; :func:`consistent_winding` turns it back (an
        already consistent mesh, the usual case, is used as given: one O(m) check).
        """
        if self._sign_faces is None:
            F = consistent_winding(self.vertices, self.faces)
            if np.array_equal(F, self.faces):
                F = self.faces
            else:
                F = np.ascontiguousarray(F)
                F.setflags(write=False)
            self._sign_faces = F
        return self._sign_faces

    def _normals(self) -> np.ndarray:
        """Unit normals of the faces as :meth:`_winding` winds them (rows as given)."""
        if self._face_normals is None:
            n = _unit(np.cross(self._b - self._a, self._c - self._a))
            W = self._winding()
            if W is not self.faces:
                t = self.vertices[W]
                n = _unit(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]))
            self._face_normals = n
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
        """Nearest intersection of each ray with the mesh (libigl's AABB ray cast).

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
        if not np.all(np.isfinite(orig)):
            raise BladeCamInputError("origins: contain NaN or inf")
        norm = np.linalg.norm(D, axis=1)
        if np.any(~np.isfinite(norm)) or np.any(norm < GEOMETRY.degenerate_length_mm):
            raise BladeCamInputError("directions: expected finite non-zero vectors")
        D = np.ascontiguousarray(D / norm[:, None])
        orig = np.ascontiguousarray(orig)
        k = len(orig)
        best_t = np.full(k, np.inf)
        best_face = np.full(k, -1, dtype=np.int64)
        best_bary = np.zeros((k, 3))
        if k == 0:
            return RayHits(best_face >= 0, best_face, best_bary, best_t, np.zeros((0, 3)))
        ways = (1.0, -1.0) if both_directions else (1.0,)
        # libigl counts only hits strictly ahead of the origin: each ray starts a hair
        # behind it, so that a triangle through the origin (t = 0) is hit as before.
        back = _RAY_BACKOFF_MM
        for sign in ways:
            face, t, uv = self._tree().intersect_ray_first(
                self.vertices,
                self.faces,
                np.ascontiguousarray(orig - back * sign * D),
                np.ascontiguousarray(sign * D),
                min_t=float(max_distance) + back,
            )
            t = np.maximum(t - back, 0.0)
            ok = (face >= 0) & np.isfinite(t) & (t <= max_distance)
            better = ok & (t < np.abs(best_t))
            best_t[better] = sign * t[better]
            best_face[better] = face[better]
            best_bary[better] = np.stack(
                [1.0 - uv[better, 0] - uv[better, 1], uv[better, 0], uv[better, 1]], axis=1
            )
        hit = best_face >= 0
        # libigl's hit parameters carry ~1e-8 rounding: re-evaluate the face it found in
        # double precision (Möller–Trumbore), keeping libigl's where a hit on an edge
        # falls just outside the face by rounding.
        idx = np.flatnonzero(hit)
        if idx.size:
            ok, t, bary = self._moller_trumbore(orig[idx], D[idx], best_face[idx])
            good = ok & (np.abs(t - best_t[idx]) < 1e-6)
            best_t[idx[good]] = t[good]
            best_bary[idx[good]] = bary[good]
        pts = np.full((k, 3), np.nan)
        pts[hit] = orig[hit] + best_t[hit, None] * D[hit]
        return RayHits(hit=hit, face=best_face, barycentric=best_bary, t=best_t, points=pts)

    def _moller_trumbore(self, orig, D, f):
        """Exact ray-triangle test of rays ``(orig, D)`` against faces ``f``, row by row."""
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
        eps = _BARY_ZERO
        hit = valid & (u >= -eps) & (v >= -eps) & (u + v <= 1.0 + eps)
        return hit, t, np.stack([1.0 - u - v, u, v], axis=1)
