"""Repair a batch of blades from a script: one nominal, many scans, on Dask.

Usage::

    python examples/batch_repair.py NOMINAL SCAN_DIR OUT_DIR [--machine NAME]
        [--workers N | --scheduler tcp://HOST:8786] [--reconstruct-only]

Every scan in SCAN_DIR whose suffix blade_cam reads as points (see
``blade-cam --capabilities``) is one Dask task; each gets ``OUT_DIR/<stem>/`` as
``blade-cam repair`` writes it, and ``OUT_DIR/summary.csv`` / ``summary.json`` hold one row
per blade. A blade that fails is a row with its error; the others go on. Exit code 0 when
every blade succeeded, 1 otherwise. The same as ``blade-cam batch NOMINAL SCAN_DIR/* -o
OUT_DIR``, through the Python API.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from blade_cam.batch import progress_bar, run_batch
from blade_cam.errors import BladeCamError
from blade_cam.io.formats import Kind, read_suffixes


def main(argv: list[str] | None = None) -> int:
    """Run the batch; return 0 when every blade succeeded, 1 otherwise (2 bad usage)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("nominal", type=Path)
    ap.add_argument("scans", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--machine", default="generic-5axis-ac-trt")
    ap.add_argument("--workers", type=int)
    ap.add_argument("--scheduler")
    ap.add_argument("--reconstruct-only", action="store_true")
    args = ap.parse_args(argv)
    suffixes = read_suffixes(Kind.POINTS)
    scans = sorted(p for p in args.scans.iterdir() if p.suffix.lower() in suffixes)
    try:
        result = run_batch(
            args.nominal,
            scans,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            reconstruct_only=args.reconstruct_only,
            repair_options=None if args.reconstruct_only else {"machine": args.machine},
            progress=progress_bar(),
        )
    except BladeCamError as exc:
        print(f"batch_repair: error: {exc}", file=sys.stderr)
        return 2
    for o in result.outcomes:
        print(f"{Path(o.scan).name}: {o.status} {o.error} ({o.seconds:.1f} s on {o.worker})")
    print(f"summary: {result.summary_csv}")
    return 0 if result.ok else 1


if __name__ == "__main__":
    sys.exit(main())
