"""Repair a batch of blades from a script: one nominal, many scans.

Usage::

    python examples/batch_repair.py NOMINAL.ply SCAN_DIR OUT_DIR [--machine NAME]

Every ``*.ply``/``*.xyz``/``*.npy`` scan in SCAN_DIR gets its own folder in OUT_DIR with the
deformed model, ``repair.cl``, ``repair.ngc`` and the simulation report. A blade that fails
(bad scan, gouge, machine limits) is reported and the batch goes on; the exit code is the
number of failures (0 when all succeed).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from blade_cam.cam.repair import run_repair
from blade_cam.errors import BladeCamError

SCAN_SUFFIXES = (".ply", ".xyz", ".txt", ".csv", ".npy")


def main(argv: list[str] | None = None) -> int:
    """Repair every scan of the folder; return the number of failures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("nominal", type=Path)
    ap.add_argument("scans", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--machine", default="generic-5axis-ac-trt")
    args = ap.parse_args(argv)
    scans = sorted(p for p in args.scans.iterdir() if p.suffix.lower() in SCAN_SUFFIXES)
    failures = 0
    for scan in scans:
        try:
            result = run_repair(args.nominal, scan, args.out / scan.stem, machine=args.machine)
        except BladeCamError as exc:
            failures += 1
            print(f"{scan.name}: FAILED: {exc}", file=sys.stderr)
            continue
        print(f"{scan.name}: ok -> {result.files['gcode']}")
    return failures


if __name__ == "__main__":
    sys.exit(main())
