"""Check that scanner formats reconstruct to the same blade as the PLY of the same points.

Run once (not part of the test suite: four reconstructions)::

    .venv/bin/python benchmarks/bench_scan_formats.py [--size tiny]

The scan of a synthetic case is written as PLY (blade_cam), E57 (pye57, metres, single
precision as pye57 writes it), PTX (by hand, identity transform) and binary PCD (by hand);
``blade-cam reconstruct`` runs on each and the deformed vertices are compared with the PLY
run's.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def _write_scans(d: Path, P: np.ndarray) -> None:
    import pye57

    from blade_cam.io import write_points

    write_points(d / "scan.ply", P)
    e = pye57.E57(str(d / "scan.e57"), mode="w")
    e.write_scan_raw({f"cartesian{c}": P[:, i] / 1000.0 for i, c in enumerate("XYZ")})
    e.close()
    with open(d / "scan.ptx", "w") as fh:
        fh.write(f"{len(P)}\n1\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
        fh.writelines(f"{x!r} {y!r} {z!r} 0.5\n" for x, y, z in P.tolist())
    head = (
        "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {len(P)}\nHEIGHT 1\nPOINTS {len(P)}\nDATA binary\n"
    )
    (d / "scan.pcd").write_bytes(head.encode() + P.astype("<f8").tobytes())


def main(argv=None) -> int:
    """Print the table; return 0 when every format reconstructs within 0.001 mm of PLY."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="tiny", choices=("tiny", "small", "default"))
    args = ap.parse_args(argv)

    from blade_cam.io import read_mesh, write_mesh
    from blade_cam.synth.case import make_case

    case = make_case("paper", seed=0, size=args.size)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        write_mesh(d / "nominal.ply", case.nominal_vertices, case.nominal_faces)
        _write_scans(d, case.scan_points)
        for ext in ("ply", "e57", "ptx", "pcd"):
            cmd = [
                sys.executable,
                "-m",
                "blade_cam",
                "reconstruct",
                str(d / "nominal.ply"),
                str(d / f"scan.{ext}"),
                "-o",
                str(d / f"rec_{ext}.ply"),
                "--quiet",
            ]
            subprocess.run(cmd, check=True)
            out[ext] = read_mesh(d / f"rec_{ext}.ply")[0]
    truth = np.linalg.norm(out["ply"] - case.reference_vertices, axis=1).mean()
    print(f"size {args.size}: PLY run mean vertex error vs truth {truth:.4f} mm")
    print("| scan format | max mm vs PLY run | mean mm vs PLY run |")
    print("|---|---|---|")
    worst = 0.0
    for ext in ("e57", "ptx", "pcd"):
        dist = np.linalg.norm(out[ext] - out["ply"], axis=1)
        worst = max(worst, dist.max())
        print(f"| {ext.upper()} | {dist.max():.3g} | {dist.mean():.3g} |")
    return 0 if worst < 1e-3 else 1


if __name__ == "__main__":
    sys.exit(main())
