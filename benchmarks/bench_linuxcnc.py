"""LinuxCNC simulator proof of a repair program on the four trunnion configurations.

Runs ``blade-cam repair`` on a synthetic case (``--size``, default the default case) once per
trunnion kind (``generic-5axis-ac-trt-tcp``, ``generic-5axis-bc-trt-tcp``), or reuses
``--repair DIR`` (one folder for every configuration) / ``--repair-ac DIR --repair-bc DIR``;
posts each ``repair.cl`` for its kind in joint and TCP mode (LinuxCNC dialect), runs every
program in LinuxCNC's simulator on the real ``xyzac-trt-kins`` / ``xyzbc-trt-kins`` at each
``--feed-override`` and prints, per run, the distance from the cutter locations to the
sampled tool tip (max, p99), the kinematics check, the largest feed sample step against its
limit (the sweep step, ``POST.sim_sample_step_fraction`` of the ball radius), the gouge of
the sampled ball sweep against ``deformed.ply``, the rapid clearance, the simulated seconds
and wall / CPU seconds (CPU: this process plus its children, i.e. LinuxCNC).

Why a feed override keeps the proof: the LinuxCNC programs (joint and TCP) run in exact
path (``G61``: no blending, every programmed point reached), so the path does not depend on
the feed. The override only
spaces the 0.1 ms samples farther apart along it, and the proof fails when a feed sample
step exceeds the sweep step; running the same program at 1x and at Nx shows the same
end-point errors and gouge (see ``results_linuxcnc.md``).

Usage::

    .venv/bin/python benchmarks/bench_linuxcnc.py [--size default] [--moves N]
        [--repair DIR | --repair-ac DIR --repair-bc DIR] [--feed-override 25 [1 ...]]
        [--configs generic-5axis-ac-trt ...]
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from blade_cam.cam.import_paths import read_cldata
from blade_cam.cam.linuxcnc_sim import find_linuxcnc, prove_program, run_simulation
from blade_cam.cam.machines import Setup, get_machine
from blade_cam.cam.posts.gcode import post_gcode_detailed
from blade_cam.io import read_json, read_mesh, write_mesh, write_points

#: Configuration -> the repair (trunnion kind) it posts.
CONFIGS = {
    "generic-5axis-ac-trt": "ac",
    "generic-5axis-ac-trt-tcp": "ac",
    "generic-5axis-bc-trt": "bc",
    "generic-5axis-bc-trt-tcp": "bc",
}
REPAIR_MACHINE = {"ac": "generic-5axis-ac-trt-tcp", "bc": "generic-5axis-bc-trt-tcp"}


def _cpu() -> float:
    me = resource.getrusage(resource.RUSAGE_SELF)
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + ch.ru_utime + ch.ru_stime


def _repair(size: str, work: Path, kind: str) -> Path:
    from blade_cam.cli.main import main
    from blade_cam.synth.case import make_case

    if not (work / "scan.ply").exists():
        case = make_case("paper", seed=0, size=size)
        write_mesh(work / "nominal.ply", case.nominal_vertices, case.nominal_faces)
        write_points(work / "scan.ply", case.scan_points)
    out = work / kind
    args = ["repair", str(work / "nominal.ply"), str(work / "scan.ply"), "-o", str(out)]
    t0, c0 = time.perf_counter(), _cpu()
    if main(args + ["--machine", REPAIR_MACHINE[kind], "--dialect", "fanuc"]) != 0:
        raise SystemExit("repair failed")
    print(f"repair {kind}: {time.perf_counter() - t0:.1f} s wall, {_cpu() - c0:.1f} s CPU")
    return out


def _row(name, override, proof, n_moves, wall, cpu) -> str:
    verdict = "ok" if proof.ok else f"FAIL: {proof.message}"
    return (
        f"| {name} | {proof.mode} | {override:g}x | {n_moves} | {proof.n_samples} | "
        f"{proof.max_endpoint_error_mm * 1e3:.3f} | {proof.p99_endpoint_error_mm * 1e3:.3f} | "
        f"{proof.max_kinematics_error_mm * 1e3:.4f} | {proof.max_sample_step_mm:.4f} / "
        f"{proof.sample_step_limit_mm:.3f} | {proof.gouge_mm:.4f} | "
        f"{proof.rapid_clearance_mm:.4f} | {proof.sim_seconds:.1f} | {wall:.1f} | {cpu:.1f} "
        f"| {verdict} |"
    )


def main(argv=None) -> int:
    """Run the benchmark; print one table row per configuration and feed override."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="default", help="synthetic case size (default: default)")
    ap.add_argument("--moves", type=int, default=0, help="first N moves only (0: all)")
    ap.add_argument("--repair", type=Path, help="reuse this repair output folder for all")
    ap.add_argument("--repair-ac", type=Path, help="reuse this repair for the AC trunnion")
    ap.add_argument("--repair-bc", type=Path, help="reuse this repair for the BC trunnion")
    ap.add_argument(
        "--feed-override", type=float, nargs="+", default=[25.0], help="feed overrides to run"
    )
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    args = ap.parse_args(argv)
    if find_linuxcnc() is None:
        print("LinuxCNC simulator not installed (linuxcnc-uspace)", file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory(prefix="bench_lcnc_") as tmp:
        given = {"ac": args.repair_ac or args.repair, "bc": args.repair_bc or args.repair}
        outs = {}
        for kind in sorted({CONFIGS[c] for c in args.configs}):
            outs[kind] = given[kind] or _repair(args.size, Path(tmp), kind)
            print(f"repair {kind}: {outs[kind]}")
        print(
            "| configuration | mode | feed override | moves | samples | end-point error max "
            "(µm) | p99 (µm) | kinematics (µm) | feed sample step / limit (mm) | gouge (mm) "
            "| rapid clearance (mm) | sim (s) | wall (s) | CPU (s) | proof |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for name in args.configs:
            out = outs[CONFIGS[name]]
            cl = read_cldata(out / "repair.cl")
            if args.moves:
                cl = cl.subset(np.arange(min(args.moves, len(cl))))
            report = read_json(out / "simulation.json")
            setup = Setup(np.asarray(report["setup"]["scan_to_machine"]))
            mesh = read_mesh(out / "deformed.ply")
            machine = get_machine(name, dialect="linuxcnc")
            posted = post_gcode_detailed(cl, machine, setup=setup)
            path = Path(tmp) / f"{name}.ngc"
            path.write_text(posted.text)
            for override in args.feed_override:
                t, c = time.perf_counter(), _cpu()
                sim = run_simulation(
                    machine,
                    path,
                    mode=machine.kinematics,
                    timeout_s=7200,
                    feed_override=override,
                    tool_numbers=(cl.tool.tool_number,),
                )
                proof = prove_program(sim, posted, cl, mesh=mesh)
                del sim
                print(
                    _row(name, override, proof, len(cl), time.perf_counter() - t, _cpu() - c),
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
