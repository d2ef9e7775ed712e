"""Timing of the geometry hot spots on the default synthetic case, with peers.

Run ``python benchmarks/bench_geometry.py``. Cases come from
``blade_cam.synth.case.make_case(preset="paper", size="default", seed=0)`` (~29k vertices,
57k faces, 200k scan points). Times are CPU seconds of this process
(``time.process_time``), so they stay meaningful on a shared, loaded machine.

One table, peers in the same run:

- ``MeshQuery.closest`` (exact) vs ``trimesh.proximity.closest_point`` (rtree candidates,
  exact per triangle) vs brute force over all triangles, on small query sets, with the
  largest distance difference to brute force;
- then the full-size cases for ``MeshQuery`` alone (trimesh per point extrapolated):
  200k points within 0.05 mm of the deposited surface, the 200k scan against the reference
  mesh, 20k points 5-20 mm away, the same queries warm-started with ``hint_faces``;
- ``point_normals`` and ``point_mean_curvature`` on the 200k scan points.
"""

from __future__ import annotations

import time

import numpy as np
import trimesh

from blade_cam.geometry import (
    MeshQuery,
    closest_point_on_triangles,
    face_areas,
    point_mean_curvature,
    point_normals,
)
from blade_cam.synth.case import make_case


def _sample_surface(V, F, n, rng):
    a = face_areas(V, F)
    f = rng.choice(len(F), size=n, p=a / a.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    bary = np.c_[1 - s, s * (1 - r2), s * r2]
    return np.einsum("kc,kcd->kd", bary, V[F[f]])


def _brute(P, V, F):
    tri = V[F]
    out = np.empty(len(P))
    for i, p in enumerate(P):
        pts, _ = closest_point_on_triangles(
            np.repeat(p[None], len(F), 0), tri[:, 0], tri[:, 1], tri[:, 2]
        )
        out[i] = np.sqrt(np.min(np.sum((pts - p) ** 2, axis=1)))
    return out


def _timed(fn):
    t = time.process_time()
    out = fn()
    return time.process_time() - t, out


def main() -> None:
    rng = np.random.default_rng(0)
    case = make_case(preset="paper", size="default", seed=0)
    F = case.nominal_faces
    Vd, Vr, scan = case.deposited_vertices, case.reference_vertices, case.scan_points
    print(f"mesh: {len(Vd)} vertices, {len(F)} faces; scan {len(scan)} points")
    near = _sample_surface(Vd, F, 200_000, rng) + rng.normal(scale=0.05 / 3**0.5, size=(200_000, 3))
    d = rng.normal(size=(20_000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    far = _sample_surface(Vd, F, 20_000, rng) + d * rng.uniform(5, 20, size=(20_000, 1))
    build, q = _timed(lambda: MeshQuery(Vd, F))
    qr = MeshQuery(Vr, F)
    tm = trimesh.Trimesh(Vd, F, process=False)

    rows = []
    print("\n| case | queries | ours s | trimesh s | brute s | max abs diff to brute mm |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, X in (("near 0.05 mm", near[:2000]), ("far 5-20 mm", far[:500])):
        sub = X[:100]
        t_brute, ref = _timed(lambda s=sub: _brute(s, Vd, F))
        t_ours, cp = _timed(lambda x=X: q.closest(x))
        t_tri, (_, dist_tri, _) = _timed(lambda x=X: trimesh.proximity.closest_point(tm, x))
        diff = np.abs(cp.distance[:100] - ref).max()
        rows.append((name, len(X), t_ours, t_tri))
        print(
            f"| {name} | {len(X)} | {t_ours:.3f} | {t_tri:.2f} | {t_brute * len(X) / 100:.1f}"
            f" (extrap.) | ours {diff:.1e}, trimesh {np.abs(dist_tri[:100] - ref).max():.1e} |"
        )
    print(f"\nMeshQuery build: {build:.2f} s")
    print("\n| full-size case | ours s | with hint_faces s | trimesh s (extrap.) |")
    print("|---|---:|---:|---:|")
    per_point = {name: t_tri / n for name, n, _, t_tri in rows}
    full = (
        ("200k near deposited surface", q, near, per_point["near 0.05 mm"]),
        ("200k scan vs reference mesh", qr, scan, per_point["near 0.05 mm"]),
        ("20k far 5-20 mm", q, far, per_point["far 5-20 mm"]),
    )
    for name, query, X, tri_pp in full:
        t1, cp = _timed(lambda qq=query, x=X: qq.closest(x))
        t2, cp2 = _timed(lambda qq=query, x=X, h=cp.face: qq.closest(x, hint_faces=h))
        if not np.array_equal(cp.distance, cp2.distance):
            raise RuntimeError("hint_faces changed the distances")
        print(f"| {name} | {t1:.2f} | {t2:.2f} | {tri_pp * len(X):.0f} |")
    t, _ = _timed(lambda: q.closest(near, signed=True))
    print(f"| 200k near, signed | {t:.2f} | | |")

    print("\n| point cloud (200k scan points) | s |")
    print("|---|---:|")
    t, n = _timed(lambda: point_normals(scan, k=16))
    print(f"| point_normals k=16 | {t:.2f} |")
    for k in (60, 100, 200):
        t, _ = _timed(lambda kk=k: point_mean_curvature(scan, n, k=kk))
        print(f"| point_mean_curvature k={k} | {t:.2f} |")


if __name__ == "__main__":
    main()
