"""Robustness of the default reconstruction to scan quality, coverage, pose and deformation.

One synthetic case per row (``blade_cam.synth.make_case``, the scanner options of
:class:`blade_cam.synth.scanner.ScanParams`), reconstructed with the default configuration:

* noise: zero-mean Gaussian along the normal, std 0.01-0.05 mm, three seeds each;
* outliers: 1-10 % of the points thrown 0.5-3 mm off the LE/TE;
* scan size: 5k-1M points;
* holes (unscanned round patches), one flank missing, root/platform missing;
* pose: other seeds (each case is placed at a random rotation of up to 180 degrees about a
  random axis and up to 60 mm away);
* deformation beyond the generator's family: the issue-9 ``mixed`` kinds and the FEM field.

Accuracy against the case's reference (deformed, undamaged) blade with
:func:`blade_cam.inspection.deviation_report`: surface deviation (model -> truth) max/mean and
damaged-region max, truth -> model max, vertex error max. Wall and process CPU seconds of
``reconstruct`` (the machine may be shared: both are printed), and what the report says (its
warnings) or the error raised. Prints one markdown table.

Usage: ``python benchmarks/bench_robustness.py [--size small|default|tiny] [--quick]
[--only noise,outliers,points,coverage,pose,deformation]``
"""

from __future__ import annotations

import argparse
import time

from blade_cam.errors import BladeCamInputError, RegistrationError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.inspection.deviation import deviation_report
from blade_cam.reconstruction import reconstruct
from blade_cam.synth.case import make_case


def rows(quick: bool) -> list[tuple[str, str, dict]]:
    """(group, label, make_case keywords) of every row."""
    seeds = (0,) if quick else (0, 1, 2)
    out = []
    for std in (0.01, 0.02, 0.03, 0.05):
        for sd in seeds:
            scan = {"noise": "zero_mean", "noise_std_mm": std, "outlier_fraction": 0.0}
            out.append(("noise", f"std {std:.2f} mm, seed {sd}", {"seed": sd, "scan": scan}))
    for frac in (0.01, 0.03, 0.05, 0.10):
        out.append(("outliers", f"{frac:.0%} outliers", {"scan": {"outlier_fraction": frac}}))
    for n in (5_000, 20_000, 200_000) if quick else (5_000, 20_000, 60_000, 200_000, 1_000_000):
        out.append(("points", f"{n} points", {"scan": {"n_points": n}}))
    cov = (
        ("5 holes of 3 mm", {"holes": 5, "hole_radius_mm": 3.0}),
        ("12 holes of 4 mm", {"holes": 12, "hole_radius_mm": 4.0}),
        ("pressure flank missing", {"missing_regions": ("PF",)}),
        ("suction flank missing", {"missing_regions": ("SF",)}),
        ("root/platform missing", {"missing_regions": ("platform",)}),
    )
    out += [("coverage", label, {"scan": scan}) for label, scan in cov]
    for sd in (10, 11) if quick else (10, 11, 12, 13):
        out.append(("pose", f"seed {sd}", {"seed": sd}))
    for name in ("mixed", "paper_fem"):
        out.append(("deformation", name, {"deformation": name}))
    return out


def evaluate(case, rec) -> dict:
    rep = deviation_report(
        rec.vertices,
        case.reference_vertices,
        case.nominal_faces,
        labels=case.labels,
        damaged=case.damaged,
    ).to_dict()
    back = MeshQuery(rec.vertices, case.nominal_faces).closest(case.reference_vertices)
    return {
        "surf_max": rep["surface_deviation"]["all"]["max_mm"],
        "surf_mean": rep["surface_deviation"]["all"]["mean_mm"],
        "dmg_max": rep["surface_deviation"]["damaged"]["max_mm"],
        "back_max": float(back.distance.max()),
        "vert_max": rep["vertex_error"]["all"]["max_mm"],
    }


def warnings_of(report: dict) -> str:
    found = list(report.get("trust", {}).get("warnings", []))
    for key, step in report.items():
        if isinstance(step, dict) and step.get("warnings") and key != "trust":
            found += [str(w) for w in step["warnings"]]
    text = "; ".join(found) if found else "none"
    return text if len(text) <= 140 else text[:137] + "..."


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="small", choices=("default", "small", "tiny"))
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--quick", action="store_true", help="one seed per noise level, fewer rows")
    ap.add_argument("--only", default=None, help="comma-separated groups")
    args = ap.parse_args()
    groups = None if args.only is None else set(args.only.split(","))
    print(
        f"## Robustness of `reconstruct` (default config), size {args.size}, preset {args.preset}\n"
    )
    print(
        "| group | case | scan points | surface max (mm) | surface mean (mm) | damaged max (mm) "
        "| truth->model max (mm) | vertex max (mm) | wall s | CPU s | report says |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|"
    )
    for group, label, kw in rows(args.quick):
        if groups is not None and group not in groups:
            continue
        case = make_case(args.preset, size=args.size, **{"seed": 0, **kw})
        t, c = time.perf_counter(), time.process_time()
        try:
            rec = reconstruct((case.nominal_vertices, case.nominal_faces), case.scan_points)
        except (RegistrationError, BladeCamInputError) as exc:
            wall, cpu = time.perf_counter() - t, time.process_time() - c
            print(
                f"| {group} | {label} | {len(case.scan_points)} | – | – | – | – | – | "
                f"{wall:.1f} | {cpu:.1f} | refused: {type(exc).__name__}: {exc} |",
                flush=True,
            )
            continue
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        s = evaluate(case, rec)
        print(
            f"| {group} | {label} | {len(case.scan_points)} | {s['surf_max']:.3f} | "
            f"{s['surf_mean']:.4f} | {s['dmg_max']:.3f} | {s['back_max']:.3f} | "
            f"{s['vert_max']:.3f} | {wall:.1f} | {cpu:.1f} | {warnings_of(rec.report)} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
