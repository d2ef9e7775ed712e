"""G-code post processor for 3-, 4- and 5-axis (table-table) machines.

The post maps the cutter locations (workpiece frame) into the machine with a
:class:`~blade_cam.cam.machines.Setup`, solves the joint values with
:func:`blade_cam.cam.kinematics.inverse` (no tool-centre-point mode is assumed), checks
travel, rotary and feed limits and writes metric, absolute G-code:

- safe start block ``G17 G21 G40 G49 G80 G90 G94``, tool change ``T.. M6``, ``G43 H..``
  with a move to the safe Z, spindle ``S.. M3``, optional coolant ``M8``;
- ``G0`` for rapids, ``G1`` for feed moves; a feed move that turns a rotary axis is
  written in inverse-time mode (``G93``, ``F`` = 1 / minutes of the move), the others in
  ``G94`` mm/min;
- a rapid that turns a rotary axis first retracts to the safe Z, turns the tables there,
  moves over the target and descends (the first move is always approached this way);
- the end retracts to the safe Z, stops spindle and coolant and ends with ``M30``.

Fanuc output adds the ``%`` tape marks, the ``O`` number and ``N`` numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from blade_cam.cam.kinematics import check_joint_limits, forward, inverse
from blade_cam.cam.machines import GcodeDialect, Machine, Setup, get_machine
from blade_cam.cam.posts.dialects import Dialect, get_dialect
from blade_cam.cam.posts.lines import ProgramLines
from blade_cam.cam.posts.posted import PostedProgram
from blade_cam.cam.posts.rotaries import rewrap_continuous_rotaries
from blade_cam.cam.posts.tcp import post_tcp
from blade_cam.cam.program import ClProgram, Motion
from blade_cam.errors import BladeCamInputError, MachineLimitError
from blade_cam.io.atomic import write_text_atomic
from blade_cam.tolerances import POST

__all__ = ["PostedProgram", "post_gcode", "post_gcode_detailed", "write_gcode"]


def _fmt(values: np.ndarray, decimals: int) -> list[str]:
    out = [f"{v:.{decimals}f}" for v in np.round(values, decimals).tolist()]
    zero = f"-{0:.{decimals}f}"
    return [s[1:] if s == zero else s for s in out]


def _fmt_feed(f: float) -> str:
    """Feed word value with at least 4 significant decimals for small inverse times."""
    d = POST.gcode_decimals
    if f < 1.0:
        d += max(0, -math.floor(math.log10(f)))
    return f"{f:.{d}f}"


def _linearize(machine: Machine, tip_m, axis_m, motion, feed):
    """Split feed moves whose joint-space interpolation leaves the straight tip segment.

    Between two cutter locations the controller interpolates the joints linearly; where
    the rotaries turn, the tip then runs on a curve. A feed move whose tip strays more than
    ``POST.linearize_mm`` from the segment (measured at a quarter, half and three quarters)
    gets ``n - 1`` intermediate cutter locations (tip on the segment, axis where the joint
    interpolation turns it) with ``n = ceil(sqrt(deviation / tolerance))`` (the deviation
    falls as ``1 / n²``).

    Returns
    -------
    tip_m, axis_m, motion, feed : arrays of the expanded program
    src : (k',) int
        Program move each row is (-1 for an inserted one).
    """
    k = len(tip_m)
    src = np.arange(k)
    if machine.n_joints == 3 or k < 2:
        return tip_m, axis_m, motion, feed, src
    J = inverse(machine, tip_m, axis_m)
    cand = np.flatnonzero(
        (motion[1:] == Motion.FEED)
        & (np.abs(np.diff(J[:, 3:], axis=0)).max(axis=1) > POST.rapid_rotary_retract_deg)
    )
    i = cand + 1
    dev = np.zeros(i.size)
    for f in (0.25, 0.5, 0.75):
        tip_f, _ = forward(machine, (1 - f) * J[i - 1] + f * J[i])
        want = (1 - f) * tip_m[i - 1] + f * tip_m[i]
        dev = np.maximum(dev, np.linalg.norm(tip_f - want, axis=1))
    n_sub = np.minimum(np.ceil(np.sqrt(dev / POST.linearize_mm)), 1000).astype(np.int64)
    split = n_sub > 1
    if not np.any(split):
        return tip_m, axis_m, motion, feed, src
    reps = np.ones(k, dtype=np.int64)
    reps[i[split]] = n_sub[split]
    row = np.repeat(np.arange(k), reps)  # the move each expanded row belongs to
    last = np.r_[row[1:] != row[:-1], True]
    frac = np.ones(row.size)
    for m, n in zip(i[split].tolist(), n_sub[split].tolist(), strict=True):
        at = np.flatnonzero(row == m)
        frac[at] = np.arange(1, n + 1) / n
    prev = np.maximum(row - 1, 0)
    tip2 = (1 - frac)[:, None] * tip_m[prev] + frac[:, None] * tip_m[row]
    # the axis the controller's own joint interpolation turns through: its rotaries stay
    # between the two moves' (within the limits), where the chord between the two axes
    # can tilt past a limit (two axes at A = 118 deg, C 90 deg apart: the chord 126 deg)
    _, ax2 = forward(machine, (1 - frac)[:, None] * J[prev] + frac[:, None] * J[row])
    exact = frac == 1.0
    tip2[exact], ax2[exact] = tip_m[row[exact]], axis_m[row[exact]]
    return tip2, ax2, motion[row], feed[row], np.where(last, row, -1)


def _midpoint_deviation(machine: Machine, joints, tip_m, motion) -> float:
    """Largest chordal error of rotary interpolation over the feed moves (mm).

    Distance between the tip at the joint-space midpoint of a move and the midpoint of the
    straight tip segment.
    """
    feed = np.flatnonzero(motion[1:] == Motion.FEED) + 1
    if feed.size == 0 or machine.n_joints == 3:
        return 0.0
    mid_j = 0.5 * (joints[feed] + joints[feed - 1])
    tip_mid, _ = forward(machine, mid_j)
    want = 0.5 * (tip_m[feed] + tip_m[feed - 1])
    return float(np.linalg.norm(tip_mid - want, axis=1).max())


class _JointWriter(ProgramLines):
    """A joint-value program: modal axis words, the feed mode and a record of each motion line.

    Parameters
    ----------
    dia : Dialect
    machine : Machine
    use_n : bool
        Write ``N`` block numbers.
    """

    def __init__(self, dia: Dialect, machine: Machine, use_n: bool) -> None:
        super().__init__(dia, use_n)
        self.names = machine.axis_names
        self.n = machine.n_joints
        self.current: list[str | None] = [None] * self.n  # the words the control holds
        self.current_vals = [math.nan] * self.n
        self.feed_mode = 94
        self.f: str | None = None  # the F word in effect in G94
        self.joints: list[list[float]] = []
        self.rapid: list[bool] = []
        self.source: list[int] = []

    def motion(self, g: int, vals, wds, source: int, f_word: str | None = None) -> bool:
        """A ``G0``/``G1`` line with the words that changed; None words are left out.

        Returns
        -------
        bool
            Whether a line was written (False when no word changed).
        """
        n = self.n
        cur = self.current
        parts = [
            f"{self.names[j]}{wds[j]}" for j in range(n) if wds[j] is not None and wds[j] != cur[j]
        ]
        if not parts:
            return False
        text = f"G{g} " + " ".join(parts)
        if f_word is not None:
            text += f" F{f_word}"
        self.emit(text)
        for j in range(n):
            if wds[j] is not None:
                cur[j] = wds[j]
                self.current_vals[j] = vals[j]
        self.joints.append(list(self.current_vals))
        self.rapid.append(g == 0)
        self.source.append(source)
        return True

    def set_feed_mode(self, mode: int) -> None:
        """``G94`` (mm/min) or ``G93`` (inverse time); a change forgets the F word."""
        if self.feed_mode != mode:
            self.emit(f"G{mode}")
            self.feed_mode = mode
            self.f = None

    def feed(self, vals, wds, source: int, f_word: str) -> None:
        """A ``G1`` in mm/min; its ``F`` word is written only when it changes."""
        self.set_feed_mode(94)
        if self.motion(1, vals, wds, source, f_word=f_word if self.f != f_word else None):
            self.f = f_word

    def to_safe_z(self, plan: _JointPlan) -> None:
        """A rapid straight up to the safe Z (nothing when already there)."""
        vals = [math.nan] * self.n
        wds: list[str | None] = [None] * self.n
        vals[2], wds[2] = plan.safe_z, plan.safe_z_word
        self.motion(0, vals, wds, -1)


@dataclass(frozen=True, eq=False)
class _JointPlan:
    """The program in machine joints, ready to write.

    Parameters
    ----------
    tip : (k, 3) float
        Tool tips in the machine frame (feed moves split by :func:`_linearize`).
    motion : (k,) int8
    feed : (k,) float
    source : (k,) int
        Program move of each row (-1 for a split-in one).
    joints : (k, n) float
        Joint values, rounded as printed.
    unwind : (k,) bool
        Feed moves before which the post retracts to unwind a continuous rotary.
    words : list of k tuples of str
        Each row's printed joint words.
    safe_z : float
    safe_z_word : str
    """

    tip: np.ndarray
    motion: np.ndarray
    feed: np.ndarray
    source: np.ndarray
    joints: np.ndarray
    unwind: np.ndarray
    words: list
    safe_z: float
    safe_z_word: str


def _checked_request(program, machine, setup, program_number, dialect):
    """The machine, dialect and set-up of a post request, every argument checked."""
    if not isinstance(program, ClProgram):
        raise BladeCamInputError(f"program: expected ClProgram, got {type(program).__name__}")
    machine = get_machine(machine, dialect=dialect)
    dia = get_dialect(machine.dialect)
    if setup is None:
        setup = Setup.identity()
    if not isinstance(setup, Setup):
        raise BladeCamInputError(f"setup: expected Setup, got {type(setup).__name__}")
    if not (isinstance(program_number, int | np.integer) and 1 <= int(program_number) <= 9999):
        raise BladeCamInputError(
            f"program_number: expected an integer 1..9999, got {program_number!r}"
        )
    if len(program) == 0:
        raise BladeCamInputError("program: has no moves to post")
    feed = program.feed_mm_per_min
    over = (program.motion == Motion.FEED) & (feed > machine.max_feed_mm_per_min)
    if np.any(over):
        i = int(np.flatnonzero(over)[0])
        raise MachineLimitError(
            f"move {i}: feed F = {feed[i]:.1f} mm/min exceeds the maximum "
            f"{machine.max_feed_mm_per_min:.1f} mm/min of machine {machine.name!r}"
        )
    return machine, dia, setup


def _refuse_for_joint_machine(dia: Dialect, machine: Machine, tcp_vector: bool) -> None:
    """Dialects and options that need the controller's tool-centre-point control."""
    if dia.name in (GcodeDialect.SIEMENS, GcodeDialect.HEIDENHAIN):
        raise BladeCamInputError(
            f"dialect: {dia.name} programs are written for tool-centre-point machines "
            f"(kinematics: tcp, e.g. generic-5axis-ac-trt-tcp); machine {machine.name!r} "
            "is posted in joint values (linuxcnc or fanuc)"
        )
    if tcp_vector:
        raise BladeCamInputError("tcp_vector: needs a tool-centre-point machine")


def _plan_joints(machine: Machine, program: ClProgram, setup: Setup) -> _JointPlan:
    """Machine-frame tips, split feed moves, unwound and rounded joints, all limit-checked."""
    T = setup.workpiece_to_machine
    R, t = T[:3, :3], T[:3, 3]
    tip_m, axis_m, motion, feed, src = _linearize(
        machine,
        program.tip @ R.T + t,
        program.axis @ R.T,
        program.motion,
        program.feed_mm_per_min,
    )
    joints, unwind = rewrap_continuous_rotaries(machine, inverse(machine, tip_m, axis_m), motion)
    dec = POST.gcode_decimals
    joints = np.round(joints, dec)
    check_joint_limits(machine, joints)
    safe_z = round(machine.safe_z_mm, dec)
    check_joint_limits(
        machine,
        np.column_stack([joints[:, :2], np.full(len(joints), safe_z), joints[:, 3:]]),
    )
    words = [_fmt(joints[:, j], dec) for j in range(machine.n_joints)]
    return _JointPlan(
        tip=tip_m,
        motion=motion,
        feed=feed,
        source=src,
        joints=joints,
        unwind=unwind,
        words=list(zip(*words, strict=True)),
        safe_z=safe_z,
        safe_z_word=_fmt(np.array([safe_z]), dec)[0],
    )


def _move_minutes(machine: Machine, plan: _JointPlan) -> tuple[np.ndarray, list[bool]]:
    """Each move's duration at its feed and the machine's limits, and where a rotary turns.

    Returns
    -------
    minutes : (k,) float
        Time of each move (the slowest of tip feed, linear-axis and rotary limits).
    rotary_change : list of k bool
        Moves that turn a rotary by more than ``POST.rapid_rotary_retract_deg`` (and the
        first move, on a rotary machine).
    """
    n = machine.n_joints
    joints, tip, feed = plan.joints, plan.tip, plan.feed
    k = len(tip)
    rot_delta = np.zeros(k)
    if n > 3 and k > 1:
        rot_delta[1:] = np.abs(np.diff(joints[:, 3:n], axis=0)).max(axis=1)
    rotary_change = (rot_delta > POST.rapid_rotary_retract_deg).tolist()
    if n > 3:
        rotary_change[0] = True
    dist = np.zeros(k)
    mdist = np.zeros(k)
    if k > 1:
        dist[1:] = np.linalg.norm(np.diff(tip, axis=0), axis=1)
        mdist[1:] = np.linalg.norm(np.diff(joints[:, :3], axis=0), axis=1)
    minutes = np.maximum.reduce(
        [
            dist / np.where(feed > 0, feed, 1.0),
            mdist / machine.max_feed_mm_per_min,
            rot_delta / machine.max_rotary_deg_per_min,
            np.full(k, POST.min_move_time_min),
        ]
    )
    return minutes, rotary_change


def _write_header(
    w: _JointWriter, program: ClProgram, machine: Machine, plan: _JointPlan, opts: dict
) -> None:
    """Tape marks, number and comments; the safe start block, safe Z, tool, spindle."""
    dia = w.dia
    tool = program.tool
    if dia.percent_lines:
        w.raw("%")
    title = (
        opts["comment"] if opts["comment"] is not None else (program.name or "blade_cam program")
    )
    if dia.program_number:
        c = dia.comment(title)
        w.raw(f"O{int(opts['program_number']):04d}" + (f" {c}" if c else ""))
    elif dia.comment(title):
        w.raw(dia.comment(title))
    for text in (
        f"machine {machine.name} ({machine.kind}, {dia.name})",
        f"tool T{tool.tool_number} ball end mill D{tool.diameter_mm:g} mm",
        "units mm, absolute, cutter locations at the ball tip",
        *opts["header_comments"],
    ):
        if dia.comment(text):
            w.raw(dia.comment(text))
    w.emit("G17 G21 G40 G49 G80 G90 G94")
    if dia.blend_tolerance_mm is not None and w.n > 3:
        # LinuxCNC's G64 P bounds the blend in X Y Z only; with the tip depending on the
        # rotaries too, exact path mode is what reaches every cutter location.
        w.emit("G61")
    elif dia.blend_tolerance_mm is not None:
        w.emit(f"G64 P{dia.blend_tolerance_mm:g}")
    w.to_safe_z(plan)
    w.current[2] = None  # Z before the tool length offset is not a tracked position
    w.emit(dia.tool_change.format(t=int(tool.tool_number)))
    w.emit(f"G43 H{int(tool.tool_number)}")
    w.emit(dia.spindle_on.format(s=int(round(float(tool.spindle_rpm)))))
    if opts["coolant"]:
        w.emit("M8")


def _approach_over(w: _JointWriter, plan: _JointPlan, vals: list, wds) -> None:
    """Retract to the safe Z, turn the tables there and move over the target."""
    w.set_feed_mode(94)
    w.to_safe_z(plan)
    if w.n > 3:
        w.motion(0, [math.nan] * 3 + vals[3:], [None] * 3 + list(wds[3:]), -1)
    w.motion(
        0,
        [vals[0], vals[1], plan.safe_z, *vals[3:]],
        [wds[0], wds[1], plan.safe_z_word, *wds[3:]],
        -1,
    )


def _write_moves(
    w: _JointWriter, machine: Machine, plan: _JointPlan, tool, n_moves: int
) -> np.ndarray:
    """Every move: approaches over the target, G94 feeds, G93 where a rotary turns.

    After move ``i - 1`` the machine stands exactly at ``joints[i - 1]`` (the approach of a
    rapid ends at the move itself), so the per-move times are computed up front.

    Returns
    -------
    (n_moves,) int
        Index of the motion line that ends at each program move.
    """
    minutes, rotary_change = _move_minutes(machine, plan)
    move_line = np.empty(n_moves, dtype=np.int64)
    feed_cache: dict[float, str] = {}

    def feed_word(f: float) -> str:
        word = feed_cache.get(f)
        if word is None:
            word = feed_cache[f] = _fmt_feed(f)
        return word

    plunge = getattr(tool, "plunge_feed_mm_per_min", None)
    rapid_code = int(Motion.RAPID)
    rows = zip(
        plan.joints.tolist(),
        plan.words,
        plan.motion.tolist(),
        plan.feed.tolist(),
        minutes.tolist(),
        plan.source.tolist(),
        plan.unwind.tolist(),
        rotary_change,
        strict=True,
    )
    for i, (vals, wds, mot, feed, minute, src, unwind, turns) in enumerate(rows):
        if mot == rapid_code or i == 0 or unwind:
            if turns or i == 0:
                _approach_over(w, plan, vals, wds)
            if mot == rapid_code:
                w.motion(0, vals, wds, src)
            else:
                w.feed(
                    vals, wds, src, feed_word(feed if plunge is None else min(feed, float(plunge)))
                )
        elif turns:
            w.set_feed_mode(93)
            w.motion(1, vals, wds, src, f_word=_fmt_feed(1.0 / minute))
        else:
            w.feed(vals, wds, src, feed_word(feed))
        if src >= 0:
            move_line[src] = len(w.joints) - 1
    return move_line


def _write_end(w: _JointWriter, plan: _JointPlan, coolant: bool) -> None:
    """Retract to the safe Z, spindle (and coolant) off, ``M30``."""
    w.set_feed_mode(94)
    w.to_safe_z(plan)
    w.end_iso(coolant)


def post_gcode_detailed(
    program: ClProgram,
    machine,
    *,
    setup: Setup | None = None,
    program_number: int = 1000,
    comment: str | None = None,
    coolant: bool = False,
    line_numbers: bool | None = None,
    dialect: str | None = None,
    header_comments=(),
    tcp_vector: bool = False,
) -> PostedProgram:
    """Post a program and keep the joint values of every motion line.

    Parameters
    ----------
    program : ClProgram
        Cutter locations in the workpiece frame.
    machine : Machine or str
        Machine or built-in machine name / JSON file.
    setup : Setup, optional
        Workpiece to machine placement; default: the workpiece frame is the machine frame.
    program_number : int
        Fanuc ``O`` number (1–9999).
    comment : str, optional
        First comment line; default the program name.
    coolant : bool
        Turn flood coolant on (``M8``) after the spindle and off (``M9``) at the end.
    line_numbers : bool, optional
        Write ``N`` words; default per dialect (Fanuc yes, LinuxCNC no).
    dialect : GcodeDialect, optional
        Override the machine's dialect. ``siemens`` and ``heidenhain`` need a
        tool-centre-point machine (``kinematics: tcp``).
    header_comments : sequence of str
        Extra comment lines after the standard header (e.g. the set-up transform).
    tcp_vector : bool
        Tool-centre-point Fanuc programs: ``G43.5`` with ``I J K`` instead of ``G43.4``.

    Returns
    -------
    PostedProgram

    Raises
    ------
    MachineLimitError
        A move outside the travel, rotary or feed limits (names the move and the axis), or
        a tool axis the machine cannot reach.
    """
    machine, dia, setup = _checked_request(program, machine, setup, program_number, dialect)
    if machine.is_tcp:
        return post_tcp(
            program,
            machine,
            setup=setup,
            program_number=program_number,
            comment=comment,
            coolant=coolant,
            line_numbers=line_numbers,
            header_comments=header_comments,
            tcp_vector=tcp_vector,
        )
    _refuse_for_joint_machine(dia, machine, tcp_vector)
    plan = _plan_joints(machine, program, setup)
    w = _JointWriter(dia, machine, dia.line_numbers if line_numbers is None else bool(line_numbers))
    opts = {
        "comment": comment,
        "program_number": program_number,
        "header_comments": tuple(header_comments),
        "coolant": coolant,
    }
    _write_header(w, program, machine, plan, opts)
    move_line = _write_moves(w, machine, plan, program.tool, len(program))
    _write_end(w, plan, coolant)
    J = np.asarray(w.joints, dtype=np.float64).reshape(-1, machine.n_joints)
    source = np.asarray(w.source, dtype=np.int64)
    check_joint_limits(machine, J, move_index=np.where(source >= 0, source, 0))
    return PostedProgram(
        text=w.text(),
        joints=J,
        rapid=np.asarray(w.rapid, dtype=bool),
        source_move=source,
        move_line=move_line,
        setup=setup,
        machine=machine,
        max_midpoint_deviation_mm=_midpoint_deviation(machine, plan.joints, plan.tip, plan.motion),
    )


def post_gcode(
    program: ClProgram,
    machine,
    *,
    setup: Setup | None = None,
    program_number: int = 1000,
    comment: str | None = None,
    coolant: bool = False,
    line_numbers: bool | None = None,
    dialect: str | None = None,
) -> str:
    """Post a cutter-location program to G-code text.

    See :func:`post_gcode_detailed` for the parameters; this returns only the text.
    """
    return post_gcode_detailed(
        program,
        machine,
        setup=setup,
        program_number=program_number,
        comment=comment,
        coolant=coolant,
        line_numbers=line_numbers,
        dialect=dialect,
    ).text


def write_gcode(path, program: ClProgram, machine, **options) -> PostedProgram:
    """Post ``program`` and write it atomically to ``path``; returns the posted program."""
    posted = post_gcode_detailed(program, machine, **options)
    write_text_atomic(path, posted.text)
    return posted
