"""``blade-cam batch`` on a real Dask LocalCluster and on an external scheduler + worker."""

from __future__ import annotations

import csv
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from blade_cam.cli.main import main
from blade_cam.errors import BladeCamInputError
from blade_cam.io import read_mesh, write_mesh, write_points
from blade_cam.synth.case import make_case

BAD_PLY = (
    b"ply\nformat ascii 1.0\nelement vertex 5000\nproperty float x\nproperty float y\n"
    b"property float z\nend_header\n1 2 3\n"
)


@pytest.fixture(scope="module")
def blades(tmp_path_factory):
    case = make_case("paper", seed=0, size="tiny")
    d = tmp_path_factory.mktemp("batch")
    write_mesh(d / "nominal.ply", case.nominal_vertices, case.nominal_faces)
    write_points(d / "blade1.xyz", case.scan_points)
    (d / "corrupt.ply").write_bytes(BAD_PLY)
    keep = np.random.default_rng(0).choice(len(case.scan_points), 1500, replace=False)
    write_points(d / "sparse.xyz", case.scan_points[keep])
    return case, d


def _summary(out: Path) -> tuple[dict, list[dict]]:
    summary = json.loads((out / "summary.json").read_text())
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return summary, rows


def _check_outputs(case, d: Path, out: Path, extra: int = 0) -> dict:
    """The good and the corrupt scan's rows (the first two), and ``extra`` more failed."""
    summary, rows = _summary(out)
    assert [r["scan"] for r in rows[:2]] == [str(d / "blade1.xyz"), str(d / "corrupt.ply")]
    assert [r["status"] for r in rows] == ["ok", "failed"] + ["failed"] * extra
    assert "PLY header declares 5000 vertex" in rows[1]["error"]
    assert rows[0]["worker"].startswith("tcp://127.0.0.1:")
    assert summary["n_ok"] == 1 and summary["n_failed"] == 1 + extra
    assert 0.0 < float(rows[0]["median_distance_mm"]) < 0.1 and rows[0]["n_warnings"] == "0"
    V, F = read_mesh(out / "blade1" / "deformed.ply")
    np.testing.assert_array_equal(F, case.nominal_faces)
    assert np.linalg.norm(V - case.reference_vertices, axis=1).mean() < 0.1
    assert not (out / "corrupt" / "deformed.ply").exists()
    return summary


@pytest.mark.slow
def test_local_cluster_batch_one_corrupt_scan(blades, capsys):
    case, d = blades
    out = d / "out_local"
    args = [str(d / "nominal.ply"), str(d / "blade1.xyz"), str(d / "corrupt.ply")]
    sparse = str(d / "sparse.xyz")
    code = main(["batch", *args, sparse, "-o", str(out), "--reconstruct-only", "--workers", "1"])
    assert code == 1
    summary = _check_outputs(case, d, out, extra=1)
    # a scan too sparse for the fit: refused by name, as blade-cam reconstruct refuses it
    row = _summary(out)[1][2]
    assert row["scan"] == sparse and row["status"] == "failed"
    assert "too sparse for the fit" in row["error"] and "sparse.xyz" in row["error"]
    assert not (out / "sparse" / "deformed.ply").exists()
    assert summary["scheduler"] == "LocalCluster" and summary["n_workers"] == 1
    err = capsys.readouterr().err
    assert "3/3 blades" in err and "blade-cam: failed:" in err and "corrupt.ply" in err


def test_usage_errors_before_any_work(blades, capsys, monkeypatch):
    _, d = blades
    nom = str(d / "nominal.ply")
    (d / "blade1.dat").write_text("1 2 3\n")
    for extra, msg in (
        ([str(d / "missing.ply")], "scan file not found"),
        ([str(d / "blade1.xyz"), str(d / "blade1.xyz")], "same name as"),
        ([str(d / "blade1.dat")], "unknown points format"),
    ):
        assert main(["batch", nom, *extra, "-o", str(d / "never")]) == 2
        assert msg in capsys.readouterr().err
    assert main(["batch", nom, str(d / "blade1.xyz"), "-o", str(d / "n2"), "--workers", "0"]) == 2
    assert not (d / "never").exists() and not (d / "n2").exists()
    from blade_cam.batch import run_batch, runner

    monkeypatch.setattr(runner, "_CONNECT_TIMEOUT_S", 2)

    with pytest.raises(BladeCamInputError, match="cannot reach a Dask scheduler"):
        run_batch(nom, [d / "blade1.xyz"], d / "n3", scheduler=f"tcp://127.0.0.1:{_free_port()}")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_port(port: int, timeout: float) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise TimeoutError(f"scheduler port {port} not open after {timeout} s")


@pytest.mark.slow
def test_external_scheduler_and_worker_processes(blades, tmp_path):
    case, d = blades
    port = _free_port()
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    logs = [open(tmp_path / n, "w") for n in ("scheduler.log", "worker.log")]  # noqa: SIM115
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--no-dashboard",
            ],
            stdout=logs[0],
            stderr=subprocess.STDOUT,
            env=env,
        )
    ]
    try:
        _wait_port(port, 60)
        procs.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "distributed.cli.dask_worker",
                    f"tcp://127.0.0.1:{port}",
                    "--nworkers",
                    "1",
                    "--nthreads",
                    "1",
                    "--host",
                    "127.0.0.1",
                    "--no-dashboard",
                ],
                stdout=logs[1],
                stderr=subprocess.STDOUT,
                env=env,
            )
        )
        out = d / "out_external"
        args = [str(d / "nominal.ply"), str(d / "blade1.xyz"), str(d / "corrupt.ply")]
        code = subprocess.run(
            [
                sys.executable,
                "-m",
                "blade_cam",
                "batch",
                *args,
                "-o",
                str(out),
                "--reconstruct-only",
                "--scheduler",
                f"tcp://127.0.0.1:{port}",
            ],
            capture_output=True,
            text=True,
            timeout=400,
        ).returncode
        assert code == 1
        summary = _check_outputs(case, d, out)
        assert summary["scheduler"] == f"tcp://127.0.0.1:{port}" and summary["n_workers"] == 1
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)
        for f in logs:
            f.close()
