"""Independent sweep verification of a posted program against a truth mesh.

This is the acceptance check of a repair program, kept apart from the code that builds
and corrects it (:mod:`blade_cam.cam.gouge`): other sampling, another sign rule, another
direction of the question.

- **Poses** are sampled densely between the program's points: from a
  :class:`~blade_cam.cam.program.ClProgram` (or a CLDATA file) the tip moves linearly and
  the axis turns along the great circle (slerp); from the joint values of a posted G-code
  (LinuxCNC ``rs274``'s canonical moves) the joints move linearly, as the machine moves
  them, and every sub-step goes through :func:`blade_cam.cam.kinematics.forward`, so what
  is checked is what the machine does between the lines, not only the cutter locations.
- **Gouge**: the signed distance of every swept ball centre to the truth mesh from
  libigl's ``signed_distance`` with the winding-number sign (the gouge check uses
  pseudo-normals), ``r − d`` is the depth the ball reaches below the truth surface. The
  flutes (cylinder of the cutting radius up to the flute length) are included.
- **Material left**: the question asked from the surface: samples on the truth faces of
  the region (barycentric grid, ``surface_spacing_mm`` apart), each one's distance to the
  nearest swept feed ball centre minus ``r`` (k-d tree over the centres) is the material
  the sweep leaves there (negative: gouged).
- **Links**: every rapid's ball and the whole tool body (flutes, shank up to the holder
  face) of every pose, against the truth mesh and, optionally, the scanned stock: the
  deposit points **still there** when the rapid runs (a point is cut away at the first
  feed pose whose ball contains it; a rapid through deposit that an earlier pass removed
  passes through air). A rapid whose ball or body comes closer than ``clearance_mm`` is
  listed.

Sampling errors (documented bounds): ball centres ``step_fraction · r`` apart leave
cusps of ``(step_fraction · r)² / (8 r)`` (0.3 µm at the default for r = 3 mm) in the
material-left measure; the surface grid ``h`` apart misses a gouge's deepest point by at
most ``h² / (6 r)``; the body is sampled along its axis and between poses at a quarter of
the smaller tool radius.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from blade_cam.cam.gouge import slerp_axes
from blade_cam.cam.program import ClProgram, Motion
from blade_cam.cam.tools import BallEndMill
from blade_cam.errors import BladeCamInputError
from blade_cam.io.validation import as_mesh

__all__ = ["SweepReport", "sweep_poses", "sweep_verify"]

#: Queries per call of libigl's signed distance (memory bound).
_QUERY_CHUNK = 500_000
#: Clearances of the tool are exact up to this much beyond the required one (mm).
_LINK_REACH_MM = 5.0
#: Sliver of the flute cylinder left between the axis samples of the flute check (mm).
_FLUTE_SLIVER_MM = 0.001
#: Largest number of surface samples on the region (spacing grows to stay below).
_MAX_SURFACE_SAMPLES = 2_000_000


@dataclass(frozen=True)
class SweepPoses:
    """Densely sampled tool poses of a program.

    Attributes
    ----------
    move : (q,) int64
        Move (program point or G-code motion line) each pose belongs to: the pose lies on
        the way from the previous point to this one.
    tip, axis : (q, 3) float
        Tip and unit axis, workpiece frame.
    rapid : (q,) bool
        Whether the move is a rapid traverse.
    """

    move: np.ndarray
    tip: np.ndarray
    axis: np.ndarray
    rapid: np.ndarray


@dataclass(frozen=True)
class SweepReport:
    """What an independent sweep of a program does to the truth part (lengths in mm).

    Attributes
    ----------
    gouge_mm : float
        Deepest cut of the ball or flutes below the truth surface (0 if none).
    gouge_move : int
        Move of the deepest gouge (-1 if none).
    gouge_position : tuple of float
        Tip at the deepest gouge (NaNs if none).
    material_left_mm : float or None
        Largest material left on the region's surface samples (``None`` without a region;
        ``inf`` where a sample is farther than ``uncut_cap_mm`` from every feed ball).
    material_left_position : tuple of float
        Surface sample with the most material left.
    region_samples : int
        Surface samples measured on the region.
    uncut_fraction : float
        Fraction of the region samples with more than ``left_threshold_mm`` left.
    links_inside : tuple of int
        Rapid moves whose ball or tool body comes closer than ``clearance_mm`` to the part
        (truth mesh or deposit points).
    min_link_clearance_mm : float
        Smallest clearance of a rapid's ball or body (``inf`` without rapids; exact up to
        ``clearance_mm`` + 5 mm, capped there).
    body_hits : tuple of int
        Feed moves whose shank or holder face touches the part.
    min_body_clearance_mm : float
        Smallest clearance of the shank over all poses.
    n_poses : int
        Poses swept.
    n_moves : int
        Moves of the program.
    """

    gouge_mm: float
    gouge_move: int
    gouge_position: tuple
    material_left_mm: float | None
    material_left_position: tuple
    region_samples: int
    uncut_fraction: float
    links_inside: tuple
    min_link_clearance_mm: float
    body_hits: tuple
    min_body_clearance_mm: float
    n_poses: int
    n_moves: int

    def to_dict(self) -> dict:
        """Plain-dict form (JSON-ready except for infinities)."""
        d = dict(self.__dict__)
        d["gouge_position"] = list(self.gouge_position)
        d["material_left_position"] = list(self.material_left_position)
        d["links_inside"] = list(self.links_inside)
        d["body_hits"] = list(self.body_hits)
        return d


def _subdivide(length: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Move index and parameter ``u`` in (0, 1] of the sub-steps of every move."""
    count = np.maximum(1, np.ceil(length / step).astype(np.int64))
    move = np.repeat(np.arange(len(length)), count)
    first = np.r_[0, np.cumsum(count)[:-1]]
    u = (np.arange(int(count.sum())) - np.repeat(first, count) + 1) / np.repeat(count, count)
    return move, u


