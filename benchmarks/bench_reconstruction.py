"""Benchmark matrix of the deformed-blade reconstruction (issue 9), resumable.

Cases: every deformation kind of ``make_case(deformation=...)`` (``family``: the preset's
untwist/bend/camber field alone; the new kinds added to it; ``mixed`` = issue 9's reference;
``modes``; ``fem`` = the linear-elastic FEM deformation added to the family; ``paper_fem`` =
the FEM deformation alone) x preset (paper, hard, clean) x nominal (``default``: blade_cam's
own mesh; ``fir_sep``: fir-tree root + separate platform shell; ``rotor37``: NASA Rotor 37;
optionally the foreign ``remesh`` / ``gmsh`` / ... nominals of :mod:`blade_cam.synth.foreign`)
x size (small, default) x seed. Methods:

* ``default``: blade_cam's default reconstruction (section field + residual field);
* ``section``: the section field alone (``residual_field=False``);
* ``paper``: ``--method paper`` (Su et al. as published);
* ``amberg``: ``trimesh.registration.nricp_amberg`` (template = the nominal after
  blade_cam's rigid alignment, target = 30k scan points; few steps: slow).

Columns: surface deviation of the model's vertices from the true (deformed, undamaged)
surface without its span-wise stretch (``blade_cam.synth.span_stretch``: no scan sees it,
issue 9 leaves it out; non-zero for the FEM kinds only, whose raw figures are kept as the
``*_raw`` fields and the ``raw`` column), max over the intact vertices and over the rebuilt
(damaged) ones, mean over all; the distance of the true surface's vertices to the model
(truth->model); the estimated scanner offset beside the scan's true noise mean; wall and
process CPU seconds of the reconstruction alone (the machine is shared: CPU time is the
steadier figure); pass/fail against issue 9's targets (:func:`verdict`).

Every finished row is appended at once to a JSON-lines cache (``--cache``) keyed by case,
method and code version (a hash of the engine's source, :func:`code_version`), so a crash or
a deadline loses nothing: ``--resume`` skips the rows already there, ``--report`` only prints
the tables from the cache. ``--code REV`` runs the engine of git revision ``REV`` (a
``git archive`` snapshot), e.g. the session's starting default as a peer.

Usage::

    python benchmarks/bench_reconstruction.py --sizes small,default --seeds 0,1,2
        --presets paper,hard,clean --nominals default,fir_sep,rotor37
        --peers paper,amberg --resume [--deadline 10:30] [--code REV]
    python benchmarks/bench_reconstruction.py --report [--report-code HEAD] [--baseline REV]
    python benchmarks/bench_reconstruction.py --sweep 200000,1000000 --sizes ""
"""

from __future__ import annotations

import argparse
import datetime as dt
import functools
import hashlib
import json
import os
import resource
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

import blade_cam
from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.rigid import apply_transform, invert_transform
from blade_cam.reconstruction import ReconstructionConfig, reconstruct
from blade_cam.registration.nonrigid_icp import subsample_points
from blade_cam.synth.case import make_case

try:  # an engine before the stretch-free scoring (``--code`` of an older commit): raw figures
    from blade_cam.synth.span_stretch import span_stretch
except ImportError:  # pragma: no cover - old engines only
    span_stretch = None

REPO = Path(__file__).resolve().parents[1]
KINDS = (
    "family",
    "dent",
    "curl",
    "le_curl",
    "mode2",
    "torsion2",
    "chordwise",
    "mixed",
    "modes",
    "fem",
    "paper_fem",
)
PRESETS = ("paper", "hard", "clean")
NOMINALS = ("default", "fir_sep", "rotor37")
FOREIGN = ("remesh", "gmsh", "decimate", "capless", "cad", "rotated")
METHODS = ("default", "section", "paper", "amberg")
METHOD_NAMES = {
    "default": "refined (default)",
    "section": "refined, section field only",
    "paper": "paper (Su et al.)",
    "amberg": "trimesh nricp_amberg",
}
NOMINAL_NAMES = {
    "default": "own mesh",
    "fir_sep": "fir-tree + separate platform",
    "rotor37": "NASA Rotor 37",
}
ROTOR37 = Path("/work/shared/data/rotor37")
DEFAULT_CACHE = REPO / "benchmarks" / "results_reconstruction.jsonl"

