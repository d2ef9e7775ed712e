"""Benchmark: repair programs on nominal meshes blade_cam's mesher did not make.

Run once (not part of the test suite)::

    .venv/bin/python benchmarks/bench_foreign_nominals.py [--size tiny] [--json out.json]
        [--nominal gmsh --nominal remesh ...] [--machine generic-3axis ...]

For each foreign nominal (:mod:`blade_cam.synth.foreign`: gmsh of the STEP, pymeshlab
remeshing and decimation, the capless two-shell mesh and its remeshing, the CAD
tessellation, a rotated copy, Rotor 37 remeshed, the blade scaled to 24 mm and 180 mm)
of one case (deformed, damaged and scanned by the generator), and blade_cam's own mesh
(``own``) as the peer:

1. writes the case folder (``nominal.ply`` the foreign mesh, the truth rebound to it);
2. runs :func:`blade_cam.cam.repair.run_repair` with its defaults on each machine (the
   reconstruction once, on the first machine; the others reuse its ``deformed.ply``
   and the prepared nominal — the machine does not change either);
3. sweeps the posted program independently against the TRUE deformed blade (the case's
   structured reference mesh, the physical truth; :func:`blade_cam.cam.sweep.sweep_verify`
   when present, else :func:`blade_cam.cam.simulation.simulate`): gouge, material left on
   the repaired (damaged) region, rapid links inside the part (the true blade and the
   scanned stock still there when the rapid runs);
4. prints one row per nominal and machine: labels found (tip faces, platform and LE/TE
   vertices), moves, gouge, material left, links inside, wall and CPU seconds (the
   machine is shared: wall time misleads, CPU time is the process's).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

MACHINES = ("generic-5axis-ac-trt", "generic-4axis-a", "generic-3axis")
ROTOR37 = Path("/work/shared/data/rotor37")

#: name -> (base case options, scale, foreign kind, foreign options)
NOMINALS: dict[str, tuple[dict, float, str | None, dict]] = {
    "own": ({}, 1.0, None, {}),  # the peer: blade_cam's own mesher
    "gmsh": ({}, 1.0, "gmsh", {"size_mm": 1.0}),
    "remesh": ({}, 1.0, "remesh", {"size_mm": 0.6}),
    "remesh_capless": ({}, 1.0, "remesh", {"size_mm": 0.6, "of": "capless"}),
    "decimate": ({}, 1.0, "decimate", {"fraction": 0.3}),
    "capless": ({}, 1.0, "capless", {}),
    "cad": ({}, 1.0, "cad", {}),
    "rotated": ({}, 1.0, "rotated", {}),
    "rotor37_remesh": ({"rotor37": str(ROTOR37)}, 1.0, "remesh", {"size_mm": 0.8}),
    "scaled_24mm_remesh": ({}, 0.4, "remesh", {"size_mm": 0.3}),
    "scaled_180mm_decimate": ({}, 3.0, "decimate", {"fraction": 0.3}),
}


def _clock():
    return time.perf_counter(), time.process_time()


def _since(t0) -> tuple[float, float]:
    return time.perf_counter() - t0[0], time.process_time() - t0[1]


def _labels(V, F) -> dict:
    from blade_cam.regions import Region
    from blade_cam.segmentation.nominal_regions import segment_nominal

    seg = segment_nominal(V, F)
    return {
        "tip_faces": int(np.sum(seg.face_labels == Region.TIP)),
        "platform_v": int(np.sum(seg.labels == Region.PLATFORM)),
        "le_v": int(np.sum(seg.labels == Region.LEADING_EDGE)),
        "te_v": int(np.sum(seg.labels == Region.TRAILING_EDGE)),
    }


def _independent_check(result, truth_V, truth_F, region, scan, tool) -> dict:
    """Gouge / material left / links of the program against the true deformed blade."""
    try:
        from blade_cam.cam.sweep import sweep_verify
    except ImportError:  # H2's sweep not there yet: the existing simulation
        from blade_cam.cam.simulation import simulate

        sim = simulate(result.program, truth_V, truth_F, tool=tool, region_mask=region)
        return {"check": "simulate", **{k: v for k, v in sim.to_dict().items()}}
    rep = sweep_verify(
        list(result.programs) or result.program,  # set-ups: no travel between them
        truth_V,
        truth_F,
        tool=tool,
        region_mask=region,
        deposit_points=scan,
        surface_spacing_mm=0.15,
    )
    return {
        "check": "sweep",
        "gouge_mm": float(rep.gouge_mm),
        "gouge_move": int(rep.gouge_move),
        "left_mm": None if rep.material_left_mm is None else float(rep.material_left_mm),
        "uncut_fraction": float(rep.uncut_fraction),
        "links_inside": len(rep.links_inside),
        "min_link_clearance_mm": float(rep.min_link_clearance_mm),
        "body_hits": len(rep.body_hits),
    }


def _run_nominal(name: str, size: str, machines, seed: int, work: Path) -> list[dict]:
    from blade_cam.cam.repair import prepare_nominal, run_repair
    from blade_cam.cam.tools import default_tool
    from blade_cam.synth.case import make_case, write_case
    from blade_cam.synth.foreign import foreign_case, scale_case

    base_kw, scale, kind, opts = NOMINALS[name]
    if "rotor37" in base_kw and not ROTOR37.is_dir():
        return [{"nominal": name, "error": f"{ROTOR37} not found"}]
    t0 = _clock()
    case = make_case("paper", seed=seed, size=size, **base_kw)
    if scale != 1.0:
        case = scale_case(case, scale)
    fc = case if kind is None else foreign_case(case, kind, **opts)
    folder = write_case(fc, work / name)
    build_s = _since(t0)
    labels = _labels(fc.nominal_vertices, fc.nominal_faces)
    tool = default_tool()
    rows = []
    deformed = prepared = None
    for machine in machines:
        row = {
            "nominal": name,
            "machine": machine,
            "vertices": len(fc.nominal_vertices),
            "build_wall_s": round(build_s[0], 1),
            **labels,
        }
        t1 = _clock()
        try:
            if prepared is None:
                prepared = prepare_nominal(folder / "nominal.ply", tool=tool)
            result = run_repair(
                folder / "nominal.ply",
                folder / "scan.ply",
                work / f"{name}-{machine}",
                machine=machine,
                deformed=deformed,
                prepared=prepared,
            )
            wall, cpu = _since(t1)
            seconds = result.report["seconds"]
            row.update(
                moves=len(result.program),
                wall_s=round(wall, 1),
                cpu_s=round(cpu, 1),
                correct_s=round(seconds.get("correct_s", 0.0), 1),
                reconstruction="yes" if deformed is None else "reused",
            )
            if deformed is None:
                deformed = result.files["deformed"]
            row.update(
                _independent_check(
                    result,
                    case.reference_vertices,
                    case.nominal_faces,
                    case.damaged,
                    case.scan_points,
                    tool,
                )
            )
        except Exception as exc:  # a benchmark reports every failure and goes on
            wall, cpu = _since(t1)
            row.update(
                error=f"{type(exc).__name__}: {str(exc).splitlines()[0][:160]}",
                wall_s=round(wall, 1),
                cpu_s=round(cpu, 1),
            )
            traceback.print_exc(file=sys.stderr)
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def _table(rows: list[dict]) -> str:
    head = (
        f"{'nominal':22s} {'machine':21s} {'verts':>6s} {'tipF':>5s} {'platV':>6s} "
        f"{'LE/TE v':>9s} {'moves':>6s} {'gouge':>7s} {'left':>7s} {'links':>5s} "
        f"{'wall s':>7s} {'cpu s':>6s} {'corr s':>6s}  note"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        if "machine" not in r:
            lines.append(f"{r['nominal']:22s} skipped: {r.get('error')}")
            continue
        left = r.get("left_mm")
        lines.append(
            f"{r['nominal']:22s} {r['machine']:21s} {r.get('vertices', 0):6d} "
            f"{r.get('tip_faces', 0):5d} {r.get('platform_v', 0):6d} "
            f"{r.get('le_v', 0):4d}/{r.get('te_v', 0):<4d} {r.get('moves', 0):6d} "
            f"{r.get('gouge_mm', float('nan')):7.4f} "
            f"{float('nan') if left is None else left:7.4f} "
            f"{r.get('links_inside', -1):5d} {r.get('wall_s', 0):7.1f} {r.get('cpu_s', 0):6.1f} "
            f"{r.get('correct_s', 0):6.1f}"
            f"  {r.get('error', r.get('reconstruction', ''))}"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", default="tiny", choices=("tiny", "small", "default"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--nominal", action="append", choices=list(NOMINALS), default=None)
    p.add_argument("--machine", action="append", choices=MACHINES, default=None)
    p.add_argument("--json", default=None, help="write the rows to this JSON file")
    p.add_argument("--keep", default=None, help="keep the case and repair folders here")
    args = p.parse_args(argv)
    nominals = args.nominal or list(NOMINALS)
    machines = args.machine or list(MACHINES)
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_foreign_") as tmp:
        work = Path(args.keep) if args.keep else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        for name in nominals:
            rows += _run_nominal(name, args.size, machines, args.seed, work)
    print(_table(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
