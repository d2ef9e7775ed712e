"""Diagnostic: where, how much and by which stage the rebuilt (unscanned) region is off.

    nice -n 10 .venv/bin/python benchmarks/diag_rebuilt_region.py --case /tmp/J/keep/cad
    nice -n 10 .venv/bin/python benchmarks/diag_rebuilt_region.py --nominal cad --size small

``--case`` reads a case folder (``write_case``: nominal, scan, the truth on the nominal's own
topology); ``--nominal`` builds one with ``bench_foreign_nominals.build_nominal`` (``own``,
``cad``, ``capless``, ``decimate``, ...) into ``--work``. The reconstruction runs with the
default method; the section field's result (the global model, before the local residual
field) is captured by wrapping ``pipeline.fit_residual_field``.

For the damaged vertices (the truth's mask on the nominal's own vertices) it prints, per
stage (``section``: the section field alone; ``final``: with the residual field):

- the vertex error ``model - truth`` split along the truth's vertex normal (what a ball
  cutter sees: negative = the model inside the blade, a gouge), along the span, and the
  rest (tangent across the span);
- the surface deviations: model vertices to the truth surface (signed) and truth vertices
  to the model surface, the figures a sweep sees;
- the same per part of the region (tip cap, flanks, LE/TE noses) and per distance band
  from the damage line (the nearest undamaged vertex): extrapolation error grows with it;
- the ten worst vertices (span, distance to the damage line, components).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent))


def _load(args):
    from blade_cam.synth.case import read_case

    if args.case:
        return read_case(args.case), None
    if args.spec:  # a bench_reconstruction case: kind/preset/nominal/size/seed
        import bench_reconstruction as br

        kind, preset, nominal, size, seed = args.spec.split("/")
        spec = br.CaseSpec(kind, preset, nominal, size, int(seed))
        case = br.build_case(spec)
        return case, (case if nominal in br.NOMINALS else None)
    import bench_foreign_nominals as bfn

    state = bfn.build_nominal(args.nominal, args.size, args.seed, Path(args.work))
    if "error" in state:
        raise SystemExit(state["error"])
    return state["fc"], state["case"]


def _ideal_scan(
    physical, n_points: int, seed: int, *, intact_only: bool, noise=(0.0, 0.0)
) -> np.ndarray:
    """Noise-free points spread by area over the whole true deformed blade (tip too).

    ``physical`` is the structured case (its reference mesh: the physical truth). Fitted
    instead of the scan, it gives the model's error with every vertex seen: what is left
    is the nominal's representation (its facets against the curved surface), not the
    extrapolation into the rebuilt region.
    """
    from blade_cam.geometry.mesh_ops import face_areas

    V, F = physical.reference_vertices, physical.nominal_faces
    a = face_areas(V, F)
    if intact_only:  # the faces the weld covers are not seen (the extrapolation alone)
        a = np.where(physical.damaged[F].any(axis=1), 0.0, a)
    rng = np.random.default_rng(seed)
    f = rng.choice(len(F), size=n_points, p=a / a.sum())
    u = rng.random((n_points, 2))
    flip = u.sum(axis=1) > 1.0
    u[flip] = 1.0 - u[flip]
    from blade_cam.geometry.mesh_ops import face_normals

    tri = V[F[f]]
    P = tri[:, 0] + u[:, :1] * (tri[:, 1] - tri[:, 0]) + u[:, 1:] * (tri[:, 2] - tri[:, 0])
    mean, sd = noise  # along the true normal: a scanner's bias and its noise
    if mean or sd:
        P = P + face_normals(V, F)[f] * rng.normal(mean, sd, size=n_points)[:, None]
    return P


def _config(pairs: list[str]):
    """A ReconstructionConfig from ``section.KEY=VALUE``, ``residual.KEY=...``, ``KEY=...``."""
    import dataclasses

    from blade_cam.reconstruction import ReconstructionConfig

    cfg = ReconstructionConfig()
    for pair in pairs:
        key, value = pair.split("=", 1)
        value = json.loads(value)
        if key.startswith("section."):
            sub = dataclasses.replace(cfg.section_fit, **{key[8:]: value})
            cfg = dataclasses.replace(cfg, section_fit=sub)
        elif key.startswith("residual."):
            sub = dataclasses.replace(cfg.residual, **{key[9:]: value})
            cfg = dataclasses.replace(cfg, residual=sub)
        else:
            cfg = dataclasses.replace(cfg, **{key: value})
    return cfg


def _dropped(case, physical, what) -> np.ndarray:
    """The case's scan without its outliers and/or the points on the weld."""
    from blade_cam.geometry.closest_point import MeshQuery

    P = case.scan_points
    keep = np.ones(len(P), dtype=bool)
    if "outliers" in what:
        keep[np.asarray(case.parameters.get("scan_outlier_indices", []), dtype=np.int64)] = False
    if "deposit" in what or "damaged" in what:
        if physical is None:
            raise SystemExit("--drop deposit/damaged needs the physical truth (--nominal, --spec)")
        q = MeshQuery(physical.reference_vertices, physical.nominal_faces)
        cp = q.closest(P, signed=True)
        if "deposit" in what:
            keep &= cp.distance < 0.1
        if "damaged" in what:
            on = MeshQuery(physical.deposited_vertices, physical.nominal_faces).closest(P).face
            keep &= ~physical.damaged[physical.nominal_faces[on]].any(axis=1)
    return P[keep]


