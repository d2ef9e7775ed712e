"""Benchmark of the CAM back end: transfer + clip + post of 100k cutter locations.

Run once (not part of the test suite)::

    .venv/bin/python benchmarks/bench_cam.py [--size small] [--points 100000] [--json out.json]

1. Builds a synthetic repair case, reconstructs the deformed blade (``--truth-model`` uses
   the true deformed blade instead, to time the CAM alone).
2. Programs finishing + tip toolpaths on the nominal and repeats them up to ``--points``
   cutter contacts.
3. Times ``transfer`` (onto the deformed model), ``deposit_mask`` + ``clip_to_region``,
   the 5-axis G-code post (kinematics, limits, formatting) of the clipped program and of
   the full transferred program, and the CLDATA writer. Target: < 5 s in all.
4. Compares, on the same deposit region, the morphed program (transferred onto the
   reconstruction) with what a shop gets without morphing: the nominal toolpaths moved
   rigidly onto the part (best-fit transform only). Both are simulated against the true
   deformed blade: gouge below it, RMS of the machined surface, material left.

``--foreign`` runs the foreign-nominal table instead (one run, rows side by side)::

    .venv/bin/python benchmarks/bench_cam.py --foreign [--size tiny] [--md out.md]
        [--nominal own --nominal gmsh ...] [--machine generic-3axis ...] [--keep DIR]
        [--machines-first]

``--machines-first`` runs every nominal on the first machine before the next machine (a
long run stopped early has every nominal on the 5-axis machine); the table is written
after every row either way.

Each nominal (blade_cam's own mesh as the peer; gmsh, pymeshlab remeshing/decimation,
the capless two-shell mesh, the CAD tessellation, Rotor 37 remeshed, the blade scaled
x3; :mod:`bench_foreign_nominals`) is deformed, damaged and scanned by the case
generator, repaired with ``run_repair``'s defaults on every machine, and the posted
program is swept independently against the TRUE deformed blade (on blade_cam's mesh and
on the nominal's own topology, with the nominal's representation error as the floor) and
against blade_cam's deformed model: gouge, material left on the repaired region, rapid
links inside the part (true blade + scanned stock still there when the rapid runs), moves,
wall and CPU seconds (``bench_foreign_nominals.TABLE_NOTES``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

#: Wall and CPU seconds of each timed step (the machine may be shared: wall time misleads).
TIMES: dict[str, dict[str, float]] = {}


def _timed(label, fn, *args, **kwargs):
    t, c = time.perf_counter(), time.process_time()
    out = fn(*args, **kwargs)
    TIMES[label] = {"wall_s": time.perf_counter() - t, "cpu_s": time.process_time() - c}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--size", default=None, choices=("default", "small", "tiny"), help="small (--foreign: tiny)"
    )
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--truth-model", action="store_true", help="skip the reconstruction")
    ap.add_argument("--json", help="also write the results here")
    ap.add_argument("--foreign", action="store_true", help="the foreign-nominal table")
    ap.add_argument("--nominal", action="append", default=None, help="with --foreign")
    ap.add_argument("--machine", action="append", default=None, help="with --foreign")
    ap.add_argument("--md", help="with --foreign: write the table as markdown here")
    ap.add_argument("--keep", help="with --foreign: keep the case and repair folders here")
    ap.add_argument(
        "--machines-first",
        action="store_true",
        help="with --foreign: every nominal on the first machine, then on the next",
    )
    args = ap.parse_args(argv)
    if args.foreign:
        return _foreign(args)
    args.size = args.size or "small"

    from blade_cam.cam.clipping import clip_to_region
    from blade_cam.cam.deposit import deposit_excess, deposit_mask
    from blade_cam.cam.gouge import check_gouge
    from blade_cam.cam.machines import default_setup, get_machine
    from blade_cam.cam.posts.cldata import write_cldata
    from blade_cam.cam.posts.gcode import post_gcode_detailed
    from blade_cam.cam.program import ClProgram
    from blade_cam.cam.repair import nominal_toolpaths
    from blade_cam.cam.simulation import simulate
    from blade_cam.cam.toolpath import BoundToolpath, PathGeometry, concatenate_toolpaths, evaluate
    from blade_cam.cam.tools import default_tool
    from blade_cam.cam.transfer import transfer
    from blade_cam.errors import BladeCamError
    from blade_cam.geometry.closest_point import MeshQuery
    from blade_cam.geometry.mesh_ops import vertex_normals
    from blade_cam.geometry.rigid import invert_transform
    from blade_cam.synth.case import make_case
    from blade_cam.tolerances import TOOLPATH

    res: dict = {"size": args.size, "preset": args.preset, "seed": args.seed}
    case = _timed("make_case_s", make_case, args.preset, seed=args.seed, size=args.size)
    F = case.nominal_faces
    V_nom = case.nominal_vertices
    truth = case.reference_vertices
    P = case.scan_points
    if args.truth_model:
        V = truth
        nominal_to_scan = invert_transform(case.scan_to_blade)
        res["model"] = "true deformed blade"
    else:
        from blade_cam.reconstruction.pipeline import reconstruct

        rec = _timed("reconstruct_s", reconstruct, (V_nom, F), P)
        V = rec.vertices
        nominal_to_scan = rec.nominal_to_scan
        res["model"] = "reconstruction"
        res["reconstruction_vertex_error_mm"] = {
            "max": float(np.linalg.norm(V - truth, axis=1).max()),
            "mean": float(np.linalg.norm(V - truth, axis=1).mean()),
        }
    tool = default_tool()
    base = _timed(
        "strategies_s", nominal_toolpaths, V_nom, F, tool, labels=case.labels, scallop_mm=0.002
    )
    reps = int(np.ceil(args.points / len(base)))
    path = concatenate_toolpaths([base] * reps) if reps > 1 else base
    if len(path) > args.points:
        n = args.points
        path = BoundToolpath(
            face=path.face[:n],
            barycentric=path.barycentric[:n],
            axis_local=path.axis_local[:n],
            motion=path.motion[:n],
            feed_mm_per_min=path.feed_mm_per_min[:n],
            pass_id=path.pass_id[:n],
            tool=path.tool,
            name=path.name,
            offset_mm=path.offset_mm[:n],
            topology=path.topology,
        )
    res["nominal_points_programmed"] = len(base)
    res["points"] = len(path)

    geo = _timed("transfer_s", transfer, path, V, F)
    query = MeshQuery(V, F)
    mask = _timed("deposit_mask_s", deposit_mask, P, V, F, query=query)
    # As run_repair: the deposit as the scan shows it, inside the machining region only
    # (outside it the excess is scanner noise, glints and outliers).
    excess = np.where(
        mask,
        np.maximum(
            deposit_excess(P, V, F, max_distance_mm=TOOLPATH.deposit_search_mm, query=query), 0.0
        ),
        0.0,
    )
    deposited_V = V + excess[:, None] * vertex_normals(V, F)
    program = _timed(
        "clip_s", clip_to_region, geo, path, mask, V, F, tool, deposited_V=deposited_V, query=query
    )
    machine = get_machine("generic-5axis-ac-trt")
    setup = default_setup(machine, V, F)
    _timed("post_clipped_s", post_gcode_detailed, program, machine, setup=setup)
    full = ClProgram(geo.tip, geo.axis, path.motion, path.feed_mm_per_min, tool)
    try:
        posted_full = _timed("post_full_s", post_gcode_detailed, full, machine, setup=setup)
        res["full_program_gcode_lines"] = posted_full.text.count("\n")
    except BladeCamError as exc:
        res["post_full_error"] = str(exc)
    _timed("cldata_full_s", write_cldata, full)
    post_key = "post_full_s" if "post_full_s" in TIMES else "post_clipped_s"
    chain = ("transfer_s", "deposit_mask_s", "clip_s", post_key)
    res["transfer_clip_post"] = {
        kind: sum(TIMES[k][kind] for k in chain) for kind in ("wall_s", "cpu_s")
    }
    res["clipped_moves"] = len(program)
    res["deposit_vertices"] = int(mask.sum())

    # ---- morphed vs unmorphed (rigid best fit only) -------------------------------------
    geo_nom = evaluate(base, V_nom, F)
    R, tr = nominal_to_scan[:3, :3], nominal_to_scan[:3, 3]
    rigid = PathGeometry(
        contact=geo_nom.contact @ R.T + tr,
        normal=geo_nom.normal @ R.T,
        axis=geo_nom.axis @ R.T,
        centre=geo_nom.centre @ R.T + tr,
        tip=geo_nom.tip @ R.T + tr,
    )
    V_rigid = V_nom @ R.T + tr
    morphed_geo = transfer(base, V, F)
    compare = {}
    for label, g, Vm in (("morphed", morphed_geo, V), ("unmorphed", rigid, V_rigid)):
        prog = clip_to_region(g, base, mask, Vm, F, tool, deposited_V=deposited_V)
        entry: dict = {"moves": len(prog)}
        if len(prog):
            sim = _timed(
                f"simulate_{label}",
                simulate,
                prog,
                V,
                F,
                tool,
                deposited_V=deposited_V,
                truth_V=truth,
                region_mask=mask,
            )
            entry.update(sim.to_dict())
            try:
                check_gouge(prog, truth, F, tool)
                entry["gouge_check_vs_truth"] = "clean"
            except BladeCamError as exc:
                entry["gouge_check_vs_truth"] = str(exc)[:200]
        compare[label] = entry
    res["morphed_vs_unmorphed"] = compare
    res["times"] = TIMES
    text = json.dumps(res, indent=2, default=float)
    print(text)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    return 0


#: Nominals of the foreign table (names of bench_foreign_nominals.NOMINALS); the two slow
#: ones (Rotor 37, 180 mm) last.
FOREIGN = (
    "own",
    "capless",
    "gmsh",
    "remesh",
    "decimate",
    "cad",
    "rotor37_remesh",
    "scaled_180mm_decimate",
)


def _foreign(args) -> int:
    """The foreign-nominal table: every nominal x machine, measured in this one run."""
    import tempfile
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_foreign_nominals as bfn

    size = args.size or "tiny"
    nominals = args.nominal or list(FOREIGN)
    machines = args.machine or list(bfn.MACHINES)
    unknown = sorted(set(nominals) - set(bfn.NOMINALS)) + sorted(set(machines) - set(bfn.MACHINES))
    if unknown:
        raise SystemExit(f"bench_cam: unknown nominal or machine {unknown}")
    t0, c0 = time.perf_counter(), time.process_time()
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="bench_cam_foreign_") as tmp:
        work = Path(args.keep or tmp)
        work.mkdir(parents=True, exist_ok=True)
        # machines first: every case built up front, so a nominal whose case cannot be
        # built at this size says so before the long run, not at its turn
        states = (
            {n: bfn.build_nominal(n, size, args.seed, work) for n in nominals}
            if args.machines_first
            else {}
        )
        jobs = (
            [(n, m) for m in machines for n in nominals]
            if args.machines_first
            else [(n, m) for n in nominals for m in machines]
        )
        for k, (name, machine) in enumerate(jobs):
            if name not in states:
                states[name] = bfn.build_nominal(name, size, args.seed, work)
            if "error" in states[name] and any(r["nominal"] == name for r in rows):
                continue  # a case that could not be built: one row says so
            rows.append(bfn.run_machine(states[name], machine, work))
            # Written after every row: a long run stopped early keeps what it measured.
            _write_foreign(args, _by_nominal(rows, nominals), size, t0, c0, done=k + 1 == len(jobs))
    return 0


def _by_nominal(rows: list[dict], nominals) -> list[dict]:
    """The rows grouped by nominal (in ``nominals``' order), machines in run order."""
    return sorted(rows, key=lambda r: list(nominals).index(r["nominal"]))


def _write_foreign(args, rows, size, t0, c0, *, done: bool) -> None:
    import platform
    from pathlib import Path

    import bench_foreign_nominals as bfn

    table = bfn._table(rows)
    total = (time.perf_counter() - t0, time.process_time() - c0)
    state = "complete" if done else "in progress (rows so far)"
    summary = bfn.target_summary(rows)
    if done:
        print(table)
        print(summary)
        print(
            f"total {total[0]:.0f} s wall, {total[1]:.0f} s CPU (machine shared: CPU is this "
            "process)"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1, default=float), encoding="utf-8")
    if args.md:
        head = [
            "# Foreign-nominal repair table (`benchmarks/bench_cam.py --foreign`)",
            "",
            f"Command: `.venv/bin/python benchmarks/bench_cam.py --foreign --size {size}"
            f"{' --machines-first' if args.machines_first else ''}`; "
            f"one run ({state}), {platform.node()}, shared 2-core machine (wall times disturbed "
            "by other jobs; CPU is this process's).",
            "",
            bfn.TABLE_NOTES,
            "```",
            table,
            f"total {total[0]:.0f} s wall, {total[1]:.0f} s CPU",
            "```",
            "",
            summary,
            "",
        ]
        Path(args.md).write_text("\n".join(head), encoding="utf-8")


if __name__ == "__main__":
    sys.exit(main())
