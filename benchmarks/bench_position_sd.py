"""Is the rebuilt tip's error noise? The predicted position sd against noise redraws.

``python benchmarks/bench_position_sd.py --case CASE [--draws 6]`` samples the case's
``deposited.ply`` (trimesh, 60k points, seed 9) once, keeps either line-scanner stripes
(0.5 mm dense bands every 2 mm of the blade frame's x, 10 % density between: the unseen-input
bench's ``scan_stripes``) or a uniform subset of the same count, and reconstructs each layout
``--draws`` times with fresh 0.02 mm normal noise on the same points. Per layout: the largest
predicted vertex sd (``Reconstruction.position_sd_mm``), the empirical sd over the draws at
that vertex and at worst, and each draw's max vertex error against ``reference.ply``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    import trimesh

    from blade_cam.io.mesh_io import read_mesh
    from blade_cam.reconstruction import reconstruct

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", type=Path, required=True)
    ap.add_argument("--draws", type=int, default=6)
    args = ap.parse_args(argv)
    V, F = read_mesh(args.case / "nominal.ply")
    Vr, _ = read_mesh(args.case / "reference.ply")
    Vd, Fd = read_mesh(args.case / "deposited.ply")
    T = np.asarray(json.loads((args.case / "case.json").read_text())["scan_to_blade"])
    m = trimesh.Trimesh(Vd, Fd, process=False)
    n = 60000
    P, fi = trimesh.sample.sample_surface(m, n, seed=9)
    N = m.face_normals[fi]
    x = (P @ T[:3, :3].T + T[:3, 3])[:, 0]
    stripes = (np.mod(x, 2.0) < 0.5) | (np.random.default_rng(23).random(n) < 0.1)
    uniform = np.zeros(n, dtype=bool)
    uniform[np.random.default_rng(1).choice(n, stripes.sum(), replace=False)] = True
    print(
        "| layout | points | predicted sd max mm | empirical sd there / max mm "
        "| max error per draw mm | wall / CPU s |"
    )
    print("|---|---|---|---|---|---|")
    for name, keep in (("stripes", stripes), ("uniform", uniform)):
        w0, c0 = time.perf_counter(), time.process_time()
        D, sds = [], []
        for s in range(args.draws):
            noise = np.random.default_rng(100 + s).normal(0.0, 0.02, (keep.sum(), 1))
            rec = reconstruct((V, F), P[keep] + noise * N[keep])
            D.append(rec.vertices - Vr)
            sds.append(rec.position_sd_mm)
        D, sd = np.array(D), np.mean(sds, axis=0)
        emp = np.sqrt(((D - D.mean(0)) ** 2).sum(2).sum(0) / (args.draws - 1))
        i = int(np.argmax(sd))
        errs = " ".join(f"{e:.3f}" for e in np.linalg.norm(D, axis=2).max(axis=1))
        print(
            f"| {name} | {keep.sum()} | {sd[i]:.4f} | {emp[i]:.4f} / {emp.max():.4f} | {errs} | "
            f"{time.perf_counter() - w0:.0f} / {time.process_time() - c0:.0f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