def _reach(tool: BallEndMill) -> float:
    """Distance from the tip to the farthest point of the tool on its axis (mm)."""
    return tool.overall_length_mm


def sweep_poses(program: ClProgram, *, step_mm: float, reach_mm: float | None = None) -> SweepPoses:
    """Poses of a cutter-location program every ``step_mm`` of tool motion.

    Tip linear, axis along the great circle; a move is cut so that no point of the tool
    within ``reach_mm`` of the tip moves more than ``step_mm`` between poses.

    Parameters
    ----------
    program : ClProgram
    step_mm : float
    reach_mm : float, optional
        Default the tool's overall length.

    Returns
    -------
    SweepPoses
    """
    tip, axis = program.tip, program.axis
    if len(tip) == 0:
        z = np.zeros((0, 3))
        return SweepPoses(np.zeros(0, np.int64), z, z, np.zeros(0, bool))
    reach = _reach(program.tool) if reach_mm is None else float(reach_mm)
    p0 = np.vstack([tip[:1], tip[:-1]])
    a0 = np.vstack([axis[:1], axis[:-1]])
    turn = np.arccos(np.clip(np.einsum("ij,ij->i", a0, axis), -1.0, 1.0))
    length = np.linalg.norm(tip - p0, axis=1) + reach * turn
    move, u = _subdivide(length, step_mm)
    t = p0[move] + u[:, None] * (tip[move] - p0[move])
    a = slerp_axes(a0[move], axis[move], u)
    return SweepPoses(move, t, a, program.motion[move] == Motion.RAPID)


