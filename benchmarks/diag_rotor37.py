"""Where the default reconstruction's error on Rotor 37 comes from (issue 9, helper I).

For each case (Rotor 37 nominal, small size) the default reconstruction runs twice — with
the deposit mask as it is and with the former mask (``pipeline._grown_by_facets`` off) —
and the section-field model and the points the residual field fits are captured. On
those the residual field is fitted again with variants of its thickness penalty. Printed
per row: intact / rebuilt max and mean surface deviation from the truth (mm, the bench's
measure), the worst intact vertex (region, distance to the damaged vertices), and how many
fitted points lie more than 0.01 mm off the true surface (deposit blend points).

Usage::

    python benchmarks/diag_rotor37.py [--kinds chordwise,dent] [--presets clean,paper]
        [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

import blade_cam.reconstruction.pipeline as pipeline
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.rigid import apply_transform, invert_transform
from blade_cam.reconstruction import ReconstructionConfig, reconstruct
from blade_cam.reconstruction.residual_field import ResidualFieldConfig, fit_residual_field
from blade_cam.regions import REGION_NAMES, Region

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_reconstruction import CaseSpec, build_case  # noqa: E402

#: Residual-field variants fitted on the captured section model.
VARIANTS = {
    "default": ResidualFieldConfig(),
    "former thickness term (every pair, weight 100)": ResidualFieldConfig(
        thickness_patch_edges=0.0, pair_thickness_fraction=1.0
    ),
    "every pair, weight 10": ResidualFieldConfig(
        thickness_patch_edges=0.0, pair_thickness_fraction=1.0, thickness_weight=10.0
    ),
    "every pair, weight 1000": ResidualFieldConfig(
        thickness_patch_edges=0.0, pair_thickness_fraction=1.0, thickness_weight=1000.0
    ),
    "patches of 3 edges": ResidualFieldConfig(thickness_patch_edges=3.0),
}


#: The variants also fitted with the former deposit mask.
FORMER_MASK_VARIANTS = ("default", "former thickness term (every pair, weight 100)")


def _capture(case, *, grown: bool) -> dict:
    """Run the default reconstruction; the residual field's inputs and the truth."""
    got: dict = {}
    fit, grow = pipeline.fit_residual_field, pipeline._grown_by_facets

    def spy(V, F, X, pts, **kw):
        got.update(section=X.copy(), points=pts.copy(), kw=kw)
        out = fit(V, F, X, pts, **kw)
        got["used"] = out[1]["used_points"]
        return out

    pipeline.fit_residual_field = spy
    if not grown:
        pipeline._grown_by_facets = lambda mask, F, face: mask
    try:
        rec = reconstruct(
            (case.nominal_vertices, case.nominal_faces), case.scan_points, ReconstructionConfig()
        )
    finally:
        pipeline.fit_residual_field, pipeline._grown_by_facets = fit, grow
    to_model = invert_transform(rec.nominal_to_scan)
    got["truth"] = apply_transform(to_model, case.reference_vertices)
    got["model"] = apply_transform(to_model, rec.vertices)
    return got


def _row(case, got: dict, X: np.ndarray, name: str) -> str:
    F, V0 = case.nominal_faces, case.nominal_vertices
    dmg = np.asarray(case.damaged, dtype=bool)
    d = MeshQuery(got["truth"], F).closest(X).distance
    worst = int(np.argmax(np.where(dmg, -1.0, d)))
    to_damage = float(cKDTree(V0[dmg]).query(V0[worst])[0]) if dmg.any() else np.inf
    region = REGION_NAMES[Region(int(case.labels[worst]))]
    return (
        f"| {name} | {d[~dmg].max():.4f} | {d[dmg].max():.4f} | {d.mean():.4f} | "
        f"{region}, {to_damage:.1f} mm from the damage |"
    )


def diagnose(kind: str, preset: str, seed: int) -> None:
    case = build_case(CaseSpec(kind, preset, "rotor37", "small", seed))
    print(f"\n### {kind} / {preset} / Rotor 37 small / seed {seed}\n")
    print("| model | intact max | rebuilt max | mean | worst intact vertex |")
    print("|---|---|---|---|---|")
    for grown in (False, True):
        got = _capture(case, grown=grown)
        blend = MeshQuery(got["truth"], case.nominal_faces).closest(got["points"][got["used"]])
        n_blend = int((blend.distance > 0.01).sum())
        mask = "deposit mask grown by facets" if grown else "former deposit mask"
        print(_row(case, got, got["section"], f"section field alone ({mask})"))
        kw = dict(got["kw"])
        for name, cfg in VARIANTS.items():
            if not grown and name not in FORMER_MASK_VARIANTS:
                continue
            kw["config"] = cfg
            X, _ = fit_residual_field(
                case.nominal_vertices, case.nominal_faces, got["section"], got["points"], **kw
            )
            print(_row(case, got, X, f"+ residual field, {name} ({mask})"))
        print(
            f"| ({mask}: {n_blend} of {int(got['used'].sum())} fitted points > 0.01 mm off "
            "the true surface) | | | | |"
        )


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--kinds", default="chordwise,dent")
    ap.add_argument("--presets", default="clean,paper")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    for preset in args.presets.split(","):
        for kind in args.kinds.split(","):
            diagnose(kind, preset, args.seed)


if __name__ == "__main__":
    main()
