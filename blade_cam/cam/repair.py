"""The one-shot adaptive repair flow: nominal + scan in, verified G-code out, as named steps.

:func:`run_repair` runs these steps (each timed in the report, each a function here):

1. :func:`read_inputs` — the nominal mesh (PLY/OBJ/STL/STEP) and the scan points;
2. :func:`deformed_model` — reconstruct the deformed blade with the nominal topology
   (:func:`blade_cam.reconstruction.pipeline.reconstruct`, Su et al.), or take one given;
3. :func:`find_deposit` — the deposit region (scan above the model) and its height;
4. :func:`prepare_nominal` — segmentation and nominal toolpaths (strategies) or imported
   ones. It depends on the nominal only: a batch computes it once and passes it to every
   blade's :func:`run_repair` as ``prepared=``;
5. :func:`transfer_paths` — settle the balls on the deformed facets, transfer the paths;
6. :func:`plan_setups` — clip to the deposit per machine set-up, leads and safe links;
7. :func:`correct_programs` — correct the moves that would gouge (lift, tilt), check again,
   drop only what cannot be corrected (named in the report);
8. simulate (:func:`blade_cam.cam.simulation.simulate`) and render ``simulation.png``;
9. :func:`post_programs` — ``repair.cl`` (APT CLDATA, scan frame) and ``repair.ngc``
   (machine G-code), verified with LinuxCNC ``rs274`` when installed.

The set always holds ``deformed.ply`` (the reconstructed blade, the target) and
``deposited.ply`` (the part as welded, before machining: the deformed model with the
deposit region's vertices fitted to the scanned weld, :func:`find_deposit`), both with the
nominal's faces (vertex *i* is nominal vertex *i*), in the scan (part) frame.

With a STEP nominal the set also holds ``deformed.step`` (:func:`deformed_step`: the
nominal's B-rep deformed through the fit) beside ``deformed.ply``.

A 3-axis machine gets two set-ups (:func:`blade_cam.cam.machines.machine_setups`); each is
clipped, checked and posted on its own: ``repair_setup1.ngc`` / ``.cl``,
``repair_setup2.ngc`` / ``.cl`` (CLDATA in that set-up's machine frame); ``repair.cl`` then
holds all set-ups in the scan frame and there is no ``repair.ngc``.

The output folder is one set: built under a temporary sibling name and renamed whole
(:func:`blade_cam.io.atomic.atomic_directory`) — a failed or interrupted run leaves the
previous set untouched and nothing of its own.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from blade_cam.cam.clipping import clip_to_region, region_value
from blade_cam.cam.correction import correct_program
from blade_cam.cam.deposit import deposit_estimate
from blade_cam.cam.fouraxis import fourth_axis_geometry
from blade_cam.cam.gouge import check_gouge, settle
from blade_cam.cam.import_paths import import_toolpath
from blade_cam.cam.kinematics import fit_axes_to_machine
from blade_cam.cam.machines import Machine, Setup, get_machine, machine_setups
from blade_cam.cam.posts.cldata import write_cldata
from blade_cam.cam.posts.gcode import post_gcode_detailed
from blade_cam.cam.program import ClProgram
from blade_cam.cam.program import concatenate as concat_programs
from blade_cam.cam.rs274 import Rs274Error, find_rs274, rs274_readable, verify_posted
from blade_cam.cam.setups import assign_setups, clear_columns, spindle_direction, vertical_geometry
from blade_cam.cam.simulation import air_cut, simulate
from blade_cam.cam.toolpath import (
    BoundToolpath,
    concatenate_toolpaths,
    load_toolpath,
    pass_floor,
)
from blade_cam.cam.tools import BallEndMill, default_tool
from blade_cam.cam.transfer import transfer
from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import mesh_components, signed_volume
from blade_cam.geometry.seams import weld_seams
from blade_cam.io import as_mesh, read_mesh, read_points, write_json, write_mesh
from blade_cam.io.atomic import atomic_directory, check_output_folder, write_text_atomic
from blade_cam.reconstruction.checked import checked_reconstruct
from blade_cam.reconstruction.trust import orient_nominal
from blade_cam.tolerances import TOOLPATH

__all__ = [
    "DEFAULT_STRATEGIES",
    "STRATEGIES",
    "Deposit",
    "PreparedNominal",
    "RepairOptions",
    "RepairResult",
    "correct_programs",
    "deformed_model",
    "deformed_step",
    "find_deposit",
    "nominal_toolpaths",
    "oriented_nominal",
    "plan_setups",
    "post_programs",
    "prepare_nominal",
    "read_inputs",
    "read_nominal",
    "run_repair",
    "transfer_paths",
    "with_finish_allowance",
]

#: Strategies ``run_repair`` can program on the nominal, in machining order.
STRATEGIES = ("roughing", "finishing", "tip")
DEFAULT_STRATEGIES = ("roughing", "finishing", "tip")

Progress = Callable[[str, float], None]

#: A corrected program whose fit to the machine turns an axis by more than this is checked
#: again as fitted (degrees).
_REFIT_DEG = 1e-4

#: 4-axis machines: a rapid between two pieces whose tool axes differ by more than this
#: goes round the clearance sphere instead of straight (degrees).
_FOUR_AXIS_LINK_TURN_DEG = 30.0

#: Names a repair output folder holds; an existing folder with anything else is refused
#: (the whole folder is replaced by the new set).
_SET_NAMES = re.compile(
    r"(deformed\.(ply|step)|deposited\.ply|repair(_setup\d+)?\.(cl|ngc)|simulation\.(json|png))\Z"
)

#: Nominal suffixes that also give a deformed STEP solid (the nominal's B-rep, deformed).
_STEP_SUFFIXES = (".step", ".stp")


@dataclass(frozen=True, eq=False)
class RepairResult:
    """What :func:`run_repair` produced.

    Parameters
    ----------
    outdir : Path
    files : dict of str to Path
        ``deformed``, ``deposited``, ``cldata``, ``gcode``, ``report``, ``png`` (and
        ``deformed_step``,
        ``deformed.step``, when the nominal is a STEP file); on a 3-axis machine
        ``gcode`` is replaced by ``gcode_setup1``, ``gcode_setup2`` and there are
        ``cldata_setup1``, ``cldata_setup2`` (``cldata`` then holds all set-ups, scan frame).
    program : ClProgram
        The repair program (all set-ups one after the other), scan frame.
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


