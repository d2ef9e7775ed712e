"""Where and why the FEM kind's rebuilt tip is off (issue 9; helper H's diagnosis).

For one small case (``--kind fem``, presets given, seed 0) this runs the default
reconstruction and prints, in the blade frame:

1. the rebuilt (damaged) region's surface error, split by the nominal's normal (tip cap:
   normal along the span; flanks; LE/TE noses: normal along the section's chord) and by span
   fraction, with the error vector's components along the span, the section's chord and
   its thickness axis (vertex to vertex: same topology);
2. the truth's displacement decomposed, section by section (slabs along the span), into what
   the section field represents (in-plane translation, turn, bow ``c^2``, ``c^3`` along the
   thickness axis) and the span component's plane ``u_s = a + b_c c + b_t t`` (stretch and the
   two tilts), beside the Kirchhoff-beam prediction of the tilts from the fitted bending
   slopes (``b_t = -d u_t / ds``, ``b_c = -d u_c / ds``), and what is left.

Usage::

    python benchmarks/diag_fem_tip.py [--kind fem] [--presets paper,clean] [--seed 0]
        [--nominal default|fir_sep]
"""

from __future__ import annotations

import argparse

import numpy as np

from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.rigid import apply_transform
from blade_cam.reconstruction import reconstruct
from blade_cam.synth.case import make_case


