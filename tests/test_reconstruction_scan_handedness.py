"""A scan of the nominal's mirror image is refused after the fit; the nominal's own passes."""

import numpy as np
import pytest
import trimesh
from _geometry_fixtures import blade

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import sample_surface
from blade_cam.geometry.rigid import apply_transform, invert_transform, random_rigid_transform
from blade_cam.reconstruction.scan_handedness import check_handedness, mirror_fit
from blade_cam.registration.rigid_icp import RigidIcpConfig, rigid_icp


def _scan(V, F, T, seed=0):
    P = sample_surface(V, F, 4000, seed=seed)
    P += np.random.default_rng(seed).normal(0.0, 0.02, P.shape)
    return apply_transform(T, P)  # nominal frame -> scan frame


@pytest.mark.parametrize("platform", [(50.0, 35.0, 8.0), None])
def test_the_scan_of_the_mirror_image_is_refused_naming_it(platform):
    V, F, _ = blade(platform=platform)
    S = _scan(V * [1.0, -1.0, 1.0], F[:, ::-1], np.eye(4))  # the other hand
    config = RigidIcpConfig(max_iterations=40)
    pose = rigid_icp(S, MeshQuery(V, F), config=config).transform  # the best a fit finds
    given, mirrored = mirror_fit(V, F, S, pose)
    assert mirrored < 0.05 and given > 0.5  # a median read 0.031 on the platform's points
    with pytest.raises(BladeCamInputError, match=r"s\.xyz: the scan is of the nominal's mirror"):
        check_handedness(V, F, S, invert_transform(pose), name="s.xyz")


def test_the_nominal_s_own_scan_and_a_symmetric_part_pass():
    V, F, _ = blade(platform=(50.0, 35.0, 8.0))
    T = random_rigid_transform(np.random.default_rng(2), max_translation_mm=200.0)
    given, mirrored = mirror_fit(V, F, _scan(V, F, T), invert_transform(T))
    assert given < 0.03 and mirrored > 1.0
    check_handedness(V, F, _scan(V, F, T), T)
    # A part that is its own mirror image (an elliptic rod): both fits alike, no refusal.
    rod = trimesh.creation.cylinder(radius=1.0, height=60.0, sections=48)
    Vs, Fs = np.asarray(rod.vertices) * [12.0, 2.0, 1.0], np.asarray(rod.faces)
    S = _scan(Vs * [1.0, -1.0, 1.0], Fs[:, ::-1], T)
    given, mirrored = mirror_fit(Vs, Fs, S, invert_transform(T))
    assert mirrored == pytest.approx(given, rel=0.3)
    check_handedness(Vs, Fs, S, T)
