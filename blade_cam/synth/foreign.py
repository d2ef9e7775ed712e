"""Nominal meshes of a case's blade that blade_cam's structured mesher did not make.

A shop's nominal comes from its own CAD system or scanner. To test every step on such
inputs, :func:`foreign_nominal` builds other representations of the *same physical blade*
as a :class:`~blade_cam.synth.case.RepairCase`:

``gmsh``
    the case's STEP solid meshed by gmsh (Frontal-Delaunay surface mesh, given size);
``remesh``
    pymeshlab isotropic explicit remeshing of the structured nominal (given edge length;
    vertices inside the tip cap, irregular valences);
``decimate``
    pymeshlab quadric edge-collapse decimation of the structured nominal (a fraction of
    its faces; graded, anisotropic triangles);
``capless``
    a structured mesh built here from the section curves: the tip cap is one strip of
    triangles joining the two flanks' last ring (no vertex inside the cap), the airfoil
    and the platform are separate closed shells (the airfoil reaches 1 mm into a
    subdivided box platform);
``cad``
    the CadQuery tessellation of the STEP solid (long thin CAD triangles);
``rotated``
    the structured nominal turned so that the span runs along another axis.

:func:`rebind_case` gives any such mesh its truth. The physical blade stays the case's
structured meshes (the scan is of the physical blade; the nominal is only a
representation): each foreign vertex takes its closest point on the structured nominal
(face, barycentric), and the same (face, barycentric) on the structured reference and
deposited meshes gives its true deformed and deposited positions (plus its own small
offset from the structured surface, carried rigidly). Labels, the damaged mask and the
deposit thickness transfer the same way, whatever the deformation field.
:func:`scale_case` makes the same case at another size (20-300 mm blades).
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, replace
from enum import StrEnum
from pathlib import Path

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery, interpolate
from blade_cam.geometry.mesh_ops import signed_volume
from blade_cam.geometry.rigid import apply_transform, compose, invert_transform
from blade_cam.io.mesh_io import weld_vertices

__all__ = [
    "ForeignKind",
    "ForeignNominal",
    "capless_mesh",
    "foreign_case",
    "foreign_nominal",
    "rebind_case",
    "representation_error",
    "scale_case",
]


class ForeignKind(StrEnum):
    """How a foreign nominal is made (see the module docstring)."""

    GMSH = "gmsh"
    REMESH = "remesh"
    DECIMATE = "decimate"
    CAPLESS = "capless"
    CAD = "cad"
    ROTATED = "rotated"


@dataclass(frozen=True)
class ForeignNominal:
    """A nominal mesh of a case's blade in its own frame.

    Attributes
    ----------
    vertices : (n, 3) float ndarray
        Vertices in the mesh's own frame (mm).
    faces : (m, 3) int64 ndarray
        Outward-oriented triangles.
    to_case : (4, 4) float ndarray
        Rigid transform from the mesh's frame to the case's blade frame.
    parameters : dict
        How it was made (JSON-compatible): ``kind`` and the options.
    """

    vertices: np.ndarray
    faces: np.ndarray
    to_case: np.ndarray
    parameters: dict


def _kind(kind) -> ForeignKind:
    try:
        return ForeignKind(kind)
    except ValueError:
        names = ", ".join(k.value for k in ForeignKind)
        raise BladeCamInputError(
            f"nominal mesh kind: unknown {kind!r} (expected one of {names})"
        ) from None


def _default_size(case) -> float:
    """Default element size: the span over 60 (1 mm on the 60 mm parametric blade)."""
    return float(case.parameters.get("span_mm", 60.0)) / 60.0


def foreign_nominal(case, kind, *, size_mm: float | None = None, **options) -> ForeignNominal:
    """Build a nominal mesh of ``case``'s blade by other means than its structured mesher.

    Parameters
    ----------
    case : RepairCase
        The case (its structured nominal, its STEP solid, its design).
    kind : ForeignKind or str
    size_mm : float, optional
        Element size: gmsh's largest element size, the remeshing target edge length, the
        capless mesh's spanwise ring spacing; default span / 60. Unused by ``decimate``,
        ``cad`` and ``rotated``.
    **options
        ``gmsh``: ``min_size_mm`` (smallest element, default size / 4);
        ``remesh`` and ``decimate``: ``of`` (``"structured"``, default, or ``"capless"``:
        the two-shell capless mesh), ``decimate``: ``fraction`` of the faces kept (default
        0.3); ``cad``:
        ``tolerance_mm`` (0.05) and ``angular_tolerance`` (0.5); ``capless``: ``n_side``
        (chord stations per side, 60); ``rotated``: ``rotation`` (3, 3) (default: span
        along +x, turned 30° about it).

    Returns
    -------
    ForeignNominal

    Raises
    ------
    BladeCamInputError
        Unknown kind or option, bad size, a kind that needs the parametric design
        (``capless``) on another case.
    """
    k = _kind(kind)
    size = _default_size(case) if size_mm is None else float(size_mm)
    if not (np.isfinite(size) and size > 0):
        raise BladeCamInputError(f"size_mm: expected a positive element size, got {size_mm}")
    builders = {
        ForeignKind.GMSH: _gmsh,
        ForeignKind.REMESH: _remesh,
        ForeignKind.DECIMATE: _decimate,
        ForeignKind.CAPLESS: _capless,
        ForeignKind.CAD: _cad,
        ForeignKind.ROTATED: _rotated,
    }
    allowed = {
        ForeignKind.GMSH: {"min_size_mm"},
        ForeignKind.REMESH: {"of"},
        ForeignKind.DECIMATE: {"fraction", "of"},
        ForeignKind.CAD: {"tolerance_mm", "angular_tolerance"},
        ForeignKind.CAPLESS: {"n_side"},
        ForeignKind.ROTATED: {"rotation"},
    }.get(k, set())
    extra = set(options) - allowed
    if extra:
        raise BladeCamInputError(
            f"{k.value}: unknown option(s) {sorted(extra)} (expected {sorted(allowed) or 'none'})"
        )
    V, F, T, params = builders[k](case, size, **options)
    V, F = _clean(V, F)
    return ForeignNominal(vertices=V, faces=F, to_case=T, parameters={"kind": k.value, **params})


def foreign_case(case, kind, *, size_mm: float | None = None, **options):
    """:func:`foreign_nominal` bound to the case's truth with :func:`rebind_case`.

    Parameters
    ----------
    case : RepairCase
    kind : ForeignKind or str
    size_mm : float, optional
    **options
        See :func:`foreign_nominal`.

    Returns
    -------
    RepairCase
    """
    nom = foreign_nominal(case, kind, size_mm=size_mm, **options)
    return rebind_case(
        case, nom.vertices, nom.faces, to_case=nom.to_case, parameters=nom.parameters
    )


def _clean(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop unused vertices; orient every closed shell outward (positive volume)."""
    from blade_cam.geometry.mesh_ops import mesh_components

    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    used = np.unique(F)
    remap = np.full(len(V), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    V, F = V[used], remap[F]
    comp = mesh_components(F, len(V))
    face_comp = comp[F[:, 0]]
    for c in np.unique(face_comp):
        sel = face_comp == c
        if signed_volume(V, F[sel]) < 0:
            F[sel] = F[sel][:, ::-1]
    return V, F


# ---- builders ---------------------------------------------------------------------------


def _scale(case) -> float:
    """Scale of a :func:`scale_case` case (1 otherwise)."""
    return float(case.parameters.get("scale", 1.0))


def _case_step(case, folder: Path) -> Path:
    from blade_cam.synth.blade_cad import export_step
    from blade_cam.synth.case import _case_solid

    return export_step(_case_solid(case.parameters), folder / "nominal.step")


def _gmsh(case, size: float, *, min_size_mm: float | None = None):
    """Surface mesh by gmsh of the case's STEP solid (element sizes ``min_size_mm`` .. size).

    The default smallest element, size / 4, does not resolve a thin leading edge (its
    radius is ~0.1 mm at the tip of the parametric blade): the facets cut the nose off by
    up to ~0.3 mm (``representation_error_mm`` of :func:`rebind_case`).
    """
    lo = 0.25 * size if min_size_mm is None else float(min_size_mm)
    if not (np.isfinite(lo) and 0.0 < lo <= size):
        raise BladeCamInputError(f"min_size_mm: expected a size in (0, {size}], got {min_size_mm}")
    import gmsh

    with tempfile.TemporaryDirectory(prefix="blade_cam_gmsh_") as tmp:
        step = _case_step(case, Path(tmp))
        gmsh.initialize(["-noenv"], readConfigFiles=False)
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.option.setNumber("General.NumThreads", 1)
            gmsh.option.setString("Geometry.OCCTargetUnit", "MM")
            gmsh.open(str(step))
            gmsh.option.setNumber("Mesh.MeshSizeMax", size)
            gmsh.option.setNumber("Mesh.MeshSizeMin", lo)
            gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 12)
            gmsh.option.setNumber("Mesh.Algorithm", 6)  # Frontal-Delaunay
            gmsh.model.mesh.generate(2)
            tags, coords, _ = gmsh.model.mesh.getNodes()
            _, _, enodes = gmsh.model.mesh.getElements(2)
        finally:
            gmsh.finalize()
    V = np.asarray(coords, dtype=np.float64).reshape(-1, 3)
    index = np.full(int(np.max(tags)) + 1, -1, dtype=np.int64)
    index[np.asarray(tags, dtype=np.int64)] = np.arange(len(tags))
    F = index[np.asarray(enodes[0], dtype=np.int64)].reshape(-1, 3)
    V, F = weld_vertices(V, F, tolerance_mm=1e-6 * max(1.0, float(np.ptp(V))))
    V, F = _orient_shells(V, F)
    params = {"size_mm": size, "min_size_mm": lo, "mesher": f"gmsh {gmsh.__version__}"}
    return V, F, np.eye(4), params