def _vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n = np.zeros_like(V)
    for k in range(3):
        np.add.at(n, F[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def _slab_axes(V0: np.ndarray, z: np.ndarray, lo: float, hi: float):
    """Chord / thickness axes and centre of the airfoil slab ``lo <= z < hi`` (PCA in xy)."""
    sel = (z >= lo) & (z < hi)
    xy = V0[sel, :2]
    ctr = xy.mean(axis=0)
    _, _, vt = np.linalg.svd(xy - ctr, full_matrices=False)
    ec, et = vt[0], vt[1]
    return sel, ctr, ec, et


def _axes_at(V0, z, span, nbins=40):
    """Per vertex: chord / thickness axes and (c, t) of its slab."""
    ec = np.zeros((len(V0), 2))
    et = np.zeros((len(V0), 2))
    c = np.zeros(len(V0))
    t = np.zeros(len(V0))
    edges = np.linspace(0.0, span * 1.0001, nbins + 1)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel, ctr, a, b = _slab_axes(V0, z, lo, hi)
        if sel.sum() < 10:
            continue
        ec[sel], et[sel] = a, b
        rel = V0[sel, :2] - ctr
        c[sel], t[sel] = rel @ a, rel @ b
    return ec, et, c, t


def error_table(case, X_blade: np.ndarray, cap_cos: float = 0.7) -> None:
    """Rebuilt-region surface error by part and span fraction (blade frame)."""
    V0, F = case.nominal_vertices, case.nominal_faces
    T = case.scan_to_blade
    truth = apply_transform(T, case.reference_vertices)
    z = V0[:, 2]
    span = float(case.parameters["span_mm"])
    n0 = _vertex_normals(V0, F)
    ec, et, c, t = _axes_at(V0, z, span)
    d = MeshQuery(truth, F).closest(X_blade).distance
    q = MeshQuery(truth, F).closest(X_blade)
    signed = np.einsum("kd,kd->k", X_blade - q.points, _vertex_normals(truth, F))
    dmg = np.asarray(case.damaged, bool)
    cap = np.abs(n0[:, 2]) > cap_cos
    n_c = np.abs(np.einsum("kd,kd->k", n0[:, :2], ec))
    edge = ~cap & (n_c > 0.7)
    flank = ~cap & ~edge
    err = X_blade - truth
    e_s = err[:, 2]
    e_c = np.einsum("kd,kd->k", err[:, :2], ec)
    e_t = np.einsum("kd,kd->k", err[:, :2], et)
    print(f"rebuilt vertices {dmg.sum()}, max surface error {d[dmg].max():.4f} mm")
    print(
        "| part | vertices | max surf | mean surf | signed mean | vertex err span (mean, max abs) "
        "| chord | thickness |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, m in (("cap", cap), ("flank", flank), ("LE/TE", edge)):
        s = dmg & m
        if not s.any():
            continue
        print(
            f"| {name} | {s.sum()} | {d[s].max():.4f} | {d[s].mean():.4f} "
            f"| {signed[s].mean():+.4f} "
            f"| {e_s[s].mean():+.4f}, {np.abs(e_s[s]).max():.4f} | {e_c[s].mean():+.4f}, "
            f"{np.abs(e_c[s]).max():.4f} | {e_t[s].mean():+.4f}, {np.abs(e_t[s]).max():.4f} |"
        )
    top = np.argsort(-np.where(dmg, d, -1))[:10]
    print("worst 10 rebuilt vertices: span fraction, part, |t| mm, c mm, surf err, err (s, c, t)")
    for i in top:
        part = "cap" if cap[i] else ("LE/TE" if edge[i] else "flank")
        print(
            f"  {z[i] / span:.3f} {part:5s} t={t[i]:+.3f} c={c[i]:+.2f} d={d[i]:.4f} "
            f"({e_s[i]:+.4f}, {e_c[i]:+.4f}, {e_t[i]:+.4f})"
        )
    # cap: the span error against t (a tilt) and c
    s = dmg & cap
    if s.sum() > 5:
        A = np.column_stack([np.ones(s.sum()), c[s], t[s]])
        coef, *_ = np.linalg.lstsq(A, e_s[s], rcond=None)
        rest = e_s[s] - A @ coef
        print(
            f"cap span error = {coef[0]:+.4f} + {coef[1]:+.5f} c + {coef[2]:+.5f} t  "
            f"(residual max {np.abs(rest).max():.4f} mm; "
            f"t range {t[s].min():+.2f}..{t[s].max():+.2f})"
        )
        i = int(top[0])
        print(
            f"at the worst vertex (c {c[i]:+.2f}, t {t[i]:+.2f} mm): stretch {coef[0]:+.4f}, "
            f"chord tilt {coef[1] * c[i]:+.4f}, thickness tilt {coef[2] * t[i]:+.4f} mm"
        )


def decomposition(case, nbins: int = 24) -> None:
    """The truth's displacement, slab by slab: section modes, span plane, Kirchhoff tilt."""
    V0 = case.nominal_vertices
    truth = apply_transform(case.scan_to_blade, case.reference_vertices)
    u = truth - V0
    z = V0[:, 2]
    span = float(case.parameters["span_mm"])
    airfoil = z > 0.02 * span
    edges = np.linspace(0.02 * span, span * 1.0001, nbins + 1)
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel, ctr, ec, et = _slab_axes(V0, z, lo, hi)
        sel &= airfoil
        if sel.sum() < 30:
            continue
        rel = V0[sel, :2] - ctr
        c, t = rel @ ec, rel @ et
        uc, ut, us = u[sel, :2] @ ec, u[sel, :2] @ et, u[sel, 2]
        # in-plane: a e_c + b e_t + th (c e_t - t e_c) + g c^2 e_t + h c^3 e_t
        z0 = np.zeros_like(c)
        A = np.vstack(
            [
                np.column_stack([np.ones_like(c), z0, -t, z0, z0]),
                np.column_stack([z0, np.ones_like(c), c, c * c, c**3]),
            ]
        )
        b = np.concatenate([uc, ut])
        p, *_ = np.linalg.lstsq(A, b, rcond=None)
        res_in = np.abs(b - A @ p).max()
        As = np.column_stack([np.ones_like(c), c, t])
        q, *_ = np.linalg.lstsq(As, us, rcond=None)
        res_s = np.abs(us - As @ q).max()
        rows.append((0.5 * (lo + hi) / span, 0.5 * (lo + hi), p, res_in, q, res_s, np.abs(t).max()))
    s_mm = np.array([r[1] for r in rows])
    a_c = np.array([r[2][0] for r in rows])
    a_t = np.array([r[2][1] for r in rows])
    # slope of the section's translations along the span (central differences)
    da_c, da_t = np.gradient(a_c, s_mm), np.gradient(a_t, s_mm)
    print(
        "| span frac | u_c | u_t | turn rad | bow c^2 | in-plane resid | u_s mean | tilt b_c "
        "| -du_c/ds | tilt b_t | -du_t/ds | span resid | max abs t |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for k, (frac, _, p, res_in, q, res_s, tmax) in enumerate(rows):
        print(
            f"| {frac:.2f} | {p[0]:+.4f} | {p[1]:+.4f} | {p[2]:+.5f} | {p[3]:+.2e} | {res_in:.4f} "
            f"| {q[0]:+.4f} | {q[1]:+.5f} | {-da_c[k]:+.5f} | {q[2]:+.5f} | {-da_t[k]:+.5f} "
            f"| {res_s:.4f} | {tmax:.2f} |"
        )


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kind", default="fem")
    ap.add_argument("--presets", default="paper,clean")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--size", default="small")
    ap.add_argument("--nominal", default="default")
    ap.add_argument("--no-fit", action="store_true", help="only the truth's decomposition")
    args = ap.parse_args(argv)
    kw = {"root": "fir_tree", "platform": "separate"} if args.nominal == "fir_sep" else {}
    deformation = None if args.kind == "family" else args.kind
    for preset in args.presets.split(","):
        case = make_case(preset, seed=args.seed, size=args.size, deformation=deformation, **kw)
        print(f"\n## {args.kind}, {preset}, seed {args.seed}, {args.size}, {args.nominal}\n")
        print("### truth displacement by section\n")
        decomposition(case)
        if args.no_fit:
            continue
        rec = reconstruct((case.nominal_vertices, case.nominal_faces), case.scan_points)
        X = apply_transform(case.scan_to_blade, rec.vertices)
        print("\n### rebuilt-region error of the default reconstruction\n")
        error_table(case, X)
        dmg = np.asarray(case.damaged, bool)
        conf = rec.confidence[dmg]
        print(f"confidence, rebuilt region: median {np.median(conf):.3f}, max {conf.max():.3f}")
        cap = np.abs(_vertex_normals(case.nominal_vertices, case.nominal_faces)[:, 2]) > 0.7
        on_cap = rec.confidence[dmg & cap]
        print(
            f"confidence, rebuilt tip cap: median {np.median(on_cap):.3f}, max {on_cap.max():.3f}"
        )
        truth = apply_transform(case.scan_to_blade, case.reference_vertices)
        back = MeshQuery(X, case.nominal_faces).closest(truth).distance
        i = int(np.argmax(back))
        where = "cap" if cap[i] else ("rebuilt" if dmg[i] else "intact")
        span = float(case.parameters["span_mm"])
        print(
            f"truth->model max {back[i]:.4f} mm at a {where} vertex, span fraction "
            f"{case.nominal_vertices[i, 2] / span:.3f}; over the cap {back[cap & dmg].max():.4f}, "
            f"elsewhere {back[~(cap & dmg)].max():.4f}"
        )


if __name__ == "__main__":
    main()
