"""Diagnosis: per-region reconstruction error on foreign nominals vs our own nominal.

Run (not part of the test suite)::

    .venv/bin/python benchmarks/diag_foreign_reconstruction.py [--size tiny] [--kind gmsh ...]

For one case and each nominal (ours, then the foreign kinds), runs the default
``reconstruct`` and prints per region (intact / rebuilt / tip cap / LE / TE / platform)
the max and mean vertex error against the rebound truth (``vertex``) and the distance of
each reconstructed vertex to the TRUE deformed surface (the structured reference mesh,
``surface``): a vertex error with a small surface distance is a tangential slide (the
truth transfer), a surface distance is what a cutter sees.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

NOMINALS = {
    "ours": None,
    "gmsh": ("gmsh", {"size_mm": 1.0}),
    "remesh": ("remesh", {"size_mm": 0.6}),
    "remesh_capless": ("remesh", {"size_mm": 0.6, "of": "capless"}),
    "decimate": ("decimate", {"fraction": 0.3}),
    "capless": ("capless", {}),
    "cad": ("cad", {}),
    "rotated": ("rotated", {}),
}


def _regions(case) -> dict[str, np.ndarray]:
    from blade_cam.regions import Region

    lab = case.labels
    airfoil = lab != int(Region.PLATFORM)
    return {
        "intact": airfoil & ~case.damaged,
        "rebuilt": case.damaged,
        "tip": lab == int(Region.TIP),
        "LE": lab == int(Region.LEADING_EDGE),
        "TE": lab == int(Region.TRAILING_EDGE),
        "platform": lab == int(Region.PLATFORM),
    }


def measure(name: str, case, fc) -> dict:
    from blade_cam.geometry.closest_point import MeshQuery
    from blade_cam.reconstruction.pipeline import reconstruct

    t0, c0 = time.perf_counter(), time.process_time()
    rec = reconstruct((fc.nominal_vertices, fc.nominal_faces), fc.scan_points)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    X = rec.vertices
    verr = np.linalg.norm(X - fc.reference_vertices, axis=1)
    serr = MeshQuery(case.reference_vertices, case.nominal_faces).closest(X).distance
    row = {"nominal": name, "vertices": len(X), "wall_s": round(wall, 1), "cpu_s": round(cpu, 1)}
    for region, m in _regions(fc).items():
        if not m.any():
            row[region] = None
            continue
        row[region] = {
            "n": int(m.sum()),
            "vmax": float(verr[m].max()),
            "vmean": float(verr[m].mean()),
            "smax": float(serr[m].max()),
            "smean": float(serr[m].mean()),
        }
    return row


def main(argv=None) -> int:
    from blade_cam.synth.case import make_case
    from blade_cam.synth.foreign import foreign_case

    ap = argparse.ArgumentParser()
    ap.add_argument("--size", default="tiny")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--kind", action="append", choices=list(NOMINALS))
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    case = make_case("paper", seed=a.seed, size=a.size)
    rows = []
    for name in a.kind or list(NOMINALS):
        spec = NOMINALS[name]
        fc = case if spec is None else foreign_case(case, spec[0], **spec[1])
        row = measure(name, case, fc)
        rows.append(row)
        line = f"{name:15s} {row['vertices']:6d} {row['cpu_s']:6.1f}s"
        for region in ("intact", "rebuilt", "tip", "LE", "TE", "platform"):
            r = row[region]
            if r is None:
                line += f" | {region} -"
                continue
            v = f"v{r['vmax']:.3f}/{r['vmean']:.4f}"
            line += f" | {region} {v} s{r['smax']:.3f}/{r['smean']:.4f}"
        print(line, flush=True)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
