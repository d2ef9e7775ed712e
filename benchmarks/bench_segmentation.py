"""Benchmark of the segmentation (Su et al., Section 3.2) on synthetic repair cases.

Run once (not part of the test suite)::

    .venv/bin/python benchmarks/bench_segmentation.py [--sizes small default] [--seed 0]

For each case size: ``segment_nominal`` against the case labels (agreement overall and per
region), and ``segment_scan`` without and with the aligned nominal: share of deposit points
kept (points whose closest deposited-mesh vertex has ``deposit_excess_mm > 0.05``; target
< 1 %), recall on the undamaged suction / pressure faces, precision (kept points that lie on
an undamaged flank), and wall-clock times.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.spatial import cKDTree

from blade_cam.geometry.rigid import apply_transform
from blade_cam.regions import REGION_NAMES, Region
from blade_cam.segmentation import segment_nominal, segment_scan
from blade_cam.synth.case import make_case


def _scan_metrics(case, seg) -> dict:
    _, near = cKDTree(case.deposited_vertices).query(case.scan_points)
    deposit = case.deposit_excess_mm[near] > 0.05
    flank = np.isin(case.labels[near], [Region.SUCTION, Region.PRESSURE]) & ~deposit
    keep = seg.keep
    return {
        "points": len(keep),
        "kept": int(keep.sum()),
        "deposit_kept_pct": 100 * keep[deposit].mean(),
        "flank_recall_pct": 100 * keep[flank].mean(),
        "precision_pct": 100 * flank[keep].mean() if keep.any() else float("nan"),
        "curvature_threshold": seg.curvature_threshold_per_mm,
        "smoothness_threshold": seg.smoothness_threshold_per_mm2,
        "curvature_neighbours": seg.curvature_neighbours,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", default=["small", "default"])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    for size in args.sizes:
        case = make_case(preset="paper", size=size, seed=args.seed)
        t0 = time.perf_counter()
        nom = segment_nominal(case.nominal_vertices, case.nominal_faces)
        t_nom = time.perf_counter() - t0
        agree = np.mean(nom.labels == case.labels)
        per = {
            REGION_NAMES[r]: (
                100 * np.mean(nom.labels[case.labels == r] == r),
                100 * np.mean(case.labels[nom.labels == r] == r),
            )
            for r in Region
        }
        print(
            f"== {size}: nominal {len(case.nominal_vertices)} vertices, {t_nom:.2f} s, "
            f"agreement {100 * agree:.1f} %"
        )
        print(
            "   per region recall / precision %: "
            + ", ".join(f"{k} {a:.1f}/{b:.1f}" for k, (a, b) in per.items())
        )
        t0 = time.perf_counter()
        seg = segment_scan(case.scan_points)
        t_scan = time.perf_counter() - t0
        m = _scan_metrics(case, seg)
        print(
            f"   scan {m['points']} points, {t_scan:.2f} s: deposit kept "
            f"{m['deposit_kept_pct']:.2f} %, flank recall {m['flank_recall_pct']:.1f} %, "
            f"precision {m['precision_pct']:.2f} % (thresholds C {m['curvature_threshold']:.4f}"
            f" /mm, S {m['smoothness_threshold']:.2e} /mm², k {m['curvature_neighbours']})"
        )
        V = apply_transform(case.blade_to_scan, case.nominal_vertices)
        t0 = time.perf_counter()
        seg = segment_scan(case.scan_points, nominal=(V, case.nominal_faces, nom.labels))
        t_guided = time.perf_counter() - t0
        m = _scan_metrics(case, seg)
        print(
            f"   scan + aligned nominal, {t_guided:.2f} s: deposit kept "
            f"{m['deposit_kept_pct']:.2f} %, flank recall {m['flank_recall_pct']:.1f} %, "
            f"precision {m['precision_pct']:.2f} %"
        )


if __name__ == "__main__":
    main()
