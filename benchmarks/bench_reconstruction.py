"""Benchmark of the deformed-blade reconstruction on every deformation kind (issue 9).

Per deformation kind (``make_case(deformation=...)``: the preset's untwist/bend/camber
family alone, then each new kind added to it, ``mixed`` = issue 9's reference, ``fem`` =
the linear-elastic FEM deformation), one case and one scan, measured in the same run:

* blade_cam refined, section field only (``residual_field=False``);
* blade_cam refined with the previous residual field (``--previous REV``: the
  ``residual_field`` module of that git revision, loaded with ``git show``, in place of the
  current one — the previous default, measured in the same run);
* blade_cam refined (default: section field + thin-plate residual field);
* blade_cam ``--method paper`` (Su et al. as published);
* ``trimesh.registration.nricp_amberg`` (template = the nominal after the rigid ICP, target
  = 30k scan points; slow, so only with ``--amberg`` and few steps, on the small size).

Columns: surface deviation of the model's vertices from the true (deformed, undamaged)
surface, max over the intact vertices and over the rebuilt (damaged) ones, mean over all;
the distance of the true surface's vertices to the model (truth->model); the estimated
scanner offset (the paper noise has a 0.02 mm mean); wall and process CPU seconds (the
machine is shared: CPU time is the steadier figure).

Then timing and memory of the default method versus the scan size (each run in its own
process, so its peak RSS is its own), and the default on other nominals (fir-tree root with
a separate platform shell, a pymeshlab isotropic remesh, Rotor 37), other seeds.

Usage: ``python benchmarks/bench_reconstruction.py [--size small|default|tiny]
[--kinds family,dent,curl,...] [--seeds 0,1,2] [--seed-kinds dent,fem,mixed]
[--previous REV] [--amberg] [--amberg-steps 3] [--amberg-seeds 0]
[--sweep 200000,1000000] [--variants] [--default-kinds dent,mixed] [--rotor37 DIR]``
"""

from __future__ import annotations

import argparse
import contextlib
import json
import resource
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np

from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.rigid import apply_transform, invert_transform
from blade_cam.reconstruction import ReconstructionConfig, reconstruct
from blade_cam.registration.nonrigid_icp import subsample_points
from blade_cam.synth.case import make_case

KINDS = ("family", "dent", "curl", "le_curl", "mode2", "torsion2", "chordwise", "mixed", "fem")


def case_of(kind: str, *, size: str, seed: int, **kw):
    """The case of one deformation kind (``family``: the preset's field alone)."""
    return make_case(
        "paper", seed=seed, size=size, deformation=None if kind == "family" else kind, **kw
    )


def score(case, V: np.ndarray) -> dict:
    """Deviation of model vertices ``V`` (scan frame, nominal topology) from the truth."""
    F = case.nominal_faces
    d = MeshQuery(case.reference_vertices, F).closest(V).distance
    back = MeshQuery(V, F).closest(case.reference_vertices).distance
    dmg = np.asarray(case.damaged, dtype=bool)
    return {
        "intact_max": float(d[~dmg].max()),
        "rebuilt_max": float(d[dmg].max()) if dmg.any() else float("nan"),
        "mean": float(d.mean()),
        "back_max": float(back.max()),
    }


def run_blade_cam(case, cfg: ReconstructionConfig):
    t, c = time.perf_counter(), time.process_time()
    rec = reconstruct((case.nominal_vertices, case.nominal_faces), case.scan_points, cfg)
    return rec, time.perf_counter() - t, time.process_time() - c


