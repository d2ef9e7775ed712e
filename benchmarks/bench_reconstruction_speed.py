"""Profile of the default reconstruction (issue 9: where its time goes).

The default case of ``bench_reconstruction.py``'s timing rows (``make_case("paper",
size="default", deformation="mixed")``, the scanner's points of the deposited blade, seed 2),
reconstructed once under :mod:`cProfile` with the **process CPU clock** as its timer (the
machine is shared: CPU time is the steadier figure; wall time is printed beside it).

Prints, for each scan size: the pipeline's own per-step report (wall seconds), the CPU
seconds of the main pieces (steps and the fits inside the refinement, measured by wrapping
them), and the functions with the most CPU time of their own (cProfile ``tottime``).

Usage: ``python benchmarks/bench_reconstruction_speed.py [--points 200000] [--top 15]``
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import resource
import time

import numpy as np

from blade_cam.geometry.mesh_ops import face_normals
from blade_cam.reconstruction import pipeline
from blade_cam.synth.case import make_case
from blade_cam.synth.scanner import ScanParams, simulate_scan

#: Pieces whose CPU time is reported (names in ``blade_cam.reconstruction.pipeline``).
PIECES = (
    "_segment_nominal",
    "_rigid",
    "_refine",
    "fit_section_field",
    "fit_residual_field",
    "local_noise_mm",
    "deposit_mask",
    "region_coverage",
    "_residual_check",
    "_labels_and_confidence",
)


def default_case(n_points: int):
    """Nominal mesh and scan of the timing rows' case."""
    c = make_case("paper", size="default", deformation="mixed")
    V, F = c.nominal_vertices, c.nominal_faces
    fn = face_normals(V, F)
    bottom = (V[F][:, :, 2].max(axis=1) <= V[:, 2].min() + 1e-6) & (fn[:, 2] < -0.9)
    scan = simulate_scan(
        c.deposited_vertices,
        F,
        visible=~bottom,
        labels=c.labels,
        params=ScanParams(n_points=n_points),
        rng=np.random.default_rng(2),
    )
    return V, F, scan.points


def _wrap_pieces(cpu: dict) -> dict:
    """Wrap the pipeline's pieces to add their CPU seconds to ``cpu``; returns originals."""
    originals = {}
    for name in PIECES:
        fn = getattr(pipeline, name)
        originals[name] = fn

        def timed(*args, _fn=fn, _name=name, **kwargs):
            t = time.process_time()
            try:
                return _fn(*args, **kwargs)
            finally:
                cpu[_name] = cpu.get(_name, 0.0) + time.process_time() - t

        setattr(pipeline, name, timed)
    return originals


def profile(n_points: int, top: int) -> None:
    V, F, P = default_case(n_points)
    cpu: dict = {}
    originals = _wrap_pieces(cpu)
    prof = cProfile.Profile(time.process_time)
    try:
        t, c = time.perf_counter(), time.process_time()
        prof.enable()
        rec = pipeline.reconstruct((V, F), P)
        prof.disable()
        wall, total = time.perf_counter() - t, time.process_time() - c
    finally:
        for name, fn in originals.items():
            setattr(pipeline, name, fn)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"\n## {len(V)} vertices, {len(P)} scan points: {wall:.1f} s wall, {total:.1f} s CPU "
        f"(with the profiler), peak RSS {rss:.0f} MB (case included)\n"
    )
    print("| step | wall s (report) |\n|---|---|")
    for k, v in rec.report.items():
        if isinstance(v, dict) and "seconds" in v:
            print(f"| {k} | {v['seconds']:.2f} |")
    print("\n| piece | CPU s |\n|---|---|")
    for name in PIECES:
        if name in cpu:
            print(f"| {name.lstrip('_')} | {cpu[name]:.2f} |")
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(top)
    rows = [ln for ln in out.getvalue().splitlines() if ln.strip()[:1].isdigit()]
    rows = [ln for ln in rows if "function calls" not in ln]
    print("\n| calls | own CPU s | cumulative CPU s | function |\n|---|---|---|---|")
    for ln in rows[:top]:
        parts = ln.split(None, 5)
        func = parts[5].replace(str(pipeline.__file__).rsplit("/", 2)[0] + "/", "")
        func = func.split("site-packages/")[-1]
        print(f"| {parts[0]} | {float(parts[1]):.2f} | {float(parts[3]):.2f} | `{func}` |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", default="200000", help="scan sizes, e.g. 200000,1000000")
    ap.add_argument("--top", type=int, default=15)
    args = ap.parse_args()
    print("# Reconstruction profile (default method, mixed kind; process CPU clock)")
    for n in (int(x) for x in args.points.split(",") if x):
        profile(n, args.top)


if __name__ == "__main__":
    main()
