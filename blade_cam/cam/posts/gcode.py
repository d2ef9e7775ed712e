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
from blade_cam.cam.posts.dialects import get_dialect
from blade_cam.cam.program import ClProgram, Motion
from blade_cam.errors import BladeCamInputError, MachineLimitError
from blade_cam.io.atomic import write_text_atomic
from blade_cam.tolerances import POST

__all__ = ["PostedProgram", "post_gcode", "post_gcode_detailed", "write_gcode"]


@dataclass(frozen=True, eq=False)
class PostedProgram:
    """G-code text and what each motion line of it means.

    Parameters
    ----------
    text : str
        The G-code.
    joints : (q, n_joints) float
        Joint values of every motion line (``G0``/``G1`` with a move), in output order;
        X, Y, Z in mm, A, C in degrees, rounded as printed.
    rapid : (q,) bool
        Whether each motion line is a ``G0``.
    source_move : (q,) int
        Program move each motion line carries out, or -1 for a retract / approach the post
        inserted.
    move_line : (k,) int
        For each program move, the index (into ``joints``) of the motion line that ends at
        it (a move repeating the previous position points at the previous line).
    setup : Setup
        Set-up used (workpiece frame to machine frame).
    machine : Machine
    max_midpoint_deviation_mm : float
        Largest distance, over the feed moves, between the tip at the joint-space midpoint
        and the midpoint of the straight tip segment in the workpiece (the chordal error
        rotary interpolation adds between cutter locations); 0 for tool-centre-point
        programs, whose tip the controller moves straight.
    programmed : (q, n) float
        The values printed on each motion line: the joints, or for a tool-centre-point
        machine the tool tip (table frame) and the rotary angles (or ``I J K``).
    """

    text: str
    joints: np.ndarray
    rapid: np.ndarray
    source_move: np.ndarray
    move_line: np.ndarray
    setup: Setup
    machine: Machine
    max_midpoint_deviation_mm: float = 0.0
    programmed: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.programmed is None:
            object.__setattr__(self, "programmed", self.joints)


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
    tool = program.tool
    feed = program.feed_mm_per_min
    motion = program.motion
    over = (motion == Motion.FEED) & (feed > machine.max_feed_mm_per_min)
    if np.any(over):
        i = int(np.flatnonzero(over)[0])
        raise MachineLimitError(
            f"move {i}: feed F = {feed[i]:.1f} mm/min exceeds the maximum "
            f"{machine.max_feed_mm_per_min:.1f} mm/min of machine {machine.name!r}"
        )

    if machine.is_tcp:
        from blade_cam.cam.posts.tcp import post_tcp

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
    if dia.name in (GcodeDialect.SIEMENS, GcodeDialect.HEIDENHAIN):
        raise BladeCamInputError(
            f"dialect: {dia.name} programs are written for tool-centre-point machines "
            f"(kinematics: tcp, e.g. generic-5axis-ac-trt-tcp); machine {machine.name!r} "
            "is posted in joint values (linuxcnc or fanuc)"
        )
    if tcp_vector:
        raise BladeCamInputError("tcp_vector: needs a tool-centre-point machine")
    T = setup.workpiece_to_machine
    R, t = T[:3, :3], T[:3, 3]
    tip_m = program.tip @ R.T + t
    axis_m = program.axis @ R.T
    tip_m, axis_m, motion, feed, src = _linearize(machine, tip_m, axis_m, motion, feed)
    joints, unwind = _rewrap_continuous_rotaries(machine, inverse(machine, tip_m, axis_m), motion)
    dec = POST.gcode_decimals
    joints = np.round(joints, dec)
    check_joint_limits(machine, joints)
    n = machine.n_joints
    names = machine.axis_names
    safe_z = round(machine.safe_z_mm, dec)
    check_joint_limits(
        machine,
        np.column_stack([joints[:, :2], np.full(len(joints), safe_z), joints[:, 3:]]),
    )

    # Formatted joint words, one list per axis.
    words = [_fmt(joints[:, j], dec) for j in range(n)]
    safe_z_word = _fmt(np.array([safe_z]), dec)[0]

    lines: list[str] = []
    use_n = dia.line_numbers if line_numbers is None else bool(line_numbers)
    counter = [0]

    def emit(text: str) -> None:
        if use_n:
            counter[0] = counter[0] % 99990 + 10
            lines.append(f"N{counter[0]} {text}")
        else:
            lines.append(text)

    motion_joints: list[list[float]] = []
    motion_rapid: list[bool] = []
    motion_source: list[int] = []
    move_line = np.empty(len(program), dtype=np.int64)

    # Modal state.
    current = [None] * n  # printed words
    current_vals = [math.nan] * n
    state = {"feed_mode": 94, "f": None}

    def motion_line(g: int, vals: list[float], wds: list, source: int, f_word=None) -> bool:
        """Emit a motion line with the words that changed; unknown (None) words are skipped."""
        parts = [
            f"{names[j]}{wds[j]}" for j in range(n) if wds[j] is not None and wds[j] != current[j]
        ]
        if not parts:
            return False
        text = f"G{g} " + " ".join(parts)
        if f_word is not None:
            text += f" F{f_word}"
        emit(text)
        for j in range(n):
            if wds[j] is not None:
                current[j] = wds[j]
                current_vals[j] = vals[j]
        motion_joints.append(list(current_vals))
        motion_rapid.append(g == 0)
        motion_source.append(source)
        return True

    def set_feed_mode(mode: int) -> None:
        if state["feed_mode"] != mode:
            emit(f"G{mode}")
            state["feed_mode"] = mode
            state["f"] = None

    # ---- header ----
    if dia.percent_lines:
        lines.append("%")
    title = comment if comment is not None else (program.name or "blade_cam program")
    if dia.program_number:
        c = dia.comment(title)
        lines.append(f"O{int(program_number):04d}" + (f" {c}" if c else ""))
    elif dia.comment(title):
        lines.append(dia.comment(title))
    for text in (
        f"machine {machine.name} ({machine.kind}, {dia.name})",
        f"tool T{tool.tool_number} ball end mill D{tool.diameter_mm:g} mm",
        "units mm, absolute, cutter locations at the ball tip",
        *header_comments,
    ):
        if dia.comment(text):
            lines.append(dia.comment(text))
    emit("G17 G21 G40 G49 G80 G90 G94")
    if dia.blend_tolerance_mm is not None and n > 3:
        # LinuxCNC's G64 P bounds the blend in X Y Z only; with the tip depending on the
        # rotaries too, exact path mode is what reaches every cutter location.
        emit("G61")
    elif dia.blend_tolerance_mm is not None:
        emit(f"G64 P{dia.blend_tolerance_mm:g}")
    motion_line(
        0,
        [math.nan, math.nan, safe_z] + [math.nan] * (n - 3),
        [None, None, safe_z_word] + [None] * (n - 3),
        -1,
    )
    current[2] = None  # Z before the tool length offset is not a tracked position
    emit(dia.tool_change.format(t=int(tool.tool_number)))
    rpm = int(round(float(tool.spindle_rpm)))
    emit(f"G43 H{int(tool.tool_number)}")
    emit(dia.spindle_on.format(s=rpm))
    if coolant:
        emit("M8")

    # ---- moves ----
    # After move i - 1 the machine stands exactly at joints[i - 1] (the approach of a rapid
    # ends at the move itself), so the per-move deltas can be computed up front.
    k = len(tip_m)
    rot_tol = POST.rapid_rotary_retract_deg
    rot_delta = np.zeros(k)
    if n > 3 and k > 1:
        rot_delta[1:] = np.abs(np.diff(joints[:, 3:n], axis=0)).max(axis=1)
    rotary_change = (rot_delta > rot_tol).tolist()
    if n > 3:
        rotary_change[0] = True
    dist = np.zeros(k)
    mdist = np.zeros(k)
    if k > 1:
        dist[1:] = np.linalg.norm(np.diff(tip_m, axis=0), axis=1)
        mdist[1:] = np.linalg.norm(np.diff(joints[:, :3], axis=0), axis=1)
    minutes = np.maximum.reduce(
        [
            dist / np.where(feed > 0, feed, 1.0),
            mdist / machine.max_feed_mm_per_min,
            rot_delta / machine.max_rotary_deg_per_min,
            np.full(k, POST.min_move_time_min),
        ]
    )
    feed_cache: dict[float, str] = {}

    def feed_word(f: float) -> str:
        w = feed_cache.get(f)
        if w is None:
            w = feed_cache[f] = _fmt_feed(f)
        return w

    plunge = getattr(tool, "plunge_feed_mm_per_min", None)
    rows = list(zip(*words, strict=True))
    vals_all = joints.tolist()
    mot = motion.tolist()
    feed_l = feed.tolist()
    minutes_l = minutes.tolist()
    RAPID = int(Motion.RAPID)
    src_l = src.tolist()
    unwind_l = unwind.tolist()
    for i in range(k):
        vals = vals_all[i]
        wds = rows[i]
        s_i = src_l[i]
        if mot[i] == RAPID or i == 0 or unwind_l[i]:
            if rotary_change[i] or i == 0:
                # Retract, turn the tables at safe Z, move over the target, descend.
                set_feed_mode(94)
                up_w = [None] * n
                up_w[2] = safe_z_word
                up = [math.nan] * n
                up[2] = safe_z
                motion_line(0, up, up_w, -1)
                if n > 3:
                    motion_line(0, [math.nan] * 3 + vals[3:], [None] * 3 + list(wds[3:]), -1)
                over_v = [vals[0], vals[1], safe_z, *vals[3:]]
                over_w = [wds[0], wds[1], safe_z_word, *wds[3:]]
                motion_line(0, over_v, over_w, -1)
            if mot[i] == RAPID:
                motion_line(0, vals, wds, s_i)
            else:
                set_feed_mode(94)
                f = feed_l[i] if plunge is None else min(feed_l[i], float(plunge))
                f_w = feed_word(f)
                if motion_line(1, vals, wds, s_i, f_word=f_w if state["f"] != f_w else None):
                    state["f"] = f_w
        elif rotary_change[i]:
            set_feed_mode(93)
            motion_line(1, vals, wds, s_i, f_word=_fmt_feed(1.0 / minutes_l[i]))
        else:
            set_feed_mode(94)
            f_w = feed_word(feed_l[i])
            if motion_line(1, vals, wds, s_i, f_word=f_w if state["f"] != f_w else None):
                state["f"] = f_w
        if s_i >= 0:
            move_line[s_i] = len(motion_joints) - 1

    # ---- end ----
    set_feed_mode(94)
    if current[2] != safe_z_word:
        end_w = [None] * n
        end_w[2] = safe_z_word
        end = [math.nan] * n
        end[2] = safe_z
        motion_line(0, end, end_w, -1)
    emit("M5")
    if coolant:
        emit("M9")
    emit("M30")
    if dia.percent_lines:
        lines.append("%")

    J = np.asarray(motion_joints, dtype=np.float64).reshape(-1, n)
    source = np.asarray(motion_source, dtype=np.int64)
    deviation = _midpoint_deviation(machine, joints, tip_m, motion)
    check_joint_limits(machine, J, move_index=np.where(source >= 0, source, 0))
    return PostedProgram(
        text="\n".join(lines) + "\n",
        joints=J,
        rapid=np.asarray(motion_rapid, dtype=bool),
        source_move=source,
        move_line=move_line,
        setup=setup,
        machine=machine,
        max_midpoint_deviation_mm=deviation,
    )


