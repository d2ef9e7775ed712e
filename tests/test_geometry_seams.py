"""Seams and triangle soups of a nominal: merged for the fit, the given vertices kept."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from blade_cam.geometry.seams import weld_seams
from blade_cam.io.mesh_io import read_mesh
from blade_cam.io.points_io import read_points
from blade_cam.reconstruction import reconstruct


def _cube():
    V = np.array(
        [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]],
        dtype=float,
    )
    F = np.array(
        [
            [0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
            [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7],
        ]
    )  # fmt: skip
    return V, F


def _soup(V, F):
    return V[F].reshape(-1, 3), np.arange(3 * len(F)).reshape(-1, 3)


def test_a_triangle_soup_welds_back_to_the_closed_mesh():
    V, F = _cube()
    Vs, Fs = _soup(V, F)
    w = weld_seams(Vs, Fs)
    assert len(w.vertices) == 8 and len(w.faces) == 12 and w.merged == 36 - 8
    np.testing.assert_array_equal(w.vertices[w.to_welded], Vs)  # the way back is exact
    # Same connectivity as the cube (vertices renumbered in order of appearance).
    key = {tuple(v): i for i, v in enumerate(V)}
    renum = np.array([key[tuple(v)] for v in w.vertices])
    np.testing.assert_array_equal(np.sort(renum[w.faces], axis=1), np.sort(F, axis=1))


def test_a_closed_mesh_and_touching_closed_shells_are_left_alone():
    V, F = _cube()
    assert weld_seams(V, F).merged == 0
    # Two closed cubes sharing a corner point: no boundary, nothing to merge.
    V2 = np.vstack([V, V + 1.0])
    F2 = np.vstack([F, F + 8])
    w = weld_seams(V2, F2)
    assert w.merged == 0 and len(w.vertices) == 16
    np.testing.assert_array_equal(w.to_welded, np.arange(16))


def test_only_coincident_boundary_vertices_merge():
    V, F = _cube()
    # Cut the cube open along one seam: faces 0..5 keep vertex 2, faces 6.. use a copy.
    Vc = np.vstack([V, V[2:3]])
    Fc = F.copy()
    Fc[6:][Fc[6:] == 2] = 8
    w = weld_seams(Vc, Fc)
    assert w.merged == 1 and len(w.vertices) == 8
    assert w.to_welded[8] == w.to_welded[2]
    # A copy 1 um away is a different point at the default tolerance.
    Vf = Vc.copy()
    Vf[8] += 1e-3
    assert weld_seams(Vf, Fc).merged == 0


@settings(max_examples=60, deadline=None)
@given(
    repeats=st.lists(st.tuples(st.integers(0, 11), st.booleans(), st.integers(0, 12)), max_size=12),
    collapsed=st.lists(
        st.tuples(st.integers(0, 7), st.integers(0, 7), st.integers(0, 12)), max_size=6
    ),
)
def test_repeated_and_collapsed_triangles_are_dropped_for_the_fit(repeats, collapsed):
    """Any mix of repeats (either winding) and repeated-corner rows: the cube's 12 faces."""
    V, F = _cube()
    rows = [list(f) for f in F]
    for face, flip, at in repeats:  # a repeat goes after its first row
        first = next(i for i, r in enumerate(rows) if sorted(r) == sorted(F[face]))
        rows.insert(max(first + 1, at), list(F[face][::-1] if flip else F[face]))
    for a, b, at in collapsed:
        rows.insert(at, [a, a, b])
    w = weld_seams(V, np.array(rows))
    np.testing.assert_array_equal(w.faces, F)
    np.testing.assert_array_equal(w.vertices, V)
    assert w.merged == 0


@pytest.fixture(scope="module")
def tiny_clean(tiny_case_dir):
    V, F = read_mesh(tiny_case_dir / "nominal.ply")
    P = read_points(tiny_case_dir / "scan.ply")
    return V, F, P, reconstruct((V, F), P)


