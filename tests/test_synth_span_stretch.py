"""Span-wise stretch of a truth (synth.span_stretch): exact on analytic fields."""

import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.synth.span_stretch import span_stretch, without_span_stretch

SPAN = 40.0


def _tube(n_around: int = 48, n_up: int = 41):
    """An elliptic tube (semi-axes 12 and 1.5 mm, a blade-like section), z = 0..SPAN."""
    ang = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    z = np.linspace(0.0, SPAN, n_up)
    V = np.array([(12.0 * np.cos(a), 1.5 * np.sin(a), h) for h in z for a in ang])
    F = []
    for j in range(n_up - 1):
        for i in range(n_around):
            a, b = j * n_around + i, j * n_around + (i + 1) % n_around
            F += [(a, b, b + n_around), (a, b + n_around, a + n_around)]
    return V, np.array(F)


def test_a_pure_stretch_is_recovered_and_removed():
    V, F = _tube()
    s = V[:, 2] / SPAN
    a_true = 0.014 * (2 * s - s * s)  # an elastic stretch: slope largest at the root
    X = V.copy()
    X[:, 2] += a_true
    a = span_stretch(V, F, X, span_mm=SPAN)
    assert np.abs(a - a_true).max() < 1e-12
    np.testing.assert_allclose(without_span_stretch(V, F, X, span_mm=SPAN), V, atol=1e-12)


def test_tilts_and_motion_across_the_span_stay():
    V, F = _tube()
    s = V[:, 2] / SPAN
    X = V.copy()
    X[:, 2] += -0.0026 * s**3 * V[:, 0] - 0.011 * s**2 * V[:, 1]  # chord and thickness tilts
    X[:, 1] += 0.3 * s**3  # bending
    a = span_stretch(V, F, X, span_mm=SPAN)
    assert np.abs(a).max() < 1e-12
    np.testing.assert_allclose(without_span_stretch(V, F, X, span_mm=SPAN), X, atol=1e-12)


def test_stretch_plus_tilt_leaves_the_tilt():
    V, F = _tube()
    s = V[:, 2] / SPAN
    tilt = -0.0026 * s**3 * V[:, 0]
    X = V.copy()
    X[:, 2] += 0.01 * s + tilt
    out = without_span_stretch(V, F, X, span_mm=SPAN)
    np.testing.assert_allclose(out[:, 2] - V[:, 2], tilt, atol=1e-12)


def test_no_span_motion_is_exactly_nothing():
    V, F = _tube()
    X = V.copy()
    X[:, 0] += 0.2 * (V[:, 2] / SPAN) ** 3
    X[:, 2] += 1e-13  # the rounding of a frame change
    assert not span_stretch(V, F, X, span_mm=SPAN).any()
    assert np.array_equal(without_span_stretch(V, F, X, span_mm=SPAN), X)


def test_bad_input_is_refused():
    V, F = _tube(8, 4)
    with pytest.raises(BladeCamInputError, match="truth_vertices"):
        span_stretch(V, F, V[:-1], span_mm=SPAN)
    with pytest.raises(BladeCamInputError, match="span_mm"):
        span_stretch(V, F, V, span_mm=0.0)
