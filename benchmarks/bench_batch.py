"""Benchmark of ``blade-cam batch``: blades per minute with 1 vs 2 Dask workers.

Run once (not part of the test suite)::

    .venv/bin/python benchmarks/bench_batch.py [--size tiny] [--blades 4] [--repair]

Builds ``--blades`` synthetic scans of one nominal (different seeds), then runs the same
batch on a LocalCluster of 1 and of 2 worker processes (``--reconstruct-only`` unless
``--repair``) and prints a table: wall seconds, blades per minute, the sum of the tasks'
wall seconds (as the workers report them), the CPU seconds of the worker processes
(``getrusage(RUSAGE_CHILDREN)``: the cluster's processes, reaped when it closes), the
client's own CPU time and the machine's 1-minute load average sampled every second during
the run (mean and max; the machine has 2 cores and may be shared: compare the rows of one
run, not runs on different days).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import threading
import time
from pathlib import Path


class LoadSampler:
    """The 1-minute load average, sampled every ``period`` seconds in a thread."""

    def __init__(self, period: float = 1.0) -> None:
        self.period, self.samples = period, [os.getloadavg()[0]]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            self.samples.append(os.getloadavg()[0])

    def __enter__(self) -> LoadSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self.samples.append(os.getloadavg()[0])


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
            kids = resource.getrusage(resource.RUSAGE_CHILDREN)
            with LoadSampler() as load:
                res = run_batch(
                    d / "nominal.ply",
                    scans,
                    d / f"out{n}",
                    workers=n,
                    reconstruct_only=not args.repair,
                )
            wall = time.perf_counter() - t
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            worker_cpu = after.ru_utime + after.ru_stime - kids.ru_utime - kids.ru_stime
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
                    "worker_cpu_s": round(worker_cpu, 1),
                    "load_mean": round(sum(load.samples) / len(load.samples), 2),
                    "load_max": round(max(load.samples), 2),
                }
            )
    mode = "repair" if args.repair else "reconstruct-only"
    print(
        f"blade-cam batch, {mode}, size {args.size}, {args.blades} blades, "
        f"{os.cpu_count()} cores, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}"
    )
    print(
        "| workers | blades ok | wall s | blades/min | sum of task wall s | worker CPU s | "
        "client CPU s | load avg mean / max |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['workers']} | {r['ok']}/{r['blades']} | {r['wall_s']} | "
            f"{r['blades_per_min']} | {r['task_s_sum']} | {r['worker_cpu_s']} | "
            f"{r['client_cpu_s']} | {r['load_mean']} / {r['load_max']} |"
        )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