#: Issue 9's targets (mm): new kinds, and the family (max over all vertices, mean).
TARGETS = {"intact_max": 0.02, "rebuilt_max": 0.04, "mean": 0.003, "back_max": 0.04}
FAMILY_TARGETS = {"intact_max": 0.03, "rebuilt_max": 0.03, "mean": 0.002, "back_max": 0.04}
#: The scanner offset counts as estimated within this of the scan's true noise mean (mm).
OFFSET_TOLERANCE_MM = 0.005


@dataclass(frozen=True)
class CaseSpec:
    """One case of the matrix."""

    kind: str
    preset: str
    nominal: str
    size: str
    seed: int

    @property
    def key(self) -> str:
        return f"{self.kind}/{self.preset}/{self.nominal}/{self.size}/{self.seed}"


def code_version() -> str:
    """Hash of the engine source the reconstruction and the cases run on (12 hex digits).

    Every ``.py`` file of the imported ``blade_cam`` package except ``cam``, ``cli`` and
    ``batch`` (which the reconstruction does not import).
    """
    root = Path(blade_cam.__file__).resolve().parent
    h = hashlib.sha1()
    for p in sorted(root.rglob("*.py")):
        rel = p.relative_to(root).as_posix()
        if rel.split("/")[0] in ("cam", "cli", "batch") or "__pycache__" in rel:
            continue
        h.update(rel.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()[:12]


def commit_label() -> str:
    """The git commit of the engine that runs (``+dirty``: the working tree differs)."""
    if os.environ.get("BLADECAM_BENCH_COMMIT"):
        return os.environ["BLADECAM_BENCH_COMMIT"]

    def git(*a):
        return subprocess.run(
            ["git", "-C", str(REPO), *a], capture_output=True, text=True, check=True
        ).stdout.strip()

    head = git("rev-parse", "--short", "HEAD")
    return head + ("+dirty" if git("status", "--porcelain", "--", "blade_cam") else "")


@functools.lru_cache(maxsize=4)
def build_case(spec: CaseSpec):
    """The :class:`RepairCase` of ``spec``."""
    kw = {}
    if spec.nominal == "fir_sep":
        kw = {"root": "fir_tree", "platform": "separate"}
    elif spec.nominal == "rotor37":
        kw = {"rotor37": ROTOR37}
    deformation = None if spec.kind == "family" else spec.kind
    case = make_case(spec.preset, seed=spec.seed, size=spec.size, deformation=deformation, **kw)
    if spec.nominal in FOREIGN:
        from blade_cam.synth.foreign import foreign_case

        case = foreign_case(case, spec.nominal)
    return case


def true_offset_mm(case) -> float:
    """Mean of the case's scanner noise along the normal (what the offset should read)."""
    scan = case.parameters.get("scan", {})
    return 0.0 if scan.get("noise") == "none" else float(scan.get("noise_mean_mm", 0.0))


def stretch_free_truth(case) -> np.ndarray | None:
    """The case's truth (scan frame) without its span-wise stretch; None if it has none.

    Issue 9 leaves the span stretch out of the accuracy figures: no scan point sees it
    (:mod:`blade_cam.synth.span_stretch`; the FEM kinds' elastic stretch, 0.011 mm at the
    small case's tip). Tilts and all other motion stay.
    """
    if span_stretch is None:
        return None
    T = np.asarray(case.scan_to_blade, dtype=np.float64)
    blade = apply_transform(T, case.reference_vertices)
    a = span_stretch(
        case.nominal_vertices, case.nominal_faces, blade, span_mm=case.parameters["span_mm"]
    )
    if not a.any():
        return None
    span_in_scan = invert_transform(T)[:3, 2]  # the blade frame's z axis in the scan frame
    return case.reference_vertices - a[:, None] * span_in_scan[None, :]


def _deviation(truth: np.ndarray, F: np.ndarray, V: np.ndarray, dmg: np.ndarray) -> dict:
    d = MeshQuery(truth, F).closest(V).distance
    back = MeshQuery(V, F).closest(truth).distance
    return {
        "intact_max": float(d[~dmg].max()),
        "rebuilt_max": float(d[dmg].max()) if dmg.any() else None,
        "mean": float(d.mean()),
        "back_max": float(back.max()),
    }


def score(case, V: np.ndarray) -> dict:
    """Deviation of model vertices ``V`` (scan frame, nominal topology) from the truth.

    Against the truth without its span-wise stretch (:func:`stretch_free_truth`; with an
    engine older than it, ``stretch_removed`` is False and the figures are the raw ones); the
    figures against the raw truth are the ``*_raw`` fields (``truth_to_model_raw`` for
    ``back_max``), equal to the others when the truth has no stretch.
    """
    F = case.nominal_faces
    dmg = np.asarray(case.damaged, dtype=bool)
    raw = _deviation(case.reference_vertices, F, V, dmg)
    free = stretch_free_truth(case)
    out = raw if free is None else _deviation(free, F, V, dmg)
    return {
        **out,
        "stretch_removed": span_stretch is not None,
        "intact_raw": raw["intact_max"],
        "rebuilt_raw": raw["rebuilt_max"],
        "mean_raw": raw["mean"],
        "truth_to_model_raw": raw["back_max"],
    }


def not_applicable(row: dict) -> bool:
    """The case generator refused the case (e.g. the FEM kind on a solid gmsh cannot mesh)."""
    if row.get("status") == "n/a":
        return True
    return (
        row.get("status") == "error"
        and "case_wall" not in row
        and row.get("error", "").startswith("BladeCamInputError")
    )


def verdict(kind: str, row: dict) -> list[str]:
    """Names of the targets row ``row`` misses (empty: it passes).

    New kinds: intact <= 0.02, rebuilt <= 0.04, mean <= 0.003, truth->model <= 0.04 mm; the
    ``family`` keeps <= 0.03 max (intact and rebuilt) and <= 0.002 mean. Both: the scanner
    offset within :data:`OFFSET_TOLERANCE_MM` of the true noise mean (methods that estimate
    one).
    """
    if row.get("status") != "ok":
        return ["n/a"] if not_applicable(row) else ["error"]
    targets = FAMILY_TARGETS if kind == "family" else TARGETS
    failed = [k for k, lim in targets.items() if row.get(k) is not None and row[k] > lim]
    off = row.get("offset")
    if off is not None and abs(off - row["true_offset"]) > OFFSET_TOLERANCE_MM:
        failed.append("offset")
    return failed


def run_blade_cam(case, cfg: ReconstructionConfig):
    t, c = time.perf_counter(), time.process_time()
    rec = reconstruct((case.nominal_vertices, case.nominal_faces), case.scan_points, cfg)
    return rec, time.perf_counter() - t, time.process_time() - c


def run_amberg(case, nominal_to_scan: np.ndarray, *, steps: int):
    """``nricp_amberg`` from the nominal placed by ``nominal_to_scan``; model in scan frame."""
    import trimesh
    from trimesh.registration import nricp_amberg

    rigid_T = invert_transform(nominal_to_scan)
    V, F = case.nominal_vertices, case.nominal_faces
    t, c = time.perf_counter(), time.process_time()
    target = apply_transform(rigid_T, case.scan_points)
    target = target[subsample_points(target, 30000, seed=0)]
    sched = [[ws, 0.0, 0.5, 5] for ws in np.geomspace(0.02, 0.002, steps)]
    out = nricp_amberg(
        trimesh.Trimesh(V, F, process=False),
        target,
        steps=sched,
        distance_threshold=0.05,
        use_faces=False,
    )
    Vs = apply_transform(nominal_to_scan, np.asarray(out))
    return Vs, time.perf_counter() - t, time.process_time() - c


CONFIGS = {
    "default": lambda: ReconstructionConfig(),
    "section": lambda: ReconstructionConfig(residual_field=False),
    "paper": lambda: ReconstructionConfig(method="paper"),
}


def measure(spec: CaseSpec, method: str, *, cache: Cache, amberg_steps: int) -> dict:
    """One row: build the case, run ``method``, score it (errors become rows too)."""
    row = {
        "case": asdict(spec),
        "key": spec.key,
        "method": method,
        "code": cache.code,
        "commit": cache.commit,
        "started": dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "load1": os.getloadavg()[0],
    }
    try:
        t, c = time.perf_counter(), time.process_time()
        try:
            case = build_case(spec)
        except BladeCamInputError as exc:  # the generator refuses the case: not applicable
            row.update(status="n/a", error=f"BladeCamInputError: {exc}")
            return row
        row["case_wall"], row["case_cpu"] = time.perf_counter() - t, time.process_time() - c
        row.update(
            vertices=len(case.nominal_vertices),
            points=len(case.scan_points),
            damaged=int(np.sum(case.damaged)),
            true_offset=true_offset_mm(case),
        )
        if method == "amberg":
            prior = cache.find(spec.key, "default", code=None)
            T = np.asarray(prior["nominal_to_scan"]) if prior else None
            if T is None:
                T = run_blade_cam(case, ReconstructionConfig())[0].nominal_to_scan
            V, wall, cpu = run_amberg(case, T, steps=amberg_steps)
            row.update(offset=None, steps=amberg_steps)
        else:
            rec, wall, cpu = run_blade_cam(case, CONFIGS[method]())
            V = rec.vertices
            off = rec.report.get("refinement", {}).get("scanner_offset_mm")
            row.update(
                offset=None if off is None else float(off),
                nominal_to_scan=np.asarray(rec.nominal_to_scan).tolist(),
                warnings=list(rec.report.get("trust", {}).get("warnings", [])),
                step_seconds={
                    k: float(v["seconds"])
                    for k, v in rec.report.items()
                    if isinstance(v, dict) and "seconds" in v
                },
            )
        row.update(score(case, V), wall=wall, cpu=cpu, status="ok")
    except Exception as exc:  # a failed row is a result: it is recorded, the matrix goes on
        msg = (str(exc).splitlines() or [""])[0]
        row.update(status="error", error=f"{type(exc).__name__}: {msg}")
    return row


class Cache:
    """Rows already measured (JSON lines), appended one by one."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.code, self.commit = code_version(), commit_label()
        self.rows: list[dict] = []
        if self.path.exists():
            for line in self.path.read_text().splitlines():
                if line.strip():
                    self.rows.append(json.loads(line))

    def find(self, key: str, method: str, *, code: str | None) -> dict | None:
        """The newest ok row of ``key`` and ``method`` (of code ``code``; None: any)."""
        for r in reversed(self.rows):
            if r["key"] == key and r["method"] == method and r["status"] == "ok":
                if code is None or r["code"] == code:
                    return r
        return None

    def done(self, key: str, method: str) -> bool:
        return any(
            r["key"] == key and r["method"] == method and r["code"] == self.code for r in self.rows
        )

    def add(self, row: dict) -> None:
        self.rows.append(row)
        with self.path.open("a") as f:
            f.write(json.dumps(row) + "\n")


def plan(args) -> list[tuple[CaseSpec, str]]:
    """Rows in the order they are run: the most valuable first.

    Per size (small first): seed by seed, each preset and nominal, every kind, with the
    matrix methods; then the peers on their seeds/presets/nominals, per size.
    """
    rows = []
    for size in args.sizes:
        for seed in args.seeds:
            for preset in args.presets:
                for nominal in args.nominals:
                    for kind in args.kinds:
                        spec = CaseSpec(kind, preset, nominal, size, seed)
                        rows += [(spec, m) for m in args.methods]
    for size in args.peer_sizes:
        for seed in args.peer_seeds:
            for preset in args.peer_presets:
                for nominal in args.peer_nominals:
                    for kind in args.kinds:
                        spec = CaseSpec(kind, preset, nominal, size, seed)
                        rows += [(spec, m) for m in args.peers]
    return rows


def run_matrix(args, cache: Cache) -> None:
    todo = plan(args)
    if args.resume:
        todo = [(s, m) for s, m in todo if not cache.done(s.key, m)]
    print(
        f"# {len(todo)} rows to run, code {cache.code} ({cache.commit}), "
        f"engine {Path(blade_cam.__file__).parent}, cache {cache.path}",
        flush=True,
    )
    deadline = _deadline(args.deadline)
    for i, (spec, method) in enumerate(todo):
        if deadline is not None and dt.datetime.now(dt.UTC) >= deadline:
            print(f"# deadline {args.deadline} UTC reached: {len(todo) - i} rows left", flush=True)
            break
        row = measure(spec, method, cache=cache, amberg_steps=args.amberg_steps)
        cache.add(row)
        print(f"{i + 1}/{len(todo)} {spec.key} {method}: " + _brief(row), flush=True)


def _deadline(hhmm: str | None):
    if not hhmm:
        return None
    h, m = (int(x) for x in hhmm.split(":"))
    now = dt.datetime.now(dt.UTC)
    return now.replace(hour=h, minute=m, second=0, microsecond=0)


def _brief(row: dict) -> str:
    if row["status"] != "ok":
        return row["error"]
    bad = verdict(row["case"]["kind"], row)
    return (
        f"intact {row['intact_max']:.4f} rebuilt {_f(row['rebuilt_max'])} mean "
        f"{row['mean']:.4f} back {row['back_max']:.4f} offset {_f(row['offset'])} "
        f"wall {row['wall']:.1f} cpu {row['cpu']:.1f} {'FAIL ' + ','.join(bad) if bad else 'ok'}"
    )


def _f(x, digits: int = 4) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


HEAD = (
    "| size | nominal | preset | seed | method | intact max (mm) | rebuilt max (mm) | mean (mm) "
    "| truth->model max (mm) | raw: rebuilt / truth->model (mm) | offset (true) (mm) | wall s "
    "| CPU s | pass |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)

STRETCH_NOTE = (
    "Figures are against the truth without its span-wise stretch (the span displacement of "
    "each section's centroid, `blade_cam.synth.span_stretch`): issue 9 leaves the stretch out "
    "of the accuracy figures because no scan point sees it (flank and edge normals are across "
    "the span, the tip cap is under the weld); it is zero for every kind but the FEM ones, "
    "whose figures against the raw truth are the `raw` column."
)


def table_row(r: dict, name: str) -> str:
    c = r["case"]
    lead = f"| {c['size']} | {c['nominal']} | {c['preset']} | {c['seed']} | {name} |"
    if r["status"] != "ok":
        tag = "n/a: " if not_applicable(r) else ""
        return lead + f" {tag}{r['error']} |" + " |" * 8
    bad = verdict(c["kind"], r)
    off = f"{_f(r['offset'])} ({r['true_offset']:.2f})"
    raw = "-"  # rows scored before the stretch-free scoring: their figures are raw
    if r.get("stretch_removed"):
        raw = f"{_f(r['rebuilt_raw'])} / {_f(r['truth_to_model_raw'])}"
    return (
        f"{lead} {r['intact_max']:.4f} | {_f(r['rebuilt_max'])} | {r['mean']:.4f} | "
        f"{r['back_max']:.4f} | {raw} | {off} | {r['wall']:.1f} | {r['cpu']:.1f} | "
        f"{'**FAIL** ' + ', '.join(bad) if bad else 'pass'} |"
    )


def _select(cache: Cache, code: str, baseline: str | None):
    """Rows of the report, each with its label.

    The rows of code ``code`` (newest per case and method); for a case and method it did not
    run, the newest row of another code, labelled with its commit; the default rows of
    commit ``baseline`` on the cases code ``code`` ran, as a peer of their own ("default at
    ...": like for like).
    """
    mine = {(r["key"], r["method"]): r for r in cache.rows if _is_code(r, code)}
    chosen = [(r, METHOD_NAMES[m]) for (_, m), r in mine.items()]
    newest = {}
    for r in cache.rows:
        if _is_code(r, code):
            continue
        if (
            baseline
            and r["method"] == "default"
            and _is_code(r, baseline)
            and (r["key"], "default") in mine
        ):
            newest[("baseline", r["key"])] = r
        elif (r["key"], r["method"]) not in mine:
            newest[(r["key"], r["method"])] = r
    for (tag, _), r in newest.items():
        if tag == "baseline":
            chosen.append((r, f"default at {r['commit']}"))
        elif r["method"] == "default":
            chosen.append((r, f"{METHOD_NAMES['default']} [{r['commit']}, not re-run]"))
        else:
            chosen.append((r, f"{METHOD_NAMES[r['method']]} [{r['commit']}]"))
    return chosen


def _is_code(r: dict, code: str) -> bool:
    return r["code"] == code or r["commit"].startswith(code)


_ORDER = {
    "size": {"small": 0, "default": 1, "tiny": 2},
    "nominal": {n: i for i, n in enumerate(NOMINALS + FOREIGN)},
    "preset": {p: i for i, p in enumerate(PRESETS)},
}


def _sort_key(item):
    r, name = item
    c = r["case"]
    return (
        _ORDER["size"].get(c["size"], 9),
        _ORDER["nominal"].get(c["nominal"], 99),
        _ORDER["preset"].get(c["preset"], 9),
        c["seed"],
        0 if name == METHOD_NAMES["default"] else 1,
        name,
    )


def report(cache: Cache, code: str, baseline: str | None) -> None:
    """Print one table per kind, the summary (worst per kind) and the failing rows."""
    chosen = _select(cache, code, baseline)
    mine = [r for r, n in chosen if n == METHOD_NAMES["default"]]
    if not mine:
        print(f"no rows of code {code} in {cache.path}")
        return
    commits = sorted({r["commit"] for r in mine})
    print(
        "# Reconstruction benchmark matrix (issue 9)\n\n"
        f"Default-method rows: code {mine[0]['code']} (commit {', '.join(commits)}), "
        f"{len(mine)} rows, {mine[0]['started']} - {mine[-1]['started']} UTC.\n\n{STRETCH_NOTE}"
    )
    kinds = [k for k in KINDS if any(r["case"]["kind"] == k for r, _ in chosen)]
    summary(chosen, kinds)
    for size in ("small", "default", "tiny"):
        grid(chosen, kinds, size)
    if baseline:
        for size in ("small", "default", "tiny"):
            grid(chosen, kinds, size, commit=baseline)
    failures(chosen)
    for kind in kinds:
        rows = sorted((x for x in chosen if x[0]["case"]["kind"] == kind), key=_sort_key)
        print(f"\n### {kind}\n\n{HEAD}")
        for r, name in rows:
            print(table_row(r, name))


def summary(chosen, kinds) -> None:
    """Worst figures per kind and method over every seed, size, preset and nominal."""
    print(
        "\n## Summary: worst per kind (over sizes, seeds, presets, nominals)\n\n"
        "| kind | method | rows | pass | intact max | rebuilt max | mean | truth->model max "
        "| worst offset error | CPU s (mean) | n/a |\n|---|---|---|---|---|---|---|---|---|---|---|"
    )
    for kind in kinds:
        names = sorted({n for r, n in chosen if r["case"]["kind"] == kind}, key=_name_order)
        for name in names:
            rows = [r for r, n in chosen if n == name and r["case"]["kind"] == kind]
            na = sum(not_applicable(r) for r in rows)
            rows = [r for r in rows if not not_applicable(r)]
            ok = [r for r in rows if r["status"] == "ok"]
            npass = sum(not verdict(kind, r) for r in rows)
            if not ok:
                print(f"| {kind} | {name} | {len(rows)} | 0 | error |||||| {na} |")
                continue

            def worst(k, ok=ok):
                vals = [r[k] for r in ok if r.get(k) is not None]
                return _f(max(vals)) if vals else "-"

            offs = [abs(r["offset"] - r["true_offset"]) for r in ok if r.get("offset") is not None]
            cpu = np.mean([r["cpu"] for r in ok])
            print(
                f"| {kind} | {name} | {len(rows)} | {npass} | {worst('intact_max')} | "
                f"{worst('rebuilt_max')} | {worst('mean')} | {worst('back_max')} | "
                f"{_f(max(offs)) if offs else '-'} | {cpu:.1f} | {na} |"
            )


def grid(chosen, kinds, size: str, *, commit: str | None = None) -> None:
    """Worst intact / rebuilt max (mm) of the default per kind x preset x nominal.

    ``commit``: every default row of that commit instead (the report code's otherwise).
    """
    rows = [
        r
        for r, n in chosen
        if r["case"]["size"] == size
        and (
            n == METHOD_NAMES["default"]
            if commit is None
            else r["method"] == "default" and r["commit"] == commit
        )
    ]
    if not rows:
        return
    cols = [
        (p, n)
        for p in PRESETS
        for n in NOMINALS + FOREIGN
        if any(r["case"]["preset"] == p and r["case"]["nominal"] == n for r in rows)
    ]
    print(
        f"\n## Default method{' at ' + commit if commit else ''}, size {size}: "
        "worst intact / rebuilt max (mm) per preset and "
        "nominal (over seeds; passing rows / rows)\n\n| kind | "
        + " | ".join(f"{p} {n}" for p, n in cols)
        + " |\n|---|"
        + "---|" * len(cols)
    )
    for kind in kinds:
        cells = []
        for p, n in cols:
            sel = [
                r
                for r in rows
                if r["case"]["kind"] == kind
                and r["case"]["preset"] == p
                and r["case"]["nominal"] == n
            ]
            ok = [r for r in sel if r["status"] == "ok"]
            if not ok:
                cells.append("n/a" if sel and all(map(not_applicable, sel)) else "-")
                continue
            npass = sum(not verdict(kind, r) for r in ok)
            rebuilt = [r["rebuilt_max"] for r in ok if r["rebuilt_max"] is not None]
            cells.append(
                f"{max(r['intact_max'] for r in ok):.3f} / {_f(max(rebuilt), 3)} "
                f"({npass}/{len(ok)})"
            )
        print(f"| {kind} | " + " | ".join(cells) + " |")


def _name_order(name: str):
    firsts = (METHOD_NAMES["default"], "default at", METHOD_NAMES["default"] + " [")
    firsts += tuple(METHOD_NAMES[m] for m in ("section", "paper", "amberg"))
    rank = [i for i, p in enumerate(firsts) if name == p or (i and name.startswith(p))]
    return (rank[0] if rank else len(firsts), name)


def failures(chosen) -> None:
    bad = [
        (r, verdict(r["case"]["kind"], r))
        for r, n in chosen
        if n == METHOD_NAMES["default"] and verdict(r["case"]["kind"], r) and not not_applicable(r)
    ]
    old = [
        r
        for r, n in chosen
        if n.startswith(METHOD_NAMES["default"] + " [")
        and verdict(r["case"]["kind"], r)
        and not not_applicable(r)
    ]
    print(
        f"\n## Default-method rows that miss a target ({len(bad)}; and {len(old)} rows of "
        "cases not re-run on this code, in the tables with their commit)\n"
    )
    for r, what in sorted(bad, key=lambda x: (x[0]["commit"], x[0]["key"])):
        fig = "" if r["status"] != "ok" else " (" + _brief(r).rsplit(" FAIL", 1)[0] + ")"
        err = f" {r['error']}" if "error" in r else ""
        print(f"- `{r['key']}` [{r['commit']}]: {', '.join(what)}{fig}{err}")


def _timed_child(n_points: int, size: str) -> dict:
    """One default reconstruction in a fresh process: wall, CPU, peak RSS."""
    code = (
        "import json, resource, time, numpy as np\n"
        "from blade_cam.synth.case import make_case\n"
        "from blade_cam.synth.scanner import ScanParams, simulate_scan\n"
        "from blade_cam.geometry.mesh_ops import face_normals\n"
        "from blade_cam.reconstruction import reconstruct\n"
        f"c = make_case('paper', size={size!r}, deformation='mixed')\n"
        "V, F = c.nominal_vertices, c.nominal_faces\n"
        "fn = face_normals(V, F)\n"
        "bottom = (V[F][:, :, 2].max(axis=1) <= V[:, 2].min() + 1e-6) & (fn[:, 2] < -0.9)\n"
        f"P = simulate_scan(c.deposited_vertices, F, visible=~bottom, labels=c.labels,"
        f" params=ScanParams(n_points={n_points}), rng=np.random.default_rng(2)).points\n"
        "r0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "t, cp = time.perf_counter(), time.process_time()\n"
        "rec = reconstruct((V, F), P)\n"
        "out = dict(wall=time.perf_counter() - t, cpu=time.process_time() - cp,\n"
        "           rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,\n"
        "           before_mb=r0 / 1024, vertices=len(V), points=len(P),\n"
        "           steps={k: v['seconds'] for k, v in rec.report.items()\n"
        "                  if isinstance(v, dict) and 'seconds' in v})\n"
        "import blade_cam; out['engine'] = blade_cam.__file__\n"
        "print(json.dumps(out))\n"
    )
    # cwd "/": "python -c" puts the cwd first on sys.path, the checkout would shadow --code
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd="/"
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def sweep(sizes: list[int]) -> None:
    """Time and peak memory of the default method versus the scan size, one process each."""
    print(
        f"\n## Time and memory of the default method (mixed kind, one process per run; "
        f"load average {os.getloadavg()[0]:.2f} before)\n"
    )
    print(
        "| vertices | scan points | wall s | CPU s | peak RSS (MB) | RSS before the fit (MB) "
        "| steps (wall s) |\n|---|---|---|---|---|---|---|"
    )
    for n in sizes:
        r = _timed_child(n, "default")
        steps = ", ".join(f"{k} {v:.1f}" for k, v in r["steps"].items())
        print(
            f"| {r['vertices']} | {r['points']} | {r['wall']:.1f} | {r['cpu']:.1f} | "
            f"{r['rss_mb']:.0f} | {r['before_mb']:.0f} | {steps} |",
            flush=True,
        )
    print(f"\nload average after: {os.getloadavg()[0]:.2f}; engine {r['engine']}")


def snapshot(rev: str) -> tuple[Path, str]:
    """A ``git archive`` of ``blade_cam/`` at ``rev`` (in /tmp) and its short commit."""
    full = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "--short", rev],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    dest = Path("/tmp/blade_cam_bench_src") / full
    if not (dest / "blade_cam" / "__init__.py").exists():
        dest.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(
            ["git", "-C", str(REPO), "archive", full, "blade_cam"], capture_output=True, check=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest, full


def _csv(s: str) -> list[str]:
    return [x for x in s.split(",") if x]


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="small", help="e.g. small,default ('' : none)")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--presets", default="paper")
    ap.add_argument("--nominals", default="default", help=f"of {NOMINALS + FOREIGN}")
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--methods", default="default", help=f"matrix methods, of {METHODS}")
    ap.add_argument("--peers", default="", help="peer methods on the peer cases, e.g. paper,amberg")
    ap.add_argument("--peer-sizes", default=None, help="default: --sizes")
    ap.add_argument("--peer-seeds", default="0")
    ap.add_argument("--peer-presets", default="paper")
    ap.add_argument("--peer-nominals", default="default")
    ap.add_argument("--amberg-steps", type=int, default=3)
    ap.add_argument("--cache", default=str(DEFAULT_CACHE), help="JSON-lines row cache")
    ap.add_argument("--resume", action="store_true", help="skip rows already in the cache")
    ap.add_argument("--deadline", default=None, help="HH:MM UTC: start no row after it")
    ap.add_argument("--code", default=None, help="run the engine of this git revision")
    ap.add_argument("--report", action="store_true", help="only print the tables of the cache")
    ap.add_argument("--no-report", action="store_true", help="do not print them after the run")
    ap.add_argument("--report-code", default=None, help="code hash or commit (default: the run's)")
    ap.add_argument("--baseline", default=None, help="commit whose default rows are a peer")
    ap.add_argument("--sweep", default="", help="scan sizes of the timing rows, e.g. 200000")
    ap.add_argument("--rotor37", default=str(ROTOR37), help="Rotor 37 sections folder")
    args = ap.parse_args(argv)
    args.sizes, args.presets, args.nominals = (
        _csv(args.sizes),
        _csv(args.presets),
        _csv(args.nominals),
    )
    args.kinds, args.methods, args.peers = _csv(args.kinds), _csv(args.methods), _csv(args.peers)
    args.peer_sizes = args.sizes if args.peer_sizes is None else _csv(args.peer_sizes)
    args.peer_presets, args.peer_nominals = _csv(args.peer_presets), _csv(args.peer_nominals)
    args.seeds = [int(x) for x in _csv(args.seeds)]
    args.peer_seeds = [int(x) for x in _csv(args.peer_seeds)]
    args.sweep = [int(x) for x in _csv(args.sweep)]
    for name, vals, allowed in (
        ("--kinds", args.kinds, KINDS),
        ("--presets", args.presets + args.peer_presets, PRESETS),
        ("--nominals", args.nominals + args.peer_nominals, NOMINALS + FOREIGN),
        ("--methods/--peers", args.methods + args.peers, METHODS),
    ):
        bad = sorted(set(vals) - set(allowed))
        if bad:
            ap.error(f"{name}: unknown {', '.join(bad)} (expected of {', '.join(allowed)})")
    return args


def main(argv=None) -> None:
    args = parse_args(argv)
    global ROTOR37
    ROTOR37 = Path(args.rotor37)
    if args.code and not os.environ.get("BLADECAM_BENCH_COMMIT"):
        src, commit = snapshot(args.code)
        env = dict(os.environ, PYTHONPATH=str(src), BLADECAM_BENCH_COMMIT=commit)
        argv = sys.argv[1:] if argv is None else list(argv)
        os.execve(sys.executable, [sys.executable, __file__, *argv], env)
    cache = Cache(Path(args.cache))
    if not args.report:
        run_matrix(args, cache)
        if args.sweep:
            sweep(args.sweep)
    if args.report or not args.no_report:
        last = cache.rows[-1]["code"] if args.report and cache.rows else cache.code
        report(cache, args.report_code or last, args.baseline)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\npeak RSS of this process: {rss:.0f} MB")


if __name__ == "__main__":
    main()