def _setup_poses(programs, *, step_mm: float, reach_mm: float) -> SweepPoses:
    """Poses of several set-ups' programs in order; moves numbered on through them.

    Between two set-ups the part is re-fixtured: the tool does not travel from the last
    point of one to the first of the next (no poses there).
    """
    parts, offset = [], 0
    for p in programs:
        q = sweep_poses(p, step_mm=step_mm, reach_mm=reach_mm)
        parts.append(SweepPoses(q.move + offset, q.tip, q.axis, q.rapid))
        offset += len(p)
    return SweepPoses(
        np.concatenate([q.move for q in parts]),
        np.concatenate([q.tip for q in parts]).reshape(-1, 3),
        np.concatenate([q.axis for q in parts]).reshape(-1, 3),
        np.concatenate([q.rapid for q in parts]),
    )


def _joint_poses(machine, setup, joints, rapid, *, step_mm: float, reach_mm: float) -> SweepPoses:
    """Poses of a posted program, joints interpolated linearly (the machine's motion)."""
    from blade_cam.cam.kinematics import forward

    J = np.asarray(joints, dtype=np.float64)
    if len(J) == 0:
        z = np.zeros((0, 3))
        return SweepPoses(np.zeros(0, np.int64), z, z, np.zeros(0, bool))
    tip_m, axis_m = forward(machine, J)
    J0 = np.vstack([J[:1], J[:-1]])
    t0 = np.vstack([tip_m[:1], tip_m[:-1]])
    a0 = np.vstack([axis_m[:1], axis_m[:-1]])
    # Rotary joints move points up to |pivot distance| × angle: bound with the rotation.
    rot = np.radians(np.abs(J[:, 3:] - J0[:, 3:]).sum(axis=1)) if J.shape[1] > 3 else 0.0
    span = np.linalg.norm(tip_m - np.asarray(machine.pivot_mm), axis=1) + reach_mm
    turn = np.arccos(np.clip(np.einsum("ij,ij->i", a0, axis_m), -1.0, 1.0))
    length = np.linalg.norm(tip_m - t0, axis=1) + reach_mm * turn + span * rot
    move, u = _subdivide(length, step_mm)
    Jm = J0[move] + u[:, None] * (J[move] - J0[move])
    tip_s, axis_s = forward(machine, Jm)
    T = setup.workpiece_to_machine
    R, t = T[:3, :3], T[:3, 3]
    return SweepPoses(move, (tip_s - t) @ R, axis_s @ R, np.asarray(rapid, bool)[move])


def _signed_distance(V, F, points, upper_mm: float) -> np.ndarray:
    """Signed distance (winding-number sign, negative inside), capped at ``upper_mm``.

    libigl's exact hierarchical winding number, not its *fast* one: measured on a
    subdivided box, ``SIGNED_DISTANCE_TYPE_FAST_WINDING_NUMBER`` also returns approximate
    distances (2.879 mm for a point 2.95 mm above a face), the exact one 2.95.
    """
    import igl

    out = np.empty(len(points))
    kind = igl.SignedDistanceType.SIGNED_DISTANCE_TYPE_WINDING_NUMBER
    for lo in range(0, len(points), _QUERY_CHUNK):
        P = np.ascontiguousarray(points[lo : lo + _QUERY_CHUNK])
        s, _, _, _ = igl.signed_distance(P, V, F, sign_type=kind, upper_bound=upper_mm)
        out[lo : lo + len(P)] = s
    return np.minimum(out, upper_mm)


