"""Benchmark of the deformed-blade reconstruction (Su et al. Table 1 and beyond).

One synthetic repair case, every method on the same scan, one run each:

* nominal best fit: coarse alignment only (rigid);
* rigid ICP: coarse alignment + root-seeded trimmed rigid ICP;
* ``trimesh.registration.nricp_amberg`` (template = nominal after rigid ICP, target = scan);
* blade_cam, ARAP off (plain non-rigid ICP matching, Laplacian stitching only);
* blade_cam paper mode (Su et al. as published);
* blade_cam refined mode (default), also on a zero-mean-noise scan.

Accuracy against the case's reference (deformed, undamaged) blade in the scan frame with
:func:`blade_cam.inspection.deviation_report`; then the time of the default pipeline versus
the scan size. Prints markdown tables.

Then, blade_cam refined on other nominals of the same blade (the STEP tessellated by
CadQuery: an irregular CAD triangulation with its own topology; a fir-tree root and a
separate platform shell), more seeds, and optionally NASA Rotor 37.

Usage: ``python benchmarks/bench_reconstruction.py [--size default|small|tiny]
[--sweep 50000,200000,1000000] [--no-amberg] [--seeds 1,2,3] [--rotor37 DIR]
[--no-variants]``
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import face_normals
from blade_cam.geometry.rigid import apply_transform, invert_transform
from blade_cam.inspection.deviation import deviation_report
from blade_cam.reconstruction import ReconstructionConfig, reconstruct
from blade_cam.registration.coarse import coarse_align
from blade_cam.registration.nonrigid_icp import subsample_points
from blade_cam.registration.rigid_icp import rigid_icp
from blade_cam.synth.case import make_case
from blade_cam.synth.scanner import ScanParams, simulate_scan


def rescan(case, *, n_points: int, noise: str, seed: int = 1) -> np.ndarray:
    """A new scan of the case's deposited blade (platform underside not visible)."""
    V, F = case.nominal_vertices, case.nominal_faces
    fn = face_normals(V, F)
    bottom = (V[F][:, :, 2].max(axis=1) <= V[:, 2].min() + 1e-6) & (fn[:, 2] < -0.9)
    outliers = 0.01 if noise == "paper" else 0.0
    res = simulate_scan(
        case.deposited_vertices,
        F,
        visible=~bottom,
        labels=case.labels,
        params=ScanParams(n_points=n_points, noise=noise, outlier_fraction=outliers),
        rng=np.random.default_rng(seed),
    )
    return res.points


def score(case, V_scan_frame: np.ndarray) -> dict:
    rep = deviation_report(
        V_scan_frame,
        case.reference_vertices,
        case.nominal_faces,
        labels=case.labels,
        damaged=case.damaged,
    ).to_dict()
    sd, ve = rep["surface_deviation"], rep["vertex_error"]
    return {
        "surf_max": sd["all"]["max_mm"],
        "surf_mean": sd["all"]["mean_mm"],
        "dmg_max": sd["damaged"]["max_mm"],
        "dmg_mean": sd["damaged"]["mean_mm"],
        "vert_max": ve["all"]["max_mm"],
        "vert_mean": ve["all"]["mean_mm"],
    }


def run_rigid(case, P):
    V, F = case.nominal_vertices, case.nominal_faces
    q = MeshQuery(V, F)
    t = time.perf_counter()
    ca = coarse_align(P, V, F, query=q)
    t_coarse = time.perf_counter() - t
    coarse = apply_transform(invert_transform(ca.transform), V)
    root = float(V[:, 2].min()) + 0.2 * float(np.ptp(V[:, 2]))
    ri = rigid_icp(P, q, init=ca.transform, root_mask=lambda X: X[:, 2] <= root)
    t_icp = time.perf_counter() - t
    return (coarse, t_coarse), (apply_transform(invert_transform(ri.transform), V), t_icp), ri


