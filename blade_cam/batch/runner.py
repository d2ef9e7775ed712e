"""Many blades against one nominal on a Dask cluster: one task per blade.

The nominal is prepared once and shared: for a repair its segmentation and toolpaths
(:func:`blade_cam.cam.repair.prepare_nominal`) are computed in one Dask task whose result
every blade task receives as ``run_repair(..., prepared=...)`` (Dask copies it to each
worker once);
for ``reconstruct_only`` the nominal mesh is read once and scattered to every worker. Each
blade writes ``OUTDIR/<scan stem>/`` as ``blade-cam repair`` (or ``reconstruct``) does; a
failing blade is a row with ``status: failed`` and its one-line error, never a stop.

Default cluster: a :class:`distributed.LocalCluster` of worker *processes* on this machine
(one thread each: the numeric work holds the GIL between NumPy calls). With ``scheduler=
"tcp://HOST:PORT"`` the same tasks run on an existing cluster unchanged; its workers must
see the nominal, scan and output paths (a shared file system).
"""

from __future__ import annotations

import csv
import io
import logging
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

from blade_cam.errors import BladeCamInputError
from blade_cam.io import write_json, write_text_atomic
from blade_cam.io.formats import Kind, format_for

__all__ = [
    "SUMMARY_COLUMNS",
    "BatchResult",
    "BladeOutcome",
    "progress_bar",
    "run_batch",
    "validate_batch_inputs",
]

#: Seconds to wait for an external scheduler to answer.
_CONNECT_TIMEOUT_S = 20
#: Seconds to wait for the first worker of an external scheduler.
_WAIT_FOR_WORKERS_S = 60

#: Columns of ``summary.csv`` (and keys of each ``summary.json`` row).
SUMMARY_COLUMNS = (
    "scan",
    "outdir",
    "status",
    "error",
    "seconds",
    "worker",
    "n_vertices",
    "mean_confidence",
    "median_distance_mm",
    "n_warnings",
    "deposit_vertices",
    "max_excess_mm",
    "n_moves",
)


@dataclass(frozen=True)
class BladeOutcome:
    """One blade of a batch.

    Attributes
    ----------
    scan : str
        The scan file.
    outdir : str
        ``OUTDIR/<scan stem>``.
    status : str
        ``"ok"`` or ``"failed"``.
    error : str
        The one-line error of a failed blade (``""`` when ok).
    seconds : float
        Wall time of the blade's task on its worker.
    worker : str
        Address of the Dask worker that ran it.
    figures : dict
        Key figures: ``n_vertices``, ``median_distance_mm`` (scan to model),
        ``n_warnings`` (the fit's trust warnings), ``mean_confidence`` (reconstruct only),
        and for a repair ``deposit_vertices``, ``max_excess_mm``, ``n_moves``.
    """

    scan: str
    outdir: str
    status: str
    error: str
    seconds: float
    worker: str
    figures: dict = field(default_factory=dict)

    def row(self) -> dict:
        """The summary row (``SUMMARY_COLUMNS``)."""
        base = {k: v for k, v in asdict(self).items() if k != "figures"}
        return {c: base.get(c, self.figures.get(c, "")) for c in SUMMARY_COLUMNS}


@dataclass(frozen=True)
class BatchResult:
    """What :func:`run_batch` produced: one outcome per scan, in the order given."""

    outcomes: tuple[BladeOutcome, ...]
    summary_json: Path
    summary_csv: Path
    seconds: float
    n_workers: int
    scheduler: str

    @property
    def ok(self) -> bool:
        """True when every blade succeeded."""
        return all(o.status == "ok" for o in self.outcomes)


def validate_batch_inputs(nominal, scans: Sequence, outdir) -> tuple[Path, list[Path], Path]:
    """Check the batch's files before any work (usage errors).

    Raises
    ------
    BladeCamInputError
        Missing nominal or scan, unknown format, no scans, two scans with the same stem
        (their output folders would collide), an output path that is a file.
    """
    nom = Path(nominal)
    _readable(nom, "nominal")
    format_for(nom, reads=Kind.MESH)
    if not scans:
        raise BladeCamInputError("scans: expected at least one scan file")
    paths = [Path(s) for s in scans]
    stems: dict[str, Path] = {}
    for p in paths:
        _readable(p, "scan")
        format_for(p, reads=Kind.POINTS)
        if p.stem in stems:
            raise BladeCamInputError(
                f"{p}: same name as {stems[p.stem]} (each blade's folder is OUTDIR/<scan stem>)"
            )
        stems[p.stem] = p
    out = Path(outdir)
    if out.exists() and not out.is_dir():
        raise BladeCamInputError(f"{out}: output folder is a file")
    return nom, paths, out


def _readable(p: Path, what: str) -> None:
    if not p.is_file():
        raise BladeCamInputError(f"{p}: {what} file not found")
    if not os.access(p, os.R_OK):
        raise BladeCamInputError(f"{p}: {what} file is not readable")


