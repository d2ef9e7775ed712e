"""A/B rows: reconstruction configs on the same cases, in one run (accuracy only).

    nice -n 10 .venv/bin/python benchmarks/ab_reconstruction.py \\
        --cases family/paper/cad/default/0,dent/paper/rotor37/small/0 \\
        --variant base --variant '{"section.curved_facets": true}'

A case is ``kind/preset/nominal/size/seed`` of ``bench_reconstruction`` (its ``build_case``
and ``score``: surface deviation against the stretch-free truth; the foreign nominals against
their own-topology truth). A variant is ``base`` (the default config) or a JSON object of
config fields: ``section.X`` (``SectionFieldConfig``), ``residual.X``
(``ResidualFieldConfig``) or a top-level ``ReconstructionConfig`` field. Each case is built
once and reconstructed with every variant; one JSON line per row (intact / rebuilt max,
mean, truth->model, the scanner offset, wall and process CPU seconds: the machine is
shared, CPU is the steadier figure).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def variant_config(name: str):
    """The ReconstructionConfig of a variant (``base`` or a JSON object of fields)."""
    from blade_cam.reconstruction import ReconstructionConfig

    cfg = ReconstructionConfig()
    if name == "base":
        return cfg
    fields = json.loads(name)
    sec = {k[8:]: v for k, v in fields.items() if k.startswith("section.")}
    res = {k[9:]: v for k, v in fields.items() if k.startswith("residual.")}
    top = {k: v for k, v in fields.items() if "." not in k}
    if sec:
        cfg = dataclasses.replace(cfg, section_fit=dataclasses.replace(cfg.section_fit, **sec))
    if res:
        cfg = dataclasses.replace(cfg, residual=dataclasses.replace(cfg.residual, **res))
    return dataclasses.replace(cfg, **top)


def row(case, key: str, name: str) -> dict:
    import bench_reconstruction as br

    try:
        rec, wall, cpu = br.run_blade_cam(case, variant_config(name))
    except Exception as exc:  # a benchmark reports every failure and goes on
        return {"case": key, "variant": name, "error": f"{type(exc).__name__}: {exc}"[:200]}
    s = br.score(case, rec.vertices)
    return {
        "case": key,
        "variant": name,
        "intact": round(s["intact_max"], 4),
        "rebuilt": round(s["rebuilt_max"] or 0.0, 4),
        "mean": round(s["mean"], 5),
        "t2m": round(s["back_max"], 4),
        "offset": round(rec.report["refinement"]["scanner_offset_mm"], 4),
        "wall_s": round(wall, 1),
        "cpu_s": round(cpu, 1),
    }


def main(argv=None) -> int:
    import bench_reconstruction as br

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", required=True, help="kind/preset/nominal/size/seed,...")
    ap.add_argument("--variant", action="append", default=[], help="base or a JSON object")
    args = ap.parse_args(argv)
    for key in args.cases.split(","):
        kind, preset, nominal, size, seed = key.split("/")
        t0 = time.perf_counter()
        case = br.build_case(br.CaseSpec(kind, preset, nominal, size, int(seed)))
        build = round(time.perf_counter() - t0, 1)
        for name in args.variant or ["base"]:
            print(json.dumps({**row(case, key, name), "build_s": build}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