def run_amberg(case, P, rigid_T, *, steps):
    import trimesh
    from trimesh.registration import nricp_amberg

    V, F = case.nominal_vertices, case.nominal_faces
    t = time.perf_counter()
    target = apply_transform(rigid_T, P)
    target = target[subsample_points(target, 30000, seed=0)]
    mesh = trimesh.Trimesh(V, F, process=False)
    out = nricp_amberg(mesh, target, steps=steps, distance_threshold=0.05, use_faces=False)
    return apply_transform(invert_transform(rigid_T), np.asarray(out)), time.perf_counter() - t


def run_blade_cam(case, P, cfg):
    t = time.perf_counter()
    rec = reconstruct((case.nominal_vertices, case.nominal_faces), P, cfg)
    return rec.vertices, time.perf_counter() - t, rec


def score_surface(case, V: np.ndarray, F: np.ndarray) -> dict:
    """Surface deviation of a model with its own topology (both directions) to the truth."""
    to_truth = MeshQuery(case.reference_vertices, case.nominal_faces).closest(V).distance
    to_model = MeshQuery(V, F).closest(case.reference_vertices).distance
    return {
        "surf_max": float(to_truth.max()),
        "surf_mean": float(to_truth.mean()),
        "back_max": float(to_model.max()),
        "back_mean": float(to_model.mean()),
    }


def variants(args) -> None:
    """blade_cam refined on other nominals and seeds: one row each."""
    import tempfile
    from pathlib import Path

    from blade_cam.io import read_mesh
    from blade_cam.synth.case import write_case

    print("\n## Other nominals and seeds (blade_cam refined, default config, paper noise)\n")
    print(
        "| nominal | vertices | scan points | surface max (mm) | surface mean (mm) "
        "| truth->model max (mm) | vertex max (mm) | seconds |\n|---|---|---|---|---|---|---|---|"
    )

    def row(name, case, V, F, sec, vertex_max):
        s = score_surface(case, V, F)
        vm = f"{vertex_max:.3f}" if vertex_max is not None else "n/a (own topology)"
        print(
            f"| {name} | {len(V)} | {len(case.scan_points)} | {s['surf_max']:.3f} | "
            f"{s['surf_mean']:.4f} | {s['back_max']:.3f} | {vm} | {sec:.1f} |",
            flush=True,
        )

    case = make_case("paper", seed=args.seed, size=args.size)
    with tempfile.TemporaryDirectory() as tmp:
        write_case(case, Path(tmp) / "case")
        V, F = read_mesh(Path(tmp) / "case" / "nominal.step")
    t = time.perf_counter()
    rec = reconstruct((V, F), case.scan_points)
    row(
        "STEP, CadQuery tessellation (irregular)",
        case,
        rec.vertices,
        F,
        time.perf_counter() - t,
        None,
    )
    for label, kw in (
        ("fir-tree root + separate platform shell", dict(root="fir_tree", platform="separate")),
        *((f"structured, seed {sd}", dict(seed=sd)) for sd in args.seeds),
        *((("NASA Rotor 37", dict(rotor37=args.rotor37)),) if args.rotor37 else ()),
    ):
        kw = {"seed": args.seed, "size": args.size, **kw}
        c = make_case("paper", **kw)
        V, t, _ = run_blade_cam(c, c.scan_points, ReconstructionConfig())
        vm = score(c, V)["vert_max"]
        row(label, c, V, c.nominal_faces, t, vm)


