"""``MeshQuery.signed_distance(upper_bound=...)``: the exact query's sign, clipped.

The fixture is 17 faces of a decimated blade (helper Q's bench) round a crease vertex, and
three points 50-67 mm outside it (the blade's winding number there is 0): libigl's
``signed_distance`` read them as inside (-4 mm under a 4 mm bound), a rapid judged
colliding.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from blade_cam.geometry.closest_point import MeshQuery

DATA = Path(__file__).parent / "data"


def test_far_points_past_a_crease_keep_their_outside_sign():
    d = np.load(DATA / "igl_pseudonormal_sign_patch.npz")
    q = MeshQuery(d["vertices"], d["faces"])
    np.testing.assert_array_equal(q.signed_distance(d["points"], upper_bound=4.0), 4.0)
    assert np.all(q.closest(d["points"], signed=True).distance > 49.0)


def test_the_bound_only_clips_the_exact_signed_distance():
    m = trimesh.creation.icosphere(subdivisions=3, radius=10.0)
    q = MeshQuery(np.asarray(m.vertices), np.asarray(m.faces))
    P = np.random.default_rng(0).normal(0.0, 8.0, (4000, 3))
    exact = q.closest(P, signed=True).distance
    np.testing.assert_array_equal(q.signed_distance(P, upper_bound=1.5), np.clip(exact, -1.5, 1.5))
    r = np.linalg.norm(P, axis=1)
    clear = np.abs(r - 10.0) > 0.2  # off the facets' sag: the sphere's own side
    np.testing.assert_array_equal(np.sign(exact[clear]), np.sign(r - 10.0)[clear])
