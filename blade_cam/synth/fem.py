"""A finite-element (linear elastic) deformation of the blade solid, as in Su et al.'s ANSYS case.

The CAD solid (every shell of it: airfoil, separate platform, root) is cut at the platform top
(z = 0 of the blade frame) and meshed with tetrahedra by gmsh; scikit-fem assembles linear
elasticity (quadratic tetrahedra by default: linear ones lock in the bending of a thin blade)
with the platform-top face clamped, a centrifugal body load (rotation about an axial line
``hub_radius_mm`` below the platform) and a pressure on the pressure-side faces whose
distribution over span and chord is drawn from the load's seed. The two solutions are mixed by
their tip displacements (``pressure_share``) and the sum is scaled so the largest tip
displacement is ``tip_displacement_mm``: the material constants only set the shape (Poisson's
ratio), not the size. The result is a P1 field on the tetrahedra's corners, evaluable at any
point (:meth:`FemField.displacement`; points slightly outside the tetrahedral mesh, such as the
exact surface outside its chords, take the value at a point of the tetrahedron they are least
outside of), zero at and below the platform.

The elastic span-wise stretch under the centrifugal load is part of the solution; like the
creep stretch it is hardly visible in a scan of a blade whose tip is rebuilt (see
:mod:`blade_cam.synth.deformation_kinds`).

So is the tilt of the sections. At the small case's tip (seed 0, span 60 mm) the span
displacement of a section is a plane in its chord / thickness coordinates (mm),
``u_s = 0.014 - 0.0026 c - 0.0109 t`` (to 0.003 mm): the stretch, a turn of the section about
its thickness axis (chord tilt) and a turn about its chord (thickness tilt, 85 % of the
Kirchhoff slope ``-du_t/ds`` of the section's thickness-axis translation), while the
untwist/bend/camber family of :mod:`blade_cam.synth.deformation` moves its sections in their
own planes (all three zero). The tip cap of a damaged blade is not scanned, and the span
displacement is not seen on the flanks (their normals are across the span; on the twisted
flanks a chord tilt looks like the section's camber bow): a model that follows the family puts
the rebuilt cap 0.05 mm off this field at the chord's end (-0.015 stretch, -0.032 chord tilt,
-0.004 thickness tilt; the ``fem`` kind's rebuilt-region figure in
``benchmarks/results_reconstruction.md``), and a prior that tilted the sections like this field
would be about as far off the family (``benchmarks/results_fem_tip.md``).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.synth.deformation_kinds import FemLoad, SectionFrames, section_frames
from blade_cam.tolerances import SYNTH

#: Ti-6Al-4V: Young's modulus (MPa = N/mm^2) and Poisson's ratio.
YOUNG_MPA = 114_000.0
POISSON = 0.34


@dataclass(frozen=True)
class TetMesh:
    """A tetrahedral mesh.

    Attributes
    ----------
    nodes : (n, 3) float ndarray
    tets : (m, 4) int64 ndarray
        Positively oriented corner indices.
    """

    nodes: np.ndarray
    tets: np.ndarray


def tet_mesh_of_solid(
    solid,
    *,
    mesh_size_mm: float,
    shift=(0.0, 0.0, 0.0),
    cut_z: float | None = 0.0,
    max_surface_nodes: int = SYNTH.fem_max_surface_nodes,
) -> TetMesh:
    """Tetrahedral mesh (gmsh) of a CadQuery solid or compound.

    Overlapping solids (a separate platform shell, a root) are fused first.

    Parameters
    ----------
    solid : cadquery.Shape
    mesh_size_mm : float
        Largest tetrahedron edge, mm (gmsh refines on curvature as well).
    shift : (3,) float
        Subtracted from the solid's coordinates (to the blade frame with z = 0 at the
        platform top).
    cut_z : float or None
        Keep only the part above this height (after the shift); None keeps everything.
    max_surface_nodes : int
        Refuse (before the volume mesh) a surface mesh with more nodes: gmsh meshes the
        lofted Rotor 37 faces with 84k nodes at 2.5 mm (25 s for the surfaces alone).

    Returns
    -------
    TetMesh
    """
    import gmsh

    if not (np.isfinite(mesh_size_mm) and mesh_size_mm > 0):
        raise BladeCamInputError(f"mesh_size_mm: expected a positive size, got {mesh_size_mm}")
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "solid.brep"
        solid.exportBrep(str(path))
        gmsh.initialize(readConfigFiles=False, interruptible=False)
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            return _mesh_brep(
                gmsh, path, mesh_size_mm, np.asarray(shift, float), cut_z, max_surface_nodes
            )
        finally:
            gmsh.finalize()


def _mesh_brep(gmsh, path: Path, h: float, shift: np.ndarray, cut_z, max_nodes: int) -> TetMesh:
    occ = gmsh.model.occ
    gmsh.model.add("solid")
    vols = [e for e in occ.importShapes(str(path)) if e[0] == 3]
    if not vols:
        raise BladeCamInputError(f"{path.name}: the shape has no solid to mesh")
    occ.translate(vols, *(-shift))
    if len(vols) > 1:
        vols, _ = occ.fuse(vols[:1], vols[1:])
    if cut_z is not None:
        occ.synchronize()
        x0, y0, _, x1, y1, z1 = gmsh.model.getBoundingBox(-1, -1)
        box = occ.addBox(x0 - 1, y0 - 1, cut_z, x1 - x0 + 2, y1 - y0 + 2, z1 - cut_z + 1)
        vols, _ = occ.intersect(vols, [(3, box)])
    occ.synchronize()
    gmsh.option.setNumber("Mesh.MeshSizeMax", h)
    gmsh.option.setNumber("Mesh.MeshSizeMin", 0.1 * h)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    # Delaunay in 2-D and 3-D: 0.3 s for the small blade's surfaces (frontal: 2.2 s)
    gmsh.option.setNumber("Mesh.Algorithm", 5)
    gmsh.option.setNumber("Mesh.Algorithm3D", 1)
    gmsh.option.setNumber("General.NumThreads", 1)
    gmsh.model.mesh.generate(2)
    n_surface = len(gmsh.model.mesh.getNodes()[0])
    if n_surface > max_nodes:
        raise BladeCamInputError(
            f"fem: gmsh made {n_surface} surface nodes for this solid at mesh_size_mm={h} "
            f"(limit {max_nodes}): its CAD faces do not mesh coarsely, no FEM deformation for it"
        )
    gmsh.model.mesh.generate(3)
    tags, coords, _ = gmsh.model.mesh.getNodes()
    types, _, conn = gmsh.model.mesh.getElements(3)
    if 4 not in list(types):
        raise BladeCamInputError(f"{path.name}: gmsh made no tetrahedra")
    tets_tags = np.asarray(conn[list(types).index(4)], dtype=np.int64).reshape(-1, 4)
    lookup = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
    lookup[tags.astype(np.int64)] = np.arange(len(tags))
    nodes = np.asarray(coords, dtype=np.float64).reshape(-1, 3)
    tets = lookup[tets_tags]
    used, tets = np.unique(tets, return_inverse=True)
    tets = tets.reshape(-1, 4)
    nodes = nodes[used]
    return TetMesh(nodes=nodes, tets=_orient(nodes, tets))


def _orient(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    p = nodes[tets]
    vol = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0])
    tets = tets.copy()
    tets[vol < 0, 1], tets[vol < 0, 2] = tets[vol < 0, 2], tets[vol < 0, 1].copy()
    return tets


def solve_elasticity(
    mesh: TetMesh,
    *,
    fixed: Callable[[np.ndarray], np.ndarray],
    body_force: Callable[[np.ndarray], np.ndarray] | None = None,
    traction: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    young_mpa: float = YOUNG_MPA,
    poisson: float = POISSON,
    order: int = 2,
) -> list[np.ndarray]:
    """Linear elasticity on a tetrahedral mesh (scikit-fem), one solve per load.

    Parameters
    ----------
    mesh : TetMesh
    fixed : callable
        ``fixed(x) -> (k,) bool`` for boundary points x (3, k): clamped (zero displacement).
    body_force : callable, optional
        ``f(x) -> (3, ...)`` force per volume at quadrature points x (3, ...), N/mm^3.
    traction : callable, optional
        ``t(x, n) -> (3, ...)`` force per area on the boundary at points x with outward unit
        normals n, N/mm^2.
    young_mpa, poisson : float
    order : {1, 2}
        Polynomial order of the tetrahedra.

    Returns
    -------
    list of (n, 3) float ndarray
        Displacement of the mesh nodes (mm) under each given load, in the order body force,
        traction.
    """
    import skfem
    from skfem.helpers import dot
    from skfem.models.elasticity import lame_parameters, linear_elasticity

    tm = skfem.MeshTet(mesh.nodes.T.copy(), mesh.tets.T.copy())
    elem = skfem.ElementTetP2() if order == 2 else skfem.ElementTetP1()
    basis = skfem.Basis(tm, skfem.ElementVector(elem))
    stiffness = skfem.asm(linear_elasticity(*lame_parameters(young_mpa, poisson)), basis)
    boundary = tm.boundary_facets()
    mid = tm.p[:, tm.facets[:, boundary]].mean(axis=1)
    clamp = boundary[np.asarray(fixed(mid), dtype=bool)]
    if len(clamp) == 0:
        raise BladeCamInputError("fixed: no boundary face is clamped")
    dofs = basis.get_dofs(facets=clamp).all()
    loads = []
    if body_force is not None:

        @skfem.LinearForm
        def body(v, w):
            return dot(body_force(w.x), v)

        loads.append(skfem.asm(body, basis))
    if traction is not None:
        fb = skfem.FacetBasis(tm, basis.elem, facets=boundary)

        @skfem.LinearForm
        def surf(v, w):
            return dot(traction(w.x, w.n), v)

        loads.append(skfem.asm(surf, fb))
    from scipy.sparse.linalg import factorized

    free = basis.complement_dofs(dofs)
    solve = factorized(stiffness[free][:, free].tocsc())  # factor once, solve each load
    out = []
    for rhs in loads:
        u = np.zeros(basis.N)
        u[free] = solve(rhs[free])
        out.append(u[basis.nodal_dofs].T.copy())
    return out


@dataclass(frozen=True)
class FemField:
    """A P1 displacement field on a tetrahedral mesh, evaluable at any point.

    Attributes
    ----------
    mesh : TetMesh
    nodal_mm : (n, 3) float ndarray
        Displacement of each node, mm.
    info : dict
        Load, scaling and mesh figures (JSON-compatible).
    """

    mesh: TetMesh
    nodal_mm: np.ndarray
    info: dict

    def displacement(self, points: np.ndarray) -> np.ndarray:
        """Linear interpolation in the tetrahedron holding (or nearest to) each point.

        Parameters
        ----------
        points : (k, 3) float

        Returns
        -------
        (k, 3) float64 ndarray
            Zero for z <= 0.
        """
        from blade_cam.io.validation import as_points

        p = as_points(points, name="points")
        out = np.zeros_like(p)
        up = np.flatnonzero(p[:, 2] > 0.0)
        if len(up):
            tet, bary = locate(self.mesh, p[up])
            out[up] = np.einsum("kj,kjd->kd", bary, self.nodal_mm[self.mesh.tets[tet]])
        return out


def _barycentric(corners: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(k, c, 4) barycentric coordinates of points x (k, 3) in tets corners (k, c, 4, 3)."""
    t = np.swapaxes(corners[..., 1:, :] - corners[..., :1, :], -1, -2)  # (k, c, 3, 3)
    rhs = x[:, None, :] - corners[..., 0, :]
    lam = np.linalg.solve(t, rhs[..., None])[..., 0]
    return np.concatenate([1.0 - lam.sum(axis=-1, keepdims=True), lam], axis=-1)


