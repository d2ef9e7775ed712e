"""Benchmark of the deformed-blade STEP export: validity and distance to the deformed mesh.

Run once (not part of the test suite)::

    .venv/bin/python benchmarks/bench_step_export.py [--case DIR] [--tolerance 0.005]
        [--rows reconstruction analytic rotor37]

Rows, each on a nominal STEP tessellated as ``read_mesh`` does (``--tolerance``):

* ``default case, reconstruction``: the ``make-case`` default case (made in a temporary
  folder unless ``--case DIR`` names one); the field is the reconstruction
  ``blade-cam reconstruct DIR/nominal.step DIR/scan.ply -o deformed.ply`` gives (run here
  unless ``DIR/deformed.ply`` and ``DIR/deformed.json`` from an earlier run exist);
* ``default case, analytic``: the same nominal under a smooth non-affine field (rigid
  shift, a bend growing with the square of the span to 0.5 mm at the tip, a 0.2 mm sine
  sweep and a 0.5° twist about the span axis growing with the span);
* ``Rotor 37, analytic``: NASA Rotor 37's solid (``synth.rotor37``, periodic loft faces,
  not made by our blade generator) under the same field.

``write_deformed_step`` maps each B-rep through its field; the STEP is read back (CadQuery:
solids, validity; the volume by adaptive integration) and tessellated again, and the
distance is measured both ways between that tessellation and the deformed mesh (MeshQuery
exact closest points), and exactly (BRepExtrema) from 300 deformed-mesh vertices (the 100
farthest from the STEP's tessellation among them) to the deformed B-rep. Export time in
wall and CPU seconds (a shared machine: both). FreeCAD's ``freecadcmd``, when installed,
reads each STEP too (``Part.read``: solids, ``isValid``, ``isClosed``).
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
from pathlib import Path

import numpy as np

ROTOR37 = Path("/work/shared/data/rotor37")
ROWS = ("reconstruction", "analytic", "rotor37")

_FREECAD_SCRIPT = """
import json, os
import Part
s = Part.read(os.environ["STEP_IN"])
with open(os.environ["RESULT"], "w") as f:
    json.dump({"solids": len(s.Solids), "valid": s.isValid(), "closed": s.isClosed()}, f)
"""


def analytic_field(V: np.ndarray, span_axis: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """A smooth non-affine field: rigid shift, bend, sine sweep and twist growing with span.

    Returns
    -------
    V_def : (n, 3) float
    T : (4, 4) float
        The rigid part (a shift).
    """
    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 3.0]
    a, b = [k for k in range(3) if k != span_axis]
    s = (V[:, span_axis] - V[:, span_axis].min()) / np.ptp(V[:, span_axis])
    c = 0.5 * (V.min(axis=0) + V.max(axis=0))
    angle = np.deg2rad(0.5) * s
    x, y = V[:, a] - c[a], V[:, b] - c[b]
    W = V.copy()
    W[:, a] = c[a] + np.cos(angle) * x - np.sin(angle) * y + 0.5 * s**2
    W[:, b] = c[b] + np.sin(angle) * x + np.cos(angle) * y + 0.2 * np.sin(np.pi * s)
    return W + T[:3, 3], T


def reconstruction_field(case: Path, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """The deformed vertices and rigid fit of ``blade-cam reconstruct`` on the case."""
    from blade_cam.io import read_mesh

    ply, report = case / "deformed.ply", case / "deformed.json"
    if not (ply.exists() and report.exists()):
        cli = Path(sys.executable).with_name("blade-cam")
        subprocess.run(
            [str(cli), "reconstruct", str(case / "nominal.step"), str(case / "scan.ply")]
            + ["-o", str(ply), "--report", str(report), "--quiet"]
            + ["--step-tolerance", str(tolerance)],
            check=True,
        )
    V_def, _ = read_mesh(ply)
    return V_def, np.asarray(json.loads(report.read_text())["nominal_to_scan"])


def freecad_check(step: Path) -> str:
    """``solids/valid/closed`` as FreeCAD reads the STEP, or why not."""
    exe = shutil.which("freecadcmd")
    if exe is None:
        return "no freecadcmd"
    with tempfile.TemporaryDirectory() as tmp:
        script, result = Path(tmp) / "read.py", Path(tmp) / "r.json"
        script.write_text(_FREECAD_SCRIPT)
        env = dict(os.environ, STEP_IN=str(step), RESULT=str(result))
        subprocess.run([exe, str(script)], env=env, capture_output=True, timeout=600)
        if not result.exists():
            return "failed"
        r = json.loads(result.read_text())
    return f"{r['solids']} / {r['valid']} / {r['closed']}"


def _volume(shape) -> float:
    """Volume by adaptive integration: ``Shape.Volume()`` (fixed Gauss order) was 1.2 % off
    on the degree-9 loft faces of the default blade (16859 mm³ against 17055)."""
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape.wrapped, props, 1e-4, True)
    return props.Mass()


def _mesh_volume(V: np.ndarray, F: np.ndarray) -> float:
    """Enclosed volume of a closed, outward-oriented triangle mesh."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def brep_distance(shape, P: np.ndarray) -> np.ndarray:
    """(k,) exact distance of points to the faces of a B-rep.

    The nearest foot on each face's surface (``GeomAPI_ProjectPointOnSurf``) counts when it
    lies inside the face (``BRepTopAdaptor_FClass2d``), else the distance to the face with
    its boundary (``BRepExtrema_DistShapeShape``). (Skipping faces by their bounding boxes,
    ``BRepBndLib``, missed the nearest face on Rotor 37.)
    """
    from OCP.BRep import BRep_Tool
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape
    from OCP.BRepTopAdaptor import BRepTopAdaptor_FClass2d
    from OCP.GeomAPI import GeomAPI_ProjectPointOnSurf
    from OCP.gp import gp_Pnt, gp_Pnt2d
    from OCP.TopAbs import TopAbs_OUT

    faces = [
        (f.wrapped, BRep_Tool.Surface_s(f.wrapped), BRepTopAdaptor_FClass2d(f.wrapped, 1e-7))
        for f in shape.Faces()
    ]
    out = np.empty(len(P))
    for k, p in enumerate(P):
        q = gp_Pnt(*map(float, p))
        best = np.inf
        for face, surface, cls in faces:
            proj = GeomAPI_ProjectPointOnSurf(q, surface)
            if proj.NbPoints() > 0:
                u, v = proj.LowerDistanceParameters()
                if cls.Perform(gp_Pnt2d(u, v)) != TopAbs_OUT:
                    best = min(best, proj.LowerDistance())
                    continue
            edge_dist = BRepExtrema_DistShapeShape(BRepBuilderAPI_MakeVertex(q).Vertex(), face)
            best = min(best, edge_dist.Value())
        out[k] = best
    return out