def _surface_samples(V, F, face_mask, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points on the masked faces on a barycentric grid at most ``spacing`` apart.

    Returns the points and the face of each.
    """
    faces = np.flatnonzero(face_mask)
    tri = V[F[faces]]
    longest = np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2), axis=1)
    level = np.maximum(1, np.ceil(longest / spacing).astype(np.int64))
    pts, fid = [V[np.unique(F[faces])]], [np.full(len(np.unique(F[faces])), -1)]
    for s in np.unique(level):
        idx = np.flatnonzero(level == s)
        i, j = np.meshgrid(np.arange(s + 1), np.arange(s + 1), indexing="ij")
        keep = (i + j) <= s
        uv = np.stack([i[keep], j[keep]], axis=1) / s
        bary = np.stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)
        pts.append(np.einsum("gc,fcd->fgd", bary, tri[idx]).reshape(-1, 3))
        fid.append(np.repeat(faces[idx], len(bary)))
    return np.concatenate(pts), np.concatenate(fid)


def _load_source(source, tool, machine, setup):
    """Poses source: a ClProgram, or joints (machine, setup) of a posted program."""
    from blade_cam.cam.rs274 import Rs274Result, run_rs274

    if isinstance(source, ClProgram):
        return source, None
    if isinstance(source, str | os.PathLike):
        p = Path(source)
        if p.suffix.lower() in (".ngc", ".nc", ".tap", ".gcode"):
            source = run_rs274(p)
            if not source.ok:
                raise BladeCamInputError(f"{p}: rs274 rejects the file: {source.stderr[-200:]}")
        else:
            from blade_cam.cam.import_paths import read_cldata

            return read_cldata(p, tool=tool), None
    if isinstance(source, Rs274Result):
        if machine is None or setup is None or tool is None:
            raise BladeCamInputError(
                "sweep_verify: rs274 moves need machine=, setup= and tool= to be given"
            )
        J = source.moves[:, machine.rs274_columns]
        if machine.is_tcp:  # tool-centre-point words: the tip in the table frame, rotaries
            from blade_cam.cam.kinematics import joints_at

            J = joints_at(machine, J[:, :3], J[:, 3:5])
        return None, (J, source.rapid)
    raise BladeCamInputError(
        f"source: expected a ClProgram, a CLDATA / G-code path or an Rs274Result, got "
        f"{type(source).__name__}"
    )


def sweep_verify(
    source,
    truth_V: np.ndarray,
    truth_F: np.ndarray,
    *,
    tool: BallEndMill | None = None,
    region_mask: np.ndarray | None = None,
    machine=None,
    setup=None,
    deposit_points: np.ndarray | None = None,
    clearance_mm: float = 0.0,
    step_fraction: float = 0.05,
    surface_spacing_mm: float = 0.1,
    edge_exclusion_mm: float = 0.0,
    left_threshold_mm: float = 0.02,
    uncut_cap_mm: float = 1.0,
) -> SweepReport:
    """Sweep a program's tool densely and measure gouge, material left and unsafe links.

    Parameters
    ----------
    source : ClProgram or sequence of ClProgram or path or Rs274Result
        The program: cutter locations (workpiece frame), a CLDATA file, a G-code file
        (interpreted with LinuxCNC ``rs274``) or rs274's moves of one. A sequence: the
        programs of several set-ups, one after the other (moves numbered on through them;
        no motion from one set-up's last point to the next one's first).
    truth_V : (n, 3) float
        The true part (e.g. the true deformed blade), workpiece frame, closed.
    truth_F : (m, 3) int
    tool : BallEndMill, optional
        Default the program's tool (required with G-code / rs274 moves).
    region_mask : (n,) bool, optional
        Truth vertices of the repaired region; faces with all three vertices in it are
        sampled for the material left.
    machine : Machine, optional
        Needed with G-code / rs274 moves (forward kinematics).
    setup : Setup, optional
        Workpiece-to-machine transform of the posted G-code.
    deposit_points : (p, 3) float, optional
        Scanned points of the part before machining (deposit included): a rapid must keep
        its clearance from those still present at its time (not yet inside an earlier
        feed pose's ball).
    clearance_mm : float
        Required gap between a rapid's tool and the part.
    step_fraction : float
        Pose spacing as a fraction of the ball radius.
    surface_spacing_mm : float
        Spacing of the surface samples on the region.
    edge_exclusion_mm : float
        Region samples closer than this to a vertex outside the region are not measured.
    left_threshold_mm : float
        Material left above which a sample counts in ``uncut_fraction``.
    uncut_cap_mm : float
        Search radius beyond the ball for the material left (farther: ``inf``).

    Returns
    -------
    SweepReport
    """
    V, F = as_mesh(truth_V, truth_F, name="truth")
    if not (np.isfinite(step_fraction) and 0 < step_fraction <= 1):
        raise BladeCamInputError(f"step_fraction: expected a value in (0, 1], got {step_fraction}")
    if not (np.isfinite(surface_spacing_mm) and surface_spacing_mm > 0):
        raise BladeCamInputError(
            f"surface_spacing_mm: expected a positive length, got {surface_spacing_mm}"
        )
    setups = None
    if (
        isinstance(source, list | tuple)
        and source
        and all(isinstance(p, ClProgram) for p in source)
    ):
        setups, source = list(source), source[0]
    program, joints = _load_source(source, tool, machine, setup)
    tool = program.tool if tool is None else tool
    if not isinstance(tool, BallEndMill):
        raise BladeCamInputError(f"tool: expected a BallEndMill, got {type(tool).__name__}")
    r = tool.radius_mm
    step = step_fraction * r
    if setups is not None:
        poses = _setup_poses(setups, step_mm=step, reach_mm=r)
        n_moves = sum(len(p) for p in setups)
    elif program is not None:
        poses = sweep_poses(program, step_mm=step, reach_mm=r)
        n_moves = len(program)
    else:
        poses = _joint_poses(machine, setup, joints[0], joints[1], step_mm=step, reach_mm=r)
        n_moves = len(joints[0])
    centre = poses.tip + r * poses.axis
    sd = _signed_distance(V, F, centre, upper_mm=r + _LINK_REACH_MM + clearance_mm)
    gouge_mm, gouge_move, gouge_pos = 0.0, -1, (np.nan,) * 3
    feed = ~poses.rapid
    depth = np.where(feed, r - sd, -np.inf)
    # The flutes: a cylinder of radius r from the ball centre up to the flute length.
    flute_depth, flute_pose = _body_depth(V, F, poses, tool, feed, flutes=True)
    if np.any(feed):
        j = int(np.argmax(depth))
        best = float(depth[j])
        if flute_depth > best:
            best, j = flute_depth, flute_pose
        if best > 0:
            gouge_mm, gouge_move, gouge_pos = best, int(poses.move[j]), tuple(poses.tip[j])
    links, min_link = _link_clearance(V, F, poses, centre, sd, tool, deposit_points, clearance_mm)
    body_hits, min_body = _shank_clearance(V, F, poses, tool, feed)
    left, left_pos, n_region, uncut = None, (np.nan,) * 3, 0, 0.0
    if region_mask is not None:
        left, left_pos, n_region, uncut = _material_left(
            V,
            F,
            region_mask,
            centre[feed],
            r,
            spacing=surface_spacing_mm,
            edge_exclusion_mm=edge_exclusion_mm,
            threshold=left_threshold_mm,
            cap=uncut_cap_mm,
        )
    return SweepReport(
        gouge_mm=float(gouge_mm),
        gouge_move=gouge_move,
        gouge_position=tuple(float(x) for x in gouge_pos),
        material_left_mm=left,
        material_left_position=tuple(float(x) for x in left_pos),
        region_samples=n_region,
        uncut_fraction=uncut,
        links_inside=links,
        min_link_clearance_mm=min_link,
        body_hits=body_hits,
        min_body_clearance_mm=min_body,
        n_poses=int(len(poses.move)),
        n_moves=int(n_moves),
    )


def _body_points(
    poses: SweepPoses,
    which: np.ndarray,
    tool: BallEndMill,
    lo: float,
    hi: float,
    *,
    along_mm: float | None = None,
):
    """Axis points from height ``lo`` to ``hi`` above the tip for poses thinned to spacing.

    Poses are thinned so that consecutive kept poses are about ``s`` apart (tip travel plus
    axis turn times ``hi``), ``s`` a quarter of the smaller tool radius; points along the
    axis are ``s`` apart. Returns points, their pose index and ``s``.
    """
    s = 0.25 * min(tool.radius_mm, tool.shank_radius_mm)
    idx = np.flatnonzero(which)
    if idx.size == 0 or hi <= lo:
        return np.zeros((0, 3)), np.zeros(0, np.int64), s
    tip, axis = poses.tip[idx], poses.axis[idx]
    travel = np.r_[0.0, np.linalg.norm(np.diff(tip, axis=0), axis=1)]
    turn = np.r_[0.0, np.arccos(np.clip(np.einsum("ij,ij->i", axis[1:], axis[:-1]), -1, 1))]
    bucket = np.floor(np.cumsum(travel + hi * turn) / s).astype(np.int64)
    keep = np.r_[True, bucket[1:] != bucket[:-1]]
    keep[-1] = True
    idx = idx[keep]
    h = np.arange(lo, hi + 1e-9, s if along_mm is None else along_mm)
    pts = poses.tip[idx, None, :] + h[None, :, None] * poses.axis[idx, None, :]
    return pts.reshape(-1, 3), np.repeat(idx, len(h)), s


def _body_depth(V, F, poses, tool, which, *, flutes: bool):
    """Deepest reach of the flute cylinder below the surface and the pose where it occurs.

    Axis points ``√(8 r · 1 µm)`` apart (spheres of radius r cover the cylinder to 1 µm).
    """
    r = tool.radius_mm
    along = float(np.sqrt(8.0 * r * _FLUTE_SLIVER_MM))
    pts, pose, _ = _body_points(poses, which, tool, r + along, tool.flute_length_mm, along_mm=along)
    if len(pts) == 0:
        return -np.inf, -1
    sd = _signed_distance(V, F, pts, upper_mm=2.0 * r)
    depth = r - sd
    j = int(np.argmax(depth))
    return float(depth[j]), int(pose[j])


def _shank_clearance(V, F, poses, tool, feed):
    """Feed moves whose shank (above the flutes, up to the holder face) touches the part."""
    rs = tool.shank_radius_mm
    pts, pose, _ = _body_points(poses, feed, tool, tool.flute_length_mm, tool.overall_length_mm)
    if len(pts) == 0:
        return (), float("inf")
    clear = _signed_distance(V, F, pts, upper_mm=rs + _LINK_REACH_MM) - rs
    hits = np.unique(poses.move[pose[clear < 0.0]])
    return tuple(int(m) for m in hits), float(clear.min())


def _link_clearance(V, F, poses, centre, sd, tool, deposit_points, clearance_mm):
    """Rapid moves whose ball or body comes within ``clearance_mm`` of the part."""
    r = tool.radius_mm
    rapid = poses.rapid
    if not np.any(rapid):
        return (), float("inf")
    clear_ball = sd[rapid] - r
    moves_ball = poses.move[rapid]
    pts, pose, _ = _body_points(poses, rapid, tool, 1.25 * r, tool.overall_length_mm)
    h = np.einsum("ij,ij->i", pts - poses.tip[pose], poses.axis[pose])
    rad = np.where(h <= tool.flute_length_mm, r, tool.shank_radius_mm)
    clear_body = _signed_distance(V, F, pts, upper_mm=r + clearance_mm + _LINK_REACH_MM) - rad
    clear = np.r_[clear_ball, clear_body]
    moves = np.r_[moves_ball, poses.move[pose]]
    if deposit_points is not None:
        D = np.asarray(deposit_points, dtype=np.float64)
        if D.ndim != 2 or D.shape[1] != 3 or len(D) == 0:
            raise BladeCamInputError(f"deposit_points: expected (p, 3) points, got {D.shape}")
        q_pts = np.vstack([centre[rapid], pts])
        q_pose = np.r_[np.flatnonzero(rapid), pose]
        q_rad = np.r_[np.full(int(rapid.sum()), r), rad]
        stock = _stock_clearance(D, centre, ~rapid, r, q_pts, q_pose, q_rad, clearance_mm)
        clear = np.minimum(clear, stock)
    hits = np.unique(moves[clear < clearance_mm])
    return tuple(int(m) for m in hits), float(clear.min())


def _stock_clearance(D, centre, feed, r, q_pts, q_pose, q_rad, clearance_mm):
    """Clearance of tool points to the deposit points still present at their pose.

    A deposit point is cut away at the first feed pose whose ball centre comes within
    ``r`` of it (the flutes also cut: ignoring them keeps the stock longer, the check
    stricter). Only points within reach of a query are considered; the query points of
    one run of rapid poses see the same stock (no feed pose between them).

    Parameters
    ----------
    D : (p, 3) float
        Scanned stock points.
    centre : (q, 3) float
        Ball centres of all poses; ``feed`` (q,) bool marks the feed poses.
    r : float
    q_pts : (t, 3) float
        Tool points (ball centres, body axis points) of rapid poses ``q_pose`` (t,) int,
        each a sphere of radius ``q_rad`` (t,) float.
    clearance_mm : float

    Returns
    -------
    (t,) float
        Distance to the nearest present stock point minus the radius, capped at
        ``clearance_mm + 5`` mm.
    """
    cap = clearance_mm + _LINK_REACH_MM
    out = np.full(len(q_pts), cap)
    reach = float(q_rad.max()) + cap
    near, _ = cKDTree(q_pts).query(D, distance_upper_bound=reach)
    cand = D[np.isfinite(near)]
    if len(cand) == 0:
        return out
    # Time each candidate point is cut: the first feed pose whose ball contains it.
    feed_idx = np.flatnonzero(feed)
    removed = np.full(len(cand), len(centre))
    if feed_idx.size:
        hits = cKDTree(cand).query_ball_tree(cKDTree(centre[feed_idx]), r)
        for i, h in enumerate(hits):
            if h:
                removed[i] = feed_idx[min(h)]
    # Rapid runs: the number of feed poses before a pose fixes the stock it sees.
    epoch = np.cumsum(feed)[q_pose]
    for e in np.unique(epoch):
        sel = np.flatnonzero(epoch == e)
        present = cand[removed > q_pose[sel[0]]]
        if len(present) == 0:
            continue
        d, _ = cKDTree(present).query(q_pts[sel], distance_upper_bound=reach)
        out[sel] = np.minimum(d - q_rad[sel], cap)
    return out


def _material_left(
    V, F, region_mask, feed_centres, r, *, spacing, edge_exclusion_mm, threshold, cap
):
    """Largest material left on the region's surface samples, and where."""
    mask = np.asarray(region_mask, dtype=bool)
    if mask.shape != (len(V),):
        raise BladeCamInputError(
            f"region_mask: expected ({len(V)},) one value per truth vertex, got {mask.shape}"
        )
    face_mask = np.all(mask[F], axis=1)
    if not np.any(face_mask):
        raise BladeCamInputError("region_mask: no truth face has all three vertices in it")
    area = (
        0.5
        * np.linalg.norm(
            np.cross(
                V[F[face_mask, 1]] - V[F[face_mask, 0]], V[F[face_mask, 2]] - V[F[face_mask, 0]]
            ),
            axis=1,
        ).sum()
    )
    spacing = max(spacing, float(np.sqrt(2.0 * area / _MAX_SURFACE_SAMPLES)))
    S, _ = _surface_samples(V, F, face_mask, spacing)
    if edge_exclusion_mm > 0 and not np.all(mask):
        d_out, _ = cKDTree(V[~mask]).query(S)
        S = S[d_out >= edge_exclusion_mm]
    if len(S) == 0:
        return 0.0, (np.nan,) * 3, 0, 0.0
    if len(feed_centres) == 0:
        return float("inf"), tuple(S[0]), int(len(S)), 1.0
    d, _ = cKDTree(feed_centres).query(S, distance_upper_bound=r + cap)
    left = d - r  # inf where no ball within r + cap
    j = int(np.argmax(left))
    return float(left[j]), tuple(S[j]), int(len(S)), float(np.mean(left > threshold))