def _reconstruct(case, scan=None, config=None):
    """The default reconstruction, with the section field's vertices captured."""
    from blade_cam.reconstruction import pipeline

    captured = {}
    original = pipeline.fit_residual_field

    def wrapped(V, F, X, *a, **kw):
        captured["section"] = np.array(X, copy=True)
        out = original(V, F, X, *a, **kw)
        captured["final_nominal_frame"] = np.array(out[0], copy=True)
        return out

    pipeline.fit_residual_field = wrapped
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        points = case.scan_points if scan is None else scan
        rec = pipeline.reconstruct((case.nominal_vertices, case.nominal_faces), points, config)
    finally:
        pipeline.fit_residual_field = original
    seconds = (time.perf_counter() - t0, time.process_time() - c0)
    return rec, captured, seconds


def _parts(case):
    """Tip cap / flanks / noses of the damaged region (the truth's labels)."""
    from blade_cam.regions import Region

    lab = case.labels
    return {
        "tip cap": lab == int(Region.TIP),
        "flanks": np.isin(lab, [int(Region.SUCTION), int(Region.PRESSURE)]),
        "LE nose": lab == int(Region.LEADING_EDGE),
        "TE nose": lab == int(Region.TRAILING_EDGE),
    }


def _components(model, truth, F, span_dir):
    """Per vertex: error along the truth normal, along the span, the rest (mm)."""
    from blade_cam.geometry.mesh_ops import vertex_normals

    e = model - truth
    n = vertex_normals(truth, F)
    en = np.einsum("ij,ij->i", e, n)
    es = e @ span_dir
    # the part across both: e minus its component in the plane of n and the span
    basis = np.stack([n, np.broadcast_to(span_dir, n.shape)], axis=1)  # (k, 2, 3)
    ns = n @ span_dir
    det = np.maximum(1.0 - ns**2, 1e-12)
    a = (en - ns * es) / det
    b = (es - ns * en) / det
    rest = np.linalg.norm(e - a[:, None] * basis[:, 0] - b[:, None] * basis[:, 1], axis=1)
    return e, en, es, rest


def _surface(model, truth, F):
    """Signed model-vertex -> truth surface, truth-vertex -> model surface (mm)."""
    from blade_cam.geometry.closest_point import MeshQuery

    to_truth = MeshQuery(truth, F).closest(model, signed=True).distance
    to_model = MeshQuery(model, F).closest(truth, signed=True).distance
    return to_truth, to_model


def _row(name, m, en, es, rest, to_truth, to_model):
    if not m.any():
        return f"{name:>18} {0:6d}"
    return (
        f"{name:>18} {int(m.sum()):6d} | {en[m].min():+8.4f} {en[m].max():+8.4f} "
        f"{np.abs(es[m]).max():7.4f} {rest[m].max():7.4f} | {to_truth[m].min():+8.4f} "
        f"{to_truth[m].max():+8.4f} | {np.abs(to_model[m]).max():7.4f}"
    )


HEADER = (
    f"{'part':>18} {'verts':>6} | {'n min':>8} {'n max':>8} {'|span|':>7} {'rest':>7} | "
    f"{'surf min':>8} {'surf max':>8} | {'t->m':>7}"
)


def _stage_table(case, model, span_dir, dist_line, bands):
    F = case.nominal_faces
    dmg = case.damaged
    e, en, es, rest = _components(model, case.reference_vertices, F, span_dir)
    to_truth, to_model = _surface(model, case.reference_vertices, F)
    lines = [HEADER, _row("damaged", dmg, en, es, rest, to_truth, to_model)]
    for name, m in _parts(case).items():
        lines.append(_row(name, dmg & m, en, es, rest, to_truth, to_model))
    for lo, hi in bands:
        m = dmg & (dist_line >= lo) & (dist_line < hi)
        lines.append(_row(f"line {lo:.1f}-{hi:.1f} mm", m, en, es, rest, to_truth, to_model))
    und = ~dmg
    lines.append(_row("intact", und, en, es, rest, to_truth, to_model))
    return "\n".join(lines), (e, en, es, rest, to_truth, to_model)


