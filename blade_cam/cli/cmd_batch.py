"""``blade-cam batch``: many blades against one nominal, one Dask task per blade."""

from __future__ import annotations

import argparse
import sys


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``batch`` subcommand."""
    from blade_cam.io.formats import suffix_help

    p = subparsers.add_parser(
        "batch",
        help="repair (or reconstruct) many scanned blades against one nominal on Dask",
        description="Run 'repair' (or, with --reconstruct-only, 'reconstruct') for every "
        "SCAN against NOMINAL, one Dask task per blade; the nominal's segmentation and "
        "toolpaths are prepared once and shared. Each blade is written to OUTDIR/<scan stem>/; "
        "OUTDIR/summary.json and summary.csv hold one row per blade (status, error, key "
        "figures, seconds, worker). A failing blade never stops the others. Exit status: "
        "0 all ok, 1 any blade failed, 2 usage errors. With --scheduler the files must be "
        "visible to the cluster's workers at the same paths.",
    )
    p.add_argument("nominal", metavar="NOMINAL", help=f"nominal model ({suffix_help('mesh')})")
    p.add_argument(
        "scans", metavar="SCAN", nargs="+", help=f"scans, one per blade ({suffix_help('points')})"
    )
    p.add_argument("-o", "--outdir", required=True, metavar="OUTDIR", help="output folder")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="existing Dask scheduler, e.g. tcp://HOST:8786 (default: a local cluster)",
    )
    p.add_argument(
        "--workers", type=int, metavar="N", help="local worker processes (default: CPU count)"
    )
    p.add_argument(
        "--reconstruct-only",
        action="store_true",
        help="only reconstruct each blade (deformed.ply and report.json)",
    )
    p.add_argument(
        "--machine",
        default="generic-5axis-ac-trt",
        metavar="NAME|FILE.json",
        help="machine of the repair (default generic-5axis-ac-trt)",
    )
    p.add_argument(
        "--no-gouge-check", action="store_true", help="skip the gouge check of each program"
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the batch; 0 when every blade succeeded, 1 when any failed."""
    from blade_cam.batch import progress_bar, run_batch
    from blade_cam.errors import BladeCamInputError
    from blade_cam.io.atomic import check_output_folder

    check_output_folder(args.outdir, option="-o/--outdir")
    if args.workers is not None and args.workers < 1:
        raise BladeCamInputError(f"--workers: expected a positive integer, got {args.workers}")
    options = {} if args.reconstruct_only else {"machine": args.machine}
    if args.no_gouge_check and not args.reconstruct_only:
        options["gouge_check"] = False
    if not args.reconstruct_only:
        from blade_cam.cam.machines import get_machine

        get_machine(args.machine)  # a bad machine is a usage error, before any work
    result = run_batch(
        args.nominal,
        args.scans,
        args.outdir,
        scheduler=args.scheduler,
        workers=args.workers,
        reconstruct_only=args.reconstruct_only,
        repair_options=options,
        progress=None if args.quiet else progress_bar(),
    )
    n_ok = sum(o.status == "ok" for o in result.outcomes)
    print(
        f"{n_ok}/{len(result.outcomes)} blades ok in {result.seconds:.1f} s on "
        f"{result.n_workers} workers; summary: {result.summary_csv}",
        file=sys.stderr,
    )
    for o in result.outcomes:
        if o.status != "ok":
            print(f"blade-cam: failed: {o.scan}: {o.error}", file=sys.stderr)
    return 0 if result.ok else 1