def table(rows: list[tuple[str, dict, float]]) -> str:
    head = (
        "| method | surface max (mm) | surface mean (mm) | damaged max (mm) | damaged mean (mm) "
        "| vertex max (mm) | vertex mean (mm) | seconds |\n|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    for name, s, sec in rows:
        lines.append(
            f"| {name} | {s['surf_max']:.3f} | {s['surf_mean']:.4f} | {s['dmg_max']:.3f} | "
            f"{s['dmg_mean']:.4f} | {s['vert_max']:.3f} | {s['vert_mean']:.4f} | {sec:.1f} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="default", choices=("default", "small", "tiny"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sweep", default="50000,200000,1000000")
    ap.add_argument("--no-amberg", action="store_true")
    ap.add_argument("--amberg-steps", type=int, default=4)
    ap.add_argument("--arap-model", action="store_true", help="also the ARAP-vertex refinement")
    ap.add_argument(
        "--seeds", default="1,2,3", help="more seeds of the structured case (variants table)"
    )
    ap.add_argument("--rotor37", default=None, help="Rotor 37 sections folder (variants table)")
    ap.add_argument("--no-variants", action="store_true", help="skip the variants table")
    args = ap.parse_args()
    args.seeds = [int(x) for x in args.seeds.split(",") if x]

    case = make_case("paper", seed=args.seed, size=args.size)
    P = case.scan_points
    print(
        f"case: paper preset, size {args.size}, {len(case.nominal_vertices)} nominal "
        f"vertices, {len(P)} scan points, {int(case.damaged.sum())} damaged vertices\n"
    )
    rows = []
    (coarse, t_c), (rigid, t_r), ri = run_rigid(case, P)
    rows.append(("nominal best fit (coarse, rigid)", score(case, coarse), t_c))
    rows.append(("rigid ICP (root-seeded)", score(case, rigid), t_r))
    if not args.no_amberg:
        steps = [[ws, 0.0, 0.5, 5] for ws in np.geomspace(0.02, 0.002, args.amberg_steps)]
        V_am, t_am = run_amberg(case, P, ri.transform, steps=steps)
        rows.append((f"trimesh nricp_amberg ({args.amberg_steps} steps)", score(case, V_am), t_am))
    off = ReconstructionConfig(method="paper", arap_matching=False, stitch_iterations=0)
    V, t, _ = run_blade_cam(case, P, off)
    rows.append(("blade_cam, ARAP off", score(case, V), t))
    V, t, rec_p = run_blade_cam(case, P, ReconstructionConfig(method="paper"))
    rows.append(("blade_cam paper (Eq. 8-10)", score(case, V), t))
    V, t, rec_r = run_blade_cam(case, P, ReconstructionConfig())
    rows.append(("blade_cam refined (default)", score(case, V), t))
    if args.arap_model:
        arap = ReconstructionConfig(refine_model="arap")
        V, t, _ = run_blade_cam(case, P, arap)
        rows.append(("blade_cam refined, ARAP-vertex model", score(case, V), t))
    Pz = rescan(case, n_points=len(P), noise="zero_mean")
    V, t, rec_z = run_blade_cam(case, Pz, ReconstructionConfig())
    rows.append(("blade_cam refined, zero-mean noise scan", score(case, V), t))
    print("## Accuracy (same case, paper noise: mean 0.02, std 0.02 mm, 1 % edge outliers)\n")
    print(table(rows))
    print(
        f"\nrefined: estimated scanner offset {rec_r.report['refinement']['scanner_offset_mm']:.4f}"
        f" mm (zero-mean scan: {rec_z.report['refinement']['scanner_offset_mm']:.4f} mm)"
    )
    steps = ", ".join(
        f"{k} {v['seconds']:.1f}s" for k, v in rec_r.report.items() if isinstance(v, dict)
    )
    print(f"refined steps: {steps}")

    sizes = [int(x) for x in args.sweep.split(",") if x]
    if sizes:
        print("\n## Time versus scan size (refined, default config)\n")
        print("| scan points | seconds | surface max (mm) | surface mean (mm) | peak RSS (MB) |")
        print("|---|---|---|---|---|")
        import resource

        for n in sizes:
            Pn = rescan(case, n_points=n, noise="paper", seed=2)
            V, t, _ = run_blade_cam(case, Pn, dataclasses.replace(ReconstructionConfig()))
            s = score(case, V)
            rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            print(f"| {n} | {t:.1f} | {s['surf_max']:.3f} | {s['surf_mean']:.4f} | {rss:.0f} |")
    if not args.no_variants:
        variants(args)


if __name__ == "__main__":
    main()
