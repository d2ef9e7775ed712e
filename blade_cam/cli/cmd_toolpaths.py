"""``blade-cam toolpaths``: program the nominal toolpaths and save them bound to the mesh."""

from __future__ import annotations

import argparse


def add_tool_arguments(p: argparse.ArgumentParser) -> None:
    """Add the ball-end mill options shared by ``toolpaths`` and ``repair``."""
    from blade_cam.cli._options import integer_in, number_in
    from blade_cam.tolerances import CLI

    g = p.add_argument_group("tool (ball-end mill; defaults: blade_cam.cam.tools.default_tool)")
    lo, hi = CLI.tool_diameter_mm
    g.add_argument(
        "--tool-diameter",
        type=number_in(lo, hi, unit="mm"),
        metavar="MM",
        help=f"ball diameter ({lo:g} to {hi:g} mm, and at most "
        f"{CLI.tool_to_blade_fraction:g} x the blade's chord-wise extent)",
    )
    lo, hi = CLI.length_to_diameter
    g.add_argument(
        "--flute-length",
        type=number_in(0.01, 5000.0, unit="mm"),
        metavar="MM",
        help=f"fluted length ({lo:g} to {hi:g} x the diameter)",
    )
    lo, hi = CLI.shank_to_diameter
    g.add_argument(
        "--shank-diameter",
        type=number_in(0.01, 1000.0, unit="mm"),
        metavar="MM",
        help=f"shank diameter ({lo:g} to {hi:g} x the ball diameter)",
    )
    lo, hi = CLI.length_to_diameter
    g.add_argument(
        "--tool-length",
        type=number_in(0.01, 5000.0, unit="mm"),
        metavar="MM",
        help=f"stick-out tip to holder ({lo:g} to {hi:g} x the diameter)",
    )
    lo, hi = CLI.spindle_rpm
    g.add_argument(
        "--spindle-rpm", type=number_in(lo, hi, unit="rpm"), metavar="RPM", help="spindle speed"
    )
    lo, hi = CLI.feed_mm_per_min
    g.add_argument(
        "--feed", type=number_in(lo, hi, unit="mm/min"), metavar="MM_PER_MIN", help="cutting feed"
    )
    g.add_argument(
        "--plunge-feed",
        type=number_in(lo, hi, unit="mm/min"),
        metavar="MM_PER_MIN",
        help="lead/plunge feed",
    )
    lo, hi = CLI.tool_number
    g.add_argument(
        "--tool-number", type=integer_in(lo, hi), metavar="T", help="tool-changer pocket"
    )


def add_scallop_argument(p: argparse.ArgumentParser, default_mm: float | None = None) -> None:
    """Add ``--scallop`` (finishing scallop height, below the tool radius).

    ``default_mm`` is the default the command applies when it is not given (help text;
    default the strategies' ``TOOLPATH.finishing_scallop_mm``).
    """
    from blade_cam.cli._options import number_in
    from blade_cam.tolerances import CLI, TOOLPATH

    lo, hi = CLI.scallop_mm
    default = TOOLPATH.finishing_scallop_mm if default_mm is None else default_mm
    p.add_argument(
        "--scallop",
        type=number_in(lo, hi, unit="mm"),
        metavar="MM",
        help=f"finishing scallop height ({lo:g} to {hi:g} mm, below the tool radius; "
        f"default {default:g})",
    )