# ---- tasks (run on the workers; module-level so they pickle by reference) ----


#: ``run_repair`` options that ``prepare_nominal`` takes instead (the shared preparation).
_PREPARE_KEYS = ("tool", "strategies", "scallop_mm", "toolpaths", "import_max_distance_mm")


def _prepare_repair(nominal: str, repair_options: dict):
    """The nominal's segmentation and toolpaths, prepared once for every blade."""
    from blade_cam.cam.repair import prepare_nominal

    kw = {k: repair_options[k] for k in _PREPARE_KEYS if repair_options.get(k) is not None}
    return prepare_nominal(nominal, **kw)


def _read_nominal(nominal: str):
    from blade_cam.io import read_mesh

    return read_mesh(nominal)


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except ValueError:  # not inside a worker (called directly)
        return "local"


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _repair_blade(nominal: str, scan: str, outdir: str, prepared, options: dict) -> dict:
    """Repair one blade into ``outdir``; never raises (a failure is a row)."""
    t0 = time.perf_counter()
    try:
        from blade_cam.cam.repair import run_repair

        opts = {k: v for k, v in options.items() if k not in _PREPARE_KEYS}
        res = run_repair(nominal, scan, outdir, prepared=prepared, **opts)
        rep = res.report
        rec = rep.get("reconstruction", {}).get("report", {})
        figures = {
            "n_vertices": rep["mesh"]["n_vertices"],
            **_fit_figures(rec),
            "deposit_vertices": rep["deposit"]["n_vertices"],
            "max_excess_mm": rep["deposit"]["max_excess_mm"],
            "n_moves": rep["program"]["n_moves"],
        }
        return _outcome(scan, outdir, "ok", "", t0, figures)
    except Exception as exc:  # a failing blade never stops the others
        return _outcome(scan, outdir, "failed", _one_line(exc), t0, {})


def _reconstruct_blade(nominal_mesh, scan: str, outdir: str, options: dict) -> dict:
    """Reconstruct one blade into ``outdir/deformed.ply`` (+ ``report.json``)."""
    t0 = time.perf_counter()
    try:
        import numpy as np

        from blade_cam.io import read_points, write_json, write_mesh
        from blade_cam.reconstruction.checked import checked_reconstruct

        V, F = nominal_mesh
        P = read_points(scan)
        # the checks of ``blade-cam reconstruct``: a sparse scan or a second blade in it is a
        # failed row naming the scan, not a model fitted to the wrong points
        rec = checked_reconstruct((V, F), P, options.get("reconstruction_config"), name=scan)
        out = Path(outdir)
        out.mkdir(parents=True, exist_ok=True)
        write_mesh(out / "deformed.ply", rec.vertices, rec.faces)
        write_json(
            out / "report.json",
            {
                "scan": scan,
                "nominal_to_scan": np.asarray(rec.nominal_to_scan).tolist(),
                "mean_confidence": float(rec.confidence.mean()),
                "steps": rec.report,
            },
        )
        figures = {
            "n_vertices": int(len(V)),
            "mean_confidence": float(rec.confidence.mean()),
            **_fit_figures(rec.report),
        }
        return _outcome(scan, outdir, "ok", "", t0, figures)
    except Exception as exc:
        return _outcome(scan, outdir, "failed", _one_line(exc), t0, {})


def _fit_figures(report: dict) -> dict:
    """Scan-to-model median distance and the number of trust warnings of a fit report."""
    trust = report.get("trust") or {}
    return {
        "median_distance_mm": (report.get("residual_check") or {}).get("median_distance_mm", ""),
        "n_warnings": len(trust.get("warnings", [])) if isinstance(trust, dict) else "",
    }


def _outcome(scan, outdir, status, error, t0, figures) -> dict:
    return asdict(
        BladeOutcome(
            scan=str(scan),
            outdir=str(outdir),
            status=status,
            error=error,
            seconds=round(time.perf_counter() - t0, 3),
            worker=_worker_address(),
            figures=figures,
        )
    )


# ---- the driver ----