@dataclass(frozen=True, eq=False)
class PreparedNominal:
    """The nominal side of a repair, independent of any scan (compute once per nominal).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
        The nominal mesh.
    toolpath : BoundToolpath
        Nominal toolpaths bound on it.
    tool : BallEndMill
        The toolpaths' cutter.
    source : str
        Where the toolpaths came from (for the report).
    """

    vertices: np.ndarray
    faces: np.ndarray
    toolpath: BoundToolpath
    tool: BallEndMill
    source: str


@dataclass(frozen=True, eq=False)
class Deposit:
    """The deposit region of a deformed model.

    Parameters
    ----------
    mask : (n,) bool
        Vertices to machine.
    excess : (n,) float
        Deposit height above the model along its vertex normals (mm), 0 outside the mask.
    deposited_V : (n, 3) float
        The part before machining (as welded), the model's topology: the mask's vertices
        fitted to the scanned weld (:func:`blade_cam.cam.deposit.deposited_surface`).
    fit : dict
        Figures of that fit (:meth:`blade_cam.cam.deposit.DepositedSurface.to_dict`).
    """

    mask: np.ndarray
    excess: np.ndarray
    deposited_V: np.ndarray
    fit: dict = field(default_factory=dict)


def oriented_nominal(V, F) -> tuple[np.ndarray, int]:
    """The nominal's faces consistently wound and facing outward, shell by shell.

    :func:`blade_cam.reconstruction.trust.orient_nominal` repairs mixed windings (each
    patch by breadth-first search, turned away from its centroid); a consistently wound
    shell (connected component) whose enclosed volume is negative — inward normals, as some
    exporters write them — is turned round too. Segmentation, strategies, the gouge check
    and the reconstruction then all see outward normals, whatever the file's winding.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int

    Returns
    -------
    faces : (m, 3) int64
        Same rows (same vertex sets), outward windings.
    n_reversed : int
        Rows whose winding changed.
    """
    V, F = as_mesh(V, F, name="nominal")
    F1, _ = orient_nominal(V, F)
    shell = mesh_components(F1, len(V))[F1[:, 0]]
    out = np.array(F1, dtype=np.int64)
    for c in np.unique(shell):
        rows = shell == c
        if signed_volume(V, F1[rows]) < 0.0:
            out[rows] = F1[rows][:, ::-1]
    return out, int(np.count_nonzero(np.any(out != F, axis=1)))


def read_nominal(nominal) -> tuple[np.ndarray, np.ndarray]:
    """The nominal mesh from a file or arrays, outward oriented (:func:`oriented_nominal`).

    Every CAM entry point reads the nominal through this function (once). Seams of
    duplicated vertices (a face-by-face CAD export, a triangle soup) are merged first
    (:func:`blade_cam.geometry.seams.weld_seams`): the strategies walk the mesh's edges.
    """
    V, F = read_mesh(nominal) if isinstance(nominal, str | Path) else as_mesh(*nominal)
    merged = weld_seams(V, F)
    return merged.vertices, oriented_nominal(merged.vertices, merged.faces)[0]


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
    # strategies (H1) and segmentation are imported here: strategies imports cam.gouge,
    # and the segmentation is only needed when no labels are given.
    from blade_cam.cam import strategies as strat
    from blade_cam.segmentation.nominal_regions import segment_nominal

    unknown = [s for s in strategies if s not in STRATEGIES]
    if unknown or not strategies:
        raise BladeCamInputError(
            f"strategies: unknown {unknown or strategies!r}, expected some of "
            + ", ".join(STRATEGIES)
        )
    if labels is None:
        labels = segment_nominal(V, F).labels
    kw = {} if scallop_mm is None else {"scallop_mm": float(scallop_mm)}
    build = {
        "roughing": lambda: strat.roughing_layers(V, F, labels, tool),
        "finishing": lambda: strat.isoparametric_finishing(V, F, labels, tool, **kw),
        "tip": lambda: strat.tip_finishing(V, F, labels, tool, **kw),
    }
    paths = [build[s]() for s in STRATEGIES if s in strategies]
    return concatenate_toolpaths(
        paths, name="+".join(s for s in STRATEGIES if s in strategies), V=V, F=F
    )