def tool_from_args(args: argparse.Namespace):
    """The :class:`~blade_cam.cam.tools.BallEndMill` described by the tool options.

    Sizes not given scale with the diameter as in the default tool (flutes 2 D, shank D,
    stick-out 10 D).
    """
    from blade_cam.cam.tools import default_tool, tool_for_diameter
    from blade_cam.errors import BladeCamInputError
    from blade_cam.tolerances import CLI

    d = args.tool_diameter if args.tool_diameter is not None else default_tool().diameter_mm

    def ratio(option: str, value, limits) -> None:
        lo, hi = limits
        if value is not None and not lo * d <= value <= hi * d:
            raise BladeCamInputError(
                f"{option}: expected {lo * d:g} to {hi * d:g} mm ({lo:g} to {hi:g} x the ball "
                f"diameter {d:g} mm), got {value:g}"
            )

    ratio("--shank-diameter", args.shank_diameter, CLI.shank_to_diameter)
    ratio("--flute-length", args.flute_length, CLI.length_to_diameter)
    ratio("--tool-length", args.tool_length, CLI.length_to_diameter)
    # The one rule for a tool from its diameter (also the CLDATA importer's CUTTER/d).
    return tool_for_diameter(
        d,
        flute_length_mm=args.flute_length,
        shank_diameter_mm=args.shank_diameter,
        overall_length_mm=args.tool_length,
        spindle_rpm=args.spindle_rpm,
        feed_mm_per_min=args.feed,
        plunge_feed_mm_per_min=args.plunge_feed,
        tool_number=args.tool_number,
    )


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``toolpaths`` subcommand.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction

    Returns
    -------
    argparse.ArgumentParser
    """
    from blade_cam.cam.repair import STRATEGIES

    p = subparsers.add_parser(
        "toolpaths",
        help="program nominal toolpaths on the nominal model and save them (.npz)",
        description="Program finishing / tip / roughing toolpaths on the nominal blade model "
        "and save them bound to its triangles (face + barycentric + local axis), ready to "
        "be transferred onto any deformed model of the same topology.",
    )
    p.add_argument("nominal", metavar="NOMINAL", help="nominal model (PLY, OBJ, STL, STEP)")
    p.add_argument("-o", "--output", required=True, metavar="PATHS.npz", help="output file")
    p.add_argument(
        "--strategy",
        action="append",
        choices=STRATEGIES,
        help="strategy to program, repeatable (default: roughing, finishing and tip)",
    )
    add_scallop_argument(p)
    p.add_argument(
        "--cldata",
        metavar="OUT.cl",
        help="also write the nominal paths as APT CLDATA (roughing layers carry THICK/)",
    )
    add_tool_arguments(p)
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Program and save the nominal toolpaths; print a summary.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    int
        0 on success.
    """
    from blade_cam.cam.program import ClProgram
    from blade_cam.cam.repair import DEFAULT_STRATEGIES, nominal_toolpaths, read_nominal
    from blade_cam.cam.toolpath import evaluate, save_toolpath
    from blade_cam.cli._options import (
        CLDATA_SUFFIXES,
        check_outputs_apart,
        check_scallop,
        check_tool_fits_blade,
    )
    from blade_cam.io.atomic import atomic_outputs, check_output_file, write_text_atomic

    check_output_file(args.output, suffixes=(".npz",), option="-o/--output")
    if args.cldata:
        check_output_file(args.cldata, suffixes=CLDATA_SUFFIXES, option="--cldata")
    check_outputs_apart(
        {"-o/--output": args.output, "--cldata": args.cldata}, {"NOMINAL": args.nominal}
    )
    tool = tool_from_args(args)
    check_scallop(args.scallop, tool)
    V, F = read_nominal(args.nominal)  # outward oriented, as repair reads it
    check_tool_fits_blade(tool, V, nominal=args.nominal)
    strategies = tuple(args.strategy) if args.strategy else DEFAULT_STRATEGIES
    path = nominal_toolpaths(V, F, tool, strategies=strategies, scallop_mm=args.scallop)
    cl_text = None
    if args.cldata:
        from blade_cam.cam.posts.cldata import pass_allowance, write_cldata

        geo = evaluate(path, V, F)
        program = ClProgram(
            geo.tip, geo.axis, path.motion, path.feed_mm_per_min, tool, name=path.name
        )
        cl_text = write_cldata(program, thick_mm=pass_allowance(path.offset_mm, path.pass_id))
    with atomic_outputs(args.output, args.cldata) as (npz_tmp, cl_tmp):
        save_toolpath(path, npz_tmp)
        if cl_tmp is not None:
            write_text_atomic(cl_tmp, cl_text)
    print(
        f"wrote {len(path)} cutter contacts in {path.n_passes} passes ({path.name}) to "
        f"{args.output}"
    )
    if args.cldata:
        print(f"wrote {args.cldata}")
    return 0
