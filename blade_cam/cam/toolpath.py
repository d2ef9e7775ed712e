"""Toolpaths bound to a mesh: cutter contacts as (face, barycentric) and axes in face frames.

The deformed blade keeps the nominal mesh topology, so a path programmed once on the nominal
is stored against the triangles, not in space: each cutter-contact (CC) point is a face index
and barycentric coordinates, each tool axis is expressed in the local orthonormal frame of
its face (``e1`` = first edge normalised, ``e3`` = face normal, ``e2 = e3 × e1``). Evaluating
the same :class:`BoundToolpath` on any mesh with the same faces gives the path on that mesh,
the axes turning with the local surface (Su et al., Section 4.3: toolpaths transferred
adaptively thanks to the shared topology).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from blade_cam.cam.program import Motion
from blade_cam.cam.tools import BallEndMill
from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery, interpolate
from blade_cam.geometry.mesh_ops import vertex_normals
from blade_cam.io.atomic import atomic_output
from blade_cam.io.validation import as_mesh, as_points
from blade_cam.tolerances import GEOMETRY, TOOLPATH

__all__ = [
    "BoundToolpath",
    "MeshFingerprint",
    "Motion",
    "PathGeometry",
    "bind",
    "bind_tips",
    "centre_directions_local",
    "check_topology",
    "concatenate_toolpaths",
    "evaluate",
    "face_frames",
    "load_toolpath",
    "pass_floor",
    "save_toolpath",
]

_FORMAT_VERSION = 1


@dataclass(frozen=True)
class MeshFingerprint:
    """Identity of a mesh topology: vertex count, face count and a hash of the faces.

    Attributes
    ----------
    n_vertices : int
    n_faces : int
    faces_sha256 : str
        SHA-256 of the faces as contiguous little-endian int64.
    """

    n_vertices: int
    n_faces: int
    faces_sha256: str

    @classmethod
    def of(cls, n_vertices: int, F: np.ndarray) -> MeshFingerprint:
        """Fingerprint of faces ``F`` (m, 3) on ``n_vertices`` vertices."""
        F = np.ascontiguousarray(np.asarray(F, dtype="<i8"))
        return cls(int(n_vertices), int(len(F)), hashlib.sha256(F.tobytes()).hexdigest())


@dataclass(frozen=True)
class PathGeometry:
    """A bound toolpath evaluated on one mesh.

    Attributes
    ----------
    contact : (k, 3) float
        Cutter-contact points (lifted by the path's ``offset_mm`` along the normal).
    normal : (k, 3) float
        Unit direction from the surface point to the ball centre: the interpolated vertex
        normal, or the path's ``centre_local`` turned with its face when set (a settled
        path, :func:`blade_cam.cam.gouge.settle`).
    axis : (k, 3) float
        Unit tool axes (tip towards spindle).
    centre : (k, 3) float
        Ball centres, ``contact + r · normal``.
    tip : (k, 3) float
        Ball tips, ``centre − r · axis``.
    """

    contact: np.ndarray
    normal: np.ndarray
    axis: np.ndarray
    centre: np.ndarray
    tip: np.ndarray

    def __len__(self) -> int:
        return int(self.contact.shape[0])


def _arr(value, *, name: str, dtype, shape_tail: tuple[int, ...], k: int | None):
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise BladeCamInputError(f"BoundToolpath.{name}: not numeric ({exc})") from None
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        tail = "".join(f", {s}" for s in shape_tail)
        raise BladeCamInputError(f"BoundToolpath.{name}: expected (k{tail}), got {arr.shape}")
    if k is not None and arr.shape[0] != k:
        raise BladeCamInputError(
            f"BoundToolpath.{name}: expected {k} entries (one per point), got {arr.shape[0]}"
        )
    if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
        raise BladeCamInputError(f"BoundToolpath.{name}: contains NaN or infinite values")
    arr = np.ascontiguousarray(arr)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class BoundToolpath:
    """A toolpath bound to the triangles of a mesh.

    Parameters
    ----------
    face : (k,) int64
        Face of each cutter-contact point.
    barycentric : (k, 3) float
        Barycentric coordinates in ``face`` (each row sums to 1).
    axis_local : (k, 3) float
        Unit tool axis in the face's local frame (see :func:`face_frames`).
    motion : (k,) int8
        :class:`Motion` of the move *to* each point. Within a pass the points are FEED; the
        first point of every pass is RAPID ("approach here"): the links between passes
        (leads, retracts) are made by :func:`blade_cam.cam.clipping.clip_to_region`.
    feed_mm_per_min : (k,) float
        Feed of each point (> 0 on feed moves).
    pass_id : (k,) int64
        Pass of each point; a pass is a run of equal ids.
    tool : BallEndMill
        Cutter the path was made for.
    name : str
        Name of the path (strategy).
    offset_mm : (k,) float, optional
        Lift of the contact point along the surface normal (roughing layers leave stock);
        default zeros.
    topology : MeshFingerprint, optional
        Topology of the mesh the path was bound on. :func:`bind` always sets it; evaluating
        or transferring onto a mesh with other faces is then refused.
    centre_local : (k, 3) float, optional
        Unit direction from the contact to the ball centre in the face's local frame. When
        absent the direction is the interpolated vertex normal; :func:`blade_cam.cam.gouge.
        settle` sets it so that the ball touches the facets without cutting into them (on a
        face interior the direction is then the face normal), and it turns with the face.
    """

    face: np.ndarray
    barycentric: np.ndarray
    axis_local: np.ndarray
    motion: np.ndarray
    feed_mm_per_min: np.ndarray
    pass_id: np.ndarray
    tool: BallEndMill
    name: str = ""
    offset_mm: np.ndarray | None = None
    topology: MeshFingerprint | None = field(default=None)
    centre_local: np.ndarray | None = None

    def __post_init__(self) -> None:
        face = _arr(self.face, name="face", dtype=np.int64, shape_tail=(), k=None)
        k = face.shape[0]
        bary = _arr(self.barycentric, name="barycentric", dtype=np.float64, shape_tail=(3,), k=k)
        axis = _arr(self.axis_local, name="axis_local", dtype=np.float64, shape_tail=(3,), k=k)
        motion = _arr(self.motion, name="motion", dtype=np.int64, shape_tail=(), k=k)
        feed = _arr(
            self.feed_mm_per_min, name="feed_mm_per_min", dtype=np.float64, shape_tail=(), k=k
        )
        pass_id = _arr(self.pass_id, name="pass_id", dtype=np.int64, shape_tail=(), k=k)
        offset = _arr(
            np.zeros(k) if self.offset_mm is None else self.offset_mm,
            name="offset_mm",
            dtype=np.float64,
            shape_tail=(),
            k=k,
        )
        centre = None
        if self.centre_local is not None:
            centre = _arr(
                self.centre_local, name="centre_local", dtype=np.float64, shape_tail=(3,), k=k
            )
            if k and np.any(np.abs(np.linalg.norm(centre, axis=1) - 1.0) > 1e-6):
                raise BladeCamInputError("BoundToolpath.centre_local: expected unit vectors")
        if not isinstance(self.tool, BallEndMill):
            raise BladeCamInputError(
                f"BoundToolpath.tool: expected a BallEndMill, got {type(self.tool).__name__}"
            )
        if self.topology is not None and not isinstance(self.topology, MeshFingerprint):
            raise BladeCamInputError(
                "BoundToolpath.topology: expected a MeshFingerprint or None, got "
                f"{type(self.topology).__name__}"
            )
        if k:
            if face.min() < 0 or (
                self.topology is not None and face.max() >= self.topology.n_faces
            ):
                raise BladeCamInputError("BoundToolpath.face: face index out of range")
            sums = bary.sum(axis=1)
            off = np.abs(sums - 1.0) > TOOLPATH.barycentric_tolerance
            if np.any(off):
                bad = int(np.flatnonzero(off)[0])
                raise BladeCamInputError(
                    f"BoundToolpath.barycentric: point {bad} sums to {sums[bad]:.9g}, expected 1"
                )
            norms = np.linalg.norm(axis, axis=1)
            off = np.abs(norms - 1.0) > 1e-6
            if np.any(off):
                bad = int(np.flatnonzero(off)[0])
                raise BladeCamInputError(
                    f"BoundToolpath.axis_local: point {bad} has |axis| = {norms[bad]:.9g}, "
                    "expected a unit vector"
                )
            if not np.all(np.isin(motion, (Motion.RAPID, Motion.FEED))):
                bad = int(np.flatnonzero(~np.isin(motion, (Motion.RAPID, Motion.FEED)))[0])
                raise BladeCamInputError(
                    f"BoundToolpath.motion: point {bad} has code {motion[bad]}, expected 0 "
                    "(RAPID) or 1 (FEED)"
                )
            bad_feed = (motion == Motion.FEED) & (feed <= 0) | (feed < 0)
            if np.any(bad_feed):
                bad = int(np.flatnonzero(bad_feed)[0])
                raise BladeCamInputError(
                    f"BoundToolpath.feed_mm_per_min: point {bad} has feed {feed[bad]}, "
                    "expected > 0 on feed moves and >= 0 everywhere"
                )
        motion8 = motion.astype(np.int8)
        motion8.setflags(write=False)
        object.__setattr__(self, "face", face)
        object.__setattr__(self, "barycentric", bary)
        object.__setattr__(self, "axis_local", axis)
        object.__setattr__(self, "motion", motion8)
        object.__setattr__(self, "feed_mm_per_min", feed)
        object.__setattr__(self, "pass_id", pass_id)
        object.__setattr__(self, "offset_mm", offset)
        object.__setattr__(self, "centre_local", centre)
        object.__setattr__(self, "name", str(self.name))

    def __len__(self) -> int:
        return int(self.face.shape[0])

    @property
    def n_points(self) -> int:
        """Number of cutter-contact points ``k``."""
        return len(self)

    @property
    def n_passes(self) -> int:
        """Number of passes (runs of equal ``pass_id``)."""
        if not len(self):
            return 0
        return int(1 + np.count_nonzero(np.diff(self.pass_id) != 0))


def face_frames(V: np.ndarray, F: np.ndarray, face: np.ndarray | None = None) -> np.ndarray:
    """Local orthonormal frames of faces.

    Parameters
    ----------
    V : (n, 3) float
        Vertices.
    F : (m, 3) int
        Triangles.
    face : (k,) int, optional
        Faces whose frames are wanted; default all.

    Returns
    -------
    (k, 3, 3) float
        Rows ``e1`` (first edge ``v1 − v0`` normalised), ``e2 = e3 × e1``, ``e3`` (unit face
        normal). A vector ``a`` has local coordinates ``frames @ a``; ``local @ frames``
        maps back.

    Raises
    ------
    BladeCamInputError
        A degenerate face (zero edge or zero area).
    """
    tri = V[F] if face is None else V[F[face]]
    e1 = tri[:, 1] - tri[:, 0]
    n = np.cross(e1, tri[:, 2] - tri[:, 0])
    l1 = np.linalg.norm(e1, axis=1)
    ln = np.linalg.norm(n, axis=1)
    bad = (l1 <= GEOMETRY.degenerate_length_mm) | (ln <= GEOMETRY.degenerate_area_mm2)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        fi = i if face is None else int(face[i])
        raise BladeCamInputError(f"faces: face {fi} is degenerate, it has no local frame")
    e1 = e1 / l1[:, None]
    e3 = n / ln[:, None]
    e2 = np.cross(e3, e1)
    return np.stack([e1, e2, e3], axis=1)


def check_topology(path: BoundToolpath, V: np.ndarray, F: np.ndarray) -> None:
    """Refuse a mesh whose topology differs from the one ``path`` was bound on.

    Parameters
    ----------
    path : BoundToolpath
    V : (n, 3) float
    F : (m, 3) int

    Raises
    ------
    BladeCamInputError
        Different vertex count, face count or faces; or a face index out of range when the
        path carries no fingerprint.
    """
    if not isinstance(path, BoundToolpath):
        raise BladeCamInputError(f"path: expected a BoundToolpath, got {type(path).__name__}")
    fp = path.topology
    if fp is None:
        if len(path) and int(path.face.max()) >= len(F):
            raise BladeCamInputError(
                f"faces: the path uses face {int(path.face.max())} but the mesh has {len(F)}"
            )
        return
    if len(V) != fp.n_vertices or len(F) != fp.n_faces:
        raise BladeCamInputError(
            f"mesh: the toolpath {path.name!r} was bound on a mesh of {fp.n_vertices} vertices "
            f"and {fp.n_faces} faces, got {len(V)} and {len(F)} (the deformed model must keep "
            "the nominal topology)"
        )
    if MeshFingerprint.of(len(V), F).faces_sha256 != fp.faces_sha256:
        raise BladeCamInputError(
            f"faces: the toolpath {path.name!r} was bound on a mesh with other faces (same "
            "counts, different triangles): the deformed model must keep the nominal topology"
        )


def evaluate(
    path: BoundToolpath, V: np.ndarray, F: np.ndarray, *, normals: np.ndarray | None = None
) -> PathGeometry:
    """Evaluate a bound toolpath on a mesh of its topology.

    Parameters
    ----------
    path : BoundToolpath
    V : (n, 3) float
        Vertices of the mesh (nominal or deformed).
    F : (m, 3) int
        Its triangles, the ones the path was bound on.
    normals : (n, 3) float, optional
        Unit vertex normals of ``V`` if already known (default area-weighted).

    Returns
    -------
    PathGeometry
        ``contact = Σ bᵢ vᵢ + offset · normal``, ``normal`` = normalised interpolated vertex
        normal, ``axis = axis_local @ frame``, ``centre = contact + r · normal``,
        ``tip = centre − r · axis``.
    """
    V, F = as_mesh(V, F, name="mesh")
    check_topology(path, V, F)
    if normals is None:
        N = vertex_normals(V, F) if path.centre_local is None else V
    else:
        N = np.asarray(normals, dtype=np.float64)
    if N.shape != V.shape:
        raise BladeCamInputError(f"normals: expected {V.shape}, got {N.shape}")
    r = path.tool.radius_mm
    face, bary = path.face, path.barycentric
    surface = interpolate(V, F, face, bary)
    frames = face_frames(V, F, face)
    if path.centre_local is not None:
        normal = np.einsum("kj,kjd->kd", path.centre_local, frames)
    else:
        normal = interpolate(N, F, face, bary)
    ln = np.linalg.norm(normal, axis=1)
    bad = ln <= GEOMETRY.degenerate_length_mm
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise BladeCamInputError(
            f"mesh: the vertex normals cancel at toolpath point {i} (face {int(face[i])})"
        )
    normal = normal / ln[:, None]
    axis = np.einsum("kj,kjd->kd", path.axis_local, frames)
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    contact = surface + path.offset_mm[:, None] * normal
    centre = contact + r * normal
    tip = centre - r * axis
    for a in (contact, normal, axis, centre, tip):
        a.setflags(write=False)
    return PathGeometry(contact=contact, normal=normal, axis=axis, centre=centre, tip=tip)


def pass_floor(offset_mm, pass_id) -> np.ndarray:
    """The smallest offset of each point's pass: the stock the pass is designed to leave.

    A roughing layer stands its layer offset above the surface, a finishing pass 0; the
    lifts :func:`blade_cam.cam.gouge.settle` adds where a ball would cut a facet only ever
    add, so the smallest offset of a pass (a run of equal ``pass_id``) is its design.

    Parameters
    ----------
    offset_mm : (k,) float
    pass_id : (k,) int

    Returns
    -------
    (k,) float
    """
    offset = np.asarray(offset_mm, dtype=np.float64)
    pid = np.asarray(pass_id)
    if len(pid) == 0:
        return np.zeros(0)
    start = np.flatnonzero(np.r_[True, pid[1:] != pid[:-1]])
    return np.repeat(np.minimum.reduceat(offset, start), np.diff(np.r_[start, len(pid)]))


def _defaults(k: int, tool: BallEndMill, motion, feed, pass_id, offset):
    motion = np.full(k, int(Motion.FEED), np.int8) if motion is None else motion
    feed = np.full(k, tool.feed_mm_per_min) if feed is None else feed
    pass_id = np.zeros(k, np.int64) if pass_id is None else pass_id
    offset = np.zeros(k) if offset is None else offset
    return motion, feed, pass_id, offset


def bind(
    points_cc: np.ndarray,
    axes: np.ndarray,
    V: np.ndarray,
    F: np.ndarray,
    *,
    tool: BallEndMill,
    motion: np.ndarray | None = None,
    feed_mm_per_min: np.ndarray | None = None,
    pass_id: np.ndarray | None = None,
    offset_mm: np.ndarray | None = None,
    name: str = "",
    max_distance_mm: float | None = None,
    query: MeshQuery | None = None,
) -> BoundToolpath:
    """Bind cutter-contact points and tool axes to the closest points of a mesh.

    Parameters
    ----------
    points_cc : (k, 3) float
        Cutter-contact points (on or near the surface).
    axes : (k, 3) float
        Tool axes (tip towards spindle), normalised here.
    V : (n, 3) float
    F : (m, 3) int
    tool : BallEndMill
    motion : (k,) int, optional
        Default all FEED.
    feed_mm_per_min : (k,) float, optional
        Default the tool's cutting feed.
    pass_id : (k,) int, optional
        Default 0.
    offset_mm : (k,) float, optional
        Lift along the normal kept with each point; default 0.
    name : str
    max_distance_mm : float, optional
        Refuse points farther than this from the surface.
    query : MeshQuery, optional
        Precomputed query of ``(V, F)``.

    Returns
    -------
    BoundToolpath
        The contacts are projected onto the surface (their distance is dropped).
    """
    V, F = as_mesh(V, F, name="mesh")
    P = as_points(points_cc, name="points_cc")
    A = as_points(axes, name="axes")
    if A.shape != P.shape:
        raise BladeCamInputError(f"axes: expected {P.shape} (one per point), got {A.shape}")
    la = np.linalg.norm(A, axis=1)
    if np.any(la <= GEOMETRY.degenerate_length_mm):
        raise BladeCamInputError(f"axes: axis {int(np.argmin(la))} is the zero vector")
    A = A / la[:, None]
    q = MeshQuery(V, F) if query is None else query
    cp = q.closest(P)
    if max_distance_mm is not None and len(P) and cp.distance.max() > max_distance_mm:
        i = int(np.argmax(cp.distance))
        raise BladeCamInputError(
            f"points_cc: point {i} is {cp.distance[i]:.4f} mm from the surface, more than "
            f"max_distance_mm={max_distance_mm}"
        )
    frames = face_frames(V, F, cp.face)
    local = np.einsum("kjd,kd->kj", frames, A)
    motion, feed, pass_id, offset = _defaults(
        len(P), tool, motion, feed_mm_per_min, pass_id, offset_mm
    )
    return BoundToolpath(
        face=cp.face,
        barycentric=cp.barycentric,
        axis_local=local,
        motion=motion,
        feed_mm_per_min=feed,
        pass_id=pass_id,
        tool=tool,
        name=name,
        offset_mm=offset,
        topology=MeshFingerprint.of(len(V), F),
    )


def bind_tips(
    tips: np.ndarray,
    axes: np.ndarray,
    V: np.ndarray,
    F: np.ndarray,
    *,
    tool: BallEndMill,
    motion: np.ndarray | None = None,
    feed_mm_per_min: np.ndarray | None = None,
    pass_id: np.ndarray | None = None,
    name: str = "",
    max_distance_mm: float | None = None,
    query: MeshQuery | None = None,
) -> BoundToolpath:
    """Bind cutter locations (ball tips and axes, e.g. imported CLDATA) to a mesh.

    The ball centre ``tip + r · axis`` is projected onto the surface; the contact is the
    closest point, ``offset_mm`` = signed distance − r and ``centre_local`` the direction
    from the contact to the centre, so that :func:`evaluate` on the same mesh gives back
    the same ball centre and tip (to rounding).

    Parameters
    ----------
    tips : (k, 3) float
        Ball tips.
    axes : (k, 3) float
        Tool axes.
    V, F, tool, motion, feed_mm_per_min, pass_id, name, query
        As in :func:`bind`.
    max_distance_mm : float, optional
        Refuse centres farther than ``r + max_distance_mm`` from the surface.

    Returns
    -------
    BoundToolpath
    """
    V, F = as_mesh(V, F, name="mesh")
    T = as_points(tips, name="tips")
    A = as_points(axes, name="axes")
    if A.shape != T.shape:
        raise BladeCamInputError(f"axes: expected {T.shape} (one per tip), got {A.shape}")
    la = np.linalg.norm(A, axis=1)
    if np.any(la <= GEOMETRY.degenerate_length_mm):
        raise BladeCamInputError(f"axes: axis {int(np.argmin(la))} is the zero vector")
    A = A / la[:, None]
    q = MeshQuery(V, F) if query is None else query
    r = tool.radius_mm
    centre = T + r * A
    cp = q.closest(centre, signed=True)
    offset = cp.distance - r
    if max_distance_mm is not None and len(T) and np.abs(offset).max() > max_distance_mm:
        i = int(np.argmax(np.abs(offset)))
        raise BladeCamInputError(
            f"tips: cutter location {i} is {offset[i]:.4f} mm off the surface, more than "
            f"max_distance_mm={max_distance_mm}"
        )
    frames = face_frames(V, F, cp.face)
    v = centre - cp.points
    lv = np.linalg.norm(v, axis=1)
    # Outward unit direction from the contact to the centre (the face normal when the
    # centre lies on the surface), so that contact + (offset + r) · u is the centre.
    sign = np.where(cp.distance < 0, -1.0, 1.0)
    u = np.where(
        (lv > GEOMETRY.degenerate_length_mm)[:, None],
        sign[:, None] * v / np.maximum(lv, 1e-300)[:, None],
        frames[:, 2],
    )
    motion, feed, pass_id, offset = _defaults(
        len(T), tool, motion, feed_mm_per_min, pass_id, offset
    )
    return BoundToolpath(
        face=cp.face,
        barycentric=cp.barycentric,
        axis_local=np.einsum("kjd,kd->kj", frames, A),
        motion=motion,
        feed_mm_per_min=feed,
        pass_id=pass_id,
        tool=tool,
        name=name,
        offset_mm=offset,
        topology=MeshFingerprint.of(len(V), F),
        centre_local=np.einsum("kjd,kd->kj", frames, u),
    )


def centre_directions_local(path: BoundToolpath, V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """The path's contact-to-centre directions in face-local coordinates.

    Parameters
    ----------
    path : BoundToolpath
    V : (n, 3) float
    F : (m, 3) int
        The mesh the path is bound on.

    Returns
    -------
    (k, 3) float
        ``path.centre_local`` when set, else the interpolated vertex normals expressed in
        the face frames.
    """
    if path.centre_local is not None:
        return np.asarray(path.centre_local)
    g = evaluate(path, V, F)
    return np.einsum("kjd,kd->kj", face_frames(V, F, path.face), g.normal)


def concatenate_toolpaths(
    paths,
    *,
    name: str | None = None,
    V: np.ndarray | None = None,
    F: np.ndarray | None = None,
) -> BoundToolpath:
    """Join bound toolpaths one after the other, keeping every per-point field.

    Parameters
    ----------
    paths : sequence of BoundToolpath
        Same tool and topology; pass ids are renumbered 0, 1, ... in order.
    name : str, optional
        Default the names joined with ``+``.
    V, F : optional
        The binding mesh; needed only when some paths carry ``centre_local`` and others do
        not (the missing ones are filled with their interpolated normals).

    Returns
    -------
    BoundToolpath
    """
    paths = [p for p in paths if len(p)]
    if not paths:
        raise BladeCamInputError("paths: no toolpath with points to join")
    first = paths[0]
    for i, p in enumerate(paths):
        if not isinstance(p, BoundToolpath):
            raise BladeCamInputError(f"paths[{i}]: expected a BoundToolpath")
        if p.tool != first.tool:
            raise BladeCamInputError(f"paths[{i}]: uses another tool than paths[0]")
        if p.topology != first.topology:
            raise BladeCamInputError(f"paths[{i}]: bound on another mesh topology")
    pass_ids, base = [], 0
    for p in paths:
        runs = np.concatenate([[0], np.cumsum(np.diff(p.pass_id) != 0)])
        pass_ids.append(runs + base)
        base += int(runs[-1]) + 1
    centre = None
    have = [p.centre_local is not None for p in paths]
    if all(have):
        centre = np.concatenate([p.centre_local for p in paths])
    elif any(have):
        if V is None or F is None:
            raise BladeCamInputError(
                "V, F: some paths carry centre_local and others not; pass the binding mesh"
            )
        centre = np.concatenate([centre_directions_local(p, V, F) for p in paths])
    return BoundToolpath(
        face=np.concatenate([p.face for p in paths]),
        barycentric=np.concatenate([p.barycentric for p in paths]),
        axis_local=np.concatenate([p.axis_local for p in paths]),
        motion=np.concatenate([p.motion for p in paths]),
        feed_mm_per_min=np.concatenate([p.feed_mm_per_min for p in paths]),
        pass_id=np.concatenate(pass_ids),
        tool=first.tool,
        name=name if name is not None else "+".join(p.name for p in paths if p.name),
        offset_mm=np.concatenate([p.offset_mm for p in paths]),
        topology=first.topology,
        centre_local=centre,
    )


# ---- files ------------------------------------------------------------------------------


def save_toolpath(path_obj: BoundToolpath, file: str | os.PathLike) -> Path:
    """Write a bound toolpath to an ``.npz`` file atomically.

    Parameters
    ----------
    path_obj : BoundToolpath
    file : path-like
        Destination (``.npz``).

    Returns
    -------
    pathlib.Path
    """
    if not isinstance(path_obj, BoundToolpath):
        raise BladeCamInputError(
            f"path_obj: expected a BoundToolpath, got {type(path_obj).__name__}"
        )
    meta = {
        "format": "blade_cam.BoundToolpath",
        "version": _FORMAT_VERSION,
        "name": path_obj.name,
        "tool": path_obj.tool.to_dict(),
        "topology": None
        if path_obj.topology is None
        else {
            "n_vertices": path_obj.topology.n_vertices,
            "n_faces": path_obj.topology.n_faces,
            "faces_sha256": path_obj.topology.faces_sha256,
        },
    }
    final = Path(file)
    with atomic_output(final) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(
            fh,
            face=path_obj.face,
            barycentric=path_obj.barycentric,
            axis_local=path_obj.axis_local,
            motion=path_obj.motion,
            feed_mm_per_min=path_obj.feed_mm_per_min,
            pass_id=path_obj.pass_id,
            offset_mm=path_obj.offset_mm,
            **({} if path_obj.centre_local is None else {"centre_local": path_obj.centre_local}),
            meta=np.array(json.dumps(meta)),
        )
    return final


def load_toolpath(file: str | os.PathLike) -> BoundToolpath:
    """Read a bound toolpath written by :func:`save_toolpath`.

    Parameters
    ----------
    file : path-like

    Returns
    -------
    BoundToolpath

    Raises
    ------
    BladeCamInputError
        Missing file, not an ``.npz`` toolpath, or inconsistent content.
    """
    p = Path(file)
    if not p.is_file():
        raise BladeCamInputError(f"{p}: toolpath file not found")
    try:
        with np.load(p, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise BladeCamInputError(f"{p}: not an .npz toolpath ({exc})") from None
    needed = {"face", "barycentric", "axis_local", "motion", "feed_mm_per_min", "pass_id", "meta"}
    missing = needed - set(data)
    if missing:
        raise BladeCamInputError(f"{p}: not a blade_cam toolpath, missing {sorted(missing)}")
    try:
        meta = json.loads(str(data["meta"]))
    except json.JSONDecodeError as exc:
        raise BladeCamInputError(f"{p}: bad toolpath metadata ({exc})") from None
    if meta.get("format") != "blade_cam.BoundToolpath":
        raise BladeCamInputError(f"{p}: not a blade_cam toolpath (format {meta.get('format')!r})")
    if int(meta.get("version", 0)) > _FORMAT_VERSION:
        raise BladeCamInputError(
            f"{p}: toolpath format version {meta.get('version')} is newer than {_FORMAT_VERSION}"
        )
    topo = meta.get("topology")
    try:
        return BoundToolpath(
            face=data["face"],
            barycentric=data["barycentric"],
            axis_local=data["axis_local"],
            motion=data["motion"],
            feed_mm_per_min=data["feed_mm_per_min"],
            pass_id=data["pass_id"],
            tool=BallEndMill.from_dict(meta["tool"]),
            name=meta.get("name", ""),
            offset_mm=data.get("offset_mm"),
            topology=None if topo is None else MeshFingerprint(**topo),
            centre_local=data.get("centre_local"),
        )
    except BladeCamInputError as exc:
        raise BladeCamInputError(f"{p}: {exc}") from None
