import numpy as np
import pytest
import trimesh

from blade_cam.errors import BladeCamInputError
from blade_cam.inspection import comparison_table, deviation_report, labels_from_case
from blade_cam.regions import Region


def _sphere(r=5.0):
    m = trimesh.creation.icosphere(subdivisions=3, radius=r)
    return np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)


def test_translated_copy_gives_the_translation():
    V, F = _sphere()
    t = np.array([0.03, -0.04, 0.0])
    rep = deviation_report(V + t, V, F)
    assert rep.max_error_mm == pytest.approx(0.05, abs=1e-12)
    assert rep.mean_error_mm == pytest.approx(0.05, abs=1e-12)
    assert rep.vertex_stats["all"].rms_mm == pytest.approx(0.05, abs=1e-12)
    # A surface deviation is at most the vertex error.
    assert np.all(rep.surface_deviation <= rep.vertex_error + 1e-12)


def test_self_deviation_is_zero():
    V, F = _sphere()
    rep = deviation_report(V, V, F)
    assert rep.max_error_mm == 0.0
    assert rep.surface_stats["all"].max_mm == 0.0


def test_scaled_sphere_surface_deviation():
    r, eps = 5.0, 0.01
    V, F = _sphere(r)
    rep = deviation_report(V * (1 + eps), V, F, signed=True)
    # Vertices move radially by eps*r; the reference surface there is its own vertex.
    np.testing.assert_allclose(rep.surface_deviation, eps * r, rtol=1e-9)
    np.testing.assert_allclose(rep.vertex_error, eps * r, rtol=1e-9)
    inward = deviation_report(V * (1 - eps), V, F, signed=True)
    assert np.all(inward.surface_deviation < 0)
    # Inside, the nearest reference point may lie on a face: never farther than eps * r.
    assert 0.9 * eps * r < inward.surface_stats["all"].max_mm <= eps * r + 1e-12


def test_regions_and_damaged():
    V, F = _sphere()
    n = len(V)
    labels = np.where(V[:, 2] > 0, int(Region.TIP), int(Region.SUCTION)).astype(np.int8)
    damaged = V[:, 2] > 4.0
    model = V.copy()
    model[damaged] += [0.0, 0.0, 0.2]
    rep = deviation_report(model, V, F, labels=labels, damaged=damaged)
    assert rep.vertex_stats["damaged"].max_mm == pytest.approx(0.2)
    assert rep.vertex_stats["damaged"].count == damaged.sum()
    assert rep.vertex_stats["SF"].max_mm == 0.0
    assert "PF" not in rep.vertex_stats
    d = rep.to_dict()
    assert d["vertex_error"]["tip"]["max_mm"] == pytest.approx(0.2)
    assert d["n_vertices"] == n
    table = rep.as_table("Constructed deformed model")
    assert "Max error (mm)" in table and "damaged max error (mm)" in table
    assert "0.200" in table


def test_comparison_table_columns():
    V, F = _sphere()
    r1 = deviation_report(V + [0.55, 0, 0], V, F)
    r2 = deviation_report(V + [0.06, 0, 0], V, F)
    table = comparison_table({"Nominal model": r1, "Constructed deformed model": r2})
    lines = table.splitlines()
    assert "Nominal model" in lines[0] and "Constructed deformed model" in lines[0]
    assert lines[1].split()[-2:] == ["0.550", "0.060"]
    assert lines[2].startswith("Average error (mm)")


def test_labels_from_case():
    doc = {"labels": {"damaged": [0, 2], "LE": [0, 1], "TE": [2], "SF": [3]}}
    labels, damaged = labels_from_case(doc, 5)
    np.testing.assert_array_equal(labels, [3, 3, 4, 1, -1])
    np.testing.assert_array_equal(damaged, [True, False, True, False, False])
    with pytest.raises(BladeCamInputError, match="unknown label 'XX'"):
        labels_from_case({"labels": {"XX": [0]}}, 5)
    with pytest.raises(BladeCamInputError, match="refers to vertex 9"):
        labels_from_case({"labels": {"LE": [9]}}, 5)
    with pytest.raises(BladeCamInputError, match="'labels' object"):
        labels_from_case({}, 5)


def test_bad_inputs():
    V, F = _sphere()
    with pytest.raises(BladeCamInputError, match=rf"\({len(V)} vertices\), got {len(V) - 1}"):
        deviation_report(V[:-1], V, F)
    with pytest.raises(BladeCamInputError, match="labels: expected shape"):
        deviation_report(V, V, F, labels=np.zeros(3, dtype=np.int8))
    with pytest.raises(BladeCamInputError, match="unknown region values"):
        deviation_report(V, V, F, labels=np.full(len(V), 9, dtype=np.int8))
    with pytest.raises(BladeCamInputError, match="damaged: expected a boolean"):
        deviation_report(V, V, F, damaged=np.zeros(len(V)))
    with pytest.raises(BladeCamInputError, match="reports: expected at least one"):
        comparison_table({})
