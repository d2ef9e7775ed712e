"""The deposit mask grown by the nominal's facets (``pipeline._grown_by_facets``)."""

from __future__ import annotations

import numpy as np

from blade_cam.reconstruction.pipeline import _grown_by_facets


def test_the_mask_grows_to_every_point_on_a_facet_touching_a_masked_point():
    # a strip of 6 triangles over the vertices 0..7 (two rows of four)
    F = np.array([[0, 1, 4], [1, 5, 4], [1, 2, 5], [2, 6, 5], [2, 3, 6], [3, 7, 6]])
    face = np.array([0, 0, 1, 2, 3, 4, 5, 5])  # each point's closest facet
    # the strip's vertices on a 2 mm grid: every facet longer than a 1 mm margin
    V = np.array([[2.0 * (i % 4), 2.0 * (i // 4), 0.0] for i in range(8)])
    mask = np.zeros(8, dtype=bool)
    mask[0] = True  # a deposit point on facet 0 (vertices 0, 1, 4)
    out = _grown_by_facets(mask, V, F, face, 1.0)
    # facets 1 and 2 share vertex 1 or 4 with facet 0; facets 3..5 share none
    np.testing.assert_array_equal(out, [True, True, True, True, False, False, False, False])
    assert not _grown_by_facets(np.zeros(8, dtype=bool), V, F, face, 1.0).any()


def test_facets_shorter_than_the_margin_do_not_grow_the_mask():
    # the same strip at 0.5 mm: the metric margin (1 mm) already covers a facet's width
    F = np.array([[0, 1, 4], [1, 5, 4], [1, 2, 5], [2, 6, 5], [2, 3, 6], [3, 7, 6]])
    face = np.array([0, 0, 1, 2, 3, 4, 5, 5])
    V = np.array([[0.5 * (i % 4), 0.5 * (i // 4), 0.0] for i in range(8)])
    mask = np.zeros(8, dtype=bool)
    mask[0] = True
    np.testing.assert_array_equal(_grown_by_facets(mask, V, F, face, 1.0), mask)