def prepare_nominal(
    nominal,
    *,
    tool: BallEndMill | None = None,
    strategies: Sequence[str] = DEFAULT_STRATEGIES,
    scallop_mm: float | None = None,
    toolpaths=None,
    import_max_distance_mm: float = 0.05,
) -> PreparedNominal:
    """Segment the nominal and program (or import) its toolpaths: step 4, scan independent.

    Parameters
    ----------
    nominal : str or Path or tuple of ((n, 3), (m, 3))
        Nominal model file or arrays.
    tool : BallEndMill, optional
        Default :func:`blade_cam.cam.tools.default_tool`; imported toolpaths bring theirs
        (a CLDATA file's ``CUTTER``/``TLDATA``/``LOADTL``/``SPINDL``) unless one is given.
    strategies : sequence of str
        See :func:`nominal_toolpaths`; ignored with ``toolpaths``.
    scallop_mm : float, optional
        Finishing and tip scallop; default ``TOOLPATH.repair_scallop_mm`` (what the
        reconstruction's error band leaves under the repair target, not the nominal
        strategies' default).
    toolpaths : str or Path or BoundToolpath, optional
        A ``.npz`` bound path, APT CLDATA or 3-axis G-code in the nominal frame.
    import_max_distance_mm : float
        Largest gap between imported cutter locations and the nominal surface.

    Returns
    -------
    PreparedNominal
    """
    if tool is not None and not isinstance(tool, BallEndMill):
        raise BladeCamInputError(f"tool: expected a BallEndMill, got {type(tool).__name__}")
    V, F = read_nominal(nominal)
    if toolpaths is None:
        tool = default_tool() if tool is None else tool
        scallop_mm = TOOLPATH.repair_scallop_mm if scallop_mm is None else scallop_mm
        path = nominal_toolpaths(V, F, tool, strategies=strategies, scallop_mm=scallop_mm)
        source = "strategies: " + ", ".join(s for s in STRATEGIES if s in strategies)
    elif isinstance(toolpaths, BoundToolpath):
        path, source = toolpaths, "given BoundToolpath"
    else:
        p = Path(toolpaths)
        if p.suffix.lower() == ".npz":
            path = load_toolpath(p)
        else:
            path = import_toolpath(p, V, F, max_distance_mm=import_max_distance_mm, tool=tool)
        source = str(toolpaths)
    return PreparedNominal(V, F, path, path.tool, source)


