"""LinuxCNC simulator proof of a repair program on the four trunnion configurations.

Runs ``blade-cam repair`` on a synthetic case (``--size``, default the default case) for
``generic-5axis-ac-trt-tcp`` (or reuses ``--repair DIR``), then posts its ``repair.cl`` for
xyzac-trt / xyzbc-trt in joint and TCP mode, runs each program in LinuxCNC's simulator on
the real ``xyzac-trt-kins`` / ``xyzbc-trt-kins`` and prints, per configuration, the largest
distance from a cutter location to the sampled tool tip, the kinematics check, the gouge of
the sampled ball sweep against ``deformed.ply``, and wall / CPU seconds (the simulator runs
in real time; CPU is this process plus its children).

Usage::

    .venv/bin/python benchmarks/bench_linuxcnc.py [--size default] [--moves N] [--repair DIR]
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

CONFIGS = (
    "generic-5axis-ac-trt",
    "generic-5axis-ac-trt-tcp",
    "generic-5axis-bc-trt",
    "generic-5axis-bc-trt-tcp",
)


def _cpu() -> float:
    me = resource.getrusage(resource.RUSAGE_SELF)
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + ch.ru_utime + ch.ru_stime


def _repair(size: str, work: Path) -> Path:
    from blade_cam.cli.main import main
    from blade_cam.synth.case import make_case

    case = make_case("paper", seed=0, size=size)
    write_mesh(work / "nominal.ply", case.nominal_vertices, case.nominal_faces)
    write_points(work / "scan.ply", case.scan_points)
    out = work / "out"
    args = ["repair", str(work / "nominal.ply"), str(work / "scan.ply"), "-o", str(out)]
    if main(args + ["--machine", "generic-5axis-ac-trt-tcp", "--dialect", "fanuc"]) != 0:
        raise SystemExit("repair failed")
    return out


def main(argv=None) -> int:
    """Run the benchmark; print one table row per configuration."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="default", help="synthetic case size (default: default)")
    ap.add_argument("--moves", type=int, default=0, help="first N moves only (0: all)")
    ap.add_argument("--repair", type=Path, help="reuse this repair output folder")
    args = ap.parse_args(argv)
    if find_linuxcnc() is None:
        print("LinuxCNC simulator not installed (linuxcnc-uspace)", file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory(prefix="bench_lcnc_") as tmp:
        t0, c0 = time.perf_counter(), _cpu()
        out = args.repair or _repair(args.size, Path(tmp))
        if args.repair is None:
            print(f"repair: {time.perf_counter() - t0:.1f} s wall, {_cpu() - c0:.1f} s CPU")
        cl = read_cldata(out / "repair.cl")
        if args.moves:
            cl = cl.subset(np.arange(min(args.moves, len(cl))))
        setup = Setup(np.asarray(read_json(out / "simulation.json")["setup"]["scan_to_machine"]))
        mesh = read_mesh(out / "deformed.ply")
        print(f"program: {len(cl)} moves (repair.cl of {out})")
        print(
            "| configuration | mode | samples | max end-point error (µm) | kinematics (µm) "
            "| gouge (mm) | rapid clearance (mm) | wall (s) | CPU (s) |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        for name in CONFIGS:
            machine = get_machine(name, dialect="linuxcnc")
            t, c = time.perf_counter(), _cpu()
            posted = post_gcode_detailed(cl, machine, setup=setup)
            path = Path(tmp) / f"{name}.ngc"
            path.write_text(posted.text)
            sim = run_simulation(machine, path, mode=machine.kinematics, timeout_s=7200)
            proof = prove_program(sim, posted, cl, mesh=mesh)
            print(
                f"| {name} | {proof.mode} | {proof.n_samples} | "
                f"{proof.max_endpoint_error_mm * 1e3:.3f} | "
                f"{proof.max_kinematics_error_mm * 1e3:.4f} | {proof.gouge_mm:.4f} | "
                f"{proof.rapid_clearance_mm:.3f} | {time.perf_counter() - t:.1f} | "
                f"{_cpu() - c:.1f} |" + ("" if proof.ok else f" FAIL: {proof.message}")
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
