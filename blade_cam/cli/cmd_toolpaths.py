"""``blade-cam toolpaths``: program the nominal toolpaths and save them bound to the mesh."""

from __future__ import annotations

import argparse


def add_tool_arguments(p: argparse.ArgumentParser) -> None:
    """Add the ball-end mill options shared by ``toolpaths`` and ``repair``."""
    g = p.add_argument_group("tool (ball-end mill; defaults: blade_cam.cam.tools.default_tool)")
    g.add_argument("--tool-diameter", type=float, metavar="MM", help="ball diameter")
    g.add_argument("--flute-length", type=float, metavar="MM", help="fluted length")
    g.add_argument("--shank-diameter", type=float, metavar="MM", help="shank diameter")
    g.add_argument("--tool-length", type=float, metavar="MM", help="stick-out tip to holder")
    g.add_argument("--spindle-rpm", type=float, metavar="RPM", help="spindle speed")
    g.add_argument("--feed", type=float, metavar="MM_PER_MIN", help="cutting feed")
    g.add_argument("--plunge-feed", type=float, metavar="MM_PER_MIN", help="lead/plunge feed")
    g.add_argument("--tool-number", type=int, metavar="T", help="tool-changer pocket")


def tool_from_args(args: argparse.Namespace):
    """The :class:`~blade_cam.cam.tools.BallEndMill` described by the tool options.

    Sizes not given scale with the diameter as in the default tool (flutes 2 D, shank D,
    stick-out 10 D).
    """
    from blade_cam.cam.tools import BallEndMill, default_tool

    base = default_tool()
    d = args.tool_diameter if args.tool_diameter is not None else base.diameter_mm
    scale = d / base.diameter_mm

    def pick(value, default):
        return default if value is None else value

    return BallEndMill(
        diameter_mm=d,
        flute_length_mm=pick(args.flute_length, base.flute_length_mm * scale),
        shank_diameter_mm=pick(args.shank_diameter, base.shank_diameter_mm * scale),
        overall_length_mm=pick(args.tool_length, base.overall_length_mm * scale),
        spindle_rpm=pick(args.spindle_rpm, base.spindle_rpm),
        feed_mm_per_min=pick(args.feed, base.feed_mm_per_min),
        plunge_feed_mm_per_min=pick(args.plunge_feed, base.plunge_feed_mm_per_min),
        tool_number=pick(args.tool_number, base.tool_number),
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
    p.add_argument("--scallop", type=float, metavar="MM", help="finishing scallop height")
    p.add_argument("--cldata", metavar="OUT.cl", help="also write the nominal paths as APT CLDATA")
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
    from blade_cam.cam.repair import DEFAULT_STRATEGIES, nominal_toolpaths
    from blade_cam.cam.toolpath import evaluate, save_toolpath
    from blade_cam.io import read_mesh

    V, F = read_mesh(args.nominal)
    tool = tool_from_args(args)
    strategies = tuple(args.strategy) if args.strategy else DEFAULT_STRATEGIES
    path = nominal_toolpaths(V, F, tool, strategies=strategies, scallop_mm=args.scallop)
    out = save_toolpath(path, args.output)
    print(f"wrote {len(path)} cutter contacts in {path.n_passes} passes ({path.name}) to {out}")
    if args.cldata:
        from blade_cam.cam.posts.cldata import write_cldata_file

        geo = evaluate(path, V, F)
        program = ClProgram(
            geo.tip, geo.axis, path.motion, path.feed_mm_per_min, tool, name=path.name
        )
        print(f"wrote {write_cldata_file(args.cldata, program)}")
    return 0
