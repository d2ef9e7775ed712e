"""``blade-cam compare``: deviation of a model blade from a reference blade (Table 1)."""

from __future__ import annotations

import argparse


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``compare`` subcommand.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction

    Returns
    -------
    argparse.ArgumentParser
    """
    p = subparsers.add_parser(
        "compare",
        help="deviation of a model blade from a reference blade with the same topology",
        description="Compare MODEL with REFERENCE (same mesh topology): vertex error "
        "|model_i - reference_i| and distance to the reference surface, overall and per "
        "region; prints a table in the style of the paper's Table 1.",
    )
    p.add_argument("model", metavar="MODEL", help="model mesh (PLY/OBJ/STL), e.g. reconstruction")
    p.add_argument("reference", metavar="REFERENCE", help="reference mesh, e.g. reference.ply")
    p.add_argument(
        "--labels",
        metavar="CASE_JSON",
        default=None,
        help="case.json with per-vertex labels (damaged, LE, TE, SF, PF, platform, tip)",
    )
    p.add_argument(
        "--model-frame",
        choices=("scan", "blade"),
        default="scan",
        help="frame of MODEL: 'scan' (same as REFERENCE, default) or 'blade' (e.g. "
        "nominal.ply; moved to the scan frame with the inverse of case.json's scan_to_blade, "
        "needs --labels)",
    )
    p.add_argument("--signed", action="store_true", help="signed surface deviation")
    p.add_argument("--json", metavar="OUT.json", default=None, help="write the report as JSON")
    p.add_argument("--png", metavar="OUT.png", default=None, help="write a colour map of the error")
    p.add_argument("--name", default="Model", help="column title (default 'Model')")
    p.add_argument(
        "--per-vertex",
        action="store_true",
        help="also write each vertex's error (mm, model order) in the JSON under "
        "vertices.vertex_error_mm (e.g. for a colour map in a front end)",
    )
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Compute and print the deviation report; write the JSON and PNG if asked.

    Parameters
    ----------
    args : argparse.Namespace
        ``model``, ``reference``, ``labels``, ``model_frame``, ``signed``, ``json``,
        ``png``, ``name``.

    Returns
    -------
    int
        0 on success.
    """
    import numpy as np

    from blade_cam.cli._options import check_outputs_apart
    from blade_cam.errors import BladeCamInputError
    from blade_cam.geometry import apply_transform, invert_transform
    from blade_cam.inspection import deviation_report, labels_from_case, render_deviation_png
    from blade_cam.io import read_json, read_mesh, write_json
    from blade_cam.io.atomic import atomic_outputs, check_output_file

    if args.json is not None:
        check_output_file(args.json, suffixes=(".json",), option="--json")
    if args.png is not None:
        check_output_file(args.png, suffixes=(".png",), option="--png")
    check_outputs_apart(
        {"--json": args.json, "--png": args.png},
        {"MODEL": args.model, "REFERENCE": args.reference, "--labels": args.labels},
    )
    model_V, model_F = read_mesh(args.model)
    ref_V, ref_F = read_mesh(args.reference)
    if len(model_V) != len(ref_V):
        raise BladeCamInputError(
            f"{args.model}: has {len(model_V)} vertices, but {args.reference} has "
            f"{len(ref_V)}: compare needs the same mesh topology"
        )
    if model_F.shape != ref_F.shape or not np.array_equal(model_F, ref_F):
        raise BladeCamInputError(
            f"{args.model}: its faces differ from those of {args.reference}: compare needs "
            "the same mesh topology"
        )
    labels = damaged = None
    if args.labels is not None:
        doc = read_json(args.labels)
        labels, damaged = labels_from_case(doc, len(ref_V))
    if args.model_frame == "blade":
        if args.labels is None:
            raise BladeCamInputError("--model-frame blade: needs --labels CASE_JSON (transform)")
        T = np.asarray(doc.get("scan_to_blade"), dtype=np.float64)
        if T.shape != (4, 4):
            raise BladeCamInputError(f"{args.labels}: expected a 4x4 'scan_to_blade' transform")
        model_V = apply_transform(invert_transform(T), model_V)
    report = deviation_report(
        model_V, ref_V, ref_F, labels=labels, damaged=damaged, signed=args.signed
    )
    with atomic_outputs(args.json, args.png) as (json_tmp, png_tmp):
        if json_tmp is not None:
            doc_out = {
                "model": str(args.model),
                "reference": str(args.reference),
                "name": args.name,
                **report.to_dict(),
            }
            if args.per_vertex:
                doc_out["vertices"] = {"vertex_error_mm": np.asarray(report.vertex_error).tolist()}
            write_json(json_tmp, doc_out)
        if png_tmp is not None:
            render_deviation_png(
                png_tmp,
                model_V,
                ref_F,
                report.vertex_error,
                title=f"{args.name}: vertex error (max {report.max_error_mm:.3f} mm, "
                f"mean {report.mean_error_mm:.3f} mm)",
            )
    print(report.as_table(args.name))
    return 0
