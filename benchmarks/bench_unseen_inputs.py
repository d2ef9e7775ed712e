"""Benchmark: inputs blade_cam never made, run through the CLI as a new user would.

::

    .venv/bin/python benchmarks/bench_unseen_inputs.py [--only NAME ...] [--list]
        [--keep DIR] [--timeout S] [--json OUT.json] [--repair]

One tiny case (``blade-cam make-case --size tiny``) gives the truth: its nominal, its scan
and the true deformed blade in the scan frame (``reference.ply``). Every other input is
built from those files by hand (numpy, trimesh, pymeshlab), never by blade_cam's mesher:
the nominal turned so its span lies along -z, +x, -y or an oblique axis, in metres or
inches, with a tip shroud, as a two-blade sector, with duplicate, degenerate or flipped
faces, small holes, quads in OBJ, binary/ASCII STL and PLY with normals and colours; the
scan of one flank, with a far fixture cluster, 2 M points, sparser than the nominal, in
metres. Round 2: half / all faces turned, a pinched (non-manifold) vertex, nominal and scan
5000 mm from the origin, a fixture plane with spikes and strays, PLY scans with intensity /
normals / colours, XYZ columns, a European CSV (decimal commas), an ASCII STL with CRLF and
tabs, the scan in scanner coordinates, a metres STL, a second blade lying apart or joined
as a blisk neighbour, a squat blade (span x0.3), and ``repair --deformed`` on duplicate
faces. Round 3: a left-handed blade, and a left-handed nominal against the right-handed
scan; OBJ groups with their own vertices, vt/vn, n-gons and negative indices; PLY
polygons; orphan vertices; a soup and a seam jittered 1e-6 mm; slivers; T-junctions; a flank
hole; debris triangles; an open tip; 107k / 429k faces; centimetres; scans with a band, the
platform or the tip missing, 5 % outliers, stripes, view-direction noise, NaN rows,
duplicates, a two-pose E57, one flank occluded, quoted and id-first CSVs. Each row runs
``blade-cam reconstruct`` (or ``repair`` with ``--repair``) in a
subprocess with a time limit and reports either the output's distance to the truth (the
max / mean distance of the output vertices to the true blade's surface and of the true
blade's vertices to the output's surface, mm) or the error line and exit code: a refusal
is correct only when it is one line, exit 2, with no output written.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

PY = sys.executable
CLI = [PY, "-m", "blade_cam"]


@dataclass
class Row:
    """One input and what the CLI made of it."""

    name: str
    what: str
    expect: str  # "works" or "refuse"
    args: list = field(default_factory=list)
    rc: int | None = None
    line: str = ""
    wall_s: float = 0.0
    cpu_s: float = 0.0
    dist: dict = field(default_factory=dict)
    verdict: str = ""
    #: reference vertex of each of the output's first vertices (None: by surface distance)
    vmap: np.ndarray | None = None
    #: the case whose truth judges this row (default the base case)
    case: Path | None = None
    #: truth vertices of the repaired region (default the case's damaged vertices)
    region: np.ndarray | None = None
    #: the blade's size relative to the base case (the limits scale with it)
    scale: float = 1.0
    #: offset of the input's frame from the case's (the output is moved back by it)
    shift: np.ndarray | None = None
    #: rotation and offset (R, t) the scan was moved by: output = R x + t of the truth's
    frame: tuple | None = None


# --------------------------------------------------------------------------------------
# inputs


def _rot(axis, deg) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(np.radians(deg) * np.asarray(axis, float)).as_matrix()


def _span_to(target) -> np.ndarray:
    """Rotation taking +z (the case's span) to ``target``."""
    from scipy.spatial.transform import Rotation

    t = np.asarray(target, float) / np.linalg.norm(target)
    if np.allclose(t, [0, 0, -1]):
        return _rot([1, 0, 0], 180)
    r, _ = Rotation.align_vectors([t], [[0.0, 0.0, 1.0]])
    return r.as_matrix()


def _write_ply(path: Path, V, F, *, binary=True, normals=False, colours=False) -> Path:
    import trimesh

    m = trimesh.Trimesh(V, F, process=False)
    if colours:
        m.visual.vertex_colors = np.tile([200, 120, 40, 255], (len(V), 1)).astype(np.uint8)
    data = trimesh.exchange.ply.export_ply(
        m, encoding="binary" if binary else "ascii", vertex_normal=normals
    )
    path.write_bytes(data)
    return path


def _write_stl(path: Path, V, F, *, binary=True) -> Path:
    import trimesh

    m = trimesh.Trimesh(V, F, process=False)
    path.write_bytes(
        trimesh.exchange.stl.export_stl(m)
        if binary
        else trimesh.exchange.stl.export_stl_ascii(m).encode()
    )
    return path


def _write_quad_obj(path: Path, V, F) -> Path:
    """OBJ whose faces are quads where two triangles share an edge (pairs greedily)."""
    import trimesh

    m = trimesh.Trimesh(V, F, process=False)
    used = np.zeros(len(F), bool)
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in V]
    for a, b in m.face_adjacency:
        if used[a] or used[b]:
            continue
        fa, fb = F[a], F[b]
        shared = set(fa) & set(fb)
        other_b = [v for v in fb if v not in shared][0]
        # insert other_b into fa's cycle between the shared pair
        for k in range(3):
            p, q = fa[k], fa[(k + 1) % 3]
            if {p, q} == shared:
                quad = [fa[k], other_b, fa[(k + 1) % 3], fa[(k + 2) % 3]]
                break
        lines.append("f " + " ".join(str(i + 1) for i in quad))
        used[a] = used[b] = True
    for i in np.flatnonzero(~used):
        lines.append("f " + " ".join(str(j + 1) for j in F[i]))
    path.write_text("\n".join(lines) + "\n")
    return path


def _write_xyz(path: Path, P, fmt: str = "%.6f") -> Path:
    np.savetxt(path, P, fmt=fmt)
    return path


def _shroud(V, F, *, thickness=2.0, margin=3.0):
    """A box shroud on the blade's tip (separate shell, overlapping the tip by 0.5 mm)."""
    import trimesh

    top = V[:, 2].max()
    lo, hi = V[V[:, 2] > top - 5, :2].min(0) - margin, V[V[:, 2] > top - 5, :2].max(0) + margin
    box = trimesh.creation.box(
        extents=[hi[0] - lo[0], hi[1] - lo[1], thickness],
        transform=trimesh.transformations.translation_matrix(
            [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, top - 0.5 + thickness / 2]
        ),
    )
    box = box.subdivide().subdivide().subdivide()
    return np.vstack([V, box.vertices]), np.vstack([F, box.faces + len(V)]), box


def _shroud_points(case: Path, box, n: int = 6000, seed: int = 2):
    """Scan points of the shroud: its box, moved as the case's tip moved, scan frame."""
    from blade_cam.io.mesh_io import read_mesh

    meta = json.loads((case / "case.json").read_text())
    to_blade = np.asarray(meta["scan_to_blade"])
    V, _ = read_mesh(case / "nominal.ply")
    Vr, _ = read_mesh(case / "reference.ply")
    tip = np.asarray(meta["labels"]["tip"])
    R, t = to_blade[:3, :3], to_blade[:3, 3]
    moved = Vr[tip] @ R.T + t  # the true tip in the blade frame
    # the shroud moves rigidly with the tip cap (Kabsch fit of the cap's motion)
    a, b = V[tip] - V[tip].mean(0), moved - moved.mean(0)
    u, _, vt = np.linalg.svd(a.T @ b)
    Q = (u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt).T
    box_v = (np.asarray(box.vertices) - V[tip].mean(0)) @ Q.T + moved.mean(0)
    P = _sample(box_v, np.asarray(box.faces), n, seed)
    return (P - t) @ R  # blade -> scan frame: R^T (p - t), rows


