"""The benchmark matrix's bookkeeping: targets, run order, resumable row cache (no fits)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_reconstruction.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_reconstruction", _PATH)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def _row(**kw):
    row = {
        "status": "ok",
        "intact_max": 0.01,
        "rebuilt_max": 0.03,
        "mean": 0.0025,
        "back_max": 0.02,
        "offset": 0.019,
        "true_offset": 0.02,
    }
    row.update(kw)
    return row


def test_verdict_names_each_missed_target(bench):
    assert bench.verdict("dent", _row()) == []
    assert bench.verdict("dent", _row(intact_max=0.021, back_max=0.05)) == [
        "intact_max",
        "back_max",
    ]
    assert bench.verdict("dent", _row(offset=0.0)) == ["offset"]
    assert bench.verdict("dent", _row(offset=None)) == []  # a method without an offset
    assert bench.verdict("dent", {"status": "error"}) == ["error"]


def test_verdict_family_has_its_own_targets(bench):
    # 0.025 mm intact passes the family (<= 0.03) but 0.0025 mean does not (<= 0.002)
    assert bench.verdict("family", _row(intact_max=0.025)) == ["mean"]
    assert bench.verdict("family", _row(mean=0.0015, rebuilt_max=0.035)) == ["rebuilt_max"]


def test_plan_runs_small_seeds_before_default_size_and_peers_last(bench):
    args = bench.parse_args(
        "--sizes small,default --seeds 0,1 --kinds dent,fem --peers paper".split()
    )
    order = [(s.size, s.seed, s.kind, m) for s, m in bench.plan(args)]
    assert order[:4] == [
        ("small", 0, "dent", "default"),
        ("small", 0, "fem", "default"),
        ("small", 1, "dent", "default"),
        ("small", 1, "fem", "default"),
    ]
    assert order[4][0] == "default"
    assert [m for *_, m in order[-4:]] == ["paper"] * 4
    assert len(order) == 2 * 2 * 2 + 2 * 2


def test_cache_resumes_rows_of_the_same_code_only(bench, tmp_path):
    path = tmp_path / "rows.jsonl"
    cache = bench.Cache(path)
    cache.add(
        {
            "key": "dent/paper/default/small/0",
            "method": "default",
            "code": cache.code,
            "commit": "x",
            "status": "ok",
        }
    )
    cache.add(
        {
            "key": "fem/paper/default/small/0",
            "method": "default",
            "code": "other",
            "commit": "y",
            "status": "ok",
        }
    )
    again = bench.Cache(path)
    assert len(again.rows) == 2
    assert again.done("dent/paper/default/small/0", "default")
    assert not again.done("fem/paper/default/small/0", "default")
    assert not again.done("dent/paper/default/small/0", "paper")
    assert again.find("fem/paper/default/small/0", "default", code=None)["commit"] == "y"


def test_unknown_kind_is_refused(bench):
    with pytest.raises(SystemExit):
        bench.parse_args(["--kinds", "dent,bogus"])


def _tube_case(stretch_mm: float):
    """An open elliptic tube as a case: truth = nominal + a span stretch + a bend, in a
    shifted and turned scan frame (the scoring works in the scan frame)."""
    from types import SimpleNamespace

    from blade_cam.geometry.rigid import apply_transform

    ang = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    z = np.linspace(0.0, 30.0, 16)
    V = np.array([(10.0 * np.cos(a), 1.2 * np.sin(a), h) for h in z for a in ang])
    F = []
    for j in range(len(z) - 1):
        for i in range(len(ang)):
            a, b = j * len(ang) + i, j * len(ang) + (i + 1) % len(ang)
            F += [(a, b, b + len(ang)), (a, b + len(ang), a + len(ang))]
    X = V.copy()
    X[:, 2] += stretch_mm * V[:, 2] / 30.0
    X[:, 1] += 0.1 * (V[:, 2] / 30.0) ** 3  # a bend across the span stays in the truth
    c, s = np.cos(0.4), np.sin(0.4)
    blade_to_scan = np.array([[c, -s, 0, 5.0], [s, c, 0, -2.0], [0, 0, 1, 1.0], [0, 0, 0, 1]])
    case = SimpleNamespace(
        nominal_vertices=V,
        nominal_faces=np.array(F),
        reference_vertices=apply_transform(blade_to_scan, X),
        scan_to_blade=np.linalg.inv(blade_to_scan),
        damaged=V[:, 2] > 25.0,
        parameters={"span_mm": 30.0},
    )
    return case, blade_to_scan, V, X


def test_score_leaves_the_span_stretch_out_and_keeps_the_raw_figures(bench):
    from blade_cam.geometry.rigid import apply_transform

    case, to_scan, V, X = _tube_case(0.02)
    no_stretch = X.copy()
    no_stretch[:, 2] = V[:, 2]
    s = bench.score(case, apply_transform(to_scan, no_stretch))  # the model without stretch
    assert s["stretch_removed"]
    assert s["rebuilt_max"] < 1e-9 and s["back_max"] < 1e-9
    # the truth's top rim stands 0.02 mm above the model's: only truth->model sees it
    assert s["truth_to_model_raw"] > 0.015 and s["rebuilt_raw"] >= s["rebuilt_max"]


def test_score_of_a_truth_without_span_motion_is_the_raw_score(bench):
    from blade_cam.geometry.rigid import apply_transform

    case, to_scan, V, X = _tube_case(0.0)
    model = apply_transform(to_scan, V)  # the nominal: off by the bend
    s = bench.score(case, model)
    assert bench.stretch_free_truth(case) is None
    for k, raw in (
        ("intact_max", "intact_raw"),
        ("rebuilt_max", "rebuilt_raw"),
        ("back_max", "truth_to_model_raw"),
        ("mean", "mean_raw"),
    ):
        assert s[k] == s[raw]
    assert s["rebuilt_max"] > 0.05
