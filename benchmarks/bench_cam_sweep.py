"""Repair programs swept independently against the TRUE deformed blade, per machine.

Run once (not part of the test suite)::

    .venv/bin/python benchmarks/bench_cam_sweep.py [--size small] [--seeds 0 1] \\
        [--machines generic-5axis-ac-trt generic-3axis generic-4axis-a] [--reconstruct] \\
        [--json out.json]

For each synthetic case and machine: ``run_repair`` (by default on the true deformed
blade as the model, ``--reconstruct`` reconstructs it from the scan), then
:func:`blade_cam.cam.sweep.sweep_verify` of every posted G-code — interpreted by LinuxCNC
``rs274`` and swept in joint space through the machine's kinematics — or, without rs274,
of the CLDATA, against the true deformed blade: gouge, material left on the repaired region
(2 mm from its border excluded), rapids whose tool comes within 0 mm of the part
(truth and scan). Printed as one table with wall and CPU seconds (shared machine: the
CPU time is the steadier figure).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _one(case_dir: Path, case, machine: str, reconstruct: bool, out: Path) -> dict:
    from blade_cam.cam.import_paths import read_cldata
    from blade_cam.cam.repair import run_repair
    from blade_cam.cam.rs274 import find_rs274, run_rs274
    from blade_cam.cam.sweep import sweep_verify

    F = case.nominal_faces
    t, c = time.perf_counter(), time.process_time()
    res = run_repair(
        case_dir / "nominal.ply",
        case_dir / "scan.ply",
        out,
        machine=machine,
        deformed=None if reconstruct else str(case_dir / "reference.ply"),
    )
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    truth = case.reference_vertices
    gouge, left, links, uncut = 0.0, 0.0, 0, 0.0
    for j, setup in enumerate(res.setups):
        key = "gcode" if "gcode" in res.files else f"gcode_setup{j + 1}"
        if find_rs274() is not None:
            src = run_rs274(res.files[key])
            kw = {"machine": res.machine, "setup": setup, "tool": res.program.tool}
        else:
            ck = "cldata" if len(res.setups) == 1 else f"cldata_setup{j + 1}"
            src = read_cldata(res.files[ck]).transformed(np.linalg.inv(setup.workpiece_to_machine))
            kw = {}
        rep = sweep_verify(
            src,
            truth,
            F,
            region_mask=res.deposit_mask,
            deposit_points=None,
            edge_exclusion_mm=2.0,
            **kw,
        )
        gouge = max(gouge, rep.gouge_mm)
        links += len(rep.links_inside)
        uncut = max(uncut, rep.uncut_fraction)
    # Material left: the union of the set-ups' sweeps (each leaves what the other cuts).
    rep_all = sweep_verify(
        res.program, truth, F, region_mask=res.deposit_mask, edge_exclusion_mm=2.0
    )
    left = rep_all.material_left_mm
    corr = res.report.get("correction") or {}
    return {
        "machine": machine,
        "moves": int(len(res.program)),
        "gouge_mm": gouge,
        "left_mm": left,
        "uncut_fraction": rep_all.uncut_fraction,
        "links_inside": links,
        "lifted": corr.get("n_lifted", 0),
        "tilted": corr.get("n_tilted", 0),
        "dropped": corr.get("n_dropped", 0),
        "rerouted": corr.get("n_links_rerouted", 0),
        "wall_s": wall,
        "cpu_s": cpu,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="small", choices=("default", "small", "tiny"))
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument(
        "--machines",
        nargs="+",
        default=["generic-5axis-ac-trt", "generic-3axis", "generic-4axis-a"],
    )
    ap.add_argument("--reconstruct", action="store_true")
    ap.add_argument(
        "--foreign",
        nargs="*",
        default=[],
        help="also foreign nominals (blade_cam.synth.foreign kinds: gmsh remesh decimate "
        "capless cad rotated); 'native' is the case's own mesh",
    )
    ap.add_argument("--json")
    args = ap.parse_args(argv)

    from blade_cam.synth.case import make_case, write_case

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            base = make_case(args.preset, seed=seed, size=args.size)
            for kind in ["native", *args.foreign]:
                if kind == "native":
                    case = base
                else:
                    from blade_cam.synth.foreign import foreign_case

                    case = foreign_case(base, kind)
                d = write_case(case, Path(tmp) / f"case{seed}_{kind}")
                for m in args.machines:
                    try:
                        out = Path(tmp) / f"out{seed}_{kind}_{m}"
                        row = _one(d, case, m, args.reconstruct, out)
                    except Exception as exc:  # a refusal is a result of the benchmark too
                        row = {"machine": m, "error": f"{type(exc).__name__}: {exc}"[:160]}
                    row["seed"], row["nominal"] = seed, kind
                    rows.append(row)
                    print(json.dumps(row), flush=True)
    print("seed nominal  machine                 moves  gouge   left  uncut links", end="")
    print(" lift tilt drop rer  wall   cpu")
    for r in rows:
        if "error" in r:
            print(f"{r['seed']:4d} {r['nominal']:8s} {r['machine']:22s} {r['error']}")
            continue
        print(
            f"{r['seed']:4d} {r['nominal']:8s} {r['machine']:22s} {r['moves']:6d} "
            f"{r['gouge_mm']:.4f} "
            f"{r['left_mm']:.4f} {r['uncut_fraction']:.3f} {r['links_inside']:5d} "
            f"{r['lifted']:4d} {r['tilted']:4d} {r['dropped']:4d} {r['rerouted']:3d} "
            f"{r['wall_s']:5.1f} {r['cpu_s']:5.1f}"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2, default=float), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
