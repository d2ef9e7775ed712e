"""The deformed blade as a STEP solid: the nominal B-rep refitted to the fitted field.

The reconstruction gives, for every vertex of the nominal's tessellation, its deformed
position (same topology): a displacement field on the nominal surface, interpolated inside
each triangle by its barycentric weights (MeshQuery closest point). Each face of the nominal
B-rep is converted to a B-spline surface (``BRepBuilderAPI_NurbsConvert``) and refitted:

1. its degree is raised to at least ``STEP_EXPORT.min_degree`` (planes come as degree 1)
   and it is made non-periodic; both keep the geometry and the (u, v) parametrisation;
2. the pole displacements are the least-squares fit (with a small second-difference
   smoothing) of the field sampled on a tensor grid of (u, v) — the Greville abscissae of
   the knots and their midpoints, over the face's (u, v) box. Weights are kept: the fit is
   linear in the homogeneous poles, and the tensor grid makes it two 1-D solves. A face
   filling less than ``STEP_EXPORT.tensor_fill`` of its box (a trimmed one: the field
   beyond its boundary is no data) is fitted at its check points instead, one sparse solve;
3. the refitted face is checked at the nodes, triangle centres and edge midpoints of the
   nominal face's own tessellation, on a 0.5 mm grid inside the face and every 0.1 mm
   along its edges; every knot span holding a point off by more than
   ``STEP_EXPORT.fit_tolerance_mm`` is split (in its longer direction) and the face refitted.

Moving poles by the field sampled AT the poles (the first version) is exact only for
affine fields: 0.048 mm off on the default blade. Knot insertion and degree elevation keep
the (u, v) parametrisation, so every face's trimming curves in (u, v) (its pcurves) stay
valid: the edges are rebuilt on the refitted surfaces from the pcurves, the faces sewn (both
faces of a shared edge are checked along it, so the gap is about twice the fit tolerance at
most) and the shell closed into a solid.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import BSpline
from scipy.sparse.linalg import splu

from blade_cam.errors import BladeCamInputError, BladeCamInternalError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.rigid import apply_transform
from blade_cam.io.atomic import atomic_output
from blade_cam.tolerances import STEP_EXPORT

__all__ = ["DeformedStep", "deform_shape", "write_deformed_step"]


@dataclass(frozen=True)
class DeformedStep:
    """A deformed solid and how it was built.

    Attributes
    ----------
    shape : cadquery.Shape
        The deformed solid.
    n_faces : int
    n_poles : int
        Poles of the refitted faces in all (after knot insertion and degree elevation).
    valid : bool
        OpenCascade's ``BRepCheck_Analyzer`` verdict.
    fit_max_mm : float
        Largest distance, over all faces' check points, between a refitted face and the
        deformed position of the point (the field at its nominal position).
    fit_mean_mm : float
        Mean of the same distances.
    refinements : int
        Most knot-insertion rounds any face needed.
    max_edge_tolerance_mm : float
        Largest edge tolerance of the sewn solid (the widest gap sewing closed).
    """

    shape: object
    n_faces: int
    n_poles: int
    valid: bool
    fit_max_mm: float = float("nan")
    fit_mean_mm: float = float("nan")
    refinements: int = 0
    max_edge_tolerance_mm: float = float("nan")


@dataclass(frozen=True)
class _FaceFit:
    surface: object
    n_poles: int
    residual: np.ndarray
    rounds: int


def _field(V_nom, V_def, F, nominal_to_scan):
    """A callable mapping nominal-surface points to their deformed positions.

    The rigid part of the fit is applied exactly; the residual displacement is
    interpolated barycentrically in the closest nominal triangle.
    """
    T = np.eye(4) if nominal_to_scan is None else np.asarray(nominal_to_scan, dtype=float)
    residual = np.asarray(V_def, float) - apply_transform(T, np.asarray(V_nom, float))
    F = np.asarray(F, np.int64)
    query = MeshQuery(np.asarray(V_nom, float), F)

    def move(P: np.ndarray) -> np.ndarray:
        cp = query.closest(P)
        d = np.einsum("kj,kjc->kc", cp.barycentric, residual[F[cp.face]])
        return apply_transform(T, P) + d

    return move


def deform_shape(shape, V_nom, V_def, F, *, nominal_to_scan=None) -> DeformedStep:
    """Map a B-rep through the displacement field of a reconstruction.

    Parameters
    ----------
    shape : cadquery.Shape
        The nominal solid (the one ``V_nom, F`` tessellates).
    V_nom : (n, 3) float
        Nominal mesh vertices (the tessellation of ``shape``).
    V_def : (n, 3) float
        Deformed vertices, same order (``Reconstruction.vertices``).
    F : (m, 3) int
    nominal_to_scan : (4, 4) float, optional
        Rigid part of the fit (``Reconstruction.nominal_to_scan``), applied exactly; the
        rest of the displacement is fitted face by face.

    Returns
    -------
    DeformedStep

    Raises
    ------
    BladeCamInternalError
        When a face cannot be fitted within ``STEP_EXPORT.fit_tolerance_mm`` in
        ``STEP_EXPORT.max_refinements`` rounds, or the faces do not sew into a solid.
    """
    import cadquery as cq
    from OCP.BRep import BRep_Tool
    from OCP.BRepBuilderAPI import BRepBuilderAPI_NurbsConvert, BRepBuilderAPI_Sewing
    from OCP.BRepCheck import BRepCheck_Analyzer
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.Geom import Geom_BSplineSurface
    from OCP.TopAbs import TopAbs_FACE, TopAbs_SOLID
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    V_nom = np.asarray(V_nom, dtype=np.float64)
    V_def = np.asarray(V_def, dtype=np.float64)
    if V_nom.shape != V_def.shape:
        raise BladeCamInputError(
            f"deformed vertices: expected the nominal's shape {V_nom.shape}, got {V_def.shape}"
        )
    move = _field(V_nom, V_def, F, nominal_to_scan)
    nurbs = BRepBuilderAPI_NurbsConvert(shape.wrapped, True).Shape()
    BRepMesh_IncrementalMesh(nurbs, STEP_EXPORT.check_tessellation_mm, False, 0.1, True)
    sewing = BRepBuilderAPI_Sewing(STEP_EXPORT.sew_tolerance_mm)
    n_faces = n_poles = rounds = 0
    residuals = []
    exp = TopExp_Explorer(nurbs, TopAbs_FACE)
    while exp.More():
        face = TopoDS.Face_s(exp.Current())
        surf = BRep_Tool.Surface_s(face)
        if not isinstance(surf, Geom_BSplineSurface):  # OCP returns the derived type
            raise BladeCamInternalError(
                f"STEP export: a face is a {type(surf).__name__} after NURBS conversion"
            )
        fit = _fit_face(face, surf, move)
        sewing.Add(_rebuild_face(face, fit.surface))
        residuals.append(fit.residual)
        n_faces += 1
        n_poles += fit.n_poles
        rounds = max(rounds, fit.rounds)
        exp.Next()
    sewing.Perform()
    solid = _solid_from(sewing.SewedShape())
    if solid.ShapeType() != TopAbs_SOLID:
        raise BladeCamInternalError("STEP export: the sewn faces did not close into a solid")
    r = np.concatenate(residuals)
    return DeformedStep(
        cq.Shape.cast(solid),
        n_faces,
        n_poles,
        bool(BRepCheck_Analyzer(solid).IsValid()),
        fit_max_mm=float(r.max()),
        fit_mean_mm=float(r.mean()),
        refinements=rounds,
        max_edge_tolerance_mm=_max_edge_tolerance(solid),
    )


# ---- one face --------------------------------------------------------------------------


def _fit_face(face, surf, move) -> _FaceFit:
    """Refit one B-spline face to the field, inserting knots until it is within tolerance."""
    from OCP.BRepTools import BRepTools

    bs = surf.Copy()
    bs.IncreaseDegree(  # first: on the unclamped knots SetUNotPeriodic leaves, it raises
        max(bs.UDegree(), STEP_EXPORT.min_degree), max(bs.VDegree(), STEP_EXPORT.min_degree)
    )
    if bs.IsUPeriodic():
        bs.SetUNotPeriodic()
    if bs.IsVPeriodic():
        bs.SetVNotPeriodic()
    box = BRepTools.UVBounds_s(face)
    uv_check, fill = _check_uv(face, _Spline.of(bs), box)
    S_check = _evaluate(_Spline.of(bs), uv_check)
    target_check = move(S_check)
    tol = STEP_EXPORT.fit_tolerance_mm
    for rounds in range(STEP_EXPORT.max_refinements + 1):
        spline = _Spline.of(bs)
        if fill >= STEP_EXPORT.tensor_fill:
            fitted = _fit_spline(spline, box, move)
        else:  # a trimmed face: the field beyond its boundary is no data
            fitted = _fit_scattered(spline, uv_check, target_check)
        residual = np.linalg.norm(_evaluate(fitted, uv_check) - target_check, axis=1)
        bad = residual > tol
        if not bad.any():
            _set_poles(bs, fitted.poles)
            return _FaceFit(bs, fitted.poles.shape[0] * fitted.poles.shape[1], residual, rounds)
        if rounds < STEP_EXPORT.max_refinements:
            _refine(bs, spline, uv_check[bad])
    raise BladeCamInternalError(
        f"STEP export: a face stays {residual.max():.4f} mm off the deformation field after "
        f"{STEP_EXPORT.max_refinements} knot refinements (tolerance {tol} mm)"
    )


@dataclass(frozen=True)
class _Spline:
    """A non-periodic (rational) B-spline surface as arrays."""

    tu: np.ndarray  # flat knots in u, (nu + pu + 1,)
    tv: np.ndarray
    pu: int
    pv: int
    poles: np.ndarray  # (nu, nv, 3)
    weights: np.ndarray  # (nu, nv)

    @staticmethod
    def of(bs) -> _Spline:
        tu = _array1(bs.UKnotSequence())
        tv = _array1(bs.VKnotSequence())
        nu, nv = bs.NbUPoles(), bs.NbVPoles()
        poles = np.empty((nu, nv, 3))
        weights = np.ones((nu, nv))
        rational = bs.IsURational() or bs.IsVRational()
        for i in range(nu):
            for j in range(nv):
                p = bs.Pole(i + 1, j + 1)
                poles[i, j] = (p.X(), p.Y(), p.Z())
                if rational:
                    weights[i, j] = bs.Weight(i + 1, j + 1)
        return _Spline(tu, tv, bs.UDegree(), bs.VDegree(), poles, weights)

    def with_poles(self, poles: np.ndarray) -> _Spline:
        return _Spline(self.tu, self.tv, self.pu, self.pv, poles, self.weights)


def _array1(arr) -> np.ndarray:
    return np.array([arr.Value(i) for i in range(arr.Lower(), arr.Upper() + 1)])


def _design(x: np.ndarray, t: np.ndarray, p: int) -> sp.csr_matrix:
    """(len(x), n) B-spline basis matrix; x clipped to the knot range."""
    n = len(t) - p - 1
    return BSpline.design_matrix(np.clip(x, t[p], t[n]), t, p).tocsr()


def _grid(t: np.ndarray, p: int, lo: float, hi: float) -> np.ndarray:
    """Greville abscissae and their midpoints inside [lo, hi] (slightly widened), and lo, hi."""
    n = len(t) - p - 1
    g = np.array([t[i + 1 : i + p + 1].mean() for i in range(n)])
    x = np.concatenate([g, 0.5 * (g[1:] + g[:-1]), [lo, hi]])
    margin = 0.02 * (hi - lo)
    x = x[(x >= lo - margin) & (x <= hi + margin)]
    return np.unique(np.clip(x, t[p], t[n]))


def _homogeneous(s: _Spline) -> np.ndarray:
    """(nu, nv, 4): weighted poles and weights."""
    return np.concatenate([s.poles * s.weights[..., None], s.weights[..., None]], axis=2)


def _evaluate(s: _Spline, uv: np.ndarray) -> np.ndarray:
    """(k, 3) surface points at scattered (k, 2) parameters."""
    Nu = _design(uv[:, 0], s.tu, s.pu)
    Nv = _design(uv[:, 1], s.tv, s.pv)
    k = len(uv)
    iu = Nu.indices.reshape(k, s.pu + 1)
    iv = Nv.indices.reshape(k, s.pv + 1)
    H = _homogeneous(s)[iu[:, :, None], iv[:, None, :]]  # (k, pu+1, pv+1, 4)
    h = np.einsum("ka,kb,kabc->kc", Nu.data.reshape(k, -1), Nv.data.reshape(k, -1), H)
    return h[:, :3] / h[:, 3:]


def _fit_spline(s: _Spline, box, move) -> _Spline:
    """The spline with its poles refitted to ``move`` on a tensor grid over ``box``.

    Fits the homogeneous pole displacements dH (weights kept):
    ``sum_ij Nu_i Nv_j dH_ij = W (target - S)`` at the grid points, with a small
    second-difference smoothing in each direction; the tensor grid makes the least-squares
    problem two 1-D ones (``Nu dH Nv^T = Y``).
    """
    umin, umax, vmin, vmax = box
    u = _grid(s.tu, s.pu, umin, umax)
    v = _grid(s.tv, s.pv, vmin, vmax)
    Nu, Nv = _design(u, s.tu, s.pu), _design(v, s.tv, s.pv)
    H0 = _homogeneous(s)
    nu, nv = H0.shape[:2]
    Hu = (Nu @ H0.reshape(nu, -1)).reshape(len(u), nv, 4)
    Hg = np.einsum("bj,ajc->abc", Nv.toarray(), Hu)  # (a, b, 4)
    W = Hg[..., 3:]
    S = Hg[..., :3] / W
    target = move(S.reshape(-1, 3)).reshape(S.shape)
    Y = W * (target - S)  # (a, b, 3)
    X1 = _solve_1d(Nu, Y.reshape(len(u), -1)).reshape(nu, len(v), 3)
    dH = _solve_1d(Nv, X1.transpose(1, 0, 2).reshape(len(v), -1)).reshape(nv, nu, 3)
    Hnew = H0[..., :3] + dH.transpose(1, 0, 2)
    return s.with_poles(Hnew / s.weights[..., None])


def _solve_1d(N: sp.csr_matrix, Y: np.ndarray) -> np.ndarray:
    """Solve min ||N X - Y||^2 + lam ||D X||^2, D the second difference of the rows of X."""
    n = N.shape[1]
    A = (N.T @ N).tocsc()
    if n >= 3:
        D = sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(n - 2, n))
        lam = STEP_EXPORT.smoothing * float(A.diagonal().mean())
        A = (A + lam * (D.T @ D)).tocsc()
    A = A + 1e-12 * float(A.diagonal().mean()) * sp.identity(n, format="csc")
    return splu(A).solve(np.asarray(N.T @ Y))


def _refine(bs, s: _Spline, uv_bad: np.ndarray) -> None:
    """Split every knot span holding a bad point, in the span's longer direction."""
    ku, kv = np.unique(s.tu), np.unique(s.tv)
    iu = np.clip(np.searchsorted(ku, uv_bad[:, 0], side="right") - 1, 0, len(ku) - 2)
    iv = np.clip(np.searchsorted(kv, uv_bad[:, 1], side="right") - 1, 0, len(kv) - 2)
    cells, first = np.unique(np.c_[iu, iv], axis=0, return_index=True)
    v_mid = uv_bad[first, 1]
    u_mid = uv_bad[first, 0]
    lu = _chord(s, np.c_[ku[cells[:, 0]], v_mid], np.c_[ku[cells[:, 0] + 1], v_mid])
    lv = _chord(s, np.c_[u_mid, kv[cells[:, 1]]], np.c_[u_mid, kv[cells[:, 1] + 1]])
    split_u = np.unique(cells[lu >= 0.5 * lv, 0])
    split_v = np.unique(cells[lv >= 0.5 * lu, 1])
    for i in split_u:
        bs.InsertUKnot(0.5 * (ku[i] + ku[i + 1]), 1, 1e-12, True)
    for j in split_v:
        bs.InsertVKnot(0.5 * (kv[j] + kv[j + 1]), 1, 1e-12, True)