def _worst(case, comps, dist_line, span_coord, k=10):
    e, en, es, rest, to_truth, to_model = comps
    dmg = np.flatnonzero(case.damaged)
    order = dmg[np.argsort(-np.abs(to_truth[dmg]))][:k]
    names = {0: "platform", 1: "SF", 2: "PF", 3: "LE", 4: "TE", 5: "tip"}
    out = [
        f"{'vertex':>7} {'region':>8} {'span':>7} {'line':>6} | {'n':>8} {'span':>8} "
        f"{'rest':>7} | {'surf':>8}"
    ]
    for i in order:
        out.append(
            f"{i:7d} {names.get(int(case.labels[i]), '?'):>8} {span_coord[i]:7.2f} "
            f"{dist_line[i]:6.2f} | {en[i]:+8.4f} {es[i]:+8.4f} {rest[i]:7.4f} | "
            f"{to_truth[i]:+8.4f}"
        )
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", help="a case folder (write_case)")
    ap.add_argument("--nominal", default="cad", help="bench_foreign_nominals name")
    ap.add_argument(
        "--spec",
        help="a bench_reconstruction case kind/preset/nominal/size/seed, e.g. "
        "family/hard/rotor37/small/0 (its own nominals: the truth is the physical one)",
    )
    ap.add_argument("--size", default="small")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--work", default="/tmp/R/diag")
    ap.add_argument("--json", help="write the figures here")
    ap.add_argument(
        "--noise",
        type=float,
        nargs=2,
        default=(0.0, 0.0),
        metavar=("MEAN", "SD"),
        help="with --ideal: normal noise of the points (mm)",
    )
    ap.add_argument(
        "--drop",
        action="append",
        default=[],
        choices=("outliers", "deposit", "damaged"),
        help="without --ideal: drop the scan's outliers (the case's indices), the points on "
        "the weld (farther than 0.1 mm outside the true deformed blade) or every point over "
        "a face with a damaged vertex (the weld and its blend; these two need the truth)",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=JSON",
        help="a config option: section.curved_facets=true, residual.KEY=..., seed=1",
    )
    ap.add_argument(
        "--ideal",
        choices=("full", "intact"),
        help="fit noise-free points over the whole true blade (full) or its undamaged "
        "faces (intact) instead of the scan (needs --nominal: the physical truth)",
    )
    args = ap.parse_args(argv)
    Path(args.work).mkdir(parents=True, exist_ok=True)
    case, physical = _load(args)
    scan = None
    if args.ideal:
        if physical is None:
            raise SystemExit("--ideal needs --nominal (the physical truth)")
        scan = _ideal_scan(
            physical,
            len(case.scan_points),
            args.seed,
            intact_only=args.ideal == "intact",
            noise=args.noise,
        )
    elif args.drop:
        scan = _dropped(case, physical, args.drop)
    rec, captured, (wall, cpu) = _reconstruct(case, scan, _config(args.set))
    T = rec.nominal_to_scan
    R = case.scan_to_blade[:3, :3]
    span_dir = R.T @ np.array([0.0, 0.0, 1.0])  # the blade frame's span (z) in the scan frame
    truth = case.reference_vertices
    span_coord = (truth - truth[case.labels != 0].mean(axis=0)) @ span_dir
    und = ~case.damaged
    dist_line = cKDTree(truth[und]).query(truth)[0]
    top = float(np.ceil(dist_line.max()))
    edges = [0.0, 1.0, 2.0, 4.0, max(top, 4.5)]
    bands = list(zip(edges[:-1], edges[1:], strict=True))
    print(
        f"nominal {len(case.nominal_vertices)} vertices, {int(case.damaged.sum())} damaged; "
        f"scan {len(case.scan_points)} points; reconstruct {wall:.1f} s wall / {cpu:.1f} s CPU"
    )
    report = {}
    stages = {"final": rec.vertices}
    if captured.get("section", np.empty((0, 3))).shape == rec.vertices.shape:
        stages = {"section": captured["section"] @ T[:3, :3].T + T[:3, 3], **stages}
    for name, model in stages.items():
        table, comps = _stage_table(case, model, span_dir, dist_line, bands)
        print(f"\n## {name}: model - truth on the nominal's own vertices (mm)\n{table}")
        print(f"\nworst damaged vertices ({name}, by signed surface deviation):")
        print(_worst(case, comps, dist_line, span_coord))
        _, en, es, rest, to_truth, to_model = comps
        d = case.damaged
        report[name] = {
            "normal_min": float(en[d].min()),
            "normal_max": float(en[d].max()),
            "span_max": float(np.abs(es[d]).max()),
            "surface_min": float(to_truth[d].min()),
            "surface_max": float(to_truth[d].max()),
            "truth_to_model": float(np.abs(to_model[d]).max()),
            "intact_surface": float(np.abs(to_truth[und]).max()),
        }
    ref = rec.report.get("refinement", {})
    print(
        "\nrefinement:",
        json.dumps(
            {
                k: ref.get(k)
                for k in (
                    "smoothing_length_mm",
                    "deposit_points_excluded",
                    "scanner_offset_mm",
                    "noise_mm",
                )
            }
        ),
    )
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