def test_a_nominal_with_repeated_and_collapsed_faces_reconstructs_as_the_clean_one(tiny_clean):
    """An STL-style export: 10 % of the triangles twice (half reversed), 5 % collapsed."""
    V, F, P, clean = tiny_clean
    rng = np.random.default_rng(0)
    k = rng.choice(len(F), len(F) // 10, replace=False)
    again = F[k].copy()
    again[::2] = again[::2, ::-1]
    bad = np.column_stack([F[k[::2], 0], F[k[::2], 0], F[k[::2], 1]])
    Fd = np.vstack([F, again, bad])
    rec = reconstruct((V, Fd), P)  # refused before: "cannot be wound consistently"
    np.testing.assert_array_equal(rec.faces, Fd)  # the given rows
    np.testing.assert_allclose(rec.vertices, clean.vertices, atol=1e-9)


def test_reconstruction_of_a_soup_nominal_matches_the_welded_one(tiny_clean):
    V, F, P, welded = tiny_clean
    Vs, Fs = _soup(V, F)
    soup = reconstruct((Vs, Fs), P)
    np.testing.assert_array_equal(soup.faces, Fs)  # the given topology, row for row
    assert soup.report["trust"]["merged_seam_vertices"] == len(Vs) - len(V)
    # Every soup vertex sits where the welded fit put its vertex: the same fit up to the
    # vertex order (the merged mesh numbers its vertices in order of appearance), 1 um.
    np.testing.assert_allclose(soup.vertices, welded.vertices[F].reshape(-1, 3), atol=0.005)
    # The copies of one vertex are one point of the output (no seam opens).
    orig = F.reshape(-1)
    first = np.full(len(V), -1)
    first[orig[::-1]] = np.arange(len(orig))[::-1]
    np.testing.assert_array_equal(soup.vertices, soup.vertices[first[orig]])
    # Labels agree but for a few ties at region borders that the vertex order breaks.
    assert np.mean(soup.labels == welded.labels[F].reshape(-1)) > 0.999


def test_the_cam_reads_a_soup_nominal_and_its_reconstruction_merged(tiny_case_dir):
    from blade_cam.cam.repair import deformed_model, read_nominal

    V, F = read_mesh(tiny_case_dir / "nominal.ply")
    Vs, Fs = _soup(V, F)
    Vn, Fn = read_nominal((Vs, Fs))
    assert len(Vn) == len(V) and len(Fn) == len(F)
    # A reconstruction written with the soup's topology (`reconstruct` keeps it) is taken.
    moved = Vs + np.array([0.0, 0.0, 0.01])
    Vd, rep = deformed_model(Vn, Fn, None, deformed=(moved, Fs))
    assert rep == {"given": "arrays"}
    np.testing.assert_allclose(Vd, Vn + [0.0, 0.0, 0.01], atol=1e-12)


def test_seam_copies_apart_in_their_last_bits_merge():
    # A soup of a 70 mm cube whose corner copies were computed apart (1e-6 mm jitter, the
    # float32 steps at 70 mm are 4e-6 mm): the exact 1e-7 mm grid merged none of them.
    V, F = _cube()
    Vs, Fs = _soup(70.0 * V, F)
    jitter = np.random.default_rng(0).normal(0.0, 1e-6, Vs.shape)
    w = weld_seams(Vs + jitter, Fs)
    assert len(w.vertices) == 8 and len(w.faces) == 12 and w.merged == 28
    assert np.abs(w.vertices[w.to_welded] - Vs).max() < 1e-5


def test_short_edges_and_their_neighbours_never_merge():
    # An open strip whose rim has an edge 1e-5 mm long at 70 mm (inside the float32
    # tolerance): its ends are joined by an edge, so they stay apart; a vertex 1e-5 mm
    # from a rim vertex whose shortest edge is 1e-5 mm stays apart too.
    V = np.array([[70, 0, 0], [70 + 1e-5, 0, 0], [70, 1, 0], [71, 1, 0]], dtype=float)
    F = np.array([[0, 1, 2], [1, 3, 2]])
    assert weld_seams(V, F).merged == 0
    V2 = np.vstack([V, [[70 - 1e-5, 0, 0], [69, 1, 0]]])
    F2 = np.vstack([F, [[4, 0, 5]]])
    assert weld_seams(V2, F2).merged == 0