def run_batch(
    nominal,
    scans: Sequence,
    outdir,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    reconstruct_only: bool = False,
    repair_options: dict | None = None,
    progress: Callable[[int, int, BladeOutcome], None] | None = None,
) -> BatchResult:
    """Repair (or reconstruct) every scan against one nominal, one Dask task per blade.

    Parameters
    ----------
    nominal : path-like
        The nominal model (any mesh format of :mod:`blade_cam.io.formats`).
    scans : sequence of path-like
        One scan per blade; blade ``k`` is written to ``outdir/<stem of scans[k]>/``.
    outdir : path-like
        Created; receives the blade folders, ``summary.json`` and ``summary.csv``.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://HOST:PORT``); default a
        ``LocalCluster`` of ``workers`` processes on this machine.
    workers : int, optional
        Worker processes of the local cluster (default ``min(len(scans), cpu count)``);
        ignored with ``scheduler``.
    reconstruct_only : bool
        Only reconstruct (``deformed.ply`` and ``report.json`` per blade).
    repair_options : dict, optional
        Keyword arguments of :func:`blade_cam.cam.repair.run_repair` (``machine``,
        ``tool``, ``strategies``, ``scallop_mm``, ``gouge_check``, ...), or for
        ``reconstruct_only`` a ``reconstruction_config``.
    progress : callable, optional
        ``progress(done, total, outcome)`` after each blade.

    Returns
    -------
    BatchResult

    Raises
    ------
    BladeCamInputError
        Usage errors, checked before any work (see :func:`validate_batch_inputs`).
    """
    nom, paths, out = validate_batch_inputs(nominal, scans, outdir)
    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise BladeCamInputError(f"--workers: expected a positive integer, got {workers!r}")
    options = dict(repair_options or {})
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    client, cluster = _connect(scheduler, workers or min(len(paths), os.cpu_count() or 1))
    try:
        n_workers = len(client.scheduler_info().get("workers", {}))
        rows = _submit_all(client, nom, paths, out, reconstruct_only, options, progress)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    outcomes = tuple(BladeOutcome(**r) for r in rows)
    summary = {
        "nominal": str(nom),
        "mode": "reconstruct" if reconstruct_only else "repair",
        "scheduler": scheduler or "LocalCluster",
        "n_workers": n_workers,
        "seconds": round(time.perf_counter() - t0, 3),
        "n_ok": sum(o.status == "ok" for o in outcomes),
        "n_failed": sum(o.status != "ok" for o in outcomes),
        "blades": [o.row() for o in outcomes],
    }
    write_json(out / "summary.json", summary)
    write_text_atomic(out / "summary.csv", _csv_text(outcomes))
    return BatchResult(
        outcomes,
        out / "summary.json",
        out / "summary.csv",
        summary["seconds"],
        n_workers,
        summary["scheduler"],
    )


def _connect(scheduler: str | None, n_workers: int):
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout=f"{_CONNECT_TIMEOUT_S}s")
        except (OSError, TimeoutError) as exc:
            raise BladeCamInputError(
                f"--scheduler: cannot reach a Dask scheduler at {scheduler} ({_one_line(exc)})"
            ) from None
        try:
            client.wait_for_workers(1, timeout=_WAIT_FOR_WORKERS_S)
        except TimeoutError:
            client.close()
            raise BladeCamInputError(
                f"--scheduler: no worker joined {scheduler} within {_WAIT_FOR_WORKERS_S} s"
            ) from None
        return client, None
    cluster = LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    return Client(cluster), cluster


def _submit_all(client, nom, paths, out, reconstruct_only, options, progress) -> list[dict]:
    from distributed import as_completed

    if reconstruct_only:
        shared = client.scatter(_read_nominal(str(nom)), broadcast=True)
        futures = [
            client.submit(
                _reconstruct_blade, shared, str(p), str(out / p.stem), options, pure=False
            )
            for p in paths
        ]
    else:
        shared = client.submit(_prepare_repair, str(nom), options, pure=False)
        futures = [
            client.submit(
                _repair_blade, str(nom), str(p), str(out / p.stem), shared, options, pure=False
            )
            for p in paths
        ]
    index = {f.key: k for k, f in enumerate(futures)}
    rows: list[dict | None] = [None] * len(futures)
    for done, fut in enumerate(as_completed(futures), start=1):
        try:
            row = fut.result()
        except Exception as exc:  # the shared preparation failed, or a worker died
            k = index[fut.key]
            row = asdict(
                BladeOutcome(
                    str(paths[k]), str(out / paths[k].stem), "failed", _one_line(exc), 0.0, ""
                )
            )
        rows[index[fut.key]] = row
        if progress is not None:
            progress(done, len(futures), BladeOutcome(**row))
    return rows  # type: ignore[return-value]


def _csv_text(outcomes: Sequence[BladeOutcome]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=SUMMARY_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for o in outcomes:
        writer.writerow(o.row())
    return buf.getvalue()


def progress_bar(stream=None) -> Callable[[int, int, BladeOutcome], None]:
    """A ``progress`` callback drawing ``[#####     ] 3/7 blades`` on ``stream`` (stderr)."""
    stream = sys.stderr if stream is None else stream

    def show(done: int, total: int, outcome: BladeOutcome) -> None:
        width = 30
        fill = round(width * done / total)
        mark = "ok" if outcome.status == "ok" else "FAILED"
        stream.write(
            f"[{'#' * fill}{' ' * (width - fill)}] {done}/{total} blades  "
            f"{Path(outcome.scan).name}: {mark} ({outcome.seconds:.1f} s)\n"
        )
        stream.flush()

    return show
