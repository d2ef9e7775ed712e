"""Tests of blade_cam.cam.program (ClProgram, Motion, concatenate)."""

import numpy as np
import pytest

from blade_cam.cam.program import ClProgram, Motion, concatenate
from blade_cam.cam.tools import BallEndMill, default_tool
from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.rigid import rotation_about_axis


def _program(k=5, seed=0, tool=None):
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=(k, 3))
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    motion = np.ones(k, np.int8)
    motion[0] = Motion.RAPID
    feed = np.where(motion == Motion.FEED, 900.0, 0.0)
    return ClProgram(rng.normal(size=(k, 3)) * 10, axis, motion, feed, tool or default_tool())


def test_motion_codes():
    assert Motion.RAPID == 0 and Motion.FEED == 1


def test_program_arrays_are_validated_and_read_only():
    p = _program()
    assert len(p) == 5 and p.n_moves == 5
    assert p.tip.dtype == np.float64 and p.motion.dtype == np.int8
    np.testing.assert_allclose(np.linalg.norm(p.axis, axis=1), 1.0)
    with pytest.raises(ValueError):
        p.tip[0, 0] = 1.0


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"tip": np.zeros((5, 2))}, r"tip: expected \(k, 3\)"),
        ({"axis": np.zeros((4, 3)) + [0, 0, 1]}, "axis: expected 5 entries"),
        ({"axis": np.tile([0, 0, 2.0], (5, 1))}, r"move 0 has \|axis\| = 2"),
        ({"tip": np.full((5, 3), np.nan)}, "tip: contains NaN"),
        ({"motion": np.array([0, 1, 2, 1, 1])}, "move 2 has code 2"),
        ({"feed_mm_per_min": np.array([0, 900, 0, 900, 900.0])}, "feed move 2 has feed 0"),
        ({"feed_mm_per_min": np.array([-1, 900, 9, 900, 900.0])}, "move 0 has negative feed"),
        ({"tool": "ball"}, "tool: expected a BallEndMill"),
    ],
)
def test_program_rejects_bad_input(change, match):
    p = _program()
    kw = dict(
        tip=p.tip, axis=p.axis, motion=p.motion, feed_mm_per_min=p.feed_mm_per_min, tool=p.tool
    )
    kw.update(change)
    with pytest.raises(BladeCamInputError, match=match):
        ClProgram(**kw)


def test_transformed_applies_rotation_and_translation():
    p = _program(k=7, seed=3)
    T = np.eye(4)
    T[:3, :3] = rotation_about_axis(np.array([1.0, 2.0, 3.0]) / np.sqrt(14), 0.7)
    T[:3, 3] = [5.0, -2.0, 9.0]
    q = p.transformed(T)
    np.testing.assert_allclose(q.tip, p.tip @ T[:3, :3].T + T[:3, 3], atol=1e-12)
    np.testing.assert_allclose(q.axis, p.axis @ T[:3, :3].T, atol=1e-12)
    # Distances between tips and angles between axes are preserved.
    np.testing.assert_allclose(
        np.linalg.norm(np.diff(q.tip, axis=0), axis=1),
        np.linalg.norm(np.diff(p.tip, axis=0), axis=1),
    )
    back = q.transformed(np.linalg.inv(T))
    np.testing.assert_allclose(back.tip, p.tip, atol=1e-12)
    np.testing.assert_array_equal(back.motion, p.motion)


def test_transformed_refuses_non_rigid():
    with pytest.raises(BladeCamInputError, match="not a rotation"):
        _program().transformed(np.diag([2.0, 1, 1, 1]))
    with pytest.raises(BladeCamInputError, match=r"\(4, 4\)"):
        _program().transformed(np.eye(3))


def test_concatenate_and_subset():
    a, b = _program(3, 1), _program(4, 2)
    c = concatenate([a, b], name="both")
    assert len(c) == 7 and c.name == "both"
    np.testing.assert_array_equal(c.tip[3:], b.tip)
    np.testing.assert_array_equal((a + b).motion, c.motion)
    s = c.subset(np.array([6, 0]))
    np.testing.assert_array_equal(s.tip, [b.tip[3], a.tip[0]])


def test_concatenate_rejects_mixed_tools_and_empty():
    other = BallEndMill(diameter_mm=4.0, flute_length_mm=8.0, shank_diameter_mm=4.0)
    with pytest.raises(BladeCamInputError, match=r"programs\[1\]: uses a different tool"):
        concatenate([_program(), _program(tool=other)])
    with pytest.raises(BladeCamInputError, match="at least one"):
        concatenate([])
