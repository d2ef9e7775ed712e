"""The deformed blade as STEP: the nominal B-rep mapped through a displacement field."""

from __future__ import annotations

import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.io import read_mesh
from blade_cam.reconstruction.step_export import write_deformed_step


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    import cadquery as cq

    d = tmp_path_factory.mktemp("step")
    solid = cq.Workplane().box(20, 10, 6).faces(">Z").workplane().circle(3).extrude(15).val()
    cq.exporters.export(solid, str(d / "nominal.step"), exportType="STEP")
    V, F = read_mesh(d / "nominal.step", step_tolerance_mm=0.01)
    return d, V, F


def _two_way(V_a, F_a, V_b, F_b) -> float:
    d1 = np.abs(MeshQuery(V_b, F_b).closest(V_a).distance)
    d2 = np.abs(MeshQuery(V_a, F_a).closest(V_b).distance)
    return float(max(d1.max(), d2.max()))


def test_rigid_plus_shear_field_gives_the_mapped_solid(nominal):
    import cadquery as cq

    d, V, F = nominal
    T = np.eye(4)
    T[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [5.0, -2.0, 1.0]
    shear = np.zeros_like(V)
    shear[:, 0] = 0.02 * V[:, 2]  # a smooth (affine) residual field on top of the rigid fit
    V_def = V @ T[:3, :3].T + T[:3, 3] + shear @ T[:3, :3].T
    res = write_deformed_step(
        d / "deformed.step", d / "nominal.step", V, V_def, F, nominal_to_scan=T
    )
    assert res.valid and res.n_faces >= 7
    shapes = cq.importers.importStep(str(d / "deformed.step"))
    assert len(shapes.solids().vals()) == 1 and shapes.val().isValid()
    V2, F2 = read_mesh(d / "deformed.step", step_tolerance_mm=0.01)
    assert _two_way(V2, F2, V_def, F) < 0.03  # two tessellations at 0.01 mm each
    assert _two_way(V2, F2, V @ T[:3, :3].T + T[:3, 3], F) > 0.2  # the residual was applied


def test_step_output_needs_a_step_nominal(nominal, tmp_path):
    d, V, F = nominal
    with pytest.raises(BladeCamInputError, match="a STEP output needs a STEP nominal"):
        write_deformed_step(tmp_path / "x.step", tmp_path / "n.ply", V, V, F)
    with pytest.raises(BladeCamInputError, match=r"expected a \.step or \.stp output"):
        write_deformed_step(tmp_path / "x.ply", d / "nominal.step", V, V, F)
    assert not (tmp_path / "x.step").exists()


def test_cli_step_output_refused_up_front_for_a_mesh_nominal(tmp_path, capsys):
    from blade_cam.cli.main import main
    from blade_cam.io import write_mesh, write_points

    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    write_mesh(tmp_path / "n.ply", V, np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]))
    write_points(tmp_path / "s.xyz", V)
    code = main(
        [
            "reconstruct",
            str(tmp_path / "n.ply"),
            str(tmp_path / "s.xyz"),
            "-o",
            str(tmp_path / "d.step"),
        ]
    )
    assert code == 2
    assert "a STEP output (d.step) needs a STEP nominal" in capsys.readouterr().err
    assert not (tmp_path / "d.step").exists()