def _orient_shells(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Consistent winding per connected shell (gmsh orients each CAD face on its own)."""
    import trimesh

    mesh = trimesh.Trimesh(V, F, process=False)
    trimesh.repair.fix_winding(mesh)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int64)


#: Meshes :func:`foreign_nominal` can remesh or decimate (option ``of``).
_BASES = ("structured", "capless")


def _meshset(case, of: str):
    """A pymeshlab MeshSet holding the structured nominal or the capless two-shell mesh."""
    import pymeshlab

    if of not in _BASES:
        raise BladeCamInputError(f"of: expected one of {', '.join(_BASES)}, got {of!r}")
    if of == "capless":
        V, F, _, _ = _capless(case, _default_size(case))
    else:
        V, F = case.nominal_vertices, case.nominal_faces
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int32)))
    return ms


def _remesh(case, size: float, *, of: str = "structured"):
    import pymeshlab

    ms = _meshset(case, of)
    ms.meshing_isotropic_explicit_remeshing(
        targetlen=pymeshlab.PureValue(size), iterations=6, featuredeg=30.0
    )
    m = ms.current_mesh()
    return m.vertex_matrix(), m.face_matrix(), np.eye(4), {"edge_mm": size, "of": of}


def _decimate(case, size: float, *, fraction: float = 0.3, of: str = "structured"):
    if not (0.0 < float(fraction) < 1.0):
        raise BladeCamInputError(f"fraction: expected a fraction in (0, 1), got {fraction}")
    ms = _meshset(case, of)
    target = max(100, int(fraction * ms.current_mesh().face_number()))
    ms.meshing_decimation_quadric_edge_collapse(
        targetfacenum=target, preservenormal=True, preservetopology=True, qualitythr=0.1
    )
    m = ms.current_mesh()
    return m.vertex_matrix(), m.face_matrix(), np.eye(4), {"fraction": float(fraction), "of": of}


def _cad(case, size: float, *, tolerance_mm: float = 0.05, angular_tolerance: float = 0.5):
    from blade_cam.synth.blade_cad import tessellate
    from blade_cam.synth.case import _case_solid

    V, F = tessellate(
        _case_solid(case.parameters),
        tolerance_mm=tolerance_mm,
        angular_tolerance=angular_tolerance,
    )
    params = {"tolerance_mm": float(tolerance_mm), "angular_tolerance": float(angular_tolerance)}
    return V, F, np.eye(4), params


def _default_rotation() -> np.ndarray:
    """Span (z) along +x, then 30° about the new span axis."""
    from blade_cam.geometry.rigid import rotation_about_axis

    turn = rotation_about_axis(np.array([0.0, 1.0, 0.0]), np.pi / 2)
    roll = rotation_about_axis(np.array([1.0, 0.0, 0.0]), np.radians(30.0))
    return (roll @ turn)[:3, :3] if roll.shape == (4, 4) else roll @ turn


def _rotated(case, size: float, *, rotation=None):
    R = _default_rotation() if rotation is None else np.asarray(rotation, dtype=np.float64)
    if (
        R.shape != (3, 3)
        or not np.allclose(R @ R.T, np.eye(3), atol=1e-9)
        or (np.linalg.det(R) < 0)
    ):
        raise BladeCamInputError("rotation: expected a (3, 3) proper rotation matrix")
    T = np.eye(4)
    T[:3, :3] = R
    V = apply_transform(T, case.nominal_vertices)
    return V, case.nominal_faces.copy(), invert_transform(T), {"rotation": R.tolist()}


def _capless(case, size: float, *, n_side: int = 60):
    if case.parameters.get("geometry") != "naca" or "design" not in case.parameters:
        raise BladeCamInputError(
            "capless: needs a case of the parametric blade (its section laws); got "
            f"geometry {case.parameters.get('geometry')!r}"
        )
    from blade_cam.synth.blade_cad import BladeDesign

    design = BladeDesign(**case.parameters["design"])
    scale = _scale(case)
    V, F = capless_mesh(design, ring_mm=size / scale, n_side=int(n_side))
    return scale * V, F, np.eye(4), {"ring_mm": size, "n_side": int(n_side)}


# ---- the capless, two-shell mesh ----------------------------------------------------------


def capless_mesh(
    design, *, ring_mm: float = 1.0, n_side: int = 60, n_te: int = 5, embed_mm: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Airfoil shell with strip caps (no cap vertex) and a separate subdivided box platform.

    Parameters
    ----------
    design : BladeDesign
    ring_mm : float
        Spanwise spacing of the section rings (uniform).
    n_side : int
        Chord stations per side of each ring.
    n_te : int
        Trailing-edge arc points.
    embed_mm : float
        Depth the airfoil shell reaches into the platform.

    Returns
    -------
    V : (n, 3) float ndarray
    F : (m, 3) int64 ndarray
        Two closed, outward-oriented shells.
    """
    from blade_cam.synth.airfoil import LoopLayout
    from blade_cam.synth.blade_cad import section_loop

    layout = LoopLayout(int(n_side), int(n_te))
    n_rings = max(2, int(np.ceil((design.span_mm + embed_mm) / ring_mm)) + 1)
    levels = np.linspace(-embed_mm, design.span_mm, n_rings)
    rings = [section_loop(design, z, layout) for z in levels]
    P = np.vstack([r[0] for r in rings])
    frac = rings[0][1]
    m = layout.n_points
    k = np.arange(m)
    walls = []
    for j in range(n_rings - 1):
        a, b = j * m + k, j * m + (k + 1) % m
        c, d = a + m, b + m
        walls += [np.c_[a, b, d], np.c_[a, d, c]]
    top = _strip_cap(frac, offset=(n_rings - 1) * m, up=True)
    bottom = _strip_cap(frac, offset=0, up=False)
    F_air = np.vstack(walls + [top, bottom])
    Vb, Fb = _platform_box(design, size=max(ring_mm, 2.0))
    V = np.vstack([P, Vb])
    F = np.vstack([F_air, Fb + len(P)])
    return V, F.astype(np.int64)


def _strip_cap(frac: np.ndarray, *, offset: int, up: bool) -> np.ndarray:
    """Triangles joining the two sides of a loop, LE to TE, without an interior vertex.

    The loop runs counter-clockwise seen from +z with its leading-edge point at index 0
    and its trailing-edge point at the largest chord fraction. The interior points of the
    two sides (forward and backward along the loop from the LE) are zipped by chord
    fraction: ``a + b`` triangles for ``a`` and ``b`` interior points.
    """
    m = len(frac)
    te = int(np.argmax(frac))
    A = list(range(1, te))  # forward along the loop (one side), LE -> TE
    B = list(range(m - 1, te, -1))  # backward along the loop (other side), LE -> TE
    tris = [(0, A[0], B[0])]
    i = j = 0
    while i < len(A) - 1 or j < len(B) - 1:
        if j >= len(B) - 1 or (i < len(A) - 1 and frac[A[i + 1]] <= frac[B[j + 1]]):
            tris.append((A[i], A[i + 1], B[j]))
            i += 1
        else:
            tris.append((A[i], B[j + 1], B[j]))
            j += 1
    tris.append((A[-1], te, B[-1]))
    tri = np.asarray(tris, dtype=np.int64)
    # every triangle turns counter-clockwise seen from +z for a ccw loop: normal +z
    return (tri if up else tri[:, ::-1]) + offset


def _platform_box(design, *, size: float) -> tuple[np.ndarray, np.ndarray]:
    """Closed box below z = 0, subdivided to edges of at most ``size`` mm."""
    import trimesh

    L, W, H = design.platform_length_mm, design.platform_width_mm, design.platform_height_mm
    box = trimesh.creation.box(extents=(L, W, H))
    V = np.asarray(box.vertices) + np.array([0.0, 0.0, -0.5 * H])
    F = np.asarray(box.faces, dtype=np.int64)
    V, F = trimesh.remesh.subdivide_to_size(V, F, max_edge=size)
    return np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)


