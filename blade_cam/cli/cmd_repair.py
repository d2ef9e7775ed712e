"""``blade-cam repair``: nominal model + scan of the welded blade in, verified G-code out."""

from __future__ import annotations

import argparse
import sys

from blade_cam.cli.cmd_toolpaths import add_scallop_argument, add_tool_arguments, tool_from_args


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``repair`` subcommand.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction

    Returns
    -------
    argparse.ArgumentParser
    """
    from blade_cam.cam.machines import DIALECTS, builtin_machine_names
    from blade_cam.cam.repair import STRATEGIES
    from blade_cam.cli._options import number_in
    from blade_cam.tolerances import CLI, TOOLPATH

    p = subparsers.add_parser(
        "repair",
        help="one shot: reconstruct, transfer, clip, check, simulate and post G-code",
        description="Reconstruct the deformed blade from NOMINAL and SCAN, transfer the "
        "nominal toolpaths onto it, clip them to the weld deposit, check for gouges, "
        "simulate the cut and post the program. Writes deformed.ply (the target), "
        "deposited.ply (the part as welded: the deposit fitted to the scan, same faces as "
        "deformed.ply, scan frame), repair.cl, repair.ngc, simulation.json and "
        "simulation.png to OUTDIR. On a 3-axis machine "
        "the part needs two set-ups (turned 180 deg about its span axis): each is checked "
        "and posted on its own as repair_setup1.ngc/.cl and repair_setup2.ngc/.cl "
        "(repair.cl then holds both in the scan frame). On a 4-axis machine (XYZA) each "
        "tool axis is put in the plane normal to the A axis and tilted within it where the "
        "tool body would touch the part; points no tilt clears are left uncut and counted "
        "in simulation.json under four_axis.",
    )
    p.add_argument("nominal", metavar="NOMINAL", help="nominal model (PLY, OBJ, STL, STEP)")
    p.add_argument("scan", metavar="SCAN", help="scan points of the welded blade")
    p.add_argument("-o", "--outdir", required=True, metavar="OUTDIR", help="output folder")
    p.add_argument(
        "--machine",
        default="generic-5axis-ac-trt",
        metavar="NAME|FILE.json",
        help="built-in machine ("
        + ", ".join(builtin_machine_names())
        + ") or a machine JSON file (default generic-5axis-ac-trt); *-tcp machines get "
        "tool-centre-point programs",
    )
    p.add_argument(
        "--dialect",
        choices=DIALECTS,
        help="G-code dialect (siemens: TRAORI, heidenhain: Klartext FUNCTION TCPM; both "
        "need a -tcp machine)",
    )
    p.add_argument(
        "--strategy",
        action="append",
        choices=STRATEGIES,
        help="nominal strategy, repeatable (default: roughing, finishing and tip)",
    )
    add_scallop_argument(p, TOOLPATH.repair_scallop_mm)
    lo, hi = CLI.finish_allowance_mm
    p.add_argument(
        "--finish-allowance",
        type=number_in(lo, hi, unit="mm"),
        default=TOOLPATH.finish_allowance_mm,
        metavar="MM",
        help="stock the finishing and tip passes leave on the deformed model "
        f"({lo:g} to {hi:g} mm, below the deposit's height and the roughing layers' "
        f"{TOOLPATH.roughing_allowance_mm:g} mm; default "
        f"{TOOLPATH.finish_allowance_mm:g}): trades the model's inward error against material "
        "left; CLDATA THICK and simulation.json say it",
    )
    p.add_argument(
        "--toolpaths",
        metavar="FILE",
        help="nominal toolpaths to use instead of programming them (.npz from 'blade-cam "
        "toolpaths', APT CLDATA, or 3-axis G-code, in the nominal frame)",
    )
    p.add_argument("--method", choices=("refined", "paper"), help="reconstruction method")
    p.add_argument(
        "--deformed",
        metavar="DEFORMED",
        help="use this deformed model (scan frame, nominal topology, e.g. deformed.ply of "
        "'blade-cam reconstruct') instead of reconstructing it",
    )
    p.add_argument("--no-gouge-check", action="store_true", help="skip the gouge check")
    p.add_argument("--no-rs274", action="store_true", help="skip the LinuxCNC rs274 check")
    p.add_argument("--coolant", action="store_true", help="flood coolant on (M8)")
    add_tool_arguments(p)
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the repair flow and print where the outputs are.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    int
        0 on success.
    """
    from blade_cam.cam.repair import DEFAULT_STRATEGIES, run_repair
    from blade_cam.cli._options import check_scallop, check_tool_fits_blade
    from blade_cam.io.atomic import check_output_folder

    check_output_folder(args.outdir, option="-o/--outdir")
    tool = tool_from_args(args)
    check_scallop(args.scallop, tool)
    from blade_cam.cli._options import MESH_SUFFIXES

    cheap = str(args.nominal).lower().endswith(MESH_SUFFIXES)  # STEP: only if a size is given
    if args.tool_diameter is not None or cheap:  # the blade's size decides the largest ball
        from blade_cam.io import read_mesh

        V_nom, _ = read_mesh(args.nominal)
        check_tool_fits_blade(tool, V_nom, nominal=args.nominal)
    config = None
    if args.method:
        from blade_cam.reconstruction.config import ReconstructionConfig

        config = ReconstructionConfig(method=args.method)

    def progress(step: str, fraction: float) -> None:
        print(f"  [{fraction * 100:3.0f}%] {step}", flush=True)

    result = run_repair(
        args.nominal,
        args.scan,
        args.outdir,
        machine=args.machine,
        dialect=args.dialect,
        tool=None if args.toolpaths and not _tool_options_given(args) else tool,
        strategies=tuple(args.strategy) if args.strategy else DEFAULT_STRATEGIES,
        scallop_mm=args.scallop,
        finish_allowance_mm=args.finish_allowance,
        toolpaths=args.toolpaths,
        reconstruction_config=config,
        deformed=args.deformed,
        gouge_check=not args.no_gouge_check,
        verify_rs274=not args.no_rs274,
        coolant=args.coolant,
        progress=progress,
    )
    rep = result.report
    sim = rep["simulation"]
    trust = (rep.get("reconstruction") or {}).get("report", {}).get("trust", {})
    for warning in trust.get("warnings", []):  # an honest fit that is not fully trusted
        print(f"blade-cam: warning: {warning}", file=sys.stderr, flush=True)
    print(
        f"repair program: {rep['program']['n_moves']} moves over {rep['deposit']['n_vertices']} "
        f"deposit vertices (max deposit {rep['deposit']['max_excess_mm']:.2f} mm)"
    )
    scallop = "n/a" if sim["scallop_mm"] is None else f"{sim['scallop_mm']:.3f} mm"
    print(
        f"simulation: material left max {sim['max_remaining_mm']:.3f} mm, scallop "
        f"{scallop}, gouge {sim['gouge_mm']:.4f} mm"
    )
    corr = rep.get("correction")
    if corr is not None:
        print(
            f"corrections: {corr['n_lifted']} balls lifted (max {corr['max_lift_mm']:.4f} mm), "
            f"{corr['n_tilted']} axes tilted (max {corr['max_tilt_deg']:.0f} deg), "
            f"{corr['n_links_rerouted']} links made safe, {corr['n_dropped']} points refused "
            f"({corr['uncut_length_mm']:.1f} mm of feed left uncut; see simulation.json)"
        )
    four = rep.get("four_axis")
    if four is not None:
        print(
            f"4-axis: {four['n_tilted']} of {four['n_candidates']} points tilted about A "
            f"(max {four['max_tilt_deg']:.0f} deg), {four['n_uncut']} left uncut"
        )
    if len(rep["setups"]) > 1:
        for e in rep["setups"]:
            print(f"set-up {e['number']} ({e['label']}): {e['n_moves']} moves")
    r = rep["rs274"]
    if r.get("checked"):
        print(f"rs274: ok, {r['n_moves']} moves, largest tip error {r['max_tip_error_mm']:.2e} mm")
    else:
        print(f"rs274: not checked ({r.get('reason', 'disabled')})")
    for key, path in result.files.items():
        print(f"  {key}: {path}")
    return 0


def _tool_options_given(args: argparse.Namespace) -> bool:
    """Whether any tool option was given (else imported toolpaths bring their own tool)."""
    names = ("tool_diameter", "flute_length", "shank_diameter", "tool_length", "spindle_rpm")
    names += ("feed", "plunge_feed", "tool_number")
    return any(getattr(args, name, None) is not None for name in names)