def locate(mesh: TetMesh, points: np.ndarray, *, candidates: int = 24):
    """Tetrahedron holding each point (else the one it is least outside) and barycentrics.

    Parameters
    ----------
    mesh : TetMesh
    points : (k, 3) float

    Returns
    -------
    tet : (k,) int64 ndarray
    bary : (k, 4) float ndarray
        Barycentric coordinates, clipped to the tetrahedron for points outside.
    """
    from scipy.spatial import cKDTree

    corners = mesh.nodes[mesh.tets]
    centroid = corners.mean(axis=1)
    k = min(candidates, len(mesh.tets))
    _, cand = cKDTree(centroid).query(points, k=k)
    cand = cand.reshape(len(points), k)
    best_tet = np.empty(len(points), dtype=np.int64)
    best_bary = np.empty((len(points), 4))
    for lo in range(0, len(points), 20_000):
        sl = slice(lo, lo + 20_000)
        bary = _barycentric(corners[cand[sl]], points[sl])
        i = np.argmax(bary.min(axis=-1), axis=1)
        rows = np.arange(len(i))
        best_tet[sl] = cand[sl][rows, i]
        best_bary[sl] = bary[rows, i]
    # a point outside the tetrahedra (the exact surface lies outside their chords) takes the
    # value at a point of its tetrahedron: extrapolating from a thin sliver would amplify
    best_bary = np.clip(best_bary, 0.0, None)
    best_bary /= best_bary.sum(axis=1, keepdims=True)
    return best_tet, best_bary