def measure(name: str, nominal: Path, V, F, V_def, T, out: Path, tolerance: float) -> str:
    """One table row."""
    import cadquery as cq

    from blade_cam.geometry.closest_point import MeshQuery
    from blade_cam.io import read_mesh
    from blade_cam.reconstruction.step_export import write_deformed_step

    t, c = time.perf_counter(), time.process_time()
    res = write_deformed_step(out, nominal, V, V_def, F, nominal_to_scan=T)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    shapes = cq.importers.importStep(str(out))
    V2, F2 = read_mesh(out, step_tolerance_mm=tolerance)
    d1 = np.abs(MeshQuery(V_def, F).closest(V2).distance)
    d2 = np.abs(MeshQuery(V2, F2).closest(V_def).distance)
    nominal_volume = _volume(cq.importers.importStep(str(nominal)).val())
    # the deformed mesh's vertices are the field at points ON the nominal B-rep: their exact
    # distance to the deformed B-rep is the export's own error, without tessellation
    rng = np.random.default_rng(0)
    pick = np.unique(np.r_[np.argsort(d2)[-100:], rng.choice(len(V_def), 200, replace=False)])
    exact = brep_distance(shapes.val(), V_def[pick])
    return (
        f"| {name} | {len(V)} | {res.n_faces} | {res.n_poles} | {res.refinements} | "
        f"{res.fit_max_mm:.4f} | {res.max_edge_tolerance_mm:.4f} | "
        f"{len(shapes.solids().vals())} / {shapes.val().isValid()} | {freecad_check(out)} | "
        f"{nominal_volume:.1f} → {_volume(shapes.val()):.1f} ({_mesh_volume(V_def, F):.1f}) | "
        f"{d1.max():.4f} / {d1.mean():.4f} | {d2.max():.4f} / {d2.mean():.4f} | "
        f"{exact.max():.4f} | {wall:.1f} / {cpu:.1f} |"
    )


def main(argv=None) -> int:
    """Print the table; return 0 when every solid is valid and its B-rep within 0.01 mm."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tolerance", type=float, default=0.005, help="STEP tessellation, mm")
    ap.add_argument("--case", type=Path, default=None, help="a make-case default folder")
    ap.add_argument(
        "--rows",
        nargs="+",
        choices=ROWS,
        default=list(ROWS),
        help="rows to measure (default all)",
    )
    args = ap.parse_args(argv)

    from blade_cam.io import read_mesh
    from blade_cam.synth import make_case, write_case
    from blade_cam.synth.blade_cad import export_step

    print(
        "| nominal, field | mesh vertices | faces | poles | knot rounds | fit max mm | "
        "edge tol mm | CadQuery solids / valid | FreeCAD solids / valid / closed | "
        "volume mm³ nominal → STEP (deformed mesh) | STEP→mesh max / mean mm | "
        "mesh→STEP max / mean mm | mesh vertices→B-rep exact max mm | export wall / CPU s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        case = args.case
        if case is None:
            case = d / "case"
            write_case(make_case(seed=0), case)
        nominal = case / "nominal.step"
        V, F = read_mesh(nominal, step_tolerance_mm=args.tolerance)
        rows = []
        if "reconstruction" in args.rows:
            V_def, T = reconstruction_field(case, args.tolerance)
            rows.append(("default case, reconstruction", nominal, V, F, V_def, T))
        if "analytic" in args.rows:
            rows.append(("default case, analytic", nominal, V, F, *analytic_field(V)))
        if ROTOR37.is_dir() and "rotor37" in args.rows:
            from blade_cam.synth.rotor37 import rotor37_solid

            r37 = export_step(rotor37_solid(ROTOR37), d / "rotor37.step")
            Vr, Fr = read_mesh(r37, step_tolerance_mm=args.tolerance)
            rows.append(("Rotor 37, analytic", r37, Vr, Fr, *analytic_field(Vr)))
        ok = True
        for k, (name, nom, Vn, Fn, Vd, Tn) in enumerate(rows):
            line = measure(name, nom, Vn, Fn, Vd, Tn, d / f"deformed{k}.step", args.tolerance)
            print(line, flush=True)
            cells = line.split("|")
            ok = ok and "True" in cells[8] and float(cells[13]) <= 0.01
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
