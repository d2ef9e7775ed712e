"""Timing of the geometry layer on a synthetic blade (``python benchmarks/bench_geometry.py``).

MeshQuery.closest on ~30k-vertex blade mesh with 200k scan-like queries (0.05 mm noise) and
with 20k far queries (5-20 mm off the surface); ray casting; point normals and quadric
curvature on 200k points; blade frame. Times are CPU seconds of this process
(``time.process_time``), so they stay meaningful on a shared, loaded machine.
"""

from __future__ import annotations

import time

import numpy as np

from blade_cam.geometry import (
    MeshQuery,
    estimate_blade_frame,
    face_areas,
    point_mean_curvature,
    point_normals,
    vertex_normals,
)
from blade_cam.synth.blade_cad import blade_mesh


def _sample_surface(V, F, n, rng):
    a = face_areas(V, F)
    f = rng.choice(len(F), size=n, p=a / a.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    bary = np.c_[1 - s, s * (1 - r2), s * r2]
    return np.einsum("kc,kcd->kd", bary, V[F[f]])


def main() -> None:
    rng = np.random.default_rng(0)
    bm = blade_mesh()
    V, F = bm.vertices, bm.faces
    print(f"mesh: {len(V)} vertices, {len(F)} faces")
    t = time.process_time()
    q = MeshQuery(V, F)
    print(f"MeshQuery build: {time.process_time() - t:.2f} s")
    P = _sample_surface(V, F, 200_000, rng) + rng.normal(scale=0.05, size=(200_000, 3))
    t = time.process_time()
    cp = q.closest(P)
    print(
        f"closest, 200k near queries: {time.process_time() - t:.2f} s "
        f"(median distance {np.median(cp.distance):.4f} mm)"
    )
    t = time.process_time()
    q.closest(P, signed=True)
    print(f"closest signed, 200k: {time.process_time() - t:.2f} s")
    d = rng.normal(size=(20_000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    far = _sample_surface(V, F, 20_000, rng) + d * rng.uniform(5, 20, size=(20_000, 1))
    t = time.process_time()
    q.closest(far)
    print(f"closest, 20k far queries (5-20 mm): {time.process_time() - t:.2f} s")
    N = vertex_normals(V, F)
    t = time.process_time()
    h = q.ray_hits(V + 0.01 * N, -N, max_distance=10.0)
    print(
        f"ray_hits, {len(V)} inward rays up to 10 mm: {time.process_time() - t:.2f} s "
        f"({h.hit.mean():.1%} hit)"
    )
    t = time.process_time()
    n = point_normals(P, k=16)
    print(f"point_normals 200k k=16: {time.process_time() - t:.2f} s")
    for k in (60, 200):
        t = time.process_time()
        point_mean_curvature(P, n, k=k)
        print(f"point_mean_curvature 200k k={k}: {time.process_time() - t:.2f} s")
    t = time.process_time()
    estimate_blade_frame(V, F)
    print(f"estimate_blade_frame: {time.process_time() - t:.2f} s")


if __name__ == "__main__":
    main()
