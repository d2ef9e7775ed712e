"""Solvers of the residual field's system ``H + R'R`` (thickness penalty on patch means).

The residual field (:mod:`blade_cam.reconstruction.residual_field`) solves, on its coarse
unknowns, ``B'(H + R'R)B`` with ``R`` the patch rows of the thickness penalty (each a dense
block once multiplied out). The system is captured from a real reconstruction of the default
case (``mixed``, 200k points; ``--size small`` for a quick run) and solved by each method in
the same run; CPU seconds (``time.process_time``) beside wall seconds, since the machine is
shared:

* ``formed + cholespy``: ``B'(H + R'R)B`` formed, :func:`factor_spd` (CHOLMOD, simplicial);
* ``formed + qdldl``: the same matrix through qdldl's LDL';
* ``quasi-definite (default)``: :func:`factor_spd_low_rank` (``[[B'HB, (RB)'], [RB, -I]]``);
* ``Woodbury``: a Cholesky factor of ``B'HB``, ``Z = (B'HB)^-1 (RB)'`` for every patch row,
  the dense capacitance ``I + (RB) Z``.

Usage::

    python benchmarks/bench_thickness_solve.py [--size default] [--points 200000]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

import blade_cam.reconstruction.residual_field as rf
from blade_cam.geometry.mesh_ops import face_normals
from blade_cam.reconstruction import reconstruct
from blade_cam.registration.nonrigid_icp import factor_spd, factor_spd_low_rank
from blade_cam.synth.case import make_case
from blade_cam.synth.scanner import ScanParams, simulate_scan


def captured_system(size: str, n_points: int) -> dict:
    """``H``, ``R``, ``basis`` of the residual field in one default reconstruction."""
    c = make_case("paper", size=size, deformation="mixed")
    V, F = c.nominal_vertices, c.nominal_faces
    fn = face_normals(V, F)
    bottom = (V[F][:, :, 2].max(axis=1) <= V[:, 2].min() + 1e-6) & (fn[:, 2] < -0.9)
    scan = simulate_scan(
        c.deposited_vertices,
        F,
        visible=~bottom,
        labels=c.labels,
        params=ScanParams(n_points=n_points),
        rng=np.random.default_rng(2),
    )
    got: dict = {}
    inner = rf._reduced_inverse

    def capture(H, R, a, k, basis):
        got.update(H=H, R=R, basis=basis)
        return inner(H, R, a, k, basis)

    rf._reduced_inverse = capture
    try:
        reconstruct((V, F), scan.points)
    finally:
        rf._reduced_inverse = inner
    return got


def _woodbury(A, R):
    solve = factor_spd(A)
    Z = solve(np.ascontiguousarray(R.T.toarray()))
    cap = sla.cho_factor(np.eye(R.shape[0]) + R @ Z, lower=True)

    def inv(b):
        y = solve(b)
        return y - Z @ sla.cho_solve(cap, R @ y)

    return inv


def _qdldl_formed(M):
    import qdldl

    ldl = qdldl.Solver(sp.csc_matrix(M))
    return ldl.solve


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="default", help="make_case size")
    ap.add_argument("--points", type=int, default=200000)
    args = ap.parse_args(argv)
    s = captured_system(args.size, args.points)
    B = s["basis"] if s["basis"] is not None else sp.identity(s["H"].shape[0], format="csr")
    A = (B.T @ s["H"] @ B).tocsr()
    R = (s["R"] @ B).tocsr()
    methods = {
        "formed + cholespy": lambda: factor_spd((A + R.T @ R).tocsr()),
        "formed + qdldl": lambda: _qdldl_formed(A + R.T @ R),
        "quasi-definite (default)": lambda: factor_spd_low_rank(A, R),
        "Woodbury": lambda: _woodbury(A, R),
    }
    M = (A + R.T @ R).tocsr()
    b = np.random.default_rng(0).normal(size=A.shape[0])
    print(
        f"\n## H + R'R on {A.shape[0]} unknowns, {R.shape[0]} patch rows ({R.nnz} entries); "
        f"H {A.nnz} nonzeros, R'R {(R.T @ R).nnz}; load {os.getloadavg()[0]:.2f}\n"
    )
    print("| method | factor wall s | factor CPU s | solve ms | relative residual |")
    print("|---|---|---|---|---|")
    for name, make in methods.items():
        t, c = time.perf_counter(), time.process_time()
        solve = make()
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        t = time.perf_counter()
        x = solve(b)
        ms = 1e3 * (time.perf_counter() - t)
        res = np.linalg.norm(M @ x - b) / np.linalg.norm(b)
        print(f"| {name} | {wall:.2f} | {cpu:.2f} | {ms:.0f} | {res:.1e} |", flush=True)
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
