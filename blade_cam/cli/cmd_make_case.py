"""``blade-cam make-case``: write a synthetic repair case folder with its truth."""

from __future__ import annotations

import argparse

from blade_cam.cli._options import add_seed_argument
from blade_cam.synth.blade_cad import PLATFORM_MODES
from blade_cam.synth.case import PRESETS, ROOTS, SIZES
from blade_cam.synth.deformation_kinds import NAMES
from blade_cam.synth.foreign import ForeignKind


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``make-case`` subcommand.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction

    Returns
    -------
    argparse.ArgumentParser
    """
    p = subparsers.add_parser(
        "make-case",
        help="write a synthetic repair case (nominal CAD, deformed, deposited, scan, truth)",
        description="Build a synthetic blade-repair case and write nominal.step, nominal.ply, "
        "reference.ply, deposited.ply, scan.ply and case.json to OUTDIR.",
    )
    p.add_argument("outdir", metavar="OUTDIR", help="case folder (created if missing)")
    p.add_argument("--preset", choices=PRESETS, default="paper", help="noise/deformation preset")
    add_seed_argument(p, help="random seed (integer >= 0, default 0)")
    p.add_argument("--size", choices=SIZES, default="default", help="mesh and scan size")
    p.add_argument(
        "--rotor37",
        metavar="FOLDER",
        default=None,
        help="use the NASA Rotor 37 sections in FOLDER instead of the parametric blade",
    )
    p.add_argument(
        "--root",
        choices=ROOTS,
        default=None,
        help="add a root under the platform (fir_tree: 3-lobe fir-tree, not scanned)",
    )
    p.add_argument(
        "--platform",
        choices=PLATFORM_MODES,
        default="fused",
        help="platform fused with the airfoil (one shell) or a separate closed shell",
    )
    p.add_argument(
        "--deformation",
        action="append",
        choices=NAMES,
        default=None,
        metavar="KIND",
        help="add a service-deformation kind to the untwist/bending (repeatable): "
        f"{', '.join(NAMES)} (mixed = dent + curl + mode2; fem = linear-elastic solve of the "
        "CAD solid; paper_fem = the FEM deformation alone)",
    )
    p.add_argument(
        "--nominal-mesh",
        choices=[k.value for k in ForeignKind],
        default=None,
        metavar="KIND",
        help="write a nominal.ply not made by blade_cam's mesher, with truth to match: "
        + ", ".join(k.value for k in ForeignKind)
        + " (see blade_cam.synth.foreign)",
    )
    p.add_argument(
        "--nominal-size",
        type=float,
        default=None,
        metavar="MM",
        help="element size of --nominal-mesh gmsh/remesh/capless (default span / 60)",
    )
    p.add_argument(
        "--scale",
        type=float,
        default=1.0,
        metavar="FACTOR",
        help="scale the whole blade and case (0.1-10; 60 mm span at 1)",
    )
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Build and write the case; print a short summary.

    Parameters
    ----------
    args : argparse.Namespace
        ``outdir``, ``preset``, ``seed``, ``size``, ``rotor37``, ``root``, ``platform``,
        ``deformation``, ``nominal_mesh``, ``nominal_size``, ``scale``.

    Returns
    -------
    int
        0 on success.
    """
    import numpy as np

    from blade_cam.geometry.rigid import apply_transform
    from blade_cam.io.atomic import check_output_folder
    from blade_cam.synth.case import make_case, write_case

    check_output_folder(args.outdir, option="OUTDIR")
    _check_foreign_options(args)
    case = make_case(
        args.preset,
        seed=args.seed,
        size=args.size,
        rotor37=args.rotor37,
        root=getattr(args, "root", None),
        platform=getattr(args, "platform", "fused"),
        deformation=getattr(args, "deformation", None),
    )
    case = _foreign(case, args)
    out = write_case(case, args.outdir)
    ref = apply_transform(case.scan_to_blade, case.reference_vertices)
    dist = np.linalg.norm(ref - case.nominal_vertices, axis=1)
    print(f"wrote case to {out}")
    print(
        f"  nominal: {len(case.nominal_vertices)} vertices, {len(case.nominal_faces)} faces; "
        f"scan: {len(case.scan_points)} points"
    )
    print(
        f"  nominal vs deformed: max {dist.max():.3f} mm, mean {dist.mean():.3f} mm; "
        f"damaged vertices: {int(case.damaged.sum())}; "
        f"deposit excess max {case.deposit_excess_mm.max():.2f} mm"
    )
    return 0


def _check_foreign_options(args: argparse.Namespace) -> None:
    from blade_cam.errors import BladeCamInputError

    scale = getattr(args, "scale", 1.0)
    if not 0.1 <= scale <= 10.0:
        raise BladeCamInputError(f"--scale: expected a factor in [0.1, 10], got {scale}")
    size = getattr(args, "nominal_size", None)
    if size is not None and not size > 0:
        raise BladeCamInputError(f"--nominal-size: expected a positive size in mm, got {size}")
    if getattr(args, "rotor37", None) and getattr(args, "nominal_mesh", None) == "capless":
        raise BladeCamInputError(
            "--nominal-mesh capless: built from the parametric blade's sections; not with --rotor37"
        )


def _foreign(case, args: argparse.Namespace):
    """Scale the case and bind it to a foreign nominal, as the options ask."""
    from blade_cam.synth.foreign import foreign_case, scale_case

    scale = getattr(args, "scale", 1.0)
    if scale != 1.0:
        case = scale_case(case, scale)
    kind = getattr(args, "nominal_mesh", None)
    if kind is not None:
        case = foreign_case(case, kind, size_mm=getattr(args, "nominal_size", None))
    return case