# ---- truth for any nominal ------------------------------------------------------------------


def rebind_case(case, V, F, *, to_case=None, parameters: dict | None = None):
    """The same case with another nominal mesh of its blade, with truth to match.

    Parameters
    ----------
    case : RepairCase
        A case whose meshes (nominal, reference, deposited) share the structured topology.
    V : (n, 3) float
        Foreign nominal vertices, in their own frame.
    F : (m, 3) int
        Its triangles.
    to_case : (4, 4) float, optional
        Rigid transform from the foreign frame to the case's blade frame (default identity).
    parameters : dict, optional
        Recorded under ``parameters["nominal_mesh"]``.

    Returns
    -------
    RepairCase
        ``nominal_vertices = V``, ``nominal_faces = F``; reference and deposited vertices
        (scan frame) the foreign vertices' true deformed and deposited positions; labels
        and the damaged mask from the nearest corner of the structured face, deposit
        excess interpolated; ``scan_to_blade`` mapping the scan into the foreign frame.
        The scan is unchanged.
    """
    from blade_cam.io.validation import as_mesh

    V, F = as_mesh(V, F, name="foreign nominal")
    T = np.eye(4) if to_case is None else np.asarray(to_case, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise BladeCamInputError("to_case: expected a finite (4, 4) rigid transform")
    Xc = apply_transform(T, V)
    Fs = case.nominal_faces
    cp = MeshQuery(case.nominal_vertices, Fs).closest(Xc)
    # the offset of the foreign vertex from the structured surface moves rigidly with the
    # blade (it is the chordal error of one representation against the other, ~0.01 mm)
    R = case.blade_to_scan[:3, :3]
    offset = (Xc - cp.points) @ R.T
    ref = interpolate(case.reference_vertices, Fs, cp.face, cp.barycentric) + offset
    dep = interpolate(case.deposited_vertices, Fs, cp.face, cp.barycentric) + offset
    corner = Fs[cp.face, np.argmax(cp.barycentric, axis=1)]
    excess = np.einsum("ij,ij->i", case.deposit_excess_mm[Fs[cp.face]], cp.barycentric)
    info = dict(parameters or {})
    info["to_case"] = T.tolist()
    info["max_distance_mm"] = float(cp.distance.max())
    info["representation_error_mm"] = _representation_summary(
        representation_error(case, Xc, F), case.labels, case.damaged
    )
    info["structured_vertices"] = len(case.nominal_vertices)
    params = {**case.parameters, "nominal_mesh": info}
    return replace(
        case,
        nominal_vertices=V,
        nominal_faces=F,
        reference_vertices=ref,
        deposited_vertices=dep,
        scan_to_blade=compose(invert_transform(T), case.scan_to_blade),
        labels=case.labels[corner].astype(np.int8),
        damaged=case.damaged[corner],
        deposit_excess_mm=np.maximum(excess, 0.0),
        parameters=params,
    )


def representation_error(case, V, F) -> np.ndarray:
    """How far the physical blade lies from a foreign nominal's surface, per structured vertex.

    :func:`rebind_case` puts every foreign vertex on the physical (structured) blade, but
    the foreign *facets* between them can miss it: a remeshed or lofted leading edge whose
    facets cut the nose off (0.3 mm on the 0.1 mm-radius nose at the tip of the parametric
    blade). The scan sees the physical nose; no deformation of the foreign nominal reaches
    it, so this distance is a floor of any comparison with the physical blade (a toolpath
    of the rebuilt, unscanned tip follows the nominal's facets there).

    Parameters
    ----------
    case : RepairCase
        The structured case (nominal in the blade frame).
    V : (n, 3) float
        Foreign nominal vertices in the case's blade frame.
    F : (m, 3) int

    Returns
    -------
    (k,) float
        Distance of each structured nominal vertex to the foreign surface (mm).
    """
    return MeshQuery(np.asarray(V, dtype=np.float64), F).closest(case.nominal_vertices).distance


def _representation_summary(d: np.ndarray, labels: np.ndarray, damaged: np.ndarray) -> dict:
    """Largest representation error overall, on the damaged region and per region name."""
    from blade_cam.regions import REGION_NAMES

    out = {"max": float(d.max()), "damaged": float(d[damaged].max()) if damaged.any() else 0.0}
    for region, name in REGION_NAMES.items():
        m = labels == int(region)
        if m.any():
            out[name] = float(d[m].max())
    return out


def scale_case(case, factor: float):
    """The same case for a blade ``factor`` times as large (scanner noise kept in mm).

    Every length scales (meshes, deformation, deposit); each scan point keeps its
    measurement error: it is its closest point on the deposited surface scaled, plus its
    original residual. The scan count stays, so larger blades are scanned more sparsely.

    Parameters
    ----------
    case : RepairCase
        A case with the structured nominal (call before :func:`rebind_case`).
    factor : float
        Scale factor, in [0.1, 10].

    Returns
    -------
    RepairCase
    """
    f = float(factor)
    if not (np.isfinite(f) and 0.1 <= f <= 10.0):
        raise BladeCamInputError(f"factor: expected a scale in [0.1, 10], got {factor}")
    if "nominal_mesh" in case.parameters:
        raise BladeCamInputError("case: scale the structured case before rebinding it")
    cp = MeshQuery(case.deposited_vertices, case.nominal_faces).closest(case.scan_points)
    scan = f * cp.points + (case.scan_points - cp.points)
    T = np.array(case.scan_to_blade, dtype=np.float64)
    T[:3, 3] *= f
    params = dict(case.parameters)
    params["scale"] = f * float(params.get("scale", 1.0))
    params["span_mm"] = f * float(params.get("span_mm", 60.0))
    return replace(
        case,
        nominal_vertices=f * case.nominal_vertices,
        reference_vertices=f * case.reference_vertices,
        deposited_vertices=f * case.deposited_vertices,
        scan_points=scan,
        scan_to_blade=T,
        deposit_excess_mm=f * case.deposit_excess_mm,
        parameters=params,
    )