def previous_module(rev: str):
    """The ``residual_field`` module of git revision ``rev`` (the previous default's)."""
    repo = Path(__file__).resolve().parents[1]
    src = subprocess.run(
        ["git", "-C", str(repo), "show", f"{rev}:blade_cam/reconstruction/residual_field.py"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    mod = types.ModuleType(f"residual_field_{rev}")
    sys.modules[mod.__name__] = mod  # dataclasses look their module up
    exec(compile(src, f"residual_field@{rev}", "exec"), mod.__dict__)
    return mod


@contextlib.contextmanager
def residual_fit_of(mod):
    """Run the pipeline with ``mod.fit_residual_field`` in place of the current one."""
    import blade_cam.reconstruction.pipeline as pipeline

    keep = pipeline.fit_residual_field
    pipeline.fit_residual_field = mod.fit_residual_field
    try:
        yield
    finally:
        pipeline.fit_residual_field = keep


def run_amberg(case, rigid_T, *, steps: int):
    import trimesh
    from trimesh.registration import nricp_amberg

    V, F = case.nominal_vertices, case.nominal_faces
    t, c = time.perf_counter(), time.process_time()
    target = apply_transform(rigid_T, case.scan_points)
    target = target[subsample_points(target, 30000, seed=0)]
    sched = [[ws, 0.0, 0.5, 5] for ws in np.geomspace(0.02, 0.002, steps)]
    out = nricp_amberg(
        trimesh.Trimesh(V, F, process=False),
        target,
        steps=sched,
        distance_threshold=0.05,
        use_faces=False,
    )
    Vs = apply_transform(invert_transform(rigid_T), np.asarray(out))
    return Vs, time.perf_counter() - t, time.process_time() - c


HEAD = (
    "| method | intact max (mm) | rebuilt max (mm) | mean (mm) | truth->model max (mm) "
    "| offset (mm) | wall s | CPU s |\n|---|---|---|---|---|---|---|---|"
)


def row(name, s, offset, wall, cpu) -> str:
    off = f"{offset:.4f}" if offset is not None else "-"
    return (
        f"| {name} | {s['intact_max']:.4f} | {s['rebuilt_max']:.4f} | {s['mean']:.4f} | "
        f"{s['back_max']:.4f} | {off} | {wall:.1f} | {cpu:.1f} |"
    )


def kind_table(kind: str, args) -> None:
    seeds = args.seeds if kind in args.seed_kinds or not args.seed_kinds else args.seeds[:1]
    for seed in seeds:
        case = case_of(kind, size=args.size, seed=seed)
        print(
            f"\n### {kind} (size {args.size}, seed {seed}: {len(case.nominal_vertices)} "
            f"vertices, {len(case.scan_points)} points, {int(case.damaged.sum())} damaged)\n"
        )
        print(HEAD)
        rec = None
        methods = [
            (
                "refined, section field only",
                ReconstructionConfig(residual_field=False),
                contextlib.nullcontext(),
            ),
        ]
        if args.previous_module is not None:
            methods.append(
                (
                    f"refined, previous residual field ({args.previous})",
                    ReconstructionConfig(),
                    residual_fit_of(args.previous_module),
                )
            )
        methods += [
            ("refined (default)", ReconstructionConfig(), contextlib.nullcontext()),
            ("paper (Su et al.)", ReconstructionConfig(method="paper"), contextlib.nullcontext()),
        ]
        for name, cfg, ctx in methods:
            with ctx:
                r, wall, cpu = run_blade_cam(case, cfg)
            off = r.report.get("refinement", {}).get("scanner_offset_mm")
            print(row(name, score(case, r.vertices), off, wall, cpu), flush=True)
            rec = r if name.startswith("refined (") else rec
        if args.amberg and seed in args.amberg_seeds:
            T = invert_transform(rec.nominal_to_scan)
            Vs, wall, cpu = run_amberg(case, T, steps=args.amberg_steps)
            print(
                row(
                    f"trimesh nricp_amberg ({args.amberg_steps} steps)",
                    score(case, Vs),
                    None,
                    wall,
                    cpu,
                ),
                flush=True,
            )


def _timed_child(n_points: int, size: str) -> dict:
    """One default reconstruction in a fresh process: wall, CPU, peak RSS."""
    code = (
        "import json, resource, time, numpy as np\n"
        "from blade_cam.synth.case import make_case\n"
        "from blade_cam.synth.scanner import ScanParams, simulate_scan\n"
        "from blade_cam.geometry.mesh_ops import face_normals\n"
        "from blade_cam.reconstruction import reconstruct\n"
        f"c = make_case('paper', size={size!r}, deformation='mixed')\n"
        "V, F = c.nominal_vertices, c.nominal_faces\n"
        "fn = face_normals(V, F)\n"
        "bottom = (V[F][:, :, 2].max(axis=1) <= V[:, 2].min() + 1e-6) & (fn[:, 2] < -0.9)\n"
        f"P = simulate_scan(c.deposited_vertices, F, visible=~bottom, labels=c.labels,"
        f" params=ScanParams(n_points={n_points}), rng=np.random.default_rng(2)).points\n"
        "r0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "t, cp = time.perf_counter(), time.process_time()\n"
        "rec = reconstruct((V, F), P)\n"
        "out = dict(wall=time.perf_counter() - t, cpu=time.process_time() - cp,\n"
        "           rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,\n"
        "           before_mb=r0 / 1024, vertices=len(V), points=len(P),\n"
        "           steps={k: v['seconds'] for k, v in rec.report.items()\n"
        "                  if isinstance(v, dict) and 'seconds' in v})\n"
        "print(json.dumps(out))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def sweep(args) -> None:
    print("\n## Time and memory of the default method (mixed kind, one process per run)\n")
    print(
        "| vertices | scan points | wall s | CPU s | peak RSS (MB) | steps (wall s) |\n"
        "|---|---|---|---|---|---|"
    )
    for n in args.sweep:
        r = _timed_child(n, "default")
        steps = ", ".join(f"{k} {v:.1f}" for k, v in r["steps"].items())
        print(
            f"| {r['vertices']} | {r['points']} | {r['wall']:.1f} | {r['cpu']:.1f} | "
            f"{r['rss_mb']:.0f} | {steps} |",
            flush=True,
        )


def variants(args) -> None:
    from blade_cam.synth.foreign import foreign_case

    print(f"\n## Other nominals (default method, mixed kind, size {args.size})\n")
    print(HEAD.replace("| method |", "| nominal |"))
    base = case_of("mixed", size=args.size, seed=0)
    cases = [
        (
            "fir-tree root + separate platform shell",
            lambda: case_of("mixed", size=args.size, seed=0, root="fir_tree", platform="separate"),
        ),
        ("pymeshlab isotropic remesh (own topology)", lambda: foreign_case(base, "remesh")),
    ]
    for kind in args.default_kinds:
        cases.append(
            (f"default size, {kind} kind", lambda kind=kind: case_of(kind, size="default", seed=0))
        )
    if args.rotor37:
        cases.append(
            (
                "NASA Rotor 37",
                lambda: case_of("mixed", size=args.size, seed=0, rotor37=args.rotor37),
            )
        )
    for name, make in cases:
        c = make()
        r, wall, cpu = run_blade_cam(c, ReconstructionConfig())
        print(
            row(
                f"{name}, {len(c.nominal_vertices)} v",
                score(c, r.vertices),
                r.report["refinement"]["scanner_offset_mm"],
                wall,
                cpu,
            ),
            flush=True,
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="small", choices=("default", "small", "tiny"))
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--amberg", action="store_true", help="also trimesh nricp_amberg (slow)")
    ap.add_argument("--amberg-steps", type=int, default=3)
    ap.add_argument("--amberg-seeds", default="0", help="seeds with the amberg row")
    ap.add_argument("--seed-kinds", default="", help="kinds run on every seed (default: all kinds)")
    ap.add_argument(
        "--previous", default=None, help="git revision of the previous residual field (a peer)"
    )
    ap.add_argument("--default-kinds", default="", help="kinds with a default-size row (variants)")
    ap.add_argument(
        "--sweep", default="", help="scan sizes of the timing rows, e.g. 200000,1000000"
    )
    ap.add_argument("--variants", action="store_true", help="other nominals")
    ap.add_argument("--rotor37", default=None, help="Rotor 37 sections folder (variants)")
    args = ap.parse_args()
    args.seeds = [int(x) for x in args.seeds.split(",") if x]
    args.sweep = [int(x) for x in args.sweep.split(",") if x]
    args.amberg_seeds = [int(x) for x in args.amberg_seeds.split(",") if x]
    args.seed_kinds = [k for k in args.seed_kinds.split(",") if k]
    args.default_kinds = [k for k in args.default_kinds.split(",") if k]
    args.previous_module = previous_module(args.previous) if args.previous else None
    print("# Reconstruction benchmark (paper noise: mean 0.02, std 0.02 mm, 1 % edge outliers)")
    for kind in [k for k in args.kinds.split(",") if k]:
        kind_table(kind, args)
    if args.sweep:
        sweep(args)
    if args.variants:
        variants(args)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\npeak RSS of this process: {rss:.0f} MB")


if __name__ == "__main__":
    main()
