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
from blade_cam.cam.machines import Machine, Setup, default_setup, get_machine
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
DEFAULT_STRATEGIES = ("finishing", "tip")

Progress = Callable[[str, float], None]


@dataclass(frozen=True, eq=False)
class RepairResult:
    """What :func:`run_repair` produced.

    Parameters
    ----------
    outdir : Path
    files : dict of str to Path
        ``deformed``, ``cldata``, ``gcode``, ``report``, ``png``.
    program : ClProgram
        The clipped repair program, scan frame.
    machine : Machine
    setup : Setup
        Scan frame to machine frame.
    deposit_mask : (n,) bool
        Vertices of the deformed model to machine.
    report : dict
        Everything written to ``simulation.json``.
    """

    outdir: Path
    files: dict
    program: ClProgram
    machine: Machine
    setup: Setup
    deposit_mask: np.ndarray
    report: dict = field(repr=False)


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
    from blade_cam.cam.clipping import clip_to_region, deposit_excess, deposit_mask
    from blade_cam.cam.gouge import check_gouge, settle
    from blade_cam.cam.posts.cldata import write_cldata
    from blade_cam.cam.posts.gcode import post_gcode_detailed
    from blade_cam.cam.rs274 import Rs274Error, check_rs274, find_rs274, run_rs274
    from blade_cam.cam.simulation import simulate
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
    program = clip_to_region(
        geometry,
        nominal,
        mask,
        V,
        F,
        tool,
        deposited_V=deposited_V,
        query=query,
        name="blade_cam repair",
    )
    if len(program) == 0:
        raise BladeCamInputError(
            "toolpaths: no nominal toolpath point lies in the deposit region "
            f"({int(mask.sum())} vertices); program the region ({source}) or use other "
            "strategies"
        )
    setup = default_setup(mach, V, F)
    # 3- and 4-axis machines: tilt each tool about its ball centre into a reachable axis.
    program = fit_axes_to_machine(program, mach, setup)
    times["clip_s"] = time.perf_counter() - t

    gouge_report = None
    if gouge_check:
        t = step("gouge", 0.7)
        gouge_report = check_gouge(program, V, F, tool, protected_mask=~mask, query=query)
        times["gouge_s"] = time.perf_counter() - t

    t = step("simulate", 0.75)
    sim = simulate(
        program, V, F, tool, deposited_V=deposited_V, region_mask=mask, png_path=files["png"]
    )
    times["simulate_s"] = time.perf_counter() - t

    t = step("post", 0.9)
    write_text_atomic(files["cldata"], write_cldata(program))
    posted = post_gcode_detailed(
        program,
        mach,
        setup=setup,
        program_number=program_number,
        coolant=coolant,
        comment=f"blade_cam repair of {Path(nominal_path).name}",
    )
    times["post_s"] = time.perf_counter() - t

    # The G-code is verified under its temporary name and published only if it passes.
    rs274_report: dict = {"checked": False}
    with atomic_output(files["gcode"]) as tmp_gcode:
        tmp_gcode.write_text(posted.text, encoding="utf-8")
        if verify_rs274 and find_rs274() is not None:
            t = step("rs274", 0.95)
            check = check_rs274(run_rs274(tmp_gcode), posted, program)
            rs274_report = {"checked": True, **check.to_dict()}
            times["rs274_s"] = time.perf_counter() - t
            if not check.ok:
                raise Rs274Error(
                    f"{files['gcode']}: rs274 verification failed, G-code not written: "
                    f"{check.message}"
                )
    if verify_rs274 and find_rs274() is None:
        rs274_report["reason"] = "rs274 (LinuxCNC) is not installed"

    times["total_s"] = time.perf_counter() - t_all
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
        },
        "gouge": None if gouge_report is None else gouge_report.to_dict(),
        "simulation": sim.to_dict(),
        "machine": mach.to_dict(),
        "setup": {"scan_to_machine": setup.workpiece_to_machine.tolist()},
        "gcode": {
            "dialect": mach.dialect,
            "n_motion_lines": int(posted.joints.shape[0]),
            "joint_min": np.nanmin(posted.joints, axis=0).tolist(),
            "joint_max": np.nanmax(posted.joints, axis=0).tolist(),
        },
        "rs274": rs274_report,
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
        setup=setup,
        deposit_mask=mask,
        report=report,
    )