def _pressure_side(frames: SectionFrames, x: np.ndarray, n: np.ndarray) -> np.ndarray:
    """1 on faces whose outward normal points away from the suction side, else 0."""
    flat_x = x.reshape(3, -1).T
    _, _, sn, _ = frames.at(flat_x[:, 2])
    dot = np.sum(n.reshape(3, -1).T[:, :2] * sn, axis=1)
    above = flat_x[:, 2] > SYNTH.fem_clamp_mm
    return ((dot < -0.5) & above).astype(float).reshape(x.shape[1:])


def _pressure_shape(load: FemLoad, frames: SectionFrames):
    """Seeded pressure distribution over span and chord, between 0.5 and 1.5 of its mean."""
    a = np.random.default_rng(load.seed).uniform(-1.0, 1.0, size=4)

    def shape(x):
        flat = x.reshape(3, -1).T
        s, _ = frames.chord_coordinates(flat)
        zeta = flat[:, 2] / frames.span_mm
        terms = np.stack([zeta - 0.5, zeta**2 - 1 / 3, np.cos(np.pi * s), np.sin(np.pi * s) - 0.64])
        return (1.0 + 0.3 * np.tensordot(a, terms, axes=1)).reshape(x.shape[1:])

    return shape


def fem_deformation(
    solid,
    load: FemLoad,
    *,
    nominal_vertices: np.ndarray,
    span_mm: float,
    nominal_faces: np.ndarray | None = None,
    shift=(0.0, 0.0, 0.0),
    hub_radius_mm: float | None = None,
) -> FemField:
    """FEM deformation of a blade solid under centrifugal and pressure-side loads.

    Parameters
    ----------
    solid : cadquery.Shape
        The case's CAD solid (nominal frame).
    load : FemLoad
    nominal_vertices : (n, 3) float
        Nominal surface points in the blade frame (platform top at z = 0): they locate the
        sections' pressure sides.
    span_mm : float
    nominal_faces : (m, 3) int, optional
        The nominal's triangles (exact section cuts, see
        :func:`~blade_cam.synth.deformation_kinds.section_frames`).
    shift : (3,) float
        Nominal frame minus blade frame (the platform-top centre).
    hub_radius_mm : float, optional
        Radius of the platform top from the engine axis (default 4 spans).

    Returns
    -------
    FemField
        ``info`` has the node and tetrahedron counts, the unscaled tip displacements and the
        scale factors.
    """
    frames = section_frames(nominal_vertices, span_mm=span_mm, faces=nominal_faces)
    mesh = tet_mesh_of_solid(solid, mesh_size_mm=load.mesh_size_mm, shift=shift, cut_z=0.0)
    hub = 4.0 * span_mm if hub_radius_mm is None else float(hub_radius_mm)
    pressure = _pressure_shape(load, frames)

    def centrifugal(x):  # rotation about the axial (x) line at z = -hub: rho omega^2 = 1
        return np.stack([np.zeros_like(x[0]), x[1], x[2] + hub])

    def on_pressure_side(x, n):
        return -n * (pressure(x) * _pressure_side(frames, x, n))[None]

    u_c, u_p = solve_elasticity(
        mesh,
        fixed=lambda x: x[2] <= SYNTH.fem_clamp_mm,
        body_force=centrifugal,
        traction=on_pressure_side,
    )
    tip = mesh.nodes[:, 2] >= 0.95 * mesh.nodes[:, 2].max()
    tip_c = float(np.linalg.norm(u_c[tip], axis=1).max())
    tip_p = float(np.linalg.norm(u_p[tip], axis=1).max())
    mixed = (1.0 - load.pressure_share) * u_c / tip_c + load.pressure_share * u_p / tip_p
    scale = load.tip_displacement_mm / float(np.linalg.norm(mixed[tip], axis=1).max())
    nodal = mixed * scale
    nodal[mesh.nodes[:, 2] <= SYNTH.fem_clamp_mm] = 0.0
    info = {
        "n_nodes": len(mesh.nodes),
        "n_tets": len(mesh.tets),
        "hub_radius_mm": hub,
        "young_mpa": YOUNG_MPA,
        "poisson": POISSON,
        "unit_tip_displacement_mm": {"centrifugal": tip_c, "pressure": tip_p},
        "tip_displacement_mm": float(np.linalg.norm(nodal[tip], axis=1).max()),
    }
    return FemField(mesh=mesh, nodal_mm=nodal, info=info)
