"""Timings and truth statistics of the synthetic repair cases (run once, not in CI).

.venv/bin/python benchmarks/bench_synth.py [--rotor37 FOLDER]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import face_normals
from blade_cam.geometry.rigid import apply_transform
from blade_cam.regions import Region
from blade_cam.synth import make_case, write_case


def stats(case) -> dict:
    ref = apply_transform(case.scan_to_blade, case.reference_vertices)
    e = np.linalg.norm(ref - case.nominal_vertices, axis=1)
    out = np.zeros(len(case.scan_points), dtype=bool)
    out[case.parameters["scan_outlier_indices"]] = True
    q = MeshQuery(case.deposited_vertices, case.nominal_faces)
    cp = q.closest(case.scan_points[~out])
    n = face_normals(case.deposited_vertices, case.nominal_faces)[cp.face]
    signed = np.einsum("ij,ij->i", case.scan_points[~out] - cp.points, n)
    flat = np.isin(case.labels[case.nominal_faces[cp.face]], [Region.SUCTION, Region.PRESSURE]).all(
        1
    )
    return {
        "n_vertices": len(case.nominal_vertices),
        "n_scan": len(case.scan_points),
        "deform_max_mm": float(e.max()),
        "deform_mean_mm": float(e.mean()),
        "damaged": int(case.damaged.sum()),
        "excess_max_mm": float(case.deposit_excess_mm.max()),
        "noise_mean_mm": float(signed[flat].mean()),
        "noise_std_mm": float(signed[flat].std()),
        "outliers": int(out.sum()),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rotor37", default=None)
    args = ap.parse_args()
    geometries = [None] + ([args.rotor37] if args.rotor37 else [])
    for rotor37 in geometries:
        for size in ("tiny", "small", "default"):
            for preset in ("paper", "clean", "hard"):
                t0 = time.perf_counter()
                case = make_case(preset, seed=0, size=size, rotor37=rotor37)
                t_make = time.perf_counter() - t0
                with tempfile.TemporaryDirectory() as tmp:
                    t0 = time.perf_counter()
                    write_case(case, Path(tmp) / "case")
                    t_write = time.perf_counter() - t0
                s = stats(case)
                name = "rotor37" if rotor37 else "naca"
                print(
                    f"{name:8s} {size:8s} {preset:6s} make {t_make:5.2f} s write {t_write:5.2f} s "
                    + " ".join(
                        f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in s.items()
                    )
                )


if __name__ == "__main__":
    main()