def read_inputs(nominal_path, scan_path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step 1: the nominal mesh (outward oriented) and the scan points, ``(V_nom, F, P)``."""
    V_nom, F = read_nominal(nominal_path)
    return V_nom, F, read_points(scan_path)


def deformed_model(
    V_nom, F, P, *, config=None, deformed=None, name: str = "scan"
) -> tuple[np.ndarray, dict]:
    """Step 2: the deformed model with the nominal's faces, and its report entry.

    Parameters
    ----------
    V_nom : (n, 3) float
    F : (m, 3) int
    P : (k, 3) float
        Scan points.
    config : ReconstructionConfig, optional
    deformed : str or Path or tuple, optional
        A model already reconstructed (same faces): used as it is.
    name : str
        The scan's file name, for the scan checks' messages
        (:func:`~blade_cam.reconstruction.checked.checked_reconstruct`).

    Returns
    -------
    V : (n, 3) float
    report : dict
    """
    if deformed is None:
        rec = checked_reconstruct((V_nom, F), P, config, name=name)
        if not np.array_equal(np.asarray(rec.faces), F):
            raise BladeCamInputError("reconstruction: the faces changed (internal error)")
        return np.asarray(rec.vertices, dtype=np.float64), {
            "nominal_to_scan": np.asarray(rec.nominal_to_scan).tolist(),
            "report": rec.report,
        }
    V, F_d = read_mesh(deformed) if isinstance(deformed, str | Path) else deformed
    V, F_d = as_mesh(V, F_d, name="deformed")
    if len(V) != len(V_nom) or len(F_d) != len(F):
        # a reconstruction of the nominal as given (its seams, repeated and collapsed
        # triangles in the file): cleaned by the rule read_nominal applied to the nominal
        merged = weld_seams(V, F_d)
        V, F_d = merged.vertices, merged.faces
    # The same triangles, whatever their winding (the nominal's is made outward here).
    if F_d.shape != F.shape or not np.array_equal(np.sort(F_d, axis=1), np.sort(F, axis=1)):
        raise BladeCamInputError(
            f"deformed: expected the nominal's {len(F)} faces (same topology), got "
            f"{len(F_d)} different faces"
        )
    return V, {"given": str(deformed) if isinstance(deformed, str | Path) else "arrays"}


def find_deposit(P, V, F, *, query: MeshQuery, where: str = "scan") -> Deposit:
    """Step 3: the deposit region and the as-welded surface (raises when there is none).

    :func:`blade_cam.cam.deposit.deposit_estimate`: outside the region the scan's excess is
    noise and glints and the surface stays on the model; inside, its vertices are fitted to
    the scanned weld (``deposited.ply`` of the set).
    """
    est = deposit_estimate(P, V, F, query=query)
    if not est.mask.any():
        raise BladeCamInputError(
            f"{where}: no deposit above the reconstructed blade (height > "
            f"{TOOLPATH.excess_tolerance_mm} mm): nothing to machine"
        )
    surface = est.surface
    excess = np.where(est.mask, np.maximum(surface.height, 0.0), 0.0)
    return Deposit(est.mask, excess, surface.vertices, surface.to_dict())


def transfer_paths(prepared: PreparedNominal, V, F, *, allowance_mm: float = 0.0):
    """Step 5: the balls settled on the deformed model's facets, then transferred.

    Parameters
    ----------
    prepared : PreparedNominal
    V : (n, 3) float
        Deformed model.
    F : (m, 3) int
    allowance_mm : float
        Finishing allowance: the balls of every finishing and tip pass (a pass whose
        smallest offset is below ``TOOLPATH.roughing_clip_margin_mm``, the rule clipping
        tells roughing layers by) stand this much further out along their settled normal.

    Returns
    -------
    nominal : BoundToolpath
        The settled bound path (allowance in its ``offset_mm``).
    geometry : PathGeometry
        Its evaluation on the deformed model.
    """
    nominal = with_finish_allowance(settle(prepared.toolpath, V, F), allowance_mm)
    return nominal, transfer(nominal, V, F)


def with_finish_allowance(path: BoundToolpath, allowance_mm: float) -> BoundToolpath:
    """``path`` with ``allowance_mm`` added to the offset of its finishing and tip passes.

    A pass is finishing when its smallest ``offset_mm`` is below
    ``TOOLPATH.roughing_clip_margin_mm`` (roughing layers stand at least the roughing
    allowance above the surface); its points, settle lifts included, move out by exactly
    ``allowance_mm`` along their centre direction.
    """
    if allowance_mm == 0.0 or len(path) == 0:
        return path
    finishing = pass_floor(path.offset_mm, path.pass_id) < TOOLPATH.roughing_clip_margin_mm
    return replace(path, offset_mm=path.offset_mm + np.where(finishing, allowance_mm, 0.0))


def plan_setups(geometry, nominal, deposit: Deposit, V, F, tool, mach, setups):
    """Step 6: clip the transferred path once per set-up.

    One set-up (5-axis machines): the whole region, then
    :func:`~blade_cam.cam.kinematics.fit_axes_to_machine`. A 4-axis machine: the axes are
    first put in the plane A can turn and tilted within it until the tool body clears
    (:func:`~blade_cam.cam.fouraxis.fourth_axis_geometry`); the points no tilt clears are
    left out. Several set-ups (3-axis): each point goes to the set-up that reaches its tool
    axis (:func:`~blade_cam.cam.setups.assign_setups`), whose vertical tool it is clipped
    with; set-ups with nothing to cut are left out.

    Returns
    -------
    planned : list of (int, Setup, ClProgram)
    notes : dict or None
        Summary of the 4-axis fit, or of the 3-axis points no set-up reaches (left uncut).
    """
    mask = deposit.mask
    common = {"deposited_V": deposit.deposited_V}
    inside = region_value(nominal, mask, F) >= TOOLPATH.mask_threshold - 1e-12
    if len(setups) == 1 and mach.kind == "xyza":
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
        return [(1, setups[0], fit_axes_to_machine(prog, mach, setups[0]))], None
    kw = {
        "pass_id": nominal.pass_id,
        "candidates": inside,
        "contact": geometry.contact,
        "clear": clear_columns(geometry.centre, setups, V, F, tool, candidates=inside),
    }
    which = assign_setups(geometry.axis, setups, mach, tool, refuse_unreachable=False, **kw)
    unreachable = np.flatnonzero(inside & (which < 0))
    if unreachable.size == np.count_nonzero(inside):
        assign_setups(geometry.axis, setups, mach, tool, **kw)  # raises, naming a point
    notes = None
    if unreachable.size:
        # Left uncut, named: a vertical tool reaches them in no set-up (or collides).
        notes = {
            "n_unreachable": int(unreachable.size),
            "unreachable": [
                {"point": int(i), "contact": [float(x) for x in geometry.contact[i]]}
                for i in unreachable[:20]
            ],
        }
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
    return planned, notes


def correct_programs(
    planned,
    V,
    F,
    tool,
    deposit: Deposit,
    mach,
    *,
    query: MeshQuery,
    scan_points=None,
    allowance_mm: float = 0.0,
):
    """Step 7: correct every set-up's program where it would gouge, then check it again.

    The corrected program is fitted to the machine again
    (:func:`~blade_cam.cam.kinematics.fit_axes_to_machine`); where that turns an axis
    (more than :data:`_REFIT_DEG`) the fitted program — the one that runs — is checked
    again (:func:`~blade_cam.cam.gouge.check_gouge`, which refuses a gouge it made) and its
    report replaces the correction's. The joint limits of every move are checked by the
    post (:class:`~blade_cam.errors.MachineLimitError` naming the move). With
    ``allowance_mm`` the feed moves are held off the model by that stock (checked against
    model + allowance; rapids and the tool body against the model).

    Returns
    -------
    planned : list of (int, Setup, ClProgram)
        The corrected programs (axes still within the machine: refitted).
    reports : list of CorrectionReport
    """
    out, reports = [], []
    for number, setup, prog in planned:
        fixed, rep = correct_program(
            prog,
            V,
            F,
            tool,
            protected_mask=~deposit.mask,
            query=query,
            deposited_V=deposit.deposited_V,
            stock_points=scan_points,
            machine=mach,
            setup=setup,
            allowance_mm=allowance_mm,
        )
        fitted = fit_axes_to_machine(fixed, mach, setup)
        cos = np.clip(np.einsum("ij,ij->i", fixed.axis, fitted.axis), -1.0, 1.0)
        if len(cos) and np.degrees(np.arccos(cos.min())) > _REFIT_DEG:
            gouge = check_gouge(
                fitted,
                V,
                F,
                tool,
                protected_mask=~deposit.mask,
                query=query,
                allowance_mm=allowance_mm,
            )
            rep = replace(rep, gouge=gouge)
        out.append((number, setup, fitted))
        reports.append(rep)
    return out, reports


def post_programs(
    planned, mach, work: Path, names: dict, *, verify_rs274, allowance_mm=0.0, **post_options
):
    """Step 9: post each set-up's G-code (verified by rs274 when installed) into ``work``.

    Returns the posted programs and one rs274 report per set-up; a set-up's CLDATA carries
    the finishing allowance ``allowance_mm`` as ``THICK``.

    Raises
    ------
    Rs274Error
        rs274 rejects a file or disagrees with the program.
    """
    multi = len(planned) > 1
    posts, reports = [], []
    have_rs274 = verify_rs274 and find_rs274() is not None
    base_number = post_options.pop("program_number")
    for number, setup, prog in planned:
        notes = _setup_notes(number, len(planned), setup) if multi else ()
        posted = post_gcode_detailed(
            prog,
            mach,
            setup=setup,
            program_number=base_number + (number - 1 if multi else 0),
            header_comments=notes,
            **post_options,
        )
        gname = names[f"gcode_setup{number}"] if multi else names["gcode"]
        target = work / gname
        target.write_text(posted.text, encoding="utf-8")
        if multi:
            write_text_atomic(
                work / names[f"cldata_setup{number}"],
                write_cldata(
                    prog.transformed(setup.workpiece_to_machine),
                    comments=notes,
                    thick_mm=_thick(prog, allowance_mm),
                ),
            )
        rep: dict = {"checked": False}
        if have_rs274 or (verify_rs274 and not rs274_readable(mach)):
            check = verify_posted(target, posted, prog)  # rs274, or a read-back (G43.4 ...)
            rep = {"checked": True, **check.to_dict()}
            if not check.ok:
                raise Rs274Error(f"{gname}: rs274 verification failed: {check.message}")
        elif verify_rs274:
            rep["reason"] = "rs274 (LinuxCNC) is not installed"
        posts.append(posted)
        reports.append(rep)
    return posts, reports


def _check_outdir(out: Path) -> None:
    """The output folder may be new, empty, or hold a previous repair set only."""
    check_output_folder(out, option="outdir")
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if not _SET_NAMES.match(p.name))
        if foreign:
            raise BladeCamInputError(
                f"{out}: output folder holds files that are not a repair set "
                f"({', '.join(foreign[:3])}{', ...' if len(foreign) > 3 else ''}); the whole "
                "folder is replaced by the new set: choose a new or empty folder"
            )


@dataclass(frozen=True)
class RepairOptions:
    """How :func:`run_repair` programs, checks and posts (every field a keyword of it).

    Parameters
    ----------
    machine : str or Path or Machine
        Built-in machine name or machine JSON file.
    dialect : {"linuxcnc", "fanuc"}, optional
        Override the machine's dialect.
    tool : BallEndMill, optional
        Default :func:`blade_cam.cam.tools.default_tool`, or with ``toolpaths`` the tool
        the file describes.
    strategies : sequence of str
        Nominal strategies (see :func:`nominal_toolpaths`); ignored with ``toolpaths``.
    scallop_mm : float, optional
        Finishing scallop height (default ``TOOLPATH.repair_scallop_mm``).
    finish_allowance_mm : float
        Stock the finishing and tip passes leave on the deformed model (>= 0, below the
        deposit's height): their balls stand that much further out, the correction and
        gouge check hold them off the model by it, CLDATA says it (``THICK``). The
        model's inward error on the truth then gouges that much less and its outward
        error leaves that much more (``benchmarks/results_cam_foreign.md``).
    toolpaths : str or Path or BoundToolpath, optional
        Nominal toolpaths to use instead of programming them (see :func:`prepare_nominal`).
    import_max_distance_mm : float
        Largest gap allowed between imported cutter locations and the nominal surface.
    reconstruction_config : ReconstructionConfig, optional
    gouge_check : bool
        Correct and check the program against the deformed model and the sound surface
        (:func:`blade_cam.cam.correction.correct_program`); ``False`` skips both.
    verify_rs274 : bool
        Interpret the G-code with LinuxCNC rs274 (when installed) and compare it with the
        program within 1 µm; a mismatch raises.
    coolant : bool
        Flood coolant on in the G-code.
    program_number : int
        Fanuc ``O`` number.
    """

    machine: object = "generic-5axis-ac-trt"
    dialect: str | None = None
    tool: BallEndMill | None = None
    strategies: Sequence[str] = DEFAULT_STRATEGIES
    scallop_mm: float | None = None
    finish_allowance_mm: float = TOOLPATH.finish_allowance_mm
    toolpaths: object = None
    import_max_distance_mm: float = 0.05
    reconstruction_config: object = None
    gouge_check: bool = True
    verify_rs274: bool = True
    coolant: bool = False
    program_number: int = 1000


@dataclass(frozen=True, eq=False)
class _Inputs:
    """Step 1's result: the files named and what they hold (nominal outward oriented)."""

    nominal_path: object
    scan_path: object
    V_nom: np.ndarray
    F: np.ndarray
    P: np.ndarray


@dataclass(frozen=True, eq=False)
class _Model:
    """Steps 2–3: the deformed model (scan frame), its query and the deposit on it."""

    V: np.ndarray
    rec_report: dict
    query: MeshQuery
    deposit: Deposit


@dataclass(frozen=True, eq=False)
class _Plan:
    """Steps 4–7: the nominal side, the transferred path and the checked programs."""

    prepared: PreparedNominal
    nominal: BoundToolpath
    planned: list
    four_axis: dict | None
    corrections: list | None


@dataclass(frozen=True, eq=False)
class _Written:
    """Steps 8–9: what the set holds besides the meshes (report figures)."""

    program: ClProgram
    sim: object
    air: object
    posts: list
    rs274_reports: list
    step_export: dict | None


class _Steps:
    """The timed steps of one run: ``progress(name, fraction)`` then ``times[key]``."""

    def __init__(self, progress: Progress | None):
        self.progress = progress
        self.times: dict[str, float] = {}
        self.start = time.perf_counter()

    def announce(self, name: str, fraction: float) -> None:
        if self.progress is not None:
            self.progress(name, fraction)

    @contextmanager
    def step(self, name: str, fraction: float, key: str):
        self.announce(name, fraction)
        t = time.perf_counter()
        yield
        self.times[key] = time.perf_counter() - t


def run_repair(
    nominal_path,
    scan_path,
    outdir,
    options: RepairOptions | None = None,
    *,
    deformed=None,
    prepared: PreparedNominal | None = None,
    progress: Progress | None = None,
    **overrides,
) -> RepairResult:
    """Run the whole adaptive repair flow and write its outputs to ``outdir`` as one set.

    Parameters
    ----------
    nominal_path : str or Path
        Nominal model (PLY, OBJ, STL, STEP).
    scan_path : str or Path
        Scan points of the welded blade (PLY, XYZ/TXT/CSV, NPY), any pose.
    outdir : str or Path
        Output folder: new, empty or a previous repair set (replaced whole on success).
    options : RepairOptions, optional
        Machine, tool, strategies, checks and post options (default ``RepairOptions()``).
    deformed : str or Path or tuple of ((n, 3), (m, 3)), optional
        A deformed model already reconstructed, in the scan frame with the nominal's
        faces: skips the reconstruction.
    prepared : PreparedNominal, optional
        :func:`prepare_nominal` of this nominal, computed once for many blades (then
        ``tool``, ``strategies``, ``scallop_mm`` and ``toolpaths`` are not used).
    progress : callable, optional
        ``progress(step, fraction)``.
    **overrides
        Fields of :class:`RepairOptions` replacing those of ``options``
        (``run_repair(n, s, out, machine="generic-3axis")``).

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
        No move of the program survives the correction (each refusal is named).
    MachineLimitError
        The program does not fit the machine.
    """
    opts = _options(options, overrides)
    mach = get_machine(opts.machine, dialect=opts.dialect)
    if prepared is not None and not isinstance(prepared, PreparedNominal):
        raise BladeCamInputError(
            f"prepared: expected a PreparedNominal, got {type(prepared).__name__}"
        )
    if opts.tool is not None and not isinstance(opts.tool, BallEndMill):
        raise BladeCamInputError(f"tool: expected a BallEndMill, got {type(opts.tool).__name__}")
    out = Path(outdir)
    _check_outdir(out)
    steps = _Steps(progress)
    with steps.step("read", 0.0, "read_s"):
        inputs = _read_step(nominal_path, scan_path, prepared)
    model = _model_step(inputs, opts, deformed, steps)
    plan = _plan_step(inputs, model, opts, prepared, mach, steps)
    names = _file_names([number for number, _, _ in plan.planned], len(plan.planned) > 1)
    if Path(nominal_path).suffix.lower() in _STEP_SUFFIXES:
        names["deformed_step"] = "deformed.step"
    files = {k: out / v for k, v in names.items()}
    with atomic_directory(out) as work:
        written = _write_set(work, names, inputs, model, plan, mach, opts, steps)
        steps.times["total_s"] = time.perf_counter() - steps.start
        report = _report(inputs, model, plan, written, mach, opts, files, steps.times)
        write_json(work / names["report"], report)
    steps.announce("done", 1.0)
    planned = plan.planned
    return RepairResult(
        outdir=out,
        files=files,
        program=written.program,
        machine=mach,
        setup=planned[0][1],
        deposit_mask=model.deposit.mask,
        report=report,
        setups=tuple(setup for _, setup, _ in planned),
        programs=tuple(prog for _, _, prog in planned),
    )


def _options(options: RepairOptions | None, overrides: dict) -> RepairOptions:
    """``options`` (default ``RepairOptions()``) with the keyword ``overrides`` applied."""
    if options is not None and not isinstance(options, RepairOptions):
        raise BladeCamInputError(f"options: expected a RepairOptions, got {type(options).__name__}")
    known = {f.name for f in fields(RepairOptions)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise TypeError(f"run_repair() got unexpected keyword arguments {unknown}")
    opts = replace(options or RepairOptions(), **overrides)
    a = opts.finish_allowance_mm
    if isinstance(a, bool) or not isinstance(a, int | float) or not (np.isfinite(a) and a >= 0):
        raise BladeCamInputError(f"finish_allowance_mm: expected a length >= 0 mm, got {a!r}")
    return opts


def _read_step(nominal_path, scan_path, prepared: PreparedNominal | None) -> _Inputs:
    """Step 1, and the prepared nominal's faces checked against the nominal read."""
    V_nom, F, P = read_inputs(nominal_path, scan_path)
    if prepared is not None and not np.array_equal(prepared.faces, F):
        raise BladeCamInputError(
            f"prepared: its nominal has other faces than {nominal_path} ({len(prepared.faces)} "
            f"vs {len(F)})"
        )
    return _Inputs(nominal_path, scan_path, V_nom, F, P)


def _model_step(inputs: _Inputs, opts: RepairOptions, deformed, steps: _Steps) -> _Model:
    """Steps 2–3: the deformed model and the deposit on it.

    The scan checks of ``blade-cam reconstruct`` (here for the command, the API and every
    blade of a batch alike, STEP nominals included): around the fit
    (:func:`~blade_cam.reconstruction.checked.checked_reconstruct`); with a model given, the
    one that still matters (a second blade apart, whose points would read as deposit).
    """
    F, P = inputs.F, inputs.P
    name = str(inputs.scan_path)
    if deformed is not None:
        from blade_cam.reconstruction.scan_blades import check_one_blade

        check_one_blade(inputs.V_nom, F, P, name=name)
    with steps.step("reconstruct", 0.05, "reconstruct_s"):
        V, rec_report = deformed_model(
            inputs.V_nom, F, P, config=opts.reconstruction_config, deformed=deformed, name=name
        )
    with steps.step("deposit", 0.45, "deposit_s"):
        query = MeshQuery(V, F)
        deposit = find_deposit(P, V, F, query=query, where=str(inputs.scan_path))
    return _Model(V, rec_report, query, deposit)


def _plan_step(
    inputs: _Inputs, model: _Model, opts: RepairOptions, prepared, mach: Machine, steps: _Steps
) -> _Plan:
    """Steps 4–7: nominal toolpaths, transfer, set-ups and clipping, correction."""
    V, F, deposit = model.V, inputs.F, model.deposit
    with steps.step("toolpaths", 0.5, "toolpaths_s"):
        if prepared is None:
            prepared = prepare_nominal(
                (inputs.V_nom, F),
                tool=opts.tool,
                strategies=opts.strategies,
                scallop_mm=opts.scallop_mm,
                toolpaths=opts.toolpaths,
                import_max_distance_mm=opts.import_max_distance_mm,
            )
    tool = prepared.tool
    allowance = float(opts.finish_allowance_mm)
    _check_allowance(allowance, deposit, inputs.scan_path, prepared.toolpath)
    with steps.step("transfer", 0.6, "transfer_s"):
        nominal, geometry = transfer_paths(prepared, V, F, allowance_mm=allowance)
    with steps.step("clip", 0.65, "clip_s"):
        setups = machine_setups(mach, V, F)
        planned, four_axis = plan_setups(geometry, nominal, deposit, V, F, tool, mach, setups)
        _refuse_empty(
            planned, four_axis if mach.kind == "xyza" else None, mach, deposit, prepared.source
        )
    corrections = None
    if opts.gouge_check:
        with steps.step("correct", 0.7, "correct_s"):
            planned, corrections = correct_programs(
                planned,
                V,
                F,
                tool,
                deposit,
                mach,
                query=model.query,
                scan_points=inputs.P,
                allowance_mm=allowance,
            )
    return _Plan(prepared, nominal, planned, four_axis, corrections)


def _check_allowance(allowance: float, deposit: Deposit, where, path=None) -> None:
    """Refuse a finishing allowance the deposit or the roughing cannot leave.

    It must stay below the deposit's height and below the stock the roughing layers of
    ``path`` leave (they would cut under it); checked before anything is written.
    """
    height = float(deposit.excess[deposit.mask].max()) if deposit.mask.any() else 0.0
    if allowance > 0 and not allowance < height:
        raise BladeCamInputError(
            f"--finish-allowance: expected a stock below the deposit's height {height:.3f} mm "
            f"({where}), got {allowance:g} mm"
        )
    if path is None or allowance == 0 or len(path) == 0:
        return
    floor = pass_floor(path.offset_mm, path.pass_id)
    rough = floor[floor >= TOOLPATH.roughing_clip_margin_mm]
    if rough.size and not allowance < rough.min():
        raise BladeCamInputError(
            f"--finish-allowance: expected a stock below the roughing layers' "
            f"{rough.min():.3f} mm (they would cut under it), got {allowance:g} mm; lower it "
            "or leave roughing out (--strategy finishing --strategy tip)"
        )


def _write_set(
    work: Path,
    names: dict,
    inputs: _Inputs,
    model: _Model,
    plan: _Plan,
    mach: Machine,
    opts: RepairOptions,
    steps: _Steps,
) -> _Written:
    """Steps 8–9 into ``work``: the meshes, the deformed STEP, simulation, CLDATA, G-code."""
    V, F, deposit, planned = model.V, inputs.F, model.deposit, plan.planned
    tool = plan.prepared.tool
    program = (
        planned[0][2]
        if len(planned) == 1
        else concat_programs([p for _, _, p in planned], name="blade_cam repair (all set-ups)")
    )
    write_mesh(work / names["deformed"], V, F)
    write_mesh(work / names["deposited"], deposit.deposited_V, F)
    step_export = None
    if "deformed_step" in names:
        with steps.step("step", 0.72, "step_s"):
            step_export = deformed_step(
                work / names["deformed_step"],
                inputs.nominal_path,
                inputs.V_nom,
                V,
                F,
                model.rec_report,
            )
    with steps.step("simulate", 0.75, "simulate_s"):
        sim = simulate(
            program,
            V,
            F,
            tool,
            deposited_V=deposit.deposited_V,
            region_mask=deposit.mask,
            png_path=work / names["png"],
        )
        air = air_cut(program, deposit.deposited_V, F)
    with steps.step("post", 0.9, "post_s"):
        thick = _thick(program, opts.finish_allowance_mm)
        write_text_atomic(work / names["cldata"], write_cldata(program, thick_mm=thick))
        posts, rs274_reports = post_programs(
            planned,
            mach,
            work,
            names,
            verify_rs274=opts.verify_rs274,
            allowance_mm=opts.finish_allowance_mm,
            program_number=opts.program_number,
            coolant=opts.coolant,
            comment=f"blade_cam repair of {Path(inputs.nominal_path).name}",
        )
    return _Written(program, sim, air, posts, rs274_reports, step_export)


def _thick(program: ClProgram, allowance_mm: float) -> np.ndarray | None:
    """CLDATA ``THICK`` of every move: the finishing allowance (``None`` when it is 0).

    The roughing layers stand above it by their own design stock (at least
    ``TOOLPATH.roughing_allowance_mm``); the allowance is the least stock any move leaves.
    """
    a = round(float(allowance_mm), 4)
    return None if a == 0.0 else np.full(len(program), a)


def deformed_step(path: Path, nominal_path, V_nom, V, F, rec_report: dict) -> dict:
    """The deformed blade as a STEP solid beside ``deformed.ply`` (a STEP nominal only).

    :func:`blade_cam.reconstruction.step_export.write_deformed_step` maps the nominal's
    B-rep through the fit; the rigid part is the reconstruction's ``nominal_to_scan`` (or,
    for a deformed model given, the best rigid fit of the nominal's vertices onto it).

    Returns
    -------
    dict
        ``file`` and the export's figures (``n_faces``, ``n_poles``, ``valid``, fit errors).

    Raises
    ------
    BladeCamInternalError
        The deformed solid is not a valid B-rep (the whole set is then not written).
    """
    from blade_cam.geometry.rigid import kabsch
    from blade_cam.reconstruction.step_export import write_deformed_step

    T = rec_report.get("nominal_to_scan")
    T = kabsch(V_nom, V) if T is None else np.asarray(T, dtype=np.float64)
    result = write_deformed_step(path, nominal_path, V_nom, V, F, nominal_to_scan=T)
    out: dict = {"file": path.name}
    for f in fields(result):
        value = getattr(result, f.name)
        if isinstance(value, bool | int | float | np.number):
            value = value.item() if isinstance(value, np.number) else value
            out[f.name] = None if isinstance(value, float) and not np.isfinite(value) else value
    return out


def _refuse_empty(planned, four_axis, mach, deposit, source) -> None:
    if not planned and four_axis is not None and four_axis["n_uncut"]:
        raise BladeCamInputError(
            f"machine {mach.name!r}: no point of the deposit region can be cut with a tool "
            f"axis the A axis can hold without the tool body touching the part "
            f"({four_axis['n_uncut']} points tried); use a 5-axis machine"
        )
    if not planned:
        raise BladeCamInputError(
            "toolpaths: no nominal toolpath point lies in the deposit region "
            f"({int(deposit.mask.sum())} vertices); program the region ({source}) or use "
            "other strategies"
        )


def _file_names(numbers: list[int], multi: bool) -> dict[str, str]:
    names = {
        "deformed": "deformed.ply",
        "deposited": "deposited.ply",
        "cldata": "repair.cl",
        "gcode": "repair.ngc",
        "report": "simulation.json",
        "png": "simulation.png",
    }
    if multi:
        del names["gcode"]
        for number in numbers:
            names[f"cldata_setup{number}"] = f"repair_setup{number}.cl"
            names[f"gcode_setup{number}"] = f"repair_setup{number}.ngc"
    return names


def _report(
    inputs: _Inputs,
    model: _Model,
    plan: _Plan,
    written: _Written,
    mach: Machine,
    opts: RepairOptions,
    files: dict,
    times: dict,
) -> dict:
    """The ``simulation.json`` document."""
    planned, corrections, program = plan.planned, plan.corrections, written.program
    multi = len(planned) > 1
    deposit = model.deposit
    mask = deposit.mask
    entries = [
        {
            "number": number,
            "label": setup.label,
            "scan_to_machine": setup.workpiece_to_machine.tolist(),
            "n_moves": int(len(prog)),
            "n_feed_moves": int(np.count_nonzero(prog.motion == 1)),
            "gouge": None if corrections is None else corrections[j].gouge.to_dict(),
            "correction": None if corrections is None else corrections[j].to_dict(),
            "gcode": _gcode_summary(mach, posted),
            "rs274": written.rs274_reports[j],
            "files": {
                "cldata": str(files.get(f"cldata_setup{number}", files["cldata"])),
                "gcode": str(files.get(f"gcode_setup{number}", files.get("gcode"))),
            },
        }
        for j, ((number, setup, prog), posted) in enumerate(
            zip(planned, written.posts, strict=True)
        )
    ]
    four_axis = plan.four_axis
    report = {
        "inputs": {"nominal": str(inputs.nominal_path), "scan": str(inputs.scan_path)},
        "mesh": {
            "n_vertices": int(len(model.V)),
            "n_faces": int(len(inputs.F)),
            "n_scan_points": int(len(inputs.P)),
        },
        "reconstruction": model.rec_report,
        "toolpaths": {
            "source": plan.prepared.source,
            "name": plan.nominal.name,
            "n_points": int(len(plan.nominal)),
            "n_passes": int(plan.nominal.n_passes),
        },
        "deposit": {
            "n_vertices": int(mask.sum()),
            "max_excess_mm": float(deposit.excess[mask].max()) if mask.any() else 0.0,
            "surface": deposit.fit,
        },
        "program": {
            "n_moves": int(len(program)),
            "n_feed_moves": int(np.count_nonzero(program.motion == 1)),
            "tool": plan.prepared.tool.to_dict(),
            "finish_allowance_mm": float(opts.finish_allowance_mm),
            "feed_length_mm": written.air.feed_length_mm,
            "air_cut_fraction": written.air.air_fraction,
        },
        "gouge": None if corrections is None else _worst_gouge([c.gouge for c in corrections]),
        "correction": None if corrections is None else _merge_corrections(corrections),
        **({} if four_axis is None else {_notes_key(mach): four_axis}),
        "simulation": written.sim.to_dict(),
        "machine": mach.to_dict(),
        "setup": {"scan_to_machine": planned[0][1].workpiece_to_machine.tolist()},
        "setups": entries,
        "gcode": entries[0]["gcode"] if not multi else _merge_gcode(entries),
        "rs274": written.rs274_reports[0] if not multi else _merge_rs274(written.rs274_reports),
        "seconds": times,
        "files": {k: str(v) for k, v in files.items()},
    }
    if written.step_export is not None:
        report["deformed_step"] = written.step_export
    return report


def _notes_key(mach: Machine) -> str:
    """Report key of :func:`plan_setups`' notes: the 4-axis fit, or 3-axis reach."""
    return "four_axis" if mach.kind == "xyza" else "setup_reach"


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
        "dialect": str(mach.dialect),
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


def _merge_corrections(reports) -> dict:
    d = [r.to_dict() for r in reports]
    if len(d) == 1:
        return d[0]
    merged = {"n_programs": len(d)}
    for key, value in d[0].items():
        if isinstance(value, list):
            merged[key] = [x for r in d for x in r[key]]
        elif isinstance(value, bool):
            merged[key] = all(r[key] for r in d)
        elif isinstance(value, int | float) and key.startswith("max_"):
            merged[key] = max(r[key] for r in d)
        elif isinstance(value, int | float):
            merged[key] = sum(r[key] for r in d)
    return merged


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
        "allowance_mm": max(x["allowance_mm"] for x in d),
    }
