"""The deformed blade as a STEP solid: the nominal B-rep mapped through the fitted field.

The reconstruction gives, for every vertex of the nominal's tessellation, its deformed
position (same topology). That is a displacement field on the nominal surface. Each face of
the nominal B-rep is converted to a B-spline surface (``BRepBuilderAPI_NurbsConvert``);
every pole is moved by the rigid part of the fit plus the residual displacement
interpolated at the pole's closest point on the nominal mesh (MeshQuery closest point and
barycentric weights). Moving poles keeps each surface's (u, v) parametrisation, so every
face's trimming curves in (u, v) (its pcurves) stay valid: the edges are rebuilt on the
moved surfaces from the pcurves, the faces sewn, and the shell closed into a solid.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from blade_cam.errors import BladeCamInputError, BladeCamInternalError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.rigid import apply_transform
from blade_cam.io.atomic import atomic_output

__all__ = ["DeformedStep", "deform_shape", "write_deformed_step"]

#: Sewing tolerance of the rebuilt faces (mm): adjacent faces' rebuilt edges agree to the
#: field's interpolation error, far below this.
_SEW_TOLERANCE_MM = 0.01


@dataclass(frozen=True)
class DeformedStep:
    """A deformed solid and how it was built.

    Attributes
    ----------
    shape : cadquery.Shape
        The deformed solid.
    n_faces : int
    n_poles : int
        Poles moved in all.
    valid : bool
        OpenCascade's ``BRepCheck_Analyzer`` verdict.
    """

    shape: object
    n_faces: int
    n_poles: int
    valid: bool


def _residual_field(V_nom, V_def, F, nominal_to_scan):
    """Displacement left after the rigid fit, and a callable that interpolates it."""
    T = np.eye(4) if nominal_to_scan is None else np.asarray(nominal_to_scan, dtype=float)
    residual = np.asarray(V_def, float) - apply_transform(T, np.asarray(V_nom, float))
    query = MeshQuery(np.asarray(V_nom, float), np.asarray(F, np.int64))

    def move(P: np.ndarray) -> np.ndarray:
        cp = query.closest(P)
        d = np.einsum("kj,kjc->kc", cp.barycentric, residual[np.asarray(F)[cp.face]])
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
        Rigid part of the fit (``Reconstruction.nominal_to_scan``); the rest of the
        displacement is interpolated at each pole.

    Returns
    -------
    DeformedStep
    """
    import cadquery as cq
    from OCP.BRep import BRep_Tool
    from OCP.BRepBuilderAPI import BRepBuilderAPI_NurbsConvert, BRepBuilderAPI_Sewing
    from OCP.BRepCheck import BRepCheck_Analyzer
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
    move = _residual_field(V_nom, V_def, F, nominal_to_scan)
    nurbs = BRepBuilderAPI_NurbsConvert(shape.wrapped, True).Shape()
    sewing = BRepBuilderAPI_Sewing(_SEW_TOLERANCE_MM)
    n_faces = n_poles = 0
    exp = TopExp_Explorer(nurbs, TopAbs_FACE)
    while exp.More():
        face = TopoDS.Face_s(exp.Current())
        surf = BRep_Tool.Surface_s(face)
        if not isinstance(surf, Geom_BSplineSurface):  # OCP returns the derived type
            raise BladeCamInternalError(
                f"STEP export: a face is a {type(surf).__name__} after NURBS conversion"
            )
        bs = surf.Copy()
        poles = _poles(bs)
        moved = move(poles.reshape(-1, 3)).reshape(poles.shape)
        _set_poles(bs, moved)
        sewing.Add(_rebuild_face(face, bs))
        n_faces += 1
        n_poles += poles.shape[0] * poles.shape[1]
        exp.Next()
    sewing.Perform()
    solid = _solid_from(sewing.SewedShape())
    if solid.ShapeType() != TopAbs_SOLID:
        raise BladeCamInternalError("STEP export: the sewn faces did not close into a solid")
    result = cq.Shape.cast(solid)
    return DeformedStep(result, n_faces, n_poles, bool(BRepCheck_Analyzer(solid).IsValid()))


def _poles(bs) -> np.ndarray:
    nu, nv = bs.NbUPoles(), bs.NbVPoles()
    out = np.empty((nu, nv, 3))
    for i in range(1, nu + 1):
        for j in range(1, nv + 1):
            p = bs.Pole(i, j)
            out[i - 1, j - 1] = (p.X(), p.Y(), p.Z())
    return out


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
    builder.MakeFace(new_face, surface, TopLoc_Location(), _SEW_TOLERANCE_MM / 10)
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