def _linearize(machine: Machine, tip_m, axis_m, motion, feed):
    """Split feed moves whose joint-space interpolation leaves the straight tip segment.

    Between two cutter locations the controller interpolates the joints linearly; where
    the rotaries turn, the tip then runs on a curve. A feed move whose tip strays more than
    ``POST.linearize_mm`` from the segment (measured at a quarter, half and three quarters)
    gets ``n - 1`` intermediate cutter locations (tip on the segment, axis interpolated)
    with ``n = ceil(sqrt(deviation / tolerance))`` (the deviation falls as ``1 / n²``).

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
    ax2 = (1 - frac)[:, None] * axis_m[prev] + frac[:, None] * axis_m[row]
    ax2 /= np.linalg.norm(ax2, axis=1)[:, None]
    exact = frac == 1.0
    tip2[exact], ax2[exact] = tip_m[row[exact]], axis_m[row[exact]]
    return tip2, ax2, motion[row], feed[row], np.where(last, row, -1)


def _rewrap_continuous_rotaries(machine: Machine, joints: np.ndarray, motion):
    """Bring continuous rotary axes back near zero, on retracts.

    A rapid that turns a rotary axis goes through the safe Z, where a continuous axis may
    take any 360° turn: each run of moves between such retracts is shifted by whole turns so
    that it starts within ±180°, instead of winding up over many passes around the blade.
    A rapid that does not turn it is shifted too (the post then retracts there) once the
    axis stands more than ``POST.unwind_after_deg`` past ±180°, and a feed move once it
    stands more than ``POST.unwind_feed_after_deg`` past (a spiral finish over many turns:
    the post retracts, unwinds and plunges back there). Axes with finite limits are left to
    :func:`blade_cam.cam.kinematics.inverse`, which keeps them inside.

    Returns
    -------
    joints : (k, n) float
    unwind : (k,) bool
        Feed moves before which the post must retract to unwind.
    """
    n = machine.n_joints
    k = len(joints)
    unwind = np.zeros(k, dtype=bool)
    limits = machine.joint_limits
    cols = [j for j in range(3, n) if np.all(np.isinf(limits[j]))]
    if not cols or k == 0:
        return joints, unwind
    rot = joints[:, 3:n]
    change = np.zeros(k, dtype=bool)
    change[1:] = np.any(np.abs(np.diff(rot, axis=0)) > POST.rapid_rotary_retract_deg, axis=1)
    rapid = (np.asarray(motion) == Motion.RAPID).tolist()
    change_l = change.tolist()
    at_rapid = 180.0 + POST.unwind_after_deg
    at_feed = 180.0 + POST.unwind_feed_after_deg
    out = joints.copy()
    for j in cols:
        col = joints[:, j].tolist()
        shifts = np.zeros(k)
        shift = 0.0
        for i in range(k):
            a = abs(col[i] + shift)
            if i == 0 or a > at_feed or (rapid[i] and (change_l[i] or a > at_rapid)):
                new = -360.0 * round(col[i] / 360.0)
                if i > 0 and not rapid[i] and new != shift:
                    unwind[i] = True
                shift = new
            shifts[i] = shift
        out[:, j] = joints[:, j] + shifts
    return out, unwind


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
