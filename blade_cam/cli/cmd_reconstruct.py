"""``blade-cam reconstruct``: the deformed blade from its nominal model and a scan."""

from __future__ import annotations

import argparse
import sys

from blade_cam.cli._options import add_seed_argument, integer_in, number_in
from blade_cam.tolerances import CLI, IO


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``reconstruct`` subcommand.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction

    Returns
    -------
    argparse.ArgumentParser
    """
    p = subparsers.add_parser(
        "reconstruct",
        help="build the deformed blade (nominal topology) from the nominal and a scan",
        description="Deform the NOMINAL mesh onto the SCAN of the deposited blade (Su et al. "
        "2020): segmentation, rigid and non-rigid matching, separation, ARAP stitching and "
        "(default) a noise-averaging refinement. The output has exactly the nominal's "
        "triangles (for PLY/OBJ nominals, output vertex i is nominal file vertex i) and is "
        "in the scan frame.",
    )
    p.add_argument("nominal", metavar="NOMINAL", help="nominal blade: STEP/STP, PLY, OBJ or STL")
    p.add_argument("scan", metavar="SCAN", help="scan points: PLY, XYZ/TXT/CSV or NPY (mm)")
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="OUT",
        help="output: a mesh (.ply, .obj, .stl) or, for a STEP nominal, the deformed solid "
        "(.step, .stp: the nominal B-rep mapped through the fit)",
    )
    p.add_argument("--report", metavar="REPORT.json", default=None, help="write the step report")
    p.add_argument(
        "--method",
        choices=("refined", "paper"),
        default="refined",
        help="'refined' (default: section field plus a thin-plate residual field fitted to "
        "every scan point off the deposit, scanner offset estimated) or 'paper' (Su et al. "
        "as published: segmentation, non-rigid ICP, ARAP, separation, stitching)",
    )
    p.add_argument(
        "--span-axis",
        choices=("x", "y", "z"),
        default=None,
        help="span axis of the nominal (checked against the estimated one)",
    )
    lo, hi = CLI.step_tolerance_mm
    p.add_argument(
        "--step-tolerance",
        type=number_in(lo, hi, unit="mm"),
        default=IO.step_tolerance_mm,
        metavar="MM",
        help=f"absolute chordal tolerance of the STEP tessellation ({lo:g} to {hi:g} mm, "
        f"default {IO.step_tolerance_mm})",
    )
    lo, hi = CLI.match_points
    p.add_argument(
        "--match-points",
        type=integer_in(lo, hi),
        default=None,
        metavar="N",
        help=f"segmented scan points used by the non-rigid matching ({lo} to {hi})",
    )
    add_seed_argument(p, help="seed of the random subsamples (integer >= 0, default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Read the inputs, reconstruct, write the mesh (and the report).

    Parameters
    ----------
    args : argparse.Namespace
        ``nominal``, ``scan``, ``output``, ``report``, ``method``, ``span_axis``,
        ``step_tolerance``, ``match_points``, ``seed``, ``quiet``.

    Returns
    -------
    int
        0 on success.
    """
    import dataclasses
    from pathlib import Path

    from blade_cam.cli._options import MESH_SUFFIXES, check_outputs_apart
    from blade_cam.errors import BladeCamInputError
    from blade_cam.io import read_mesh, write_json, write_mesh
    from blade_cam.io.atomic import atomic_outputs, check_output_file
    from blade_cam.io.formats import Kind, write_suffixes
    from blade_cam.io.points_io import read_scan
    from blade_cam.reconstruction import ReconstructionConfig, ReconstructionLabel
    from blade_cam.reconstruction.checked import checked_reconstruct
    from blade_cam.reconstruction.step_export import write_deformed_step

    solid_suffixes = write_suffixes(Kind.SOLID)
    out = check_output_file(
        args.output, suffixes=MESH_SUFFIXES + solid_suffixes, option="-o/--output"
    )
    step_out = out.suffix.lower() in solid_suffixes
    if step_out and Path(args.nominal).suffix.lower() not in solid_suffixes:
        raise BladeCamInputError(
            f"-o/--output: a STEP output ({out.name}) needs a STEP nominal, got {args.nominal}"
        )
    if args.report is not None:
        check_output_file(args.report, suffixes=(".json",), option="--report")
    check_outputs_apart(
        {"-o/--output": args.output, "--report": args.report},
        {"NOMINAL": args.nominal, "SCAN": args.scan},
    )

    def say(text: str) -> None:
        if not args.quiet:
            print(text, file=sys.stderr, flush=True)

    say(f"reading {args.nominal}")
    V, F = read_mesh(args.nominal, step_tolerance_mm=args.step_tolerance)
    say(f"reading {args.scan}")
    scan = read_scan(args.scan)
    P = scan.points
    say(scan.note)
    cfg = ReconstructionConfig(method=args.method, span_axis=args.span_axis, seed=args.seed)
    if args.match_points is not None:
        cfg = dataclasses.replace(cfg, match_points=args.match_points)

    def progress(step: str, fraction: float) -> None:
        say(f"[{100 * fraction:5.1f}%] {step.replace('_', ' ')}")

    rec = checked_reconstruct((V, F), P, cfg, name=args.scan, seed=args.seed, progress=progress)
    doc = None
    if args.report is not None:
        counts = {
            lab.name.lower(): int((rec.labels == int(lab)).sum()) for lab in ReconstructionLabel
        }
        doc = {
            "nominal": str(args.nominal),
            "scan": str(args.scan),
            "output": str(out),
            "nominal_to_scan": rec.nominal_to_scan,
            "labels": counts,
            "mean_confidence": float(rec.confidence.mean()),
            "steps": rec.report,
        }
    with atomic_outputs(out, args.report) as (mesh_tmp, report_tmp):
        if step_out:
            write_deformed_step(
                mesh_tmp,
                args.nominal,
                V,
                rec.vertices,
                rec.faces,
                nominal_to_scan=rec.nominal_to_scan,
            )
        else:
            write_mesh(mesh_tmp, rec.vertices, rec.faces)
        if report_tmp is not None:
            write_json(report_tmp, doc)
    for warning in rec.report.get("trust", {}).get("warnings", []):
        print(f"blade-cam: warning: {warning}", file=sys.stderr, flush=True)
    say(f"wrote {out} ({len(rec.vertices)} vertices, {len(rec.faces)} faces)")
    if args.report is not None:
        say(f"wrote {args.report}")
    return 0
