"""The one-shot adaptive repair flow: nominal + scan in, verified G-code out.

Steps (each timed in the report):

1. read the nominal mesh (PLY/OBJ/STL/STEP) and the scan points;
2. reconstruct the deformed blade with the nominal topology
   (:func:`blade_cam.reconstruction.pipeline.reconstruct`, Su et al.);
3. program the nominal toolpaths on the nominal mesh (strategies) or import them
   (CLDATA / 3-axis G-code / a saved ``.npz`` bound path);
4. transfer them onto the deformed model (same faces, axes turning with the surface);
5. clip them to the deposit (scan points above the model) and link the pieces;
6. gouge-check the program against the deformed model, the surface outside the deposit
   region protected;
7. simulate the cut (material left, gouge) and render ``simulation.png``;
8. post: ``repair.cl`` (APT CLDATA, scan frame) and ``repair.ngc`` (machine G-code with
   the kinematics solved by blade_cam), verified with LinuxCNC ``rs274`` when installed.

A 3-axis machine gets two set-ups (:func:`blade_cam.cam.machines.machine_setups`: the part
as placed and turned 180° about its span axis); each toolpath point goes to the set-up
whose vertical tool reaches its axis (:mod:`blade_cam.cam.setups`), and each set-up is
clipped, gouge-checked and posted on its own: ``repair_setup1.ngc`` / ``.cl``,
``repair_setup2.ngc`` / ``.cl`` (CLDATA in that set-up's machine frame; the transform is
in the header comments and in ``simulation.json`` under ``setups``). ``repair.cl`` then
holds all set-ups in the scan frame and there is no ``repair.ngc``.

Every output file is written atomically into ``outdir``: ``deformed.ply``,
``repair.cl``, ``repair.ngc``, ``simulation.json``, ``simulation.png``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from blade_cam.cam.kinematics import fit_axes_to_machine
from blade_cam.cam.machines import Machine, Setup, get_machine, machine_setups
from blade_cam.cam.program import ClProgram
from blade_cam.cam.toolpath import BoundToolpath, concatenate_toolpaths
from blade_cam.cam.tools import BallEndMill, default_tool
from blade_cam.errors import BladeCamInputError

__all__ = [
    "DEFAULT_STRATEGIES",
    "STRATEGIES",
    "RepairResult",
    "nominal_toolpaths",
    "run_repair",
]

#: Strategies ``run_repair`` can program on the nominal, in machining order.
STRATEGIES = ("roughing", "finishing", "tip")
DEFAULT_STRATEGIES = ("roughing", "finishing", "tip")

Progress = Callable[[str, float], None]

#: 4-axis machines: a rapid between two pieces whose tool axes differ by more than this
#: goes round the clearance sphere instead of straight (degrees).
_FOUR_AXIS_LINK_TURN_DEG = 30.0


@dataclass(frozen=True, eq=False)
class RepairResult:
    """What :func:`run_repair` produced.

    Parameters
    ----------
    outdir : Path
    files : dict of str to Path
        ``deformed``, ``cldata``, ``gcode``, ``report``, ``png``; on a 3-axis machine
        ``gcode`` is replaced by ``gcode_setup1``, ``gcode_setup2`` and there are
        ``cldata_setup1``, ``cldata_setup2`` (``cldata`` then holds all set-ups, scan frame).
    program : ClProgram
        The clipped repair program (all set-ups one after the other), scan frame.
    machine : Machine
    setup : Setup
        Scan frame to machine frame (the first set-up).
    deposit_mask : (n,) bool
        Vertices of the deformed model to machine.
    report : dict
        Everything written to ``simulation.json``.
    setups : tuple of Setup
        Every set-up that has moves (one except on 3-axis machines).
    programs : tuple of ClProgram
        The program of each set-up, scan frame.
    """

    outdir: Path
    files: dict
    program: ClProgram
    machine: Machine
    setup: Setup
    deposit_mask: np.ndarray
    report: dict = field(repr=False)
    setups: tuple = ()
    programs: tuple = ()


def nominal_toolpaths(
    V,
    F,
    tool: BallEndMill,
    *,
    strategies: Sequence[str] = DEFAULT_STRATEGIES,
    scallop_mm: float | None = None,
    labels=None,
) -> BoundToolpath:
    """Program the nominal toolpaths (one bound path, passes in strategy order).

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
        Nominal mesh.
    tool : BallEndMill
    strategies : sequence of {"roughing", "finishing", "tip"}
        ``finishing``: isoparametric passes over the flanks and edges; ``tip``: the tip
        cap; ``roughing``: offset layers above the surface.
    scallop_mm : float, optional
        Scallop height of the finishing passes (default the strategies' default).
    labels : (n,) int8, optional
        :class:`blade_cam.regions.Region` per vertex; default
        :func:`blade_cam.segmentation.nominal_regions.segment_nominal`.

    Returns
    -------
    BoundToolpath
    """
    from blade_cam.cam import strategies as strat

    unknown = [s for s in strategies if s not in STRATEGIES]
    if unknown or not strategies:
        raise BladeCamInputError(
            f"strategies: unknown {unknown or strategies!r}, expected some of "
            + ", ".join(STRATEGIES)
        )
    if labels is None:
        from blade_cam.segmentation.nominal_regions import segment_nominal

        labels = segment_nominal(V, F).labels
    kw = {} if scallop_mm is None else {"scallop_mm": float(scallop_mm)}
    paths = []
    for s in STRATEGIES:
        if s not in strategies:
            continue
        if s == "roughing":
            paths.append(strat.roughing_layers(V, F, labels, tool))
        elif s == "finishing":
            paths.append(strat.isoparametric_finishing(V, F, labels, tool, **kw))
        else:
            paths.append(strat.tip_finishing(V, F, labels, tool, **kw))
    return concatenate_toolpaths(
        paths, name="+".join(s for s in STRATEGIES if s in strategies), V=V, F=F
    )


def _load_nominal_paths(source, V, F, tool, max_distance_mm):
    from blade_cam.cam.import_paths import import_toolpath
    from blade_cam.cam.toolpath import load_toolpath

    p = Path(source)
    if p.suffix.lower() == ".npz":
        return load_toolpath(p)
    return import_toolpath(p, V, F, max_distance_mm=max_distance_mm, tool=tool)


def run_repair(
    nominal_path,
    scan_path,
    outdir,
    *,
    machine="generic-5axis-ac-trt",
    dialect: str | None = None,
    tool: BallEndMill | None = None,
    strategies: Sequence[str] = DEFAULT_STRATEGIES,
    scallop_mm: float | None = None,
    toolpaths=None,
    import_max_distance_mm: float = 0.05,
    reconstruction_config=None,
    deformed=None,
    gouge_check: bool = True,
    verify_rs274: bool = True,
    coolant: bool = False,
    program_number: int = 1000,
    progress: Progress | None = None,
) -> RepairResult:
    """Run the whole adaptive repair flow and write its outputs to ``outdir``.

    Parameters
    ----------
    nominal_path : str or Path
        Nominal model (PLY, OBJ, STL, STEP).
    scan_path : str or Path
        Scan points of the welded blade (PLY, XYZ/TXT/CSV, NPY), any pose.
    outdir : str or Path
        Output folder (created).
    machine : str or Path or Machine
        Built-in machine name or machine JSON file.
    dialect : {"linuxcnc", "fanuc"}, optional
        Override the machine's dialect.
    tool : BallEndMill, optional
        Default :func:`blade_cam.cam.tools.default_tool`.
    strategies : sequence of str
        Nominal strategies (see :func:`nominal_toolpaths`); ignored with ``toolpaths``.
    scallop_mm : float, optional
        Finishing scallop height.
    toolpaths : str or Path or BoundToolpath, optional
        Nominal toolpaths to use instead of programming them: a ``.npz`` bound path
        (``blade-cam toolpaths``), APT CLDATA or 3-axis G-code in the nominal frame.
    import_max_distance_mm : float
        Largest gap allowed between imported cutter locations and the nominal surface.
    reconstruction_config : ReconstructionConfig, optional
    deformed : str or Path or tuple of ((n, 3), (m, 3)), optional
        A deformed model already reconstructed (e.g. ``deformed.ply`` of ``blade-cam
        reconstruct``), in the scan frame with the nominal's faces: skips the
        reconstruction.
    gouge_check : bool
        Refuse the program if it gouges the deformed model or touches the sound surface
        outside the deposit region (:func:`blade_cam.cam.gouge.check_gouge`).
    verify_rs274 : bool
        Interpret the G-code with LinuxCNC rs274 (when installed) and compare it with the
        program within 1 µm; a mismatch raises.
    coolant : bool
        Flood coolant on in the G-code.
    program_number : int
        Fanuc ``O`` number.
    progress : callable, optional
        ``progress(step, fraction)``.

    Returns
    -------
    RepairResult

    Raises
    ------
    BladeCamInputError
        Bad files or options, or no deposit to machine.
    RegistrationError
        The reconstruction failed.
    ToolpathGougeError
        The repair program would gouge the blade.
    MachineLimitError
        The program does not fit the machine.
    """
    from blade_cam.cam.clipping import deposit_excess, deposit_mask
    from blade_cam.cam.gouge import check_gouge, settle
    from blade_cam.cam.posts.cldata import write_cldata
    from blade_cam.cam.posts.gcode import post_gcode_detailed
    from blade_cam.cam.program import concatenate as concat_programs
    from blade_cam.cam.rs274 import Rs274Error, check_rs274, find_rs274, run_rs274
    from blade_cam.cam.simulation import air_cut, simulate
    from blade_cam.cam.transfer import transfer
    from blade_cam.geometry.closest_point import MeshQuery
    from blade_cam.geometry.mesh_ops import vertex_normals
    from blade_cam.io import (
        as_mesh,
        atomic_output,
        read_mesh,
        read_points,
        write_json,
        write_mesh,
        write_text_atomic,
    )
    from blade_cam.reconstruction.pipeline import reconstruct
    from blade_cam.tolerances import TOOLPATH

    t_all = time.perf_counter()
    times: dict[str, float] = {}

    def step(name: str, fraction: float) -> float:
        if progress is not None:
            progress(name, fraction)
        return time.perf_counter()

    mach = get_machine(machine, dialect=dialect)
    tool = default_tool() if tool is None else tool
    if not isinstance(tool, BallEndMill):
        raise BladeCamInputError(f"tool: expected a BallEndMill, got {type(tool).__name__}")
    out = Path(outdir)
    if out.exists() and not out.is_dir():
        raise BladeCamInputError(f"{out}: output folder is a file")
    out.mkdir(parents=True, exist_ok=True)
    files = {
        "deformed": out / "deformed.ply",
        "cldata": out / "repair.cl",
        "gcode": out / "repair.ngc",
        "report": out / "simulation.json",
        "png": out / "simulation.png",
    }

    t = step("read", 0.0)
    V_nom, F = read_mesh(nominal_path)
    P = read_points(scan_path)
    times["read_s"] = time.perf_counter() - t

    t = step("reconstruct", 0.05)
    if deformed is None:
        rec = reconstruct((V_nom, F), P, reconstruction_config)
        V = np.asarray(rec.vertices, dtype=np.float64)
        F = np.asarray(rec.faces, dtype=np.int64)
        rec_report = {
            "nominal_to_scan": np.asarray(rec.nominal_to_scan).tolist(),
            "report": rec.report,
        }
    else:
        V, F_d = read_mesh(deformed) if isinstance(deformed, str | Path) else deformed
        V, F_d = as_mesh(V, F_d, name="deformed")
        if F_d.shape != F.shape or not np.array_equal(F_d, F):
            raise BladeCamInputError(
                f"deformed: expected the nominal's {len(F)} faces (same topology), got "
                f"{len(F_d)} different faces"
            )
        rec_report = {"given": str(deformed) if isinstance(deformed, str | Path) else "arrays"}
    write_mesh(files["deformed"], V, F)
    times["reconstruct_s"] = time.perf_counter() - t

    t = step("deposit", 0.45)
    query = MeshQuery(V, F)
    mask = deposit_mask(P, V, F, query=query)
    if not mask.any():
        raise BladeCamInputError(
            f"{scan_path}: no deposit above the reconstructed blade (height > "
            f"{TOOLPATH.excess_tolerance_mm} mm): nothing to machine; the deformed model is "
            f"in {files['deformed']}"
        )
    # The deposit as the scan shows it, inside the machining region only (outside it the
    # excess is scanner noise and glints).
    excess = np.where(
        mask,
        np.maximum(
            deposit_excess(P, V, F, max_distance_mm=TOOLPATH.deposit_search_mm, query=query),
            0.0,
        ),
        0.0,
    )
    deposited_V = V + excess[:, None] * vertex_normals(V, F)
    times["deposit_s"] = time.perf_counter() - t

    t = step("toolpaths", 0.5)
    if toolpaths is None:
        nominal = nominal_toolpaths(V_nom, F, tool, strategies=strategies, scallop_mm=scallop_mm)
        source = "strategies: " + ", ".join(s for s in STRATEGIES if s in strategies)
    elif isinstance(toolpaths, BoundToolpath):
        nominal, source = toolpaths, "given BoundToolpath"
    else:
        nominal = _load_nominal_paths(toolpaths, V_nom, F, tool, import_max_distance_mm)
        source = str(toolpaths)
    if nominal.tool != tool:
        tool = nominal.tool
    times["toolpaths_s"] = time.perf_counter() - t

    t = step("transfer", 0.6)
    # The balls were settled on the nominal's facets; settle them again on the deformed
    # model's own facets (a local push-out, contacts unchanged) before transferring.
    nominal = settle(nominal, V, F)
    geometry = transfer(nominal, V, F)
    times["transfer_s"] = time.perf_counter() - t

    t = step("clip", 0.65)
    setups = machine_setups(mach, V, F)
    planned, four_axis = _clip_per_setup(
        geometry, nominal, mask, V, F, tool, deposited_V, query, mach, setups
    )
    if not planned and four_axis is not None and four_axis["n_uncut"]:
        raise BladeCamInputError(
            f"machine {mach.name!r}: no point of the deposit region can be cut with a tool "
            f"axis the A axis can hold without the tool body touching the part "
            f"({four_axis['n_uncut']} points tried); use a 5-axis machine"
        )
    if not planned:
        raise BladeCamInputError(
            "toolpaths: no nominal toolpath point lies in the deposit region "
            f"({int(mask.sum())} vertices); program the region ({source}) or use other "
            "strategies"
        )
    multi = len(setups) > 1
    if multi:
        for number, _, _ in planned:
            files[f"cldata_setup{number}"] = out / f"repair_setup{number}.cl"
            files[f"gcode_setup{number}"] = out / f"repair_setup{number}.ngc"
        del files["gcode"]
    times["clip_s"] = time.perf_counter() - t

    gouge_reports = None
    if gouge_check:
        t = step("gouge", 0.7)
        gouge_reports = [
            check_gouge(prog, V, F, tool, protected_mask=~mask, query=query)
            for _, _, prog in planned
        ]
        times["gouge_s"] = time.perf_counter() - t

    program = (
        planned[0][2]
        if not multi
        else concat_programs(
            [prog for _, _, prog in planned], name="blade_cam repair (all set-ups)"
        )
    )
    t = step("simulate", 0.75)
    sim = simulate(
        program, V, F, tool, deposited_V=deposited_V, region_mask=mask, png_path=files["png"]
    )
    air = air_cut(program, deposited_V, F)
    times["simulate_s"] = time.perf_counter() - t

    t = step("post", 0.9)
    write_text_atomic(files["cldata"], write_cldata(program))
    posts = []
    for number, setup, prog in planned:
        notes = _setup_notes(number, len(planned), setup) if multi else ()
        posted = post_gcode_detailed(
            prog,
            mach,
            setup=setup,
            program_number=program_number + (number - 1 if multi else 0),
            coolant=coolant,
            comment=f"blade_cam repair of {Path(nominal_path).name}",
            header_comments=notes,
        )
        if multi:
            write_text_atomic(
                files[f"cldata_setup{number}"],
                write_cldata(prog.transformed(setup.workpiece_to_machine), comments=notes),
            )
        posts.append(posted)
    times["post_s"] = time.perf_counter() - t

    # Each G-code is verified under its temporary name and published only if it passes.
    rs274_reports = []
    have_rs274 = verify_rs274 and find_rs274() is not None
    if have_rs274:
        step("rs274", 0.95)
    t = time.perf_counter()
    for (number, _, prog), posted in zip(planned, posts, strict=True):
        target = files[f"gcode_setup{number}"] if multi else files["gcode"]
        rep: dict = {"checked": False}
        with atomic_output(target) as tmp_gcode:
            tmp_gcode.write_text(posted.text, encoding="utf-8")
            if have_rs274:
                check = check_rs274(run_rs274(tmp_gcode), posted, prog)
                rep = {"checked": True, **check.to_dict()}
                if not check.ok:
                    raise Rs274Error(
                        f"{target}: rs274 verification failed, G-code not written: {check.message}"
                    )
        if verify_rs274 and not have_rs274:
            rep["reason"] = "rs274 (LinuxCNC) is not installed"
        rs274_reports.append(rep)
    if have_rs274:
        times["rs274_s"] = time.perf_counter() - t

    times["total_s"] = time.perf_counter() - t_all
    setup_entries = [
        {
            "number": number,
            "label": setup.label,
            "scan_to_machine": setup.workpiece_to_machine.tolist(),
            "n_moves": int(len(prog)),
            "n_feed_moves": int(np.count_nonzero(prog.motion == 1)),
            "gouge": None if gouge_reports is None else gouge_reports[j].to_dict(),
            "gcode": _gcode_summary(mach, posted),
            "rs274": rs274_reports[j],
            "files": {
                "cldata": str(files.get(f"cldata_setup{number}", files["cldata"])),
                "gcode": str(files.get(f"gcode_setup{number}", files.get("gcode"))),
            },
        }
        for j, ((number, setup, prog), posted) in enumerate(zip(planned, posts, strict=True))
    ]
    report = {
        "inputs": {"nominal": str(nominal_path), "scan": str(scan_path)},
        "mesh": {"n_vertices": int(len(V)), "n_faces": int(len(F)), "n_scan_points": int(len(P))},
        "reconstruction": rec_report,
        "toolpaths": {
            "source": source,
            "name": nominal.name,
            "n_points": int(len(nominal)),
            "n_passes": int(nominal.n_passes),
        },
        "deposit": {
            "n_vertices": int(mask.sum()),
            "max_excess_mm": float(excess[mask].max()) if mask.any() else 0.0,
        },
        "program": {
            "n_moves": int(len(program)),
            "n_feed_moves": int(np.count_nonzero(program.motion == 1)),
            "tool": tool.to_dict(),
            "feed_length_mm": air.feed_length_mm,
            "air_cut_fraction": air.air_fraction,
        },
        "gouge": None if gouge_reports is None else _worst_gouge(gouge_reports),
        **({} if four_axis is None else {"four_axis": four_axis}),
        "simulation": sim.to_dict(),
        "machine": mach.to_dict(),
        "setup": {"scan_to_machine": planned[0][1].workpiece_to_machine.tolist()},
        "setups": setup_entries,
        "gcode": setup_entries[0]["gcode"] if not multi else _merge_gcode(setup_entries),
        "rs274": rs274_reports[0] if not multi else _merge_rs274(rs274_reports),
        "seconds": times,
        "files": {k: str(v) for k, v in files.items()},
    }
    write_json(files["report"], report)
    step("done", 1.0)
    return RepairResult(
        outdir=out,
        files=files,
        program=program,
        machine=mach,
        setup=planned[0][1],
        deposit_mask=mask,
        report=report,
        setups=tuple(setup for _, setup, _ in planned),
        programs=tuple(prog for _, _, prog in planned),
    )


def _clip_per_setup(geometry, nominal, mask, V, F, tool, deposited_V, query, mach, setups):
    """Clip the transferred path once per set-up: ``([(number, setup, program), ...], notes)``.

    One set-up (5-axis machines): the whole region, then
    :func:`~blade_cam.cam.kinematics.fit_axes_to_machine`. A 4-axis machine: the axes are
    first put in the plane A can turn and tilted within it until the tool body clears
    (:func:`~blade_cam.cam.fouraxis.fourth_axis_geometry`); the points no tilt clears are
    left out, and ``notes`` is its summary (``None`` otherwise). Several set-ups (3-axis):
    each point goes to the set-up that reaches its tool axis
    (:func:`~blade_cam.cam.setups.assign_setups`), whose vertical tool it is clipped with;
    set-ups with nothing to cut are left out.
    """
    from blade_cam.cam.clipping import clip_to_region, region_value
    from blade_cam.cam.fouraxis import fourth_axis_geometry
    from blade_cam.cam.setups import (
        assign_setups,
        clear_columns,
        spindle_direction,
        vertical_geometry,
    )
    from blade_cam.tolerances import TOOLPATH

    common = {"deposited_V": deposited_V, "query": query}
    inside = region_value(nominal, mask, F) >= TOOLPATH.mask_threshold - 1e-12
    if len(setups) == 1 and mach.kind == "xyza":
        # The tool axes in the plane A can turn, tilted within it where the tool body would
        # touch; points no tilt clears are left uncut. Leads and links are then computed
        # for these axes.
        fit = fourth_axis_geometry(
            geometry, setups[0], tool, V, F, pass_id=nominal.pass_id, candidates=inside
        )
        prog = clip_to_region(
            fit.geometry,
            nominal,
            mask,
            V,
            F,
            tool,
            point_mask=fit.keep,
            max_link_turn_deg=_FOUR_AXIS_LINK_TURN_DEG,
            name="blade_cam repair",
            **common,
        )
        report = fit.to_dict(geometry.contact)
        if len(prog) == 0:
            return [], report
        return [(1, setups[0], fit_axes_to_machine(prog, mach, setups[0]))], report
    if len(setups) == 1:
        prog = clip_to_region(
            geometry, nominal, mask, V, F, tool, name="blade_cam repair", **common
        )
        if len(prog) == 0:
            return [], None
        # 5-axis machines: the program as it is (fit_axes_to_machine leaves it unchanged).
        return [(1, setups[0], fit_axes_to_machine(prog, mach, setups[0]))], None
    which = assign_setups(
        geometry.axis,
        setups,
        mach,
        tool,
        pass_id=nominal.pass_id,
        candidates=inside,
        contact=geometry.contact,
        clear=clear_columns(geometry.centre, setups, V, F, tool, candidates=inside),
    )
    planned = []
    for j, setup in enumerate(setups):
        if not np.any(which == j):
            continue
        prog = clip_to_region(
            vertical_geometry(geometry, setup, tool),
            nominal,
            mask,
            V,
            F,
            tool,
            point_mask=which == j,
            retract_direction=spindle_direction(setup),
            name=f"blade_cam repair set-up {j + 1}",
            **common,
        )
        if len(prog):
            planned.append((j + 1, setup, fit_axes_to_machine(prog, mach, setup)))
    return planned, None


def _setup_notes(number: int, count: int, setup: Setup) -> tuple[str, ...]:
    """Header comment lines documenting a set-up and its transform."""
    T = setup.workpiece_to_machine
    rows = [" ".join(f"{v:.6f}" for v in T[i, :3]) + f" | {T[i, 3]:.6f}" for i in range(3)]
    return (
        f"set-up {number} of {count}: {setup.label}",
        "scan frame to this set-up's machine frame x' = R x + t, rows R | t:",
        *rows,
    )


def _gcode_summary(mach: Machine, posted) -> dict:
    return {
        "dialect": mach.dialect,
        "n_motion_lines": int(posted.joints.shape[0]),
        "joint_min": np.nanmin(posted.joints, axis=0).tolist(),
        "joint_max": np.nanmax(posted.joints, axis=0).tolist(),
    }


def _merge_gcode(entries: list[dict]) -> dict:
    g = [e["gcode"] for e in entries]
    return {
        "dialect": g[0]["dialect"],
        "n_motion_lines": int(sum(x["n_motion_lines"] for x in g)),
        "joint_min": np.min([x["joint_min"] for x in g], axis=0).tolist(),
        "joint_max": np.max([x["joint_max"] for x in g], axis=0).tolist(),
        "n_programs": len(g),
    }


def _merge_rs274(reports: list[dict]) -> dict:
    if not all(r.get("checked") for r in reports):
        return {k: v for k, v in reports[0].items() if k in ("checked", "reason")}
    return {
        "checked": True,
        "ok": all(r["ok"] for r in reports),
        "n_moves": int(sum(r["n_moves"] for r in reports)),
        "max_tip_error_mm": max(r["max_tip_error_mm"] for r in reports),
        "n_programs": len(reports),
    }


def _worst_gouge(reports) -> dict:
    if len(reports) == 1:
        return reports[0].to_dict()
    d = [r.to_dict() for r in reports]
    return {
        "moves_checked": int(sum(x["moves_checked"] for x in d)),
        "samples_checked": int(sum(x["samples_checked"] for x in d)),
        "min_clearance_mm": min(x["min_clearance_mm"] for x in d),
        "max_penetration_mm": max(x["max_penetration_mm"] for x in d),
        "min_rapid_clearance_mm": min(x["min_rapid_clearance_mm"] for x in d),
        "min_body_clearance_mm": min(x["min_body_clearance_mm"] for x in d),
        "region_checked": all(x["region_checked"] for x in d),
    }
