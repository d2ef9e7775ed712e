"""Tests of the NASA Rotor 37 blade: section loader, CadQuery solid, mesh, case."""

from pathlib import Path

import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.mesh_ops import (
    face_normals,
    is_closed,
    is_consistently_oriented,
    signed_volume,
)
from blade_cam.geometry.rigid import apply_transform
from blade_cam.regions import Region
from blade_cam.synth.airfoil import LoopLayout
from blade_cam.synth.blade_cad import PART_CAP, PART_PLATFORM, PART_PLATFORM_BOTTOM
from blade_cam.synth.case import SIZE_SPECS, make_case
from blade_cam.synth.rotor37 import (
    load_rotor37_sections,
    resample_section,
    rotor37_mesh,
    rotor37_solid,
)

REPO = Path(__file__).resolve().parents[1]
CANDIDATES = [REPO.parent / "shared" / "data" / "rotor37", Path("/work/shared/data/rotor37")]
FOLDER = next((p for p in CANDIDATES if (p / "R37_profile01.csv").is_file()), None)
pytestmark = pytest.mark.skipif(
    FOLDER is None, reason="Rotor 37 data not found in ../shared/data/rotor37 beside the repo"
)


@pytest.fixture(scope="module")
def mesh():
    return rotor37_mesh(FOLDER, resolution=SIZE_SPECS["tiny"][0])


def test_sections_are_read_in_mm():
    secs = load_rotor37_sections(FOLDER)
    assert len(secs) == 6 and all(s.shape == (301, 3) for s in secs)
    assert np.allclose(secs[0][0], [0.30697324, -20.9768896, 176.667508])  # BOM skipped, cm->mm
    radius = [s[:, 2].mean() for s in secs]
    assert np.all(np.diff(radius) > 0)  # hub to tip
    assert 170 < radius[0] < 190 and 240 < radius[-1] < 255


def test_loader_errors(tmp_path):
    with pytest.raises(BladeCamInputError, match="not found"):
        load_rotor37_sections(tmp_path / "none")
    with pytest.raises(BladeCamInputError, match="R37_profile01.csv: missing"):
        load_rotor37_sections(tmp_path)
    (tmp_path / "R37_profile01.csv").write_text("x,y,z\n1,2\n", encoding="utf-8")
    with pytest.raises(BladeCamInputError, match="R37_profile01.csv"):
        load_rotor37_sections(tmp_path)


def test_resampled_section_follows_the_table():
    sec = load_rotor37_sections(FOLDER)[2]
    layout = LoopLayout(60, 5)
    loop, frac, chord, _ = resample_section(sec, layout)
    assert loop.shape == (layout.n_points, 3)
    assert 40 < chord < 70
    from scipy.spatial import cKDTree

    # every resampled point is on the dense table polyline (within interpolation error)
    dense = np.vstack([np.linspace(sec[i], sec[i + 1], 20) for i in range(len(sec) - 1)])
    d, _ = cKDTree(dense).query(loop)
    assert d.max() < 0.05
    assert frac[0] == 0.0 and np.all(frac[layout.te_arc] == 1.0)


def test_mesh_is_closed_and_outward(mesh):
    m, span, info = mesh
    assert is_closed(m.faces) and is_consistently_oriented(m.faces)
    assert signed_volume(m.vertices, m.faces) > 0
    assert 60 < span < 85
    assert np.isclose(m.vertices[:, 2].min(), info["root_z_mm"] - 8.0)
    assert set(np.unique(m.labels)) == {int(r) for r in Region}
    n = face_normals(m.vertices, m.faces)
    v, f = m.vertices, m.faces
    top = (m.face_part == PART_PLATFORM) & np.all(v[f][:, :, 2] == info["root_z_mm"], axis=1)
    assert top.sum() > 100 and np.all(n[top, 2] > 0.99)
    assert np.all(n[m.face_part == PART_PLATFORM_BOTTOM, 2] < -0.99)
    assert np.all(n[m.face_part == PART_CAP, 2] > 0.5)  # the tip follows the conical casing


def test_solid_is_valid_and_close_to_the_mesh(mesh):
    cq = pytest.importorskip("cadquery")
    m, _, _ = mesh
    solid = rotor37_solid(FOLDER)
    assert solid.isValid()
    rng = np.random.default_rng(0)
    for i in rng.choice(np.flatnonzero(m.ring > 0), size=5, replace=False):
        assert solid.distance(cq.Vertex.makeVertex(*m.vertices[i])) < 0.02


def test_rotor37_case():
    case = make_case("paper", seed=1, size="tiny", rotor37=FOLDER)
    assert case.parameters["geometry"] == "rotor37"
    ref = apply_transform(case.scan_to_blade, case.reference_vertices)
    root_z = case.parameters["root_z_mm"]
    fixed = case.nominal_vertices[:, 2] <= root_z
    assert np.allclose(ref[fixed], case.nominal_vertices[fixed], atol=1e-9)
    e = np.linalg.norm(ref - case.nominal_vertices, axis=1)
    assert 0.3 < e.max() < 1.0
    assert case.damaged.sum() > 20 and case.deposit_excess_mm.max() <= 1.5 + 1e-9


def test_rotor37_case_files(tmp_path):
    from blade_cam.synth import read_case, write_case

    case = make_case("clean", seed=0, size="tiny", rotor37=FOLDER)
    out = write_case(case, tmp_path / "r37")
    back = read_case(out)
    assert np.array_equal(back.deposited_vertices, case.deposited_vertices)
    assert back.parameters["rotor37_folder"] == str(FOLDER.resolve())
    assert (out / "nominal.step").stat().st_size > 10_000
