"""Benchmark of the deformed-blade STEP export: validity and distance to the deformed mesh.

Run once (not part of the test suite)::

    .venv/bin/python benchmarks/bench_step_export.py [--tolerance 0.005]

The synthetic blade's STEP solid (``synth.blade_solid``) is tessellated as ``read_mesh``
does; a smooth field (a rigid shift, a bend growing with the square of the span, 0.5 mm at
the tip, and a 0.2 mm sine sweep) moves the mesh vertices; ``write_deformed_step`` maps the
B-rep through it. The STEP is read back (CadQuery: solids, validity, volume) and tessellated
again, and the distance is measured both ways between that tessellation and the deformed
mesh (MeshQuery exact closest points). Wall and CPU seconds (shared machine: both).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    """Print the table; return 0 when the solid is valid."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tolerance", type=float, default=0.005, help="STEP tessellation, mm")
    args = ap.parse_args(argv)

    import cadquery as cq

    from blade_cam.geometry.closest_point import MeshQuery
    from blade_cam.io import read_mesh
    from blade_cam.reconstruction.step_export import write_deformed_step
    from blade_cam.synth.blade_cad import blade_solid, export_step

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        export_step(blade_solid(), d / "nominal.step")
        V, F = read_mesh(d / "nominal.step", step_tolerance_mm=args.tolerance)
        T = np.eye(4)
        T[:3, 3] = [1.0, 2.0, 3.0]
        s = (V[:, 2] - V[:, 2].min()) / np.ptp(V[:, 2])
        V_def = V + T[:3, 3]
        V_def[:, 0] += 0.5 * s**2
        V_def[:, 1] += 0.2 * np.sin(np.pi * s)
        t, c = time.perf_counter(), time.process_time()
        res = write_deformed_step(
            d / "deformed.step", d / "nominal.step", V, V_def, F, nominal_to_scan=T
        )
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        shapes = cq.importers.importStep(str(d / "deformed.step"))
        V2, F2 = read_mesh(d / "deformed.step", step_tolerance_mm=args.tolerance)
    d1 = np.abs(MeshQuery(V_def, F).closest(V2).distance)
    d2 = np.abs(MeshQuery(V2, F2).closest(V_def).distance)
    print(
        f"deformed STEP of the synthetic blade ({len(V)} mesh vertices, {res.n_faces} faces, "
        f"{res.n_poles} poles); export {wall:.1f} s wall, {cpu:.1f} s CPU"
    )
    print(f"CadQuery: {len(shapes.solids().vals())} solid(s), valid {shapes.val().isValid()}")
    print("| direction | max mm | mean mm | p99 mm |")
    print("|---|---|---|---|")
    for name, dist in (("STEP -> mesh", d1), ("mesh -> STEP", d2)):
        print(f"| {name} | {dist.max():.4f} | {dist.mean():.4f} | {np.percentile(dist, 99):.4f} |")
    return 0 if res.valid else 1


if __name__ == "__main__":
    sys.exit(main())