def _chord(s: _Spline, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Length of a span: chord of three pieces between parameters a and b."""
    pts = [_evaluate(s, a + (b - a) * f) for f in (0.0, 1 / 3, 2 / 3, 1.0)]
    return sum(np.linalg.norm(q - p, axis=1) for p, q in zip(pts[:-1], pts[1:], strict=True))


def _check_uv(face, s: _Spline, box) -> tuple[np.ndarray, float]:
    """Parameters where the fit is checked, and the fraction of the (u, v) box in the face.

    The nodes, triangle centres and edge midpoints of the face's tessellation, and a grid
    of about ``STEP_EXPORT.check_spacing_mm`` on the surface kept where it is inside the face
    (a flat face's tessellation has a few nodes only).

    Returns
    -------
    uv : (k, 2) float
    fill : float
        Fraction of the grid inside the face.
    """
    from OCP.BRep import BRep_Tool
    from OCP.TopLoc import TopLoc_Location

    tri = BRep_Tool.Triangulation_s(face, TopLoc_Location())
    if tri is None or not tri.HasUVNodes():
        raise BladeCamInternalError("STEP export: a face has no tessellation to check")
    uv = np.array([(tri.UVNode(i).X(), tri.UVNode(i).Y()) for i in range(1, tri.NbNodes() + 1)])
    t = np.array([tri.Triangle(i).Get() for i in range(1, tri.NbTriangles() + 1)]) - 1
    edges = np.unique(np.sort(np.vstack([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), 1), axis=0)
    grid = _surface_grid(s, box, STEP_EXPORT.check_spacing_mm)
    inside = _inside(face, grid)
    fill = float(inside.mean())
    border = _edge_uv(face, STEP_EXPORT.check_edge_spacing_mm)
    return np.vstack([uv, uv[t].mean(axis=1), uv[edges].mean(axis=1), grid[inside], border]), fill


def _edge_uv(face, spacing: float) -> np.ndarray:
    """(k, 2) parameters along the face's edges (their pcurves), about ``spacing`` apart."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Curve2d
    from OCP.GCPnts import GCPnts_AbscissaPoint
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    out = [np.empty((0, 2))]
    exp = TopExp_Explorer(face, TopAbs_EDGE)
    while exp.More():
        edge = TopoDS.Edge_s(exp.Current())
        pc = BRepAdaptor_Curve2d(edge, face)
        length = GCPnts_AbscissaPoint.Length_s(BRepAdaptor_Curve(edge))
        n = int(min(np.ceil(length / spacing), 20_000)) + 1
        for t in np.linspace(pc.FirstParameter(), pc.LastParameter(), n):
            p = pc.Value(float(t))
            out.append(np.array([[p.X(), p.Y()]]))
        exp.Next()
    return np.vstack(out)


def _surface_grid(s: _Spline, box, spacing: float) -> np.ndarray:
    """(k, 2) tensor grid over ``box`` spaced about ``spacing`` on the surface (capped)."""
    umin, umax, vmin, vmax = box
    f = np.linspace(0.0, 1.0, 33)
    lengths = []
    for line in (
        np.c_[umin + (umax - umin) * f, np.full_like(f, 0.5 * (vmin + vmax))],
        np.c_[np.full_like(f, 0.5 * (umin + umax)), vmin + (vmax - vmin) * f],
    ):
        lengths.append(np.linalg.norm(np.diff(_evaluate(s, line), axis=0), axis=1).sum())
    n = np.clip(np.ceil(np.array(lengths) / spacing).astype(int) + 1, 3, None)
    cap = STEP_EXPORT.max_check_grid
    if n.prod() > cap:
        n = np.maximum(3, (n * np.sqrt(cap / n.prod())).astype(int))
    U, V = np.meshgrid(np.linspace(umin, umax, n[0]), np.linspace(vmin, vmax, n[1]))
    return np.c_[U.ravel(), V.ravel()]


def _inside(face, uv: np.ndarray) -> np.ndarray:
    """(k,) bool: the parameters inside the face's trimming wires (or on them)."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepTopAdaptor import BRepTopAdaptor_FClass2d
    from OCP.gp import gp_Pnt2d
    from OCP.TopAbs import TopAbs_OUT

    cls = BRepTopAdaptor_FClass2d(face, BRep_Tool.Tolerance_s(face))
    return np.array([cls.Perform(gp_Pnt2d(float(u), float(v))) != TopAbs_OUT for u, v in uv])


def _fit_scattered(s: _Spline, uv: np.ndarray, target: np.ndarray) -> _Spline:
    """The spline with its poles refitted to ``target`` at scattered ``uv`` inside the face.

    The same homogeneous least squares as :func:`_fit_spline`, one sparse system, with the
    second-difference smoothing in both directions holding poles outside the face.
    """
    H0 = _homogeneous(s)
    nu, nv = H0.shape[:2]
    Nu = _design(uv[:, 0], s.tu, s.pu)
    Nv = _design(uv[:, 1], s.tv, s.pv)
    k = len(uv)
    iu = Nu.indices.reshape(k, s.pu + 1)
    iv = Nv.indices.reshape(k, s.pv + 1)
    cols = (iu[:, :, None] * nv + iv[:, None, :]).reshape(k, -1)
    vals = np.einsum("ka,kb->kab", Nu.data.reshape(k, -1), Nv.data.reshape(k, -1)).reshape(k, -1)
    A = sp.csr_matrix((vals.ravel(), cols.ravel(), np.arange(0, vals.size + 1, vals.shape[1])))
    A.resize(k, nu * nv)
    h = A @ H0.reshape(nu * nv, 4)
    W = h[:, 3:]
    Y = W * (target - h[:, :3] / W)
    M = (A.T @ A).tocsc()
    scale = float(M.diagonal().mean())
    for n, other, first in ((nu, nv, True), (nv, nu, False)):
        if n >= 3:
            D = sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(n - 2, n))
            eye = sp.identity(other)
            R = sp.kron(D, eye) if first else sp.kron(eye, D)
            M = M + STEP_EXPORT.smoothing * scale * (R.T @ R)
    M = (M + 1e-12 * scale * sp.identity(nu * nv)).tocsc()
    dH = splu(M).solve(np.asarray(A.T @ Y)).reshape(nu, nv, 3)
    return s.with_poles((H0[..., :3] + dH) / s.weights[..., None])


def _set_poles(bs, poles: np.ndarray) -> None:
    from OCP.gp import gp_Pnt

    for i in range(poles.shape[0]):
        for j in range(poles.shape[1]):
            bs.SetPole(i + 1, j + 1, gp_Pnt(*map(float, poles[i, j])))


def _rebuild_face(face, surface):
    """The face on ``surface``: its wires rebuilt from their pcurves (same (u, v))."""
    from OCP.BRep import BRep_Builder, BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Curve2d
    from OCP.BRepLib import BRepLib
    from OCP.BRepTools import BRepTools_WireExplorer
    from OCP.ShapeFix import ShapeFix_Face
    from OCP.TopAbs import TopAbs_WIRE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopLoc import TopLoc_Location
    from OCP.TopoDS import TopoDS, TopoDS_Face, TopoDS_Wire

    builder = BRep_Builder()
    new_face = TopoDS_Face()
    builder.MakeFace(new_face, surface, TopLoc_Location(), STEP_EXPORT.sew_tolerance_mm / 10)
    wires = TopExp_Explorer(face, TopAbs_WIRE)
    while wires.More():
        wire = TopoDS.Wire_s(wires.Current())
        new_wire = TopoDS_Wire()
        builder.MakeWire(new_wire)
        edges = BRepTools_WireExplorer(wire, face)
        while edges.More():
            edge = edges.Current()
            pc = BRep_Tool.CurveOnSurface_s(edge, face, 0.0, 0.0)
            span = BRepAdaptor_Curve2d(edge, face)
            first, last = span.FirstParameter(), span.LastParameter()
            new_wire_edge = _edge_on(pc, surface, first, last, edge.Orientation())
            builder.Add(new_wire, new_wire_edge)
            edges.Next()
        new_wire.Orientation(wire.Orientation())
        builder.Add(new_face, new_wire)
        wires.Next()
    new_face.Orientation(face.Orientation())
    BRepLib.BuildCurves3d_s(new_face)
    fix = ShapeFix_Face(new_face)  # shares the vertices of consecutive rebuilt edges
    fix.Perform()
    return fix.Face()


def _edge_on(pcurve, surface, first: float, last: float, orientation):
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge

    edge = BRepBuilderAPI_MakeEdge(pcurve, surface, first, last).Edge()
    edge.Orientation(orientation)
    return edge


def _solid_from(sewed):
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeSolid
    from OCP.ShapeFix import ShapeFix_Shape, ShapeFix_Solid
    from OCP.TopAbs import TopAbs_SHELL
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    exp = TopExp_Explorer(sewed, TopAbs_SHELL)
    if not exp.More():
        raise BladeCamInternalError("STEP export: sewing the deformed faces gave no shell")
    maker = BRepBuilderAPI_MakeSolid()
    while exp.More():
        maker.Add(TopoDS.Shell_s(exp.Current()))
        exp.Next()
    fix = ShapeFix_Solid(maker.Solid())
    fix.Perform()
    whole = ShapeFix_Shape(fix.Solid())
    whole.Perform()
    return whole.Shape()


def _max_edge_tolerance(shape) -> float:
    from OCP.BRep import BRep_Tool
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    worst = 0.0
    exp = TopExp_Explorer(shape, TopAbs_EDGE)
    while exp.More():
        worst = max(worst, BRep_Tool.Tolerance_s(TopoDS.Edge_s(exp.Current())))
        exp.Next()
    return worst


def write_deformed_step(
    path: str | os.PathLike,
    nominal_step: str | os.PathLike,
    V_nom,
    V_def,
    F,
    *,
    nominal_to_scan=None,
) -> DeformedStep:
    """Write the deformed blade as a STEP solid (see :func:`deform_shape`).

    This is the one call ``blade-cam reconstruct ... -o deformed.step`` and ``repair``
    (when the nominal is STEP) make.

    Parameters
    ----------
    path : path-like
        ``.step`` / ``.stp`` output.
    nominal_step : path-like
        The nominal STEP file ``V_nom, F`` were tessellated from (``read_mesh``).
    V_nom, V_def : (n, 3) float
    F : (m, 3) int
    nominal_to_scan : (4, 4) float, optional

    Returns
    -------
    DeformedStep
    """
    import cadquery as cq

    p = Path(path)
    if p.suffix.lower() not in (".step", ".stp"):
        raise BladeCamInputError(f"{p}: expected a .step or .stp output")
    nom = Path(nominal_step)
    if nom.suffix.lower() not in (".step", ".stp"):
        raise BladeCamInputError(
            f"{nom}: a STEP output needs a STEP nominal (got {nom.suffix!r}): the deformed "
            "solid is the nominal's B-rep mapped through the fit"
        )
    shapes = cq.importers.importStep(str(nom)).vals()
    shape = shapes[0] if len(shapes) == 1 else cq.Compound.makeCompound(shapes)
    result = deform_shape(shape, V_nom, V_def, F, nominal_to_scan=nominal_to_scan)
    if not result.valid:
        raise BladeCamInternalError(f"{p}: the deformed solid is not a valid B-rep")
    with atomic_output(p) as tmp:
        status = cq.exporters.export(result.shape, str(tmp), exportType="STEP")
        if status is False:
            raise BladeCamInternalError(f"{p}: STEP writer failed")
    return result
