"""The CAM reads every nominal outward oriented: inward and mixed windings are turned round."""

import numpy as np
import trimesh

from blade_cam.cam.repair import deformed_model, oriented_nominal, read_inputs
from blade_cam.geometry.mesh_ops import signed_volume
from blade_cam.io import write_mesh


def two_shells():
    """A blade-like slab and a separate platform box (two closed, outward shells)."""
    a = trimesh.creation.box(extents=(30.0, 4.0, 60.0))
    a.apply_translation((0.0, 0.0, 32.0))
    b = trimesh.creation.box(extents=(40.0, 20.0, 4.0))
    m = trimesh.util.concatenate([a.subdivide(), b.subdivide()])
    return np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64), len(a.subdivide().faces)


def test_an_inward_shell_and_a_mixed_winding_are_made_outward():
    V, F, n_a = two_shells()
    same, n0 = oriented_nominal(V, F)
    assert n0 == 0 and np.array_equal(same, F)
    inward = F.copy()
    inward[n_a:] = inward[n_a:, ::-1]  # the platform shell faces inward
    out, n = oriented_nominal(V, inward)
    assert n == len(F) - n_a
    np.testing.assert_array_equal(np.sort(out, axis=1), np.sort(F, axis=1))
    assert signed_volume(V, out[:n_a]) > 0 and signed_volume(V, out[n_a:]) > 0
    everything = F[:, ::-1].copy()  # the whole mesh inward
    assert np.array_equal(oriented_nominal(V, everything)[0], F)
    rng = np.random.default_rng(3)
    mixed = F.copy()
    flip = rng.random(len(F)) < 0.4
    mixed[flip] = mixed[flip][:, ::-1]
    out, n = oriented_nominal(V, mixed)
    assert n == int(flip.sum())
    assert signed_volume(V, out[:n_a]) > 0 and signed_volume(V, out[n_a:]) > 0
    np.testing.assert_allclose(
        trimesh.Trimesh(V, out, process=False).face_normals,
        trimesh.Trimesh(V, F, process=False).face_normals,
        atol=1e-12,
    )


def test_repair_reads_an_inward_nominal_outward_and_accepts_its_deformed_model(tmp_path):
    V, F, _ = two_shells()
    write_mesh(tmp_path / "nominal.ply", V, F[:, ::-1])
    np.save(tmp_path / "scan.npy", V[:50])
    V_nom, F_read, P = read_inputs(tmp_path / "nominal.ply", tmp_path / "scan.npy")
    assert len(P) == 50
    np.testing.assert_array_equal(F_read, F)
    # A deformed model written with the file's (inward) winding is the same topology.
    V_def, _ = deformed_model(V_nom, F_read, P, deformed=(V + 0.1, F[:, ::-1]))
    np.testing.assert_allclose(V_def, V + 0.1)


def test_a_step_nominal_gives_deformed_step_in_the_repair_set(tmp_path, monkeypatch):
    """The wiring: the nominal STEP, both meshes and the rigid part of the fit are passed on.

    (The solid's accuracy is the exporter's, tests/test_step_export.py.)
    """
    import blade_cam.reconstruction.step_export as step_export
    from blade_cam.cam.repair import _SET_NAMES, deformed_step

    V, F, _ = two_shells()
    c, s = np.cos(0.3), np.sin(0.3)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [4.0, -1.0, 2.0]
    V_def = V @ T[:3, :3].T + T[:3, 3]
    calls = []

    def fake(path, nominal_step, V_nom, V_d, F_d, *, nominal_to_scan=None):
        calls.append((path, nominal_step, nominal_to_scan))
        return step_export.DeformedStep(shape=None, n_faces=6, n_poles=24, valid=True)

    monkeypatch.setattr(step_export, "write_deformed_step", fake)
    out = tmp_path / "deformed.step"
    # A deformed model given (no reconstruction report): the rigid part is fitted.
    rep = deformed_step(out, tmp_path / "n.step", V, V_def, F, {})
    assert rep["file"] == "deformed.step" and rep["valid"] is True and rep["n_faces"] == 6
    assert calls[0][:2] == (out, tmp_path / "n.step")
    np.testing.assert_allclose(calls[0][2], T, atol=1e-9)
    # From a reconstruction: its nominal_to_scan.
    deformed_step(out, tmp_path / "n.step", V, V_def, F, {"nominal_to_scan": np.eye(4).tolist()})
    np.testing.assert_array_equal(calls[1][2], np.eye(4))
    assert _SET_NAMES.match("deformed.step") and not _SET_NAMES.match("deformed.stp.txt")


def test_a_deformed_model_with_the_nominal_files_duplicate_faces_is_accepted(tmp_path):
    """``repair --deformed`` on a nominal with repeated triangles (STL exports): the reader
    drops them from the nominal, and the given model, written with the file's faces, is
    cleaned by the same rule (before: refused, "expected 6708 faces, got 7378")."""
    V, F, _ = two_shells()
    dup = np.vstack([F, F[::7], F[3::11, ::-1]])  # repeated, some the other way round
    write_mesh(tmp_path / "nominal.ply", V, dup)
    np.save(tmp_path / "scan.npy", V[:50])
    V_nom, F_read, P = read_inputs(tmp_path / "nominal.ply", tmp_path / "scan.npy")
    assert len(F_read) == len(F) and len(V_nom) == len(V)
    V_def, _ = deformed_model(V_nom, F_read, P, deformed=(V + 0.1, dup))
    np.testing.assert_allclose(V_def, V + 0.1)
