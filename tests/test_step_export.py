"""The deformed blade as STEP: the nominal B-rep refitted to a displacement field."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.io import read_mesh
from blade_cam.reconstruction.step_export import write_deformed_step
from blade_cam.tolerances import STEP_EXPORT

sys.path.insert(0, str(Path(__file__).resolve().parent / "freecad"))

import harness  # noqa: E402

#: Box 20 x 10 x 6 with a cylinder r = 3 on top (z 3 .. 18): planes and a periodic,
#: rational cylinder face after NURBS conversion.
_Z0, _Z1 = -3.0, 18.0

_FREECAD_READ = """
import json, os
import Part
s = Part.read(os.environ["STEP_IN"])
with open(os.environ["RESULT"], "w") as f:
    json.dump({"solids": len(s.Solids), "valid": s.isValid(), "closed": s.isClosed(),
               "volume": s.Volume}, f)
"""


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    import cadquery as cq

    d = tmp_path_factory.mktemp("step")
    solid = cq.Workplane().box(20, 10, 6).faces(">Z").workplane().circle(3).extrude(15).val()
    cq.exporters.export(solid, str(d / "nominal.step"), exportType="STEP")
    V, F = read_mesh(d / "nominal.step", step_tolerance_mm=0.005)
    return d, V, F


def _bend_twist(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Rigid ``T`` after a non-affine field: 0.5 mm bend (square of z) and a 1° twist."""
    s = (V[:, 2] - _Z0) / (_Z1 - _Z0)
    a = np.deg2rad(1.0) * s
    W = V.copy()
    W[:, 0] = np.cos(a) * V[:, 0] - np.sin(a) * V[:, 1] + 0.5 * s**2
    W[:, 1] = np.sin(a) * V[:, 0] + np.cos(a) * V[:, 1]
    return W @ T[:3, :3].T + T[:3, 3]


@pytest.fixture(scope="module")
def deformed(nominal):
    d, V, F = nominal
    T = np.eye(4)
    T[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [5.0, -2.0, 1.0]
    V_def = _bend_twist(V, T)
    res = write_deformed_step(
        d / "deformed.step", d / "nominal.step", V, V_def, F, nominal_to_scan=T
    )
    return d / "deformed.step", res, V_def, T


def _volume(shape) -> float:
    """Volume by adaptive integration (``Shape.Volume()``'s fixed Gauss order is coarse)."""
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape.wrapped, props, 1e-6, True)
    return props.Mass()


def _distances(V_a, F_a, V_b, F_b) -> tuple[float, float]:
    d1 = np.abs(MeshQuery(V_b, F_b).closest(V_a).distance)
    d2 = np.abs(MeshQuery(V_a, F_a).closest(V_b).distance)
    return float(d1.max()), float(d2.max())


def test_non_affine_field_gives_one_valid_solid_within_0_01_mm(nominal, deformed):
    import cadquery as cq

    _, V, F = nominal
    step, res, V_def, T = deformed
    assert res.valid and res.n_faces == 8
    assert res.fit_max_mm <= STEP_EXPORT.fit_tolerance_mm
    assert res.max_edge_tolerance_mm <= 2 * STEP_EXPORT.fit_tolerance_mm
    shapes = cq.importers.importStep(str(step))
    assert len(shapes.solids().vals()) == 1 and shapes.val().isValid()
    # a rigid motion and a twist keep the volume; the bend shears it (volume kept too)
    nominal_volume = 20 * 10 * 6 + np.pi * 9 * 15
    assert _volume(shapes.val()) == pytest.approx(nominal_volume, rel=2e-4)
    V2, F2 = read_mesh(step, step_tolerance_mm=0.005)
    # both ways, two tessellations at 0.005 mm each; poles moved by the field AT the
    # poles (the first version) were 0.025 mm off here
    assert max(_distances(V2, F2, V_def, F)) < 0.01
    rigid = V @ T[:3, :3].T + T[:3, 3]
    assert max(_distances(V2, F2, rigid, F)) > 0.4  # the residual field was applied


@pytest.mark.freecad
def test_freecad_reads_one_valid_closed_solid(deformed, tmp_path):
    exe = harness.require("freecadcmd")
    step, _, _, _ = deformed
    script, result = tmp_path / "read.py", tmp_path / "read.json"
    script.write_text(_FREECAD_READ)
    env = dict(os.environ, STEP_IN=str(step), RESULT=str(result), HOME=str(tmp_path))
    proc = subprocess.run(
        [*exe.split(), str(script)], env=env, capture_output=True, text=True, timeout=300
    )
    assert result.exists(), proc.stdout[-2000:] + proc.stderr[-2000:]
    r = json.loads(result.read_text())
    assert (r["solids"], r["valid"], r["closed"]) == (1, True, True)
    # FreeCAD's Shape.Volume integrates at a fixed Gauss order: 0.2 % high here
    assert r["volume"] == pytest.approx(20 * 10 * 6 + np.pi * 9 * 15, rel=5e-3)


def test_refit_surface_evaluation_matches_opencascade():
    """The array evaluation the fit uses equals OCCT's on a periodic rational surface."""
    import cadquery as cq
    from OCP.BRep import BRep_Tool
    from OCP.BRepBuilderAPI import BRepBuilderAPI_NurbsConvert

    from blade_cam.reconstruction.step_export import _evaluate, _Spline

    cyl = cq.Solid.makeCylinder(3.0, 10.0)
    nurbs = BRepBuilderAPI_NurbsConvert(cyl.wrapped, True).Shape()
    face = next(f for f in cq.Shape.cast(nurbs).Faces() if f.geomType() != "PLANE")
    bs = BRep_Tool.Surface_s(face.wrapped).Copy()
    assert bs.IsUPeriodic() and (bs.IsURational() or bs.IsVRational())
    bs.IncreaseDegree(3, 3)
    bs.SetUNotPeriodic()
    u0, u1, v0, v1 = bs.Bounds()
    rng = np.random.default_rng(0)
    uv = np.c_[rng.uniform(u0, u1, 40), rng.uniform(v0, v1, 40)]
    expected = np.array([bs.Value(u, v).Coord() for u, v in uv])
    np.testing.assert_allclose(_evaluate(_Spline.of(bs), uv), expected, atol=1e-9)
    np.testing.assert_allclose(np.hypot(expected[:, 0], expected[:, 1]), 3.0, atol=1e-9)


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
