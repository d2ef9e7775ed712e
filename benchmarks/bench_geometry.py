"""Timing of the geometry hot spots on the default synthetic case, with peers.

Run ``python benchmarks/bench_geometry.py``. Cases come from
``blade_cam.synth.case.make_case(preset="paper", size="default", seed=0)`` (~29k vertices,
57k faces, 200k scan points). Times are CPU seconds of this process
(``time.process_time``), so they stay meaningful on a shared, loaded machine.

One table, peers in the same run:

- ``MeshQuery.closest`` (libigl's AABB tree + exact re-evaluation, the one spatial query)
  and its bounded ``signed_distance`` vs libigl's own ``point_mesh_squared_distance`` vs
  ``trimesh.proximity.closest_point`` (rtree candidates, exact per triangle) vs brute force
  over all triangles, on small query sets, with the largest distance difference to brute
  force;
- then the full-size cases for ``MeshQuery`` (trimesh per point extrapolated):
  200k points within 0.05 mm of the deposited surface, the 200k scan against the reference
  mesh, 20k points 5-20 mm away: unsigned, signed, signed with a 1 mm upper bound;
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
    vertex_normals,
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


def main(size: str = "default") -> None:
    rng = np.random.default_rng(0)
    case = make_case(preset="paper", size=size, seed=0)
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

    import igl

    rows = {}
    print(
        "\n| case | queries | MeshQuery.closest s | signed_distance(upper 1 mm) s"
        " | igl.point_mesh_squared_distance s | trimesh (rtree) s | brute s (extrap.)"
        " | max abs diff to brute mm |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---|")
    for name, X in (("near 0.05 mm", near[:2000]), ("far 5-20 mm", far[:500])):
        sub = X[:100]
        t_brute, ref = _timed(lambda s=sub: _brute(s, Vd, F))
        t_mq, cp_mq = _timed(lambda x=X: MeshQuery(Vd, F).closest(x))
        t_ub, _ = _timed(lambda x=X: MeshQuery(Vd, F).signed_distance(x, upper_bound=1.0))
        t_igl, (d2_igl, _, _) = _timed(
            lambda x=X: igl.point_mesh_squared_distance(x, Vd, F.astype(np.int64))
        )
        t_tri, (_, dist_tri, _) = _timed(lambda x=X: trimesh.proximity.closest_point(tm, x))
        diffs = [
            f"MeshQuery {np.abs(cp_mq.distance[:100] - ref).max():.1e}",
            f"igl raw {np.abs(np.sqrt(d2_igl[:100]) - ref).max():.1e}",
            f"trimesh {np.abs(dist_tri[:100] - ref).max():.1e}",
        ]
        rows[name] = t_tri / len(X)
        print(
            f"| {name} | {len(X)} | {t_mq:.3f} | {t_ub:.3f} | {t_igl:.3f} | {t_tri:.2f} |"
            f" {t_brute * len(X) / 100:.1f} | {', '.join(diffs)} |"
        )
    print("(MeshQuery built and queried in each cell; igl raw builds its tree inside the call)")
    print(f"\nMeshQuery build: {build:.2f} s")
    print(
        "\n| full-size case | closest s | closest signed s | signed, upper 1 mm s"
        " | trimesh s (extrap.) |"
    )
    print("|---|---:|---:|---:|---:|")
    full = (
        ("200k near deposited surface", q, near, rows["near 0.05 mm"]),
        ("200k scan vs reference mesh", qr, scan, rows["near 0.05 mm"]),
        ("20k far 5-20 mm", q, far, rows["far 5-20 mm"]),
    )
    for name, query, X, tri_pp in full:
        query.closest(X[:10])  # build the AABB tree outside the timing
        t1, cp = _timed(lambda qq=query, x=X: qq.closest(x))
        t2, cps = _timed(lambda qq=query, x=X: qq.closest(x, signed=True))
        t3, sd = _timed(lambda qq=query, x=X: qq.signed_distance(x, upper_bound=1.0))
        near_ = np.abs(cps.distance) < 1.0
        if np.abs(sd[near_] - cps.distance[near_]).max(initial=0.0) > 1e-9:
            raise RuntimeError("bounded and exact signed distances disagree")
        print(f"| {name} | {t1:.2f} | {t2:.2f} | {t3:.2f} | {tri_pp * len(X):.0f} |")
    N = vertex_normals(Vd, F)
    t, h = _timed(lambda: q.ray_hits(Vd + 0.01 * N, -N, max_distance=10.0))
    print(f"\nray_hits, {len(Vd)} inward rays up to 10 mm: {t:.2f} s ({h.hit.mean():.1%} hit)")

    print("\n| point cloud (200k scan points) | s |")
    print("|---|---:|")
    t, n = _timed(lambda: point_normals(scan, k=16))
    print(f"| point_normals k=16 | {t:.2f} |")
    for k in (60, 100, 200):
        t, _ = _timed(lambda kk=k: point_mean_curvature(scan, n, k=kk))
        print(f"| point_mean_curvature k={k} | {t:.2f} |")


if __name__ == "__main__":
    import sys

    main(sys.argv[1] if len(sys.argv) > 1 else "default")
