"""NASA Rotor 37 blade from its public section table: loader, CadQuery solid, structured mesh.

The folder holds ``R37_profile01.csv`` .. ``R37_profile06.csv`` (hub to tip, 301 points
each, x y z in centimetres, x along the axis of rotation, z radial; files may start with a
UTF-8 byte-order mark). Everything here is in millimetres and keeps the table's frame: z is
the radius. A flat platform is added below the hub: its top is the plane
``z = min(hub z) - ROOT_DROP_MM``, and the hub section is extended straight down to it.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.synth.airfoil import LoopLayout, chord_stations, polygon_area
from blade_cam.synth.blade_cad import (
    BladeMesh,
    MeshResolution,
    Platform,
    assemble_blade_mesh,
    ring_levels,
)

N_SECTIONS = 6
#: Distance from the lowest hub point down to the platform top, mm.
ROOT_DROP_MM = 1.0
#: Platform margin around the root section, mm; platform height, mm.
PLATFORM_MARGIN_MM = 8.0
PLATFORM_HEIGHT_MM = 8.0
#: Chord fraction where the sides end and the trailing-edge arc of the mesh loop begins.
TE_FRACTION = 0.985


def _folder(folder: str | os.PathLike) -> Path:
    d = Path(folder)
    if not d.is_dir():
        raise BladeCamInputError(f"rotor37 folder {d}: not found (expected R37_profile01..06.csv)")
    return d


def load_rotor37_sections(folder: str | os.PathLike) -> list[np.ndarray]:
    """Read the six Rotor 37 sections, hub to tip, in mm.

    Parameters
    ----------
    folder : path-like
        Folder with ``R37_profile01.csv`` .. ``R37_profile06.csv``.

    Returns
    -------
    list of (301, 3) float ndarray
        Closed loops (the last point repeats the first), x axial, z radial, mm.

    Raises
    ------
    BladeCamInputError
        Missing folder or file, malformed table.
    """
    d = _folder(folder)
    sections = []
    for i in range(1, N_SECTIONS + 1):
        path = d / f"R37_profile{i:02d}.csv"
        if not path.is_file():
            raise BladeCamInputError(f"{path}: missing Rotor 37 section file")
        try:
            pts = np.loadtxt(path, delimiter=",", skiprows=1, encoding="utf-8-sig", ndmin=2)
        except ValueError as exc:
            raise BladeCamInputError(f"{path}: cannot read the section table ({exc})") from None
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 20 or not np.all(np.isfinite(pts)):
            raise BladeCamInputError(f"{path}: expected (k, 3) finite x,y,z rows, got {pts.shape}")
        sections.append(pts * 10.0)  # cm -> mm
    return sections


def _open_loop(points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if np.linalg.norm(p[0] - p[-1]) < 1e-9:
        p = p[:-1]
    return p


def _periodic_spline(loop: np.ndarray):
    from scipy.interpolate import CubicSpline

    closed = np.vstack([loop, loop[:1]])
    t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    return CubicSpline(t / t[-1], closed, bc_type="periodic")


def resample_section(
    points: np.ndarray, layout: LoopLayout, *, te_fraction: float = TE_FRACTION
) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """Resample a measured section loop into the structured :class:`LoopLayout`.

    The LE and TE are the two points farthest apart (LE: smaller x); each side is resampled
    at the mesh chord stations up to ``te_fraction``, and the loop part around the TE
    beyond it becomes the ``n_te`` arc points.

    Parameters
    ----------
    points : (k, 3) float
        Closed or open section loop, mm.
    layout : LoopLayout
    te_fraction : float
        Chord fraction where the TE arc begins.

    Returns
    -------
    loop : (N, 3) float ndarray
        Counter-clockwise seen from +z.
    chord_fraction : (N,) float ndarray
    chord_mm : float
    upper_is_suction : bool
        Whether the layout's upper side is the convex (suction) side.
    """
    loop = _open_loop(points)
    if polygon_area(loop[:, :2]) < 0:
        loop = loop[::-1]
    spline = _periodic_spline(loop)
    d2 = np.linalg.norm(loop[:, None, :] - loop[None, :, :], axis=2)
    i, j = np.unravel_index(np.argmax(d2), d2.shape)
    if loop[i, 0] > loop[j, 0]:
        i, j = j, i
    n_dense = 6000
    s = np.linspace(0.0, 1.0, n_dense, endpoint=False)
    dense = spline(s)
    chord_vec = loop[j] - loop[i]
    c_dir = chord_vec / np.linalg.norm(chord_vec)
    proj = (dense - loop[i]) @ c_dir
    k_le, k_te = int(np.argmin(proj)), int(np.argmax(proj))
    le, te = dense[k_le], dense[k_te]
    chord = float(np.linalg.norm(te - le))
    c_dir = (te - le) / chord
    u_all = (dense - le) @ c_dir / chord

    def chain(step: int) -> np.ndarray:
        idx = [k_le]
        k = k_le
        while k != k_te:
            k = (k + step) % n_dense
            idx.append(k)
        return np.asarray(idx)

    lower_idx, upper_idx = chain(+1), chain(-1)  # counter-clockwise from the LE = lower side
    x = chord_stations(layout.n_side) * te_fraction

    def sample(idx: np.ndarray) -> np.ndarray:
        u = np.maximum.accumulate(u_all[idx])
        return np.column_stack([np.interp(x, u, dense[idx, c]) for c in range(3)])

    lower, upper = sample(lower_idx), sample(upper_idx)
    # TE arc: the loop between the last lower and upper stations, through the TE
    lo_end = lower_idx[np.searchsorted(np.maximum.accumulate(u_all[lower_idx]), te_fraction)]
    up_end = upper_idx[np.searchsorted(np.maximum.accumulate(u_all[upper_idx]), te_fraction)]
    arc_idx = [lo_end]
    k = lo_end
    while k != up_end:
        k = (k + 1) % n_dense
        arc_idx.append(k)
    arc_pts = dense[np.asarray(arc_idx)]
    seg = np.linalg.norm(np.diff(arc_pts, axis=0), axis=1)
    arc_s = np.concatenate([[0.0], np.cumsum(seg)])
    targets = arc_s[-1] * np.arange(1, layout.n_te + 1) / (layout.n_te + 1)
    arc = np.column_stack([np.interp(targets, arc_s, arc_pts[:, c]) for c in range(3)])
    out = np.vstack([le, lower, arc, upper[::-1]])
    frac = np.concatenate([[0.0], x, np.ones(layout.n_te), x[::-1]])
    # suction side = convex side: the camber line bows towards it
    mid = len(x) // 2
    camber_mid = 0.5 * (lower[mid] + upper[mid])
    chord_mid = le + x[mid] * chord * c_dir
    bow = camber_mid - chord_mid
    upper_is_suction = bool(np.dot(upper[mid] - lower[mid], bow) > 0)
    return out, frac, chord, upper_is_suction


def _root_z(sections: list[np.ndarray]) -> float:
    return float(np.min(sections[0][:, 2]) - ROOT_DROP_MM)


def rotor37_mesh(
    folder: str | os.PathLike, *, resolution: MeshResolution | None = None
) -> tuple[BladeMesh, float, dict]:
    """Structured closed mesh of Rotor 37 with a flat platform under the hub.

    Parameters
    ----------
    folder : path-like
        Rotor 37 section folder.
    resolution : MeshResolution, optional

    Returns
    -------
    mesh : BladeMesh
    span_mm : float
        Height of the highest tip point above the platform top.
    info : dict
        ``rotor37_folder``, ``root_z_mm`` (platform top), platform size, tip chord length
        and direction.
    """
    res = resolution or MeshResolution()
    layout = res.layout
    sections = load_rotor37_sections(folder)
    loops, fracs, chords, sides = zip(*(resample_section(s, layout) for s in sections), strict=True)
    loops = np.asarray(loops)
    if len(set(sides)) != 1:
        raise BladeCamInputError(f"rotor37 folder {folder}: sections disagree on the suction side")
    root_z = _root_z(sections)
    radius = loops[:, :, 2].mean(axis=1)
    blade_span = float(radius[-1] - radius[0])
    # hub to tip: cubic interpolation through the six sections, fine in the tip band
    from scipy.interpolate import CubicSpline

    levels = ring_levels(blade_span, res)
    sigma = np.interp(levels + radius[0], radius, np.arange(N_SECTIONS))
    interp = CubicSpline(np.arange(N_SECTIONS), loops, axis=0)
    blade_rings = interp(sigma)
    blade_rings[0], blade_rings[-1] = loops[0], loops[-1]
    chord_interp = np.interp(sigma, np.arange(N_SECTIONS), np.asarray(chords))
    # root extension: the hub section straight down to the flat platform top
    hub = loops[0]
    gap = float(np.max(hub[:, 2]) - root_z)
    n_ext = max(2, int(np.ceil(gap / res.ring_coarse_mm)))
    t = np.linspace(0.0, 1.0, n_ext + 1)[:-1]
    root = hub.copy()
    root[:, 2] = root_z
    ext = root[None] + t[:, None, None] * (hub - root)[None]
    rings = np.concatenate([ext, blade_rings])
    frac = np.tile(fracs[0], (len(rings), 1))
    chord_mm = np.concatenate([np.full(n_ext, chords[0]), chord_interp])
    lo, hi = root[:, :2].min(axis=0), root[:, :2].max(axis=0)
    size = hi - lo + 2 * PLATFORM_MARGIN_MM
    platform = Platform(
        tuple(0.5 * (lo + hi)), float(size[0]), float(size[1]), PLATFORM_HEIGHT_MM, root_z
    )
    mesh = assemble_blade_mesh(
        rings,
        frac,
        chord_mm,
        layout=layout,
        platform=platform,
        resolution=res,
        suction_upper=sides[0],
    )
    span = float(np.max(loops[-1][:, 2]) - root_z)
    tip = loops[-1]
    chord_dir = tip[layout.te_arc[layout.n_te // 2], :2] - tip[0, :2]
    info = {
        "tip_chord_mm": float(chords[-1]),
        "tip_chord_angle_deg": float(np.degrees(np.arctan2(chord_dir[1], chord_dir[0]))),
        "rotor37_folder": str(Path(folder).resolve()),
        "root_z_mm": float(root_z),
        "platform": {
            "centre_xy_mm": [float(c) for c in platform.centre_xy_mm],
            "length_mm": platform.length_mm,
            "width_mm": platform.width_mm,
            "height_mm": platform.height_mm,
        },
    }
    return mesh, span, info


def rotor37_solid(folder: str | os.PathLike):
    """CadQuery solid of Rotor 37: loft through the six sections plus the flat platform.

    Parameters
    ----------
    folder : path-like

    Returns
    -------
    cadquery.Solid
        Valid solid in mm (z = radius).

    Raises
    ------
    BladeCamInputError
        If the loft or the fusion gives no valid solid.
    """
    import cadquery as cq

    sections = load_rotor37_sections(folder)
    root_z = _root_z(sections)
    hub = _open_loop(sections[0])
    below = hub.copy()
    below[:, 2] = root_z - 1.0  # inside the platform box
    from OCP.BRepOffsetAPI import BRepOffsetAPI_ThruSections

    wires = []
    for loop in [below] + [_open_loop(s) for s in sections]:
        edge = cq.Edge.makeSpline([cq.Vector(*p) for p in loop], periodic=True)
        wires.append(cq.Wire.assembleEdges([edge]))

    # The tip section is not planar (it follows the casing): loft shells and close them.
    # Below the hub the surface is ruled (vertical), as in rotor37_mesh; above it a smooth
    # loft through the six sections; a filled tip face and the planar root face close it.
    def loft(ws, ruled: bool):
        builder = BRepOffsetAPI_ThruSections(False, ruled, 1e-6)
        for w in ws:
            builder.AddWire(w.wrapped)
        builder.CheckCompatibility(False)
        builder.Build()
        if not builder.IsDone():
            raise BladeCamInputError("rotor37: the loft through the sections failed")
        return cq.Shape.cast(builder.Shape()).Faces()

    faces = loft(wires[:2], True) + loft(wires[1:], False)
    tip = cq.Face.makeNSidedSurface(wires[-1].Edges(), [])
    bottom = cq.Face.makeFromWires(wires[0])
    blade = cq.Solid.makeSolid(cq.Shell.makeShell([*faces, tip, bottom])).fix()
    lo, hi = hub[:, :2].min(axis=0), hub[:, :2].max(axis=0)
    size = hi - lo + 2 * PLATFORM_MARGIN_MM
    box = cq.Solid.makeBox(
        float(size[0]),
        float(size[1]),
        PLATFORM_HEIGHT_MM,
        pnt=cq.Vector(
            float(lo[0] - PLATFORM_MARGIN_MM),
            float(lo[1] - PLATFORM_MARGIN_MM),
            root_z - PLATFORM_HEIGHT_MM,
        ),
    )
    solid = blade.fuse(box).clean()
    if isinstance(solid, cq.Compound):
        solids = solid.Solids()
        if len(solids) != 1:
            raise BladeCamInputError(f"rotor37: blade and platform fused into {len(solids)} solids")
        solid = solids[0]
    if not solid.isValid():
        raise BladeCamInputError("rotor37: the lofted solid is not valid")
    return solid
