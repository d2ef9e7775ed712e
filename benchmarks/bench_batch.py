"""Benchmark of ``blade-cam batch``: blades per minute with 1 vs 2 Dask workers.

Run once (not part of the test suite)::

    .venv/bin/python benchmarks/bench_batch.py [--size tiny] [--blades 4] [--repair]

Builds ``--blades`` synthetic scans of one nominal (different seeds), then runs the same
batch on a LocalCluster of 1 and of 2 worker processes (``--reconstruct-only`` unless
``--repair``) and prints a table: wall seconds, blades per minute, the CPU seconds the
workers report (the sum of the tasks' wall times) and the client's own CPU time. The
machine may be shared: compare the two rows of one run, not runs on different days.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    """Run the benchmark and print the table; return 0 when every blade succeeded."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="tiny", choices=("tiny", "small", "default"))
    ap.add_argument("--blades", type=int, default=4)
    ap.add_argument("--repair", action="store_true", help="full repair instead of reconstruct")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--json", type=Path, help="write the rows as JSON")
    args = ap.parse_args(argv)

    from blade_cam.batch import run_batch
    from blade_cam.io import write_mesh, write_points
    from blade_cam.synth.case import make_case

    rows, all_ok = [], True
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        scans = []
        for k in range(args.blades):
            case = make_case("paper", seed=k, size=args.size)
            if k == 0:
                write_mesh(d / "nominal.ply", case.nominal_vertices, case.nominal_faces)
            scans.append(write_points(d / f"blade{k}.ply", case.scan_points))
        for n in args.workers:
            t, c = time.perf_counter(), time.process_time()
            res = run_batch(
                d / "nominal.ply",
                scans,
                d / f"out{n}",
                workers=n,
                reconstruct_only=not args.repair,
            )
            wall = time.perf_counter() - t
            all_ok &= res.ok
            rows.append(
                {
                    "workers": n,
                    "blades": len(scans),
                    "ok": sum(o.status == "ok" for o in res.outcomes),
                    "wall_s": round(wall, 1),
                    "blades_per_min": round(60.0 * len(scans) / wall, 2),
                    "task_s_sum": round(sum(o.seconds for o in res.outcomes), 1),
                    "client_cpu_s": round(time.process_time() - c, 1),
                }
            )
    mode = "repair" if args.repair else "reconstruct-only"
    print(f"blade-cam batch, {mode}, size {args.size}, {args.blades} blades")
    print("| workers | blades ok | wall s | blades/min | sum of task s | client CPU s |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['workers']} | {r['ok']}/{r['blades']} | {r['wall_s']} | "
            f"{r['blades_per_min']} | {r['task_s_sum']} | {r['client_cpu_s']} |"
        )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
