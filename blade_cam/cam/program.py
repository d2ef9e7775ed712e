"""Cutter-location programs: the tool tip and tool axis of every move, in the workpiece frame.

A :class:`ClProgram` is what the posts (G-code, CLDATA) consume and what the toolpath
importers produce. It is machine independent: positions are the ball-end tip in the
workpiece (scan) frame, in millimetres, and the tool axis is the unit vector from the tip
towards the spindle.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from blade_cam.cam.tools import BallEndMill
from blade_cam.errors import BladeCamInputError

__all__ = ["ClProgram", "Motion", "concatenate"]

#: Largest accepted deviation of ``|axis|`` from 1.
_UNIT_AXIS_TOLERANCE = 1e-6
#: Axes whose norm is closer to 1 than this are stored as given.
_RENORMALISE_ABOVE = 1e-9


class Motion(IntEnum):
    """Kind of a move: a rapid traverse (G0) or a feed move (G1)."""

    RAPID = 0
    FEED = 1


def _as_array(value, *, name: str, shape_tail: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        expected = "(k, " + ", ".join(str(s) for s in shape_tail) + ")" if shape_tail else "(k,)"
        raise BladeCamInputError(f"ClProgram.{name}: expected {expected} array, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise BladeCamInputError(f"ClProgram.{name}: contains NaN or infinite values")
    return arr


@dataclass(frozen=True, eq=False)
class ClProgram:
    """A cutter-location program in the workpiece frame.

    Parameters
    ----------
    tip : (k, 3) float
        Ball-end tip of each move (mm), workpiece frame.
    axis : (k, 3) float
        Unit tool axis of each move, from the tip towards the spindle.
    motion : (k,) int8
        :class:`Motion` of each move (``RAPID`` = 0, ``FEED`` = 1).
    feed_mm_per_min : (k,) float
        Feed of each move (mm/min); ignored for rapids but must be finite and >= 0, and
        > 0 for feed moves.
    tool : BallEndMill
        Cutter used by every move.
    name : str
        Program name (used as PARTNO / comment).

    Raises
    ------
    BladeCamInputError
        Wrong shapes, non-finite values, a non-unit axis, an unknown motion code or a
        non-positive feed on a feed move.
    """

    tip: np.ndarray
    axis: np.ndarray
    motion: np.ndarray
    feed_mm_per_min: np.ndarray
    tool: BallEndMill
    name: str = ""

    def __post_init__(self) -> None:
        tip = _as_array(self.tip, name="tip", shape_tail=(3,))
        axis = _as_array(self.axis, name="axis", shape_tail=(3,))
        feed = _as_array(self.feed_mm_per_min, name="feed_mm_per_min", shape_tail=())
        motion_raw = np.asarray(self.motion)
        if motion_raw.ndim != 1:
            raise BladeCamInputError(
                f"ClProgram.motion: expected (k,) array, got {motion_raw.shape}"
            )
        if motion_raw.size and not np.all(np.isin(motion_raw, (Motion.RAPID, Motion.FEED))):
            bad = int(np.flatnonzero(~np.isin(motion_raw, (Motion.RAPID, Motion.FEED)))[0])
            raise BladeCamInputError(
                f"ClProgram.motion: move {bad} has code {motion_raw[bad].item()!r}, expected 0 "
                "(RAPID) or 1 (FEED)"
            )
        motion = motion_raw.astype(np.int8)
        k = tip.shape[0]
        for name, arr in (
            ("axis", axis),
            ("motion", motion),
            ("feed_mm_per_min", feed),
        ):
            if arr.shape[0] != k:
                raise BladeCamInputError(
                    f"ClProgram.{name}: expected {k} entries (one per tip), got {arr.shape[0]}"
                )
        if k:
            norms = np.linalg.norm(axis, axis=1)
            off = np.abs(norms - 1.0) > _UNIT_AXIS_TOLERANCE
            if np.any(off):
                bad = int(np.flatnonzero(off)[0])
                raise BladeCamInputError(
                    f"ClProgram.axis: move {bad} has |axis| = {norms[bad]:.9g}, expected a "
                    "unit vector"
                )
            # Renormalise only where it changes something: axes read back from 9-decimal
            # CLDATA stay exactly as written (|1 - |a|| < 1e-9), so files round-trip.
            fix = np.abs(norms - 1.0) > _RENORMALISE_ABOVE
            if np.any(fix):
                axis = axis.copy()
                axis[fix] /= norms[fix, None]
            if np.any(feed < 0):
                bad = int(np.flatnonzero(feed < 0)[0])
                raise BladeCamInputError(
                    f"ClProgram.feed_mm_per_min: move {bad} has negative feed {feed[bad]}"
                )
            nofeed = (motion == Motion.FEED) & (feed <= 0)
            if np.any(nofeed):
                bad = int(np.flatnonzero(nofeed)[0])
                raise BladeCamInputError(
                    f"ClProgram.feed_mm_per_min: feed move {bad} has feed {feed[bad]}, expected > 0"
                )
        if not isinstance(self.tool, BallEndMill):
            raise BladeCamInputError(
                f"ClProgram.tool: expected a BallEndMill, got {type(self.tool).__name__}"
            )
        for arr in (tip, axis, motion, feed):
            arr.setflags(write=False)
        object.__setattr__(self, "tip", tip)
        object.__setattr__(self, "axis", axis)
        object.__setattr__(self, "motion", motion)
        object.__setattr__(self, "feed_mm_per_min", feed)
        object.__setattr__(self, "name", str(self.name))

    def __len__(self) -> int:
        return int(self.tip.shape[0])

    @property
    def n_moves(self) -> int:
        """Number of moves ``k``."""
        return len(self)

    def transformed(self, transform) -> ClProgram:
        """Return the program moved by a rigid transform ``x' = R x + t``.

        Parameters
        ----------
        transform : (4, 4) float
            Rigid transform; the tips get ``R x + t``, the axes ``R a``.

        Returns
        -------
        ClProgram
        """
        T = np.asarray(transform, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise BladeCamInputError(
                f"transform: expected a finite (4, 4) rigid transform, got shape {T.shape}"
            )
        R = T[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise BladeCamInputError("transform: the 3x3 block is not a rotation")
        return ClProgram(
            tip=self.tip @ R.T + T[:3, 3],
            axis=self.axis @ R.T,
            motion=self.motion.copy(),
            feed_mm_per_min=self.feed_mm_per_min.copy(),
            tool=self.tool,
            name=self.name,
        )

    def subset(self, mask_or_index) -> ClProgram:
        """Return the moves selected by a boolean mask or an index array, in that order."""
        idx = np.asarray(mask_or_index)
        return ClProgram(
            tip=self.tip[idx],
            axis=self.axis[idx],
            motion=self.motion[idx],
            feed_mm_per_min=self.feed_mm_per_min[idx],
            tool=self.tool,
            name=self.name,
        )

    def __add__(self, other: ClProgram) -> ClProgram:
        return concatenate([self, other])


def concatenate(programs, *, name: str | None = None) -> ClProgram:
    """Join programs one after the other.

    Parameters
    ----------
    programs : sequence of ClProgram
        At least one program; all must use the same tool (compared by equality).
    name : str, optional
        Name of the result; default the first program's name.

    Returns
    -------
    ClProgram
    """
    programs = list(programs)
    if not programs:
        raise BladeCamInputError("programs: expected at least one ClProgram")
    for i, p in enumerate(programs):
        if not isinstance(p, ClProgram):
            raise BladeCamInputError(f"programs[{i}]: expected ClProgram, got {type(p).__name__}")
        if p.tool != programs[0].tool:
            raise BladeCamInputError(
                f"programs[{i}]: uses a different tool than programs[0]; one program has one tool"
            )
    return ClProgram(
        tip=np.concatenate([p.tip for p in programs]).reshape(-1, 3),
        axis=np.concatenate([p.axis for p in programs]).reshape(-1, 3),
        motion=np.concatenate([p.motion for p in programs]).astype(np.int8),
        feed_mm_per_min=np.concatenate([p.feed_mm_per_min for p in programs]),
        tool=programs[0].tool,
        name=programs[0].name if name is None else name,
    )