def _sample(V, F, n, seed, noise=0.02):
    import trimesh

    m = trimesh.Trimesh(V, F, process=False)
    P, fi = trimesh.sample.sample_surface(m, n, seed=seed)
    rng = np.random.default_rng(seed)
    return P + rng.normal(0.0, noise, (n, 1)) * m.face_normals[fi]


def build_inputs(case: Path, work: Path, *, repair: bool) -> list[Row]:
    """Every input row, its files written under ``work``."""
    from blade_cam.io.mesh_io import read_mesh
    from blade_cam.io.points_io import read_points

    V, F = read_mesh(case / "nominal.ply")
    S = read_points(case / "scan.ply")
    Vr, Fr = read_mesh(case / "reference.ply")
    rng = np.random.default_rng(0)
    rows: list[Row] = []
    cmd = "repair" if repair else "reconstruct"

    same = np.arange(len(V))

    def nominal_row(name, what, path, expect="works", scan=case / "scan.ply", vmap=same):
        rows.append(Row(name, what, expect, [cmd, str(path), str(scan)], vmap=vmap))

    def scan_row(name, what, path, expect="works", nominal=case / "nominal.ply"):
        rows.append(Row(name, what, expect, [cmd, str(nominal), str(path)], vmap=same))

    nominal_row("peer", "the case's own nominal and scan", case / "nominal.ply")
    for name, axis in {
        "span_-z": [0, 0, -1],
        "span_+x": [1, 0, 0],
        "span_-y": [0, -1, 0],
        "span_oblique": [1, -2, 0.7],
    }.items():
        R = _span_to(axis) @ _rot([0, 0, 1], 37)
        p = _write_ply(work / f"{name}.ply", V @ R.T + [12.0, -40.0, 7.0], F)
        nominal_row(name, f"nominal turned, span along {axis}", p)
    nominal_row("metres", "nominal in metres", _write_ply(work / "m.ply", V / 1000, F), "refuse")
    nominal_row("inches", "nominal in inches", _write_ply(work / "in.ply", V / 25.4, F), "refuse")
    Vs, Fs, box = _shroud(V, F)
    nominal_row(
        "tip_shroud",
        "nominal with a box tip shroud (second shell), scan without",
        _write_ply(work / "shroud.ply", Vs, Fs),
    )
    shroud_scan = _write_xyz(work / "scan_shroud.xyz", np.vstack([S, _shroud_points(case, box)]))
    nominal_row(
        "tip_shroud_scanned",
        "nominal and scan with a box tip shroud",
        work / "shroud.ply",
        scan=shroud_scan,
    )
    R2 = _rot([1, 0, 0], 25)  # a second blade turned about an axial hub axis below
    c = np.array([0.0, 0.0, -80.0])
    V2 = np.vstack([V, (V - c) @ R2.T + c])
    F2 = np.vstack([F, F + len(V)])
    nominal_row(
        "two_blades",
        "blisk sector: two blades in one mesh",
        _write_ply(work / "two.ply", V2, F2),
        "refuse",
    )
    k = rng.choice(len(F), len(F) // 10, replace=False)
    dup_k = k
    nominal_row(
        "dup_faces",
        "10 % of the faces written twice",
        _write_ply(work / "dup.ply", V, np.vstack([F, F[k]])),
    )
    deg = np.column_stack([F[k, 0], F[k, 0], F[k, 1]])
    nominal_row(
        "degenerate",
        "10 % extra zero-area triangles",
        _write_ply(work / "deg.ply", V, np.vstack([F, deg])),
    )
    Ff = F.copy()
    Ff[k] = Ff[k][:, ::-1]
    nominal_row(
        "flipped", "10 % of the faces wound backwards", _write_ply(work / "flip.ply", V, Ff)
    )
    nm = np.column_stack([F[k[:20], 0], F[k[:20], 1], np.full(20, len(V))])
    Vn = np.vstack([V, V[F[k[0]]].mean(0) + [0.0, 0.0, 0.3]])
    nominal_row(
        "non_manifold",
        "20 fins on edges (non-manifold edges)",
        _write_ply(work / "nm.ply", Vn, np.vstack([F, nm])),
        "refuse",
    )
    holes = _holes(V, F, rng)
    nominal_row(
        "holes",
        "six small holes (faces and vertices removed)",
        _write_ply(work / "holes.ply", *holes[:2]),
        vmap=holes[2],
    )
    nominal_row(
        "quads_obj",
        "OBJ of quads (pairs of triangles) and triangles",
        _write_quad_obj(work / "quads.obj", V, F),
    )
    nominal_row("stl_binary", "binary STL", _write_stl(work / "b.stl", V, F), vmap=None)
    nominal_row("stl_ascii", "ASCII STL", _write_stl(work / "a.stl", V, F, binary=False), vmap=None)
    nominal_row(
        "ply_ascii_normals_colours",
        "ASCII PLY with normals and colours",
        _write_ply(work / "nc.ply", V, F, binary=False, normals=True, colours=True),
    )
    for k, label in ((20.0 / 60.0, "20mm"), (5.0, "300mm")):
        sc = _scaled_case(case, work / f"case_{label}", k)
        rows.append(
            Row(
                f"blade_{label}",
                f"the blade scaled x{k:.3g} (span {label})",
                "works",
                [cmd, str(sc / "nominal.ply"), str(sc / "scan.ply")],
                vmap=same,
                case=sc,
                scale=k,
            )
        )
        Vk, Fk = read_mesh(sc / "nominal.ply")
        rm = _write_ply(work / f"remesh_{label}.ply", *_pymeshlab_remesh(Vk, Fk, 0.02 * k * 60))
        rows.append(
            Row(
                f"blade_{label}_remesh",
                f"x{k:.3g}, pymeshlab isotropic remesh",
                "works",
                [cmd, str(rm), str(sc / "scan.ply")],
                vmap=None,
                case=sc,
                scale=k,
            )
        )
    # scans
    scan_row("scan_inches", "scan in inches", _write_xyz(work / "scan_in.xyz", S / 25.4), "refuse")
    le_scan, le_region = _le_deposit_scan(Vr, Fr, case, rng)
    rows.append(
        Row(
            "scan_le_deposit",
            "weld deposit on the leading edge at mid-span, tip intact",
            "works",
            [cmd, str(case / "nominal.ply"), str(_write_xyz(work / "scan_le.xyz", le_scan))],
            vmap=same,
            region=le_region,
        )
    )
    nrm = _normals_at(Vr, Fr, S)
    scan_row("scan_metres", "scan in metres", _write_xyz(work / "scan_m.xyz", S / 1000), "refuse")
    P = S.copy()
    centre = S.mean(0) + 100.0 * _unit(rng.normal(size=3))
    fixture = centre + rng.normal(0.0, 3.0, (4000, 3))
    scan_row(
        "scan_fixture",
        "scan + a far 4000-point fixture cluster 100 mm away",
        _write_xyz(work / "scan_fix.xyz", np.vstack([P, fixture])),
    )
    scan_row(
        "scan_sparse",
        "scan of 1500 points (fewer than the 3,356 vertices)",
        _write_xyz(work / "scan_sparse.xyz", S[rng.choice(len(S), 1500, replace=False)]),
        "refuse",
    )
    big = _sample(Vr, Fr, 2_000_000, 1)
    np.save(work / "scan_2m.npy", big)
    scan_row("scan_2M", "2 M points sampled from the true blade (no deposit)", work / "scan_2m.npy")
    side = _one_side(Vr, Fr, S, nrm)
    scan_row(
        "scan_one_side", "only one flank scanned", _write_xyz(work / "side.xyz", side), "refuse"
    )
    _new_inputs(rows, case, work, V, F, S, Vr, Fr, nominal_row, scan_row, cmd)
    _round3_inputs(rows, case, work, V, F, S, Vr, Fr, nominal_row, scan_row, cmd)
    second, neighbour = _other_blades(Vr, Fr, case)
    scan_row(
        "scan_second_blade",
        "scan + a second (unwelded) blade lying 120 mm away, turned 60 deg",
        _write_xyz(work / "scan_second.xyz", np.vstack([S, second])),
        "refuse",
    )
    scan_row(
        "scan_neighbour_blade",
        "scan + the neighbouring blade of a blisk (25 deg round a hub 80 mm below)",
        _write_xyz(work / "scan_neighbour.xyz", np.vstack([S, neighbour])),
        "refuse",
    )
    sq = _squat_case(case, work / "case_squat", 0.3)
    rows.append(
        Row(
            "squat_blade",
            "span x0.3 in the blade frame (20 mm span over a 50 x 35 mm platform)",
            "works",
            [cmd, str(sq / "nominal.ply"), str(sq / "scan.ply")],
            vmap=same,
            case=sq,
        )
    )
    if repair:  # the true deformed blade given as the model, on the nominal with duplicates
        dup_ref = _write_ply(work / "dup_ref.ply", Vr, np.vstack([F, F[dup_k]]))
        rows.append(
            Row(
                "dup_faces_deformed",
                "10 % duplicate faces, repair --deformed (the truth with the same faces)",
                "works",
                [cmd, str(work / "dup.ply"), str(case / "scan.ply"), "--deformed", str(dup_ref)],
                vmap=same,
            )
        )
    return rows


def _new_inputs(rows, case, work, V, F, S, Vr, Fr, nominal_row, scan_row, cmd) -> None:
    """Second round (issue 10, helper S): winding, far origin, clutter, columns, frames."""
    rng = np.random.default_rng(7)
    half = rng.random(len(F)) < 0.5
    Fh = F.copy()
    Fh[half] = Fh[half][:, ::-1]
    nominal_row(
        "half_flipped", "half the faces wound backwards", _write_ply(work / "half.ply", V, Fh)
    )
    nominal_row(
        "all_flipped",
        "every face wound backwards (inward normals)",
        _write_ply(work / "allflip.ply", V, F[:, ::-1]),
    )
    bow = _bowtie(V, F)
    nominal_row(
        "nm_vertex",
        "two holes' rims pinched into one non-manifold vertex",
        _write_ply(work / "bowtie.ply", *bow[:2]),
        vmap=bow[2],
    )
    off = np.array([5000.0, -5000.0, 5000.0])
    far_scan = _write_xyz(work / "scan_far.xyz", S + off, fmt="%.6f")
    rows.append(
        Row(
            "far_origin",
            "nominal and scan 5000 mm from the origin (same offset)",
            "works",
            [cmd, str(_write_ply(work / "far.ply", V + off, F)), str(far_scan)],
            vmap=np.arange(len(V)),
            shift=off,
        )
    )
    nominal_row(
        "far_nominal",
        "nominal 5000 mm from the origin, scan as scanned",
        _write_ply(work / "far_nom.ply", V + off, F),
    )
    scan_row(
        "scan_clutter",
        "scan + a fixture plane under the root, 1 % spikes and 300 stray points",
        _write_xyz(work / "scan_clutter.xyz", _cluttered(S, Vr, case, rng)),
    )
    nrm = _normals_at(Vr, Fr, S)
    scan_row(
        "scan_ply_props",
        "binary PLY scan: intensity before x y z, normals, colours (uchar)",
        _write_point_ply(work / "scan_props.ply", S, nrm, binary=True),
    )
    scan_row(
        "scan_ply_props_ascii",
        "ASCII PLY scan: intensity, x y z as double, normals, colours",
        _write_point_ply(work / "scan_props_a.ply", S, nrm, binary=False),
    )
    cols = np.column_stack([S, nrm, np.tile([200, 120, 40], (len(S), 1))])
    scan_row(
        "scan_xyz_columns",
        "XYZ text: x y z nx ny nz r g b, a header line",
        _write_text(work / "scan_cols.xyz", "X Y Z NX NY NZ R G B", cols, " "),
    )
    scan_row(
        "scan_csv_semicolon",
        "CSV with ';' separators and decimal commas (European export)",
        _write_text(work / "scan_eu.csv", "x;y;z", S, ";", decimal_comma=True),
    )
    nominal_row(
        "stl_ascii_crlf",
        "ASCII STL, CRLF line ends, tabs, upper-case keywords",
        _write_odd_stl(work / "odd.stl", V, F),
        vmap=None,
    )
    R = _rot([0.3, -0.8, 0.52], 137.0)
    rows.append(
        Row(
            "scan_rotated",
            "scan in scanner coordinates: turned 137 deg about an oblique axis, 800 mm off",
            "works",
            [
                cmd,
                str(case / "nominal.ply"),
                str(_write_xyz(work / "scan_rot.xyz", S @ R.T + [800.0, 250.0, -400.0])),
            ],
            vmap=np.arange(len(V)),
            frame=(R, np.array([800.0, 250.0, -400.0])),
        )
    )
    rows.append(
        Row(
            "metres_nominal_mm_scan",
            "nominal in metres (STL), scan in mm",
            "refuse",
            [cmd, str(_write_stl(work / "m.stl", V / 1000.0, F)), str(case / "scan.ply")],
        )
    )


# --------------------------------------------------------------------------------------
# round 3 (issue 10, helper W): handedness, OBJ/PLY polygons, jittered seams, slivers,
# T-junctions, a flank hole, debris, an open tip, orphan vertices, dense nominals; scans
# with a band missing, outliers, stripes, anisotropic noise, NaN rows, duplicates, E57
# with two poses.


def _round3_inputs(rows, case, work, V, F, S, Vr, Fr, nominal_row, scan_row, cmd) -> None:
    """Third round: inputs of other structure than blade_cam's own (issue 10, helper W)."""
    from blade_cam.io.mesh_io import read_mesh

    rng = np.random.default_rng(23)
    meta = json.loads((case / "case.json").read_text())
    T = np.asarray(meta["scan_to_blade"])
    R, t = T[:3, :3], T[:3, 3]
    labels = {k: np.asarray(v) for k, v in meta["labels"].items()}
    n = len(V)
    same = np.arange(n)
    Vd, Fd = read_mesh(case / "deposited.ply")

    # a left-handed blade: nominal, truth and scan mirrored in the blade frame's y
    D = np.diag([1.0, -1.0, 1.0])
    A = R.T @ D @ R  # scan frame -> mirrored scan frame: x' = A x + b
    b = (t @ D - t) @ R
    mirror_scan = _write_xyz(work / "scan_mirror.xyz", S @ A.T + b)
    rows.append(
        Row(
            "mirrored",
            "left-handed blade: nominal, truth and scan mirrored (faces rewound outward)",
            "works",
            [cmd, str(_write_ply(work / "mirror.ply", V @ D, F[:, ::-1])), str(mirror_scan)],
            vmap=same,
            frame=(A, b),
        )
    )
    nominal_row(
        "mirrored_nominal_only",
        "left-handed nominal, the right-handed blade's scan",
        work / "mirror.ply",
        "refuse",
    )
    for k, label in ((20.0 / 60.0, "20mm"), (5.0, "300mm")):
        sc = _scaled_case(case, work / f"case_{label}", k)
        Vk, Fk = read_mesh(sc / "nominal.ply")
        rows.append(
            Row(
                f"mirrored_nominal_only_{label}",
                f"left-handed nominal, the right-handed blade's scan, x{k:.3g} (span {label})",
                "refuse",
                [
                    cmd,
                    str(_write_ply(work / f"mirror_{label}.ply", Vk @ D, Fk[:, ::-1])),
                    str(sc / "scan.ply"),
                ],
                case=sc,
                scale=k,
            )
        )
    obj, obj_map = _write_group_obj(work / "groups.obj", V, F, rng)
    nominal_row(
        "obj_ngons_groups",
        "OBJ: 4 'o' groups, each with its own vertices (seams), vt/vn, n-gon fans, "
        "negative indices",
        obj,
        vmap=obj_map,
    )
    nominal_row(
        "ply_quads",
        "PLY with quad and triangle faces (list uchar int)",
        _write_poly_ply(work / "quads.ply", V, F),
    )
    orphan_V, orphan_F, orphan_map = _orphans(V, F, rng)
    nominal_row(
        "orphan_vertices",
        "60 unreferenced vertices scattered through the vertex list",
        _write_ply(work / "orphans.ply", orphan_V, orphan_F),
        vmap=orphan_map,
    )
    soup = V[F.reshape(-1)] + rng.normal(0.0, 1e-6, (3 * len(F), 3))
    nominal_row(
        "soup_jitter",
        "triangle soup, each corner's copies 1e-6 mm apart (unwelded, jittered)",
        _write_ply(work / "soup_jitter.ply", soup, np.arange(3 * len(F)).reshape(-1, 3)),
        vmap=F.reshape(-1),
    )
    Vs, Fs, smap = _jittered_seam(V, F, rng)
    nominal_row(
        "seam_jitter",
        "a chordwise seam at mid-span: upper half's rim vertices copied, 1e-6 mm off",
        _write_ply(work / "seam_jitter.ply", Vs, Fs),
        vmap=smap,
    )
    nominal_row(
        "slivers",
        "300 edges split 0.1 % from an end (sliver triangles, conforming)",
        _write_ply(work / "slivers.ply", *_split_edges(V, F, rng, 300, 0.001, both=True)),
    )
    nominal_row(
        "t_junctions",
        "200 edges split on one side only (T-junctions: cracks of zero width)",
        _write_ply(work / "tjunction.ply", *_split_edges(V, F, rng, 200, 0.5, both=False)),
    )
    hole = _flank_hole(V, F, labels, radius=3.0)
    nominal_row(
        "flank_hole",
        "a 6 mm hole in the pressure flank at mid-span",
        _write_ply(work / "flank_hole.ply", *hole[:2]),
        vmap=hole[2],
    )
    debris = _debris(V, rng)
    nominal_row(
        "debris_shells",
        "5 loose triangles 30-60 mm from the blade (debris shells)",
        _write_ply(work / "debris.ply", np.vstack([V, debris]), np.vstack([F, _debris_faces(n)])),
    )
    cap = np.zeros(n, bool)
    cap[labels["tip"]] = True
    opened = _drop_vertices(V, F, cap)
    nominal_row(
        "open_tip",
        "no tip cap: the tip's inner vertices and their faces removed",
        _write_ply(work / "open_tip.ply", *opened[:2]),
        vmap=opened[2],
    )
    for times in (2, 3):
        Vk, Fk = _subdivide(V, F, times)
        nominal_row(
            f"nominal_{len(Fk) // 1000}k",
            f"midpoint-subdivided x{times}: {len(Vk)} vertices, {len(Fk)} faces",
            _write_ply(work / f"dense{times}.ply", Vk, Fk),
        )

    # scans
    B = S @ R.T + t  # blade frame, span along +z
    z = B[:, 2]
    lo, hi = np.quantile(z[z > 0], [0.0, 1.0])
    band = (z > lo + 0.45 * (hi - lo)) & (z < lo + 0.6 * (hi - lo))
    scan_row(
        "scan_band_missing",
        "a band of 15 % of the span not scanned (45-60 %)",
        _write_xyz(work / "scan_band.xyz", S[~band]),
    )
    k = rng.choice(len(S), len(S) // 20, replace=False)
    out = S.copy()
    out[k] += _unit_rows(rng.normal(size=(len(k), 3))) * rng.uniform(0.3, 3.0, (len(k), 1))
    scan_row(
        "scan_outliers_5pct",
        "5 % of the points moved 0.3-3 mm off in random directions",
        _write_xyz(work / "scan_out5.xyz", out),
    )
    dense = _sample(Vd, Fd, 60000, 9)
    dB = dense @ R.T + t
    phase = np.mod(dB[:, 0], 2.0) < 0.5
    keep = phase | (rng.random(len(dense)) < 0.1)
    scan_row(
        "scan_stripes",
        "line-scanner stripes: 0.5 mm dense bands every 2 mm, 10 % density between",
        _write_xyz(work / "scan_stripes.xyz", dense[keep]),
    )
    view = _unit(np.array([0.3, -1.0, 0.4]))
    aniso = _sample(Vd, Fd, 20000, 10, noise=0.0) + rng.normal(0.0, 0.05, (20000, 1)) * view
    scan_row(
        "scan_view_noise",
        "0.05 mm noise along one view direction (not the normal), 20k points",
        _write_xyz(work / "scan_view.xyz", aniso),
    )
    bad = S.copy()
    k = rng.choice(len(S), 200, replace=False)
    bad[k[:150]] = np.nan
    bad[k[150:], 1] = np.inf
    scan_row(
        "scan_nan_rows",
        "XYZ with 150 'nan' rows and 50 'inf' values (an organised scanner export)",
        _write_xyz(work / "scan_nan.xyz", bad),
        "refuse",
    )
    np.save(work / "scan_nan.npy", bad)
    scan_row("scan_nan_npy", "the same as NPY", work / "scan_nan.npy", "refuse")
    k = rng.choice(len(S), len(S) // 3, replace=False)
    scan_row(
        "scan_duplicates",
        "every point twice, a third of them three times (two passes merged)",
        _write_xyz(work / "scan_dup.xyz", np.vstack([S, S, S[k]])),
    )
    scan_row("scan_cm", "scan in centimetres", _write_xyz(work / "scan_cm.xyz", S / 10.0), "refuse")
    nominal_row(
        "nominal_cm", "nominal in centimetres", _write_ply(work / "cm.ply", V / 10.0, F), "refuse"
    )
    scan_row(
        "scan_no_platform",
        "airfoil only: every point below the platform top cut away (root in the fixture)",
        _write_xyz(work / "scan_noplat.xyz", S[z > 0.5]),
        "refuse",  # the span position is not fixed: it slid 0.9 mm (14ae2fc refuses it)
    )
    scan_row(
        "scan_tip_missing",
        "the top 10 % of the span not scanned (tip broken off, not welded yet)",
        _write_xyz(work / "scan_notip.xyz", S[z < lo + 0.9 * (hi - lo)]),
    )
    dB = dense @ R.T + t
    dn = _normals_at(Vd, Fd, dense) @ R.T  # blade frame
    one = dense[(dn[:, 1] > 0.2) | (dB[:, 2] < 0.0)]  # one face and the root
    scan_row(
        "scan_one_flank_dense",
        "one flank (and the root) scanned, 60k points: the other flank occluded",
        _write_xyz(work / "scan_one_dense.xyz", one),
        "refuse",
    )
    side = _one_side(Vr, Fr, dense, _normals_at(Vr, Fr, dense))
    scan_row(
        "scan_one_side_dense",
        "only one flank scanned (as scan_one_side), 17k points of a 60k scan",
        _write_xyz(work / "side_dense.xyz", side),
        "refuse",
    )
    quoted = ['"X","Y","Z"'] + [f'"{x:.6f}","{y:.6f}","{z:.6f}"' for x, y, z in S]
    (work / "scan_quoted.csv").write_text("\n".join(quoted) + "\n")
    scan_row(
        "scan_csv_quoted",
        'CSV with quoted fields ("12.5","3.25",...) and a quoted header',
        work / "scan_quoted.csv",
    )
    ids = np.column_stack([np.arange(len(S)), S])
    scan_row(
        "scan_csv_id_first",
        "CSV 'id,x,y,z': a point index before the coordinates",
        _write_text(work / "scan_id.csv", "id,x,y,z", ids, ","),
    )
    scan_row(
        "scan_e57_two_poses",
        "E57 (pye57) of two scans in metres, each in its own pose",
        _write_e57_two(work / "two_poses.e57", S, rng),
    )


def _unit_rows(X):
    return X / np.linalg.norm(X, axis=1, keepdims=True)


def _write_group_obj(path: Path, V, F, rng):
    """An OBJ in four ``o`` groups, each writing its own vertices (seams between them).

    Faces are grouped by the octant of their centroid in the first two principal axes;
    each group writes the vertices it uses (``v``, ``vt``, ``vn``), faces as
    ``f v/vt/vn``, fans of three triangles round a vertex as one pentagon, and the last
    group's faces with negative (relative) indices. Saves the file vertex -> nominal vertex
    map.
    """
    import trimesh

    m = trimesh.Trimesh(V, F, process=False)
    X = V - V.mean(0)
    ax = np.linalg.svd(X, full_matrices=False)[2]
    c = m.triangles_center - V.mean(0)
    group = (c @ ax[0] > 0).astype(int) * 2 + (c @ ax[1] > 0).astype(int)
    vn = m.vertex_normals
    lines = ["# exported by hand", "mtllib none.mtl"]
    vmap: list[int] = []
    for g in range(4):
        fg = F[group == g]
        used = np.unique(fg)
        local = -np.ones(len(V), np.int64)
        local[used] = np.arange(len(used)) + len(vmap) + 1  # 1-based file index
        lines.append(f"o part_{g}")
        lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in V[used]]
        lines += [f"vt {u:.4f} {w:.4f}" for u, w in rng.random((len(used), 2))]
        lines += [f"vn {a:.5f} {b:.5f} {c:.5f}" for a, b, c in vn[used]]
        lines.append("usemtl steel")
        vmap += used.tolist()
        total = len(vmap)
        for poly in _fans(fg):
            ids = local[poly]
            if g == 3:  # negative indices, relative to the vertices read so far
                toks = [f"{i - total - 1}/{i - total - 1}/{i - total - 1}" for i in ids]
            else:
                toks = [f"{i}/{i}/{i}" for i in ids]
            lines.append("f " + " ".join(toks))
    path.write_text("\n".join(lines) + "\n")
    return path, np.asarray(vmap)


def _fans(F):
    """Polygons of ``F``: fans of up to three triangles round a vertex as one polygon.

    Each polygon fan-triangulated from its first vertex gives back the triangles.
    """
    by_edge = {}
    for i, f in enumerate(F):
        for k in range(3):
            by_edge[(int(f[k]), int(f[(k + 1) % 3]))] = i
    used = np.zeros(len(F), bool)
    polys = []
    for i in range(0, len(F), 5):
        if used[i]:
            continue
        poly = [int(x) for x in F[i]]
        used[i] = True
        for _ in range(2):  # the face across the edge last -> first holds (first, last, next)
            j = by_edge.get((poly[0], poly[-1]))
            if j is None or used[j]:
                break
            g = [int(x) for x in F[j]]
            g = g[g.index(poly[0]) :] + g[: g.index(poly[0])]
            if g[1] != poly[-1] or g[2] in poly:
                break
            poly.append(g[2])
            used[j] = True
        polys.append(poly)
    polys += [[int(x) for x in F[i]] for i in np.flatnonzero(~used)]
    return polys


def _write_poly_ply(path: Path, V, F) -> Path:
    """Binary PLY whose faces are the polygons of :func:`_fans` (3 to 5 corners)."""
    polys = _fans(F)
    head = [
        "ply",
        "format binary_little_endian 1.0",
        f"element vertex {len(V)}",
        *(f"property double {c}" for c in "xyz"),
        f"element face {len(polys)}",
        "property list uchar int vertex_indices",
        "end_header",
    ]
    body = [np.asarray(V, "<f8").tobytes()]
    for p in polys:
        body.append(np.uint8(len(p)).tobytes() + np.asarray(p, "<i4").tobytes())
    path.write_bytes(("\n".join(head) + "\n").encode() + b"".join(body))
    return path


def _orphans(V, F, rng, count=60):
    """``count`` unreferenced vertices inserted at random places in the vertex list."""
    n = len(V)
    total = n + count
    slots = np.sort(rng.choice(total, count, replace=False))
    is_orphan = np.zeros(total, bool)
    is_orphan[slots] = True
    new_index = np.flatnonzero(~is_orphan)  # file index of nominal vertex i
    Vo = np.empty((total, 3))
    Vo[new_index] = V
    lo, hi = V.min(0), V.max(0)
    Vo[is_orphan] = rng.uniform(lo, hi, (count, 3))
    vmap = -np.ones(total, np.int64)
    vmap[new_index] = np.arange(n)
    return Vo, new_index[F], vmap


def _jittered_seam(V, F, rng):
    """Faces above mid-span use copies (1e-6 mm off) of the vertices they share below."""
    z = V[:, 2]  # the nominal's span is +z, the platform top at 0
    mid = 0.5 * (z[z > 0].min() + z.max())
    upper = z[F].mean(1) > mid
    shared = np.intersect1d(np.unique(F[upper]), np.unique(F[~upper]))
    copy = -np.ones(len(V), np.int64)
    copy[shared] = len(V) + np.arange(len(shared))
    Fs = F.copy()
    up = Fs[upper]
    Fs[upper] = np.where(copy[up] >= 0, copy[up], up)
    Vs = np.vstack([V, V[shared] + rng.normal(0.0, 1e-6, (len(shared), 3))])
    return Vs, Fs, np.concatenate([np.arange(len(V)), shared])


def _split_edges(V, F, rng, count, at, *, both):
    """Split ``count`` interior edges at fraction ``at``; ``both=False`` splits only one
    of the two faces (a T-junction). New vertices are appended."""
    import trimesh

    m = trimesh.Trimesh(V, F, process=False)
    pairs = m.face_adjacency[rng.permutation(len(m.face_adjacency))]
    edges = m.face_adjacency_edges
    taken = np.zeros(len(F), bool)
    Vn, Fn = [V], F.copy()
    extra = []
    nv = len(V)
    order = rng.permutation(len(pairs))
    for k in order:
        fa, fb = m.face_adjacency[k]
        if taken[fa] or taken[fb]:
            continue
        e0, e1 = edges[k]
        p = V[e0] + at * (V[e1] - V[e0])
        Vn.append(p[None])
        for f in (fa, fb) if both else (fa,):
            tri = list(Fn[f])
            # the edge's corners in this face's order, and the opposite corner
            i0 = tri.index(e0)
            i1 = tri.index(e1)
            o = [x for x in tri if x not in (e0, e1)][0]
            if (i0 + 1) % 3 == i1:
                a, b = e0, e1
            else:
                a, b = e1, e0
            Fn[f] = [a, nv, o]
            extra.append([nv, b, o])
        taken[fa] = taken[fb] = True
        nv += 1
        if nv - len(V) == count:
            break
    return np.vstack(Vn), np.vstack([Fn, np.asarray(extra, np.int64)])


def _drop_vertices(V, F, drop):
    """The mesh without the vertices ``drop`` (bool) and every face touching them."""
    Fk = F[~drop[F].any(1)]
    used = np.unique(Fk)
    remap = -np.ones(len(V), np.int64)
    remap[used] = np.arange(len(used))
    return V[used], remap[Fk], used


def _flank_hole(V, F, labels, *, radius):
    """A round hole of ``radius`` mm in the pressure flank at mid-span."""
    pf = labels["PF"]
    z = V[pf, 2]
    c = V[pf[np.argmin(np.abs(z - np.median(z)))]]
    return _drop_vertices(V, F, np.linalg.norm(V - c, axis=1) < radius)


def _debris(V, rng, count=5):
    """``count`` small triangles 30-60 mm from the blade's centre (3 vertices each)."""
    c = V.mean(0)
    pts = []
    for _ in range(count):
        p = c + _unit(rng.normal(size=3)) * rng.uniform(30.0, 60.0)
        pts.append(p + rng.normal(0.0, 0.5, (3, 3)))
    return np.vstack(pts)


def _debris_faces(n, count=5):
    return n + np.arange(3 * count).reshape(-1, 3)


def _subdivide(V, F, times):
    """Midpoint subdivision (trimesh: the given vertices first, midpoints after)."""
    import trimesh

    for _ in range(times):
        V, F = trimesh.remesh.subdivide(V, F)
    return np.asarray(V), np.asarray(F, np.int64)


def _write_e57_two(path: Path, S, rng) -> Path:
    """An E57 of two scans (halves of ``S``), metres, each stored in its own local frame."""
    import pye57
    from scipy.spatial.transform import Rotation

    if path.exists():
        path.unlink()
    half = S[:, 0] > np.median(S[:, 0])
    e57 = pye57.E57(str(path), mode="w")
    for k, part in enumerate((S[half], S[~half])):
        rot = Rotation.from_rotvec(_unit(rng.normal(size=3)) * np.radians(40.0 + 70.0 * k))
        trans = rng.uniform(-2.0, 2.0, 3)  # metres
        local = (part / 1000.0 - trans) @ rot.as_matrix()  # global = R local + t
        q = rot.as_quat()  # x y z w
        e57.write_scan_raw(
            {f"cartesian{c}": local[:, i].copy() for i, c in enumerate("XYZ")},
            name=f"pose {k}",
            rotation=np.array([q[3], q[0], q[1], q[2]]),
            translation=trans,
        )
    e57.close()
    return path


def _bowtie(V, F):
    """Two small holes whose rims share one vertex: a non-manifold (pinched) vertex."""
    import trimesh

    m = trimesh.Trimesh(V, F, process=False)
    # a vertex v on a flank and two of its neighbours a, b not adjacent to each other:
    # removing the faces around a and around b except those touching v leaves v on two rims
    for v in range(len(V) // 3, len(V)):
        ring = m.vertex_neighbors[v]
        pairs = [(a, b) for a in ring for b in ring if a < b and b not in m.vertex_neighbors[a]]
        if len(ring) >= 6 and pairs:
            a, b = pairs[0]
            break
    drop = ((F == a).any(1) | (F == b).any(1)) & ~(F == v).any(1)
    Fk = F[~drop]
    used = np.unique(Fk)
    remap = -np.ones(len(V), np.int64)
    remap[used] = np.arange(len(used))
    return V[used], remap[Fk], used


def _cluttered(S, Vr, case: Path, rng):
    """The scan plus a fixture plane under the root, 1 % spikes and stray points."""
    meta = json.loads((case / "case.json").read_text())
    to_blade = np.asarray(meta["scan_to_blade"])
    R, t = to_blade[:3, :3], to_blade[:3, 3]
    B = S @ R.T + t  # blade frame: span along +z, root at the bottom
    lo, hi = B.min(0), B.max(0)
    n = 6000
    plane = np.column_stack(
        [
            rng.uniform(lo[0] - 20, hi[0] + 20, n),
            rng.uniform(lo[1] - 20, hi[1] + 20, n),
            np.full(n, lo[2] - 2.0) + rng.normal(0, 0.02, n),
        ]
    )
    k = rng.choice(len(B), len(B) // 100, replace=False)
    spikes = B[k] + rng.normal(0, 1, (len(k), 3)) * rng.uniform(0.5, 5.0, (len(k), 1))
    stray = rng.uniform(lo - 30, hi + 30, (300, 3))
    return (np.vstack([B, plane, spikes, stray]) - t) @ R  # back to the scan frame


def _write_point_ply(path: Path, P, N, *, binary: bool) -> Path:
    """A point PLY with an intensity before x y z, normals and uchar colours."""
    n = len(P)
    ftype = "float" if binary else "double"
    head = [
        "ply",
        f"format {'binary_little_endian' if binary else 'ascii'} 1.0",
        "comment scanner export",
        f"element vertex {n}",
        "property float intensity",
        *(f"property {ftype} {c}" for c in "xyz"),
        *(f"property float n{c}" for c in "xyz"),
        *(f"property uchar {c}" for c in ("red", "green", "blue")),
        "end_header",
    ]
    inten = np.linspace(0.1, 0.9, n)
    if binary:
        dt = np.dtype(
            [("i", "<f4"), ("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
            + [(f"n{c}", "<f4") for c in "xyz"]
            + [(c, "u1") for c in "rgb"]
        )
        body = np.zeros(n, dt)
        body["i"], body["x"], body["y"], body["z"] = inten, *P.T
        body["nx"], body["ny"], body["nz"] = N.T
        body["r"], body["g"], body["b"] = 200, 120, 40
        path.write_bytes(("\n".join(head) + "\n").encode() + body.tobytes())
    else:
        lines = [
            f"{i:.3f} {x:.6f} {y:.6f} {z:.6f} {a:.4f} {b:.4f} {c:.4f} 200 120 40"
            for i, (x, y, z), (a, b, c) in zip(inten, P, N, strict=True)
        ]
        path.write_text("\n".join(head + lines) + "\n")
    return path


def _write_text(path: Path, header: str, X, sep: str, *, decimal_comma=False) -> Path:
    def num(v):
        t = f"{v:.6f}"
        return t.replace(".", ",") if decimal_comma else t

    lines = [header] + [sep.join(num(v) for v in row) for row in X]
    path.write_text("\n".join(lines) + "\n")
    return path


def _write_odd_stl(path: Path, V, F) -> Path:
    """ASCII STL with CRLF line ends, tabs, upper-case keywords and a named solid."""
    import trimesh

    fn = trimesh.Trimesh(V, F, process=False).face_normals
    out = ["SOLID blade exported by hand"]
    for f, n in zip(F, fn, strict=True):
        out.append(f"\tFACET NORMAL {n[0]:e}\t{n[1]:e} {n[2]:e}")
        out.append("\t\tOUTER LOOP")
        for v in V[f]:
            out.append(f"\t\t\tVERTEX\t{v[0]:.7e}  {v[1]:.7e}\t{v[2]:.7e}")
        out.append("\t\tENDLOOP")
        out.append("\tENDFACET")
    out.append("ENDSOLID blade")
    path.write_bytes(("\r\n".join(out) + "\r\n").encode())
    return path


def _scaled_case(case: Path, folder: Path, k: float) -> Path:
    """The case's nominal, scan and truth scaled by ``k`` (labels kept)."""
    from blade_cam.io.mesh_io import read_mesh, write_mesh
    from blade_cam.io.points_io import read_points, write_points

    folder.mkdir(parents=True, exist_ok=True)
    for name in ("nominal.ply", "reference.ply"):
        Vk, Fk = read_mesh(case / name)
        write_mesh(folder / name, Vk * k, Fk)
    write_points(folder / "scan.ply", read_points(case / "scan.ply") * k)
    (folder / "case.json").write_text((case / "case.json").read_text())
    return folder


def _other_blades(Vr, Fr, case: Path):
    """The true blade sampled again (scan frame): lying apart, and as a blisk neighbour."""
    meta = json.loads((case / "case.json").read_text())
    T = np.asarray(meta["scan_to_blade"])
    R, t = T[:3, :3], T[:3, 3]
    P = _sample(Vr, Fr, 20000, 3)
    c = P.mean(0)
    second = (P - c) @ _rot([0, 0, 1], 60).T + c + [120.0, 0.0, 0.0]
    B = P @ R.T + t  # blade frame: the hub axis along x, 80 mm below the root
    hub = np.array([0.0, 0.0, -80.0])
    neighbour = ((B - hub) @ _rot([1, 0, 0], 25).T + hub - t) @ R
    return second, neighbour


def _squat_case(case: Path, folder: Path, k: float) -> Path:
    """The case with its span (blade frame z) scaled by ``k``: nominal, truth and scan."""
    from blade_cam.io.mesh_io import read_mesh, write_mesh
    from blade_cam.io.points_io import read_points, write_points

    folder.mkdir(parents=True, exist_ok=True)
    meta = json.loads((case / "case.json").read_text())
    T = np.asarray(meta["scan_to_blade"])
    R, t = T[:3, :3], T[:3, 3]
    s = np.array([1.0, 1.0, k])
    Vn, Fn = read_mesh(case / "nominal.ply")
    write_mesh(folder / "nominal.ply", Vn * s, Fn)
    Vr, Fr = read_mesh(case / "reference.ply")
    write_mesh(folder / "reference.ply", ((Vr @ R.T + t) * s - t) @ R, Fr)
    P = read_points(case / "scan.ply")
    write_points(folder / "scan.ply", ((P @ R.T + t) * s - t) @ R)
    (folder / "case.json").write_text((case / "case.json").read_text())
    return folder


def _pymeshlab_remesh(V, F, edge_mm: float):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V, F))
    ms.meshing_isotropic_explicit_remeshing(targetlen=pymeshlab.PureValue(edge_mm))
    m = ms.current_mesh()
    return np.asarray(m.vertex_matrix(), float), np.asarray(m.face_matrix(), np.int64)


def _le_deposit_scan(Vr, Fr, case: Path, rng, *, n=20000, height=1.0, radius=4.0):
    """A scan of the true blade with a weld bead on its leading edge at mid-span.

    No tip weld: the blade as it stands, sampled (0.02 mm noise), the points within
    ``radius`` mm of the LE point at mid-span pushed out along their normal by a smooth
    bead ``height`` (1 - (d/r)^2)^2. Returns the points and the truth vertices under it.
    """
    import trimesh

    labels = json.loads((case / "case.json").read_text())["labels"]
    le = np.asarray(labels["LE"])
    m = trimesh.Trimesh(Vr, Fr, process=False)
    P, fi = trimesh.sample.sample_surface(m, n, seed=5)
    N = m.face_normals[fi]
    span = _principal_axis(Vr)
    s = Vr[le] @ span
    c = Vr[le[np.argmin(np.abs(s - np.median(s)))]]
    d = np.linalg.norm(P - c, axis=1)
    bead = height * np.clip(1.0 - (d / radius) ** 2, 0.0, None) ** 2
    P = P + (bead + rng.normal(0.0, 0.02, n))[:, None] * N
    region = np.flatnonzero(np.linalg.norm(Vr - c, axis=1) < radius)
    return P, region


def _principal_axis(V):
    X = V - V.mean(0)
    return np.linalg.svd(X, full_matrices=False)[2][0]


def _unit(v):
    return v / np.linalg.norm(v)


def _normals_at(V, F, P):
    import trimesh

    m = trimesh.Trimesh(V, F, process=False)
    _, _, tri = trimesh.proximity.closest_point(m, P)
    return m.face_normals[tri]


def _one_side(V, F, S, nrm):
    """Points whose surface normal faces the +thickness side of the blade only."""
    c = V.mean(0)
    X = V - c
    _, _, vt = np.linalg.svd(X - X.mean(0), full_matrices=False)
    thick = vt[2]
    return S[nrm @ thick > 0.2]


def _holes(V, F, rng):
    """Remove the faces around six random vertices (and the vertices left unused)."""
    keep = np.ones(len(F), bool)
    for v in rng.choice(len(V), 6, replace=False):
        keep &= ~(F == v).any(1)
    Fk = F[keep]
    used = np.unique(Fk)
    remap = -np.ones(len(V), np.int64)
    remap[used] = np.arange(len(used))
    return V[used], remap[Fk], used


# --------------------------------------------------------------------------------------
# running and judging


def run_row(row: Row, work: Path, timeout: float) -> None:
    out = work / f"out_{row.name}"
    args = list(row.args)
    if args[0] == "reconstruct":
        args += ["-o", str(out) + ".ply"]
    else:
        args += ["-o", str(out)]
    for old in (Path(str(out) + ".ply"), out):  # a previous run's output
        if old.is_file():
            old.unlink()
        elif old.is_dir():
            shutil.rmtree(old)
    t0 = time.perf_counter()
    cmd = ["nice", "-n", "10", "/usr/bin/time", "-f", "CPU %U %S"] + CLI + args
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        rc, err = p.returncode, p.stderr
    except subprocess.TimeoutExpired:
        rc, err = None, f"timeout after {timeout:.0f} s"
    row.wall_s = time.perf_counter() - t0
    lines = [ln for ln in err.splitlines() if ln.strip()]
    cpu = [ln for ln in lines if ln.startswith("CPU ")]
    if cpu:
        u, s = cpu[-1].split()[1:3]
        row.cpu_s = float(u) + float(s)
    lines = [ln for ln in lines if not ln.startswith(("CPU ", "[", "Command exited"))]
    row.rc = rc
    errs = [ln for ln in lines if "error" in ln.lower() or "Traceback" in ln]
    row.line = (errs[-1] if errs else (lines[-1] if lines else ""))[:300]
    row.traceback = "Traceback" in err


def judge(row: Row, work: Path, truth, case: Path) -> None:
    out = work / f"out_{row.name}.ply"
    folder = work / f"out_{row.name}"
    written = out.exists() or folder.exists()
    if row.shift is not None or row.frame is not None:  # the truth in the input's frame
        R, t = row.frame if row.frame is not None else (np.eye(3), row.shift)
        truth = (truth[0] @ R.T + t, *truth[1:4], Path(row.args[2]))
    if row.rc == 0 and out.exists():
        row.dist = _distances(out, *truth, row.vmap)
    if row.rc == 0 and folder.is_dir():
        out = folder / "deformed.ply"
        row.dist = _distances(out, *truth, row.vmap)
        row.dist.update(_sweep(folder, truth))
    if row.dist and row.vmap is None:  # what the input mesh itself misses of the blade
        row.dist["floor_mm"] = _floor(Path(row.args[1]), truth, case)
    limit = LIMIT_MM * row.scale + row.dist.get("floor_mm", 0.0)
    good = bool(row.dist) and row.dist["max_mm"] < limit
    if row.expect == "refuse":
        ok = row.rc == 2 and not written and not row.traceback and "error" in row.line
        row.verdict = "refused clearly" if ok else "NOT refused clearly"
        if row.rc == 0 and row.dist:
            row.verdict = "worked (accepted)" if good else "WRONG RESULT"
    else:
        if row.rc == 0 and row.dist:
            row.verdict = "works" if good else "WRONG RESULT"
        elif row.rc == 2 and not written and not row.traceback:
            row.verdict = "refused (expected to work)"
        else:
            row.verdict = "FAILED"


#: A reconstruction within this of the truth (mm, times the blade's scale; plus the input
#: mesh's own distance from the blade when its vertices are not the truth's) "works".
LIMIT_MM = 0.1


def _floor(nominal: Path, truth, case: Path) -> float:
    """How far the input nominal's surface lies from the case's nominal (same metric)."""
    from blade_cam.io.mesh_io import read_mesh

    Vn, Fn = read_mesh(case / "nominal.ply")
    return _distances(nominal, Vn, Fn, truth[2], None, None, None)["max_mm"]


def _distances(out: Path, Vr, Fr, airfoil, _damaged, _scan, vmap) -> dict:
    """Distance of the output's blade vertices to the truth (mm).

    With ``vmap`` (the reference vertex of each of the output's first vertices): the vertex
    error, as ``blade-cam compare``; without: the output vertices' distance to the true
    surface and the true airfoil vertices' distance to the output surface.
    """
    import trimesh

    from blade_cam.io.mesh_io import read_mesh

    Vo, Fo = read_mesh(out)
    if vmap is not None and len(Vo) < len(vmap):  # the model on the welded vertices
        vmap = None
    if vmap is not None:  # -1: a file vertex with no truth (an orphan)
        mapped = np.flatnonzero(np.asarray(vmap) >= 0)
        e = np.linalg.norm(Vo[mapped] - Vr[np.asarray(vmap)[mapped]], axis=1)
        return {
            "max_mm": round(float(e.max()), 4),
            "mean_mm": round(float(e.mean()), 4),
            "by": "vertex",
        }
    truth = trimesh.Trimesh(Vr, Fr, process=False)
    model = trimesh.Trimesh(Vo, Fo, process=False)
    d1 = np.abs(trimesh.proximity.signed_distance(truth, Vo))
    d2 = np.abs(trimesh.proximity.signed_distance(model, Vr[airfoil]))
    return {
        "max_mm": round(float(max(d1.max(), d2.max())), 4),
        "mean_mm": round(float(d1.mean()), 4),
        "by": "surface",
    }


def _sweep(folder: Path, truth) -> dict:
    """Independent sweep of the posted CLDATA against the true deformed blade."""
    from blade_cam.cam.sweep import sweep_verify
    from blade_cam.io.points_io import read_points

    Vr, Fr, _, damaged, scan = truth
    cl = sorted(folder.glob("repair_setup*.cl")) or [folder / "repair.cl"]
    rep = sweep_verify(
        [str(p) for p in cl] if len(cl) > 1 else str(cl[0]),
        Vr,
        Fr,
        region_mask=damaged,
        deposit_points=read_points(scan),
        surface_spacing_mm=0.15,
    )
    left = rep.material_left_mm
    return {
        "gouge_mm": round(float(rep.gouge_mm), 4),
        "left_mm": None if left is None else round(float(left), 4),
        "links_inside": len(rep.links_inside),
        "moves": int(rep.n_moves),
        "rs274": _rs274(folder),
    }


def _rs274(folder: Path) -> str:
    """LinuxCNC's interpreter on every posted .ngc file: 'ok' or its first error."""
    for ngc in sorted(folder.glob("*.ngc")):
        p = subprocess.run(
            ["rs274", "-g", str(ngc)],
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
            timeout=120,
        )
        if p.returncode != 0:
            return f"{ngc.name}: {(p.stdout + p.stderr).strip().splitlines()[-1][:80]}"
    return "ok"


def _table(rows: list[Row]) -> str:
    head = "| input | what | expected | exit | result | max / mean mm | wall / CPU s | message |"
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        d = f"{r.dist['max_mm']:.3f} / {r.dist['mean_mm']:.4f}" if r.dist else ""
        if "floor_mm" in r.dist:
            d += f" (surface; the input's own {r.dist['floor_mm']:.3f})"
        if "gouge_mm" in r.dist:
            d += (
                f"; gouge {r.dist['gouge_mm']:.3f}, left {r.dist['left_mm']}, "
                f"{r.dist['links_inside']} links in, rs274 {r.dist['rs274']}"
            )
        msg = r.line.replace("|", "/")
        lines.append(
            f"| {r.name} | {r.what} | {r.expect} | {r.rc} | {r.verdict} | {d} "
            f"| {r.wall_s:.1f} / {r.cpu_s:.1f} | {msg} |"
        )
    return "\n".join(lines)


def fixture_sweep(cases: list[Path]) -> str:
    """Coarse alignment of each case's scan plus a fixture slab at 4 placements (a table).

    The slab: Gaussian in two directions (3 mm, or 8 mm for the 20k-point one), 10 times
    thinner in the third, centred 40-200 mm from the scan's centroid in a seeded direction.
    The pose error is the largest distance between the scan's blade points placed by the
    found pose (refined by ``on_nominal`` when partial) and by the case's true pose.
    """
    from blade_cam.geometry.closest_point import MeshQuery
    from blade_cam.geometry.rigid import apply_transform
    from blade_cam.io.mesh_io import read_mesh
    from blade_cam.io.points_io import read_points
    from blade_cam.registration.coarse import coarse_align, on_nominal

    lines = ["| case | fixture | points | result |", "|---|---|---|---|"]
    for case in cases:
        V, F = read_mesh(case / "nominal.ply")
        S = read_points(case / "scan.ply")
        T = np.asarray(json.loads((case / "case.json").read_text())["scan_to_blade"])
        q = MeshQuery(V, F)
        for k, (dist, n) in enumerate(((60, 4000), (100, 2000), (200, 8000), (40, 20000))):
            rng = np.random.default_rng(k)
            d = _unit(rng.normal(size=3))
            blob = rng.normal(0.0, 3.0 + 5.0 * (k == 3), (n, 3)) * [1.0, 1.0, 0.1]
            P = np.vstack([S, S.mean(0) + dist * d + blob])
            try:
                r = coarse_align(P, V, F, query=q)
                pose = on_nominal(P, q, r.transform)[0] if r.partial else r.transform
                err = np.linalg.norm(apply_transform(pose, S) - apply_transform(T, S), axis=1)
                out = f"pose error {err.max():.3f} mm"
            except Exception as exc:  # a benchmark reports every failure
                out = f"refused: {str(exc)[:90]}"
            lines.append(f"| {case.name} | {dist} mm away | {n} | {out} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", action="append", default=[])
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--keep", type=Path)
    ap.add_argument("--timeout", type=float, default=240.0)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--repair", action="store_true", help="run repair instead of reconstruct")
    ap.add_argument("--case", type=Path, help="an existing tiny case folder")
    ap.add_argument(
        "--fixtures",
        type=Path,
        nargs="+",
        metavar="CASE",
        help="only the coarse alignment with a fixture slab at 4 placements, per case folder",
    )
    a = ap.parse_args(argv)
    if a.fixtures:
        print(fixture_sweep(a.fixtures))
        return 0
    with tempfile.TemporaryDirectory(prefix="bladecam_unseen_") as tmp:
        work = a.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        case = a.case or work / "case"
        if not (case / "case.json").exists():
            subprocess.run(
                CLI + ["make-case", str(case), "--size", "tiny", "--seed", "0"],
                check=True,
                capture_output=True,
            )
        rows = build_inputs(case, work, repair=a.repair)
        if a.list:
            print("\n".join(f"{r.name}: {r.what}" for r in rows))
            return 0
        if a.only:
            rows = [r for r in rows if r.name in a.only]
        truths = {}
        for r in rows:
            c = r.case or case
            if c not in truths:
                truths[c] = _truth(c)
            truth = truths[c]
            if r.region is not None:
                region = np.zeros(len(truth[0]), bool)
                region[r.region] = True
                truth = (*truth[:3], region, Path(r.args[2]))
            run_row(r, work, a.timeout)
            judge(r, work, truth, c)
            print(f"{r.name}: {r.verdict} rc={r.rc} {r.dist} {r.line}", flush=True)
        print(_table(rows))
        if a.json:
            a.json.write_text(json.dumps([r.__dict__ for r in rows], indent=1, default=str))
    return 0


def _truth(case: Path):
    from blade_cam.io.mesh_io import read_mesh

    Vr, Fr = read_mesh(case / "reference.ply")
    labels = json.loads((case / "case.json").read_text())["labels"]
    airfoil = np.ones(len(Vr), bool)
    airfoil[labels["platform"]] = False
    damaged = np.zeros(len(Vr), bool)
    damaged[labels["damaged"]] = True
    return Vr, Fr, airfoil, damaged, case / "scan.ply"


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    raise SystemExit(main())
