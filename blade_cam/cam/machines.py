"""Machine tools and set-ups: axis layout, limits, pivots and where the blade sits.

Coordinates
-----------
The *machine frame* is the work-offset frame of the controller (G54) with every rotary
axis at zero: X, Y, Z in mm, the tool axis along +Z (from the tip to the spindle). Table
rotations turn the part by the right-hand rule: positive A turns the table about +X,
positive C about +Z (see :mod:`blade_cam.cam.kinematics`).

- ``"xyz"``: three linear axes; the tool axis must be +Z.
- ``"xyza"``: a rotary A table (a 4th axis with the blade held at its root) turning about
  the line through ``pivot_mm`` parallel to X.
- ``"xyzac-trt"``: a table-table trunnion: A tilts the cradle about the line through
  ``pivot_mm`` parallel to X; the C table turns about the line through
  ``pivot_mm + c_offset_mm`` parallel to Z (at A = 0) and carries the part.
- ``"xyzbc-trt"``: the same with a B cradle tilting about the line through ``pivot_mm``
  parallel to Y (positive B turns the table about +Y).

``kinematics`` says what the controller does with the program: ``"joint"`` (it moves the
axes to the programmed values; blade_cam solves the inverse kinematics) or ``"tcp"`` (tool
centre point: the program carries the tool tip in the table frame and the rotary angles,
the controller — Fanuc ``G43.4``, Siemens ``TRAORI``, Heidenhain ``M128``/``FUNCTION TCPM``,
LinuxCNC ``xyzac-trt-kins``/``xyzbc-trt-kins`` — moves the axes). The trunnion geometry
is also given and reported as LinuxCNC's kinematics pins name it
(:meth:`Machine.linuxcnc_pins`): ``x-rot-point``, ``y-rot-point``, ``z-rot-point`` (a point
on the C axis), ``y-offset``, ``z-offset`` (xyzac: from that point to the A axis) or
``x-offset``, ``z-offset`` (xyzbc: to the B axis).

A :class:`Setup` is the rigid transform from the workpiece (scan) frame to the machine
frame at zero rotary angles; :func:`default_setup` computes one from the blade geometry.
A 3-axis machine cannot reach both sides of a blade with a vertical tool:
:func:`machine_setups` gives it a second set-up, the part turned 180° about its stacking
(span) axis, and :mod:`blade_cam.cam.setups` splits the moves between the two.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from enum import StrEnum
from pathlib import Path

import numpy as np

from blade_cam.errors import BladeCamInputError

__all__ = [
    "DIALECTS",
    "KINDS",
    "PIVOT_PINS",
    "Dialect",
    "GcodeDialect",
    "KinematicsMode",
    "Machine",
    "MachineKind",
    "Setup",
    "builtin_machine_names",
    "default_setup",
    "flipped_setup",
    "get_machine",
    "load_machine",
    "machine_setups",
    "n_joints",
]


class MachineKind(StrEnum):
    """Axis layout of a machine (the JSON ``kind``)."""

    XYZ = "xyz"
    XYZA = "xyza"
    XYZAC_TRT = "xyzac-trt"
    XYZBC_TRT = "xyzbc-trt"


class GcodeDialect(StrEnum):
    """G-code dialect of the controller (the JSON ``dialect``, ``--dialect``).

    ``heidenhain`` is Heidenhain's conversational (Klartext) language, not ISO.
    """

    LINUXCNC = "linuxcnc"
    FANUC = "fanuc"
    SIEMENS = "siemens"
    HEIDENHAIN = "heidenhain"


#: Alias read by ``blade-cam --capabilities``.
Dialect = GcodeDialect


class KinematicsMode(StrEnum):
    """Who solves the kinematics (the JSON ``kinematics``): blade_cam or the controller."""

    JOINT = "joint"
    TCP = "tcp"


KINDS = tuple(k.value for k in MachineKind)
DIALECTS = tuple(d.value for d in GcodeDialect)
#: LinuxCNC ``xyzac-trt-kins`` / ``xyzbc-trt-kins`` HAL pins of the trunnion geometry (mm).
PIVOT_PINS = ("x-rot-point", "y-rot-point", "z-rot-point", "x-offset", "y-offset", "z-offset")

_INF = math.inf
_TRT = (MachineKind.XYZAC_TRT, MachineKind.XYZBC_TRT)


def n_joints(kind: str) -> int:
    """Number of joint values (3, 4 or 5) of a machine kind."""
    return {"xyz": 3, "xyza": 4, "xyzac-trt": 5, "xyzbc-trt": 5}[str(kind)]


def _enum(enum, value, *, name: str, machine: str):
    try:
        return enum(str(value).lower())
    except ValueError:
        raise BladeCamInputError(
            f"machine {machine!r}: unknown {name} {value!r}, expected one of "
            + ", ".join(e.value for e in enum)
        ) from None


def _limit_pair(value, *, name: str) -> tuple[float, float]:
    if value is None:
        return (-_INF, _INF)
    try:
        lo, hi = value
        lo = -_INF if lo is None else float(lo)
        hi = _INF if hi is None else float(hi)
    except (TypeError, ValueError):
        raise BladeCamInputError(
            f"{name}: expected a (min, max) pair of numbers or null, got {value!r}"
        ) from None
    if math.isnan(lo) or math.isnan(hi) or not lo < hi:
        raise BladeCamInputError(f"{name}: expected min < max, got ({lo}, {hi})")
    return (lo, hi)


def _vec3(value, *, name: str) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise BladeCamInputError(f"{name}: expected 3 finite numbers, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class Machine:
    """A machine tool for the posts and the kinematics.

    Parameters
    ----------
    name : str
        Name of the machine.
    kind : MachineKind
        Axis layout: ``"xyz"``, ``"xyza"``, ``"xyzac-trt"``, ``"xyzbc-trt"``.
    dialect : GcodeDialect
        G-code dialect of the controller.
    kinematics : KinematicsMode
        ``"joint"``: the post writes axis positions; ``"tcp"``: tool-centre-point
        programs (trunnion kinds only).
    x_limits_mm, y_limits_mm, z_limits_mm : (float, float)
        Travel of the linear axes in the machine frame (mm); ``None`` ends are unlimited.
    a_limits_deg, b_limits_deg, c_limits_deg : (float, float)
        Rotary limits (degrees); ``(-inf, inf)`` is a continuous axis.
    max_feed_mm_per_min : float
        Largest feed the machine accepts (mm/min).
    max_rotary_deg_per_min : float
        Largest rotary speed (deg/min), used to time inverse-time moves.
    pivot_mm : (3,) float
        A point on the A (or B) axis line (machine frame, mm); unused for ``"xyz"``.
    c_offset_mm : (3,) float
        From ``pivot_mm`` to the point where the C axis meets the C table surface, at
        zero tilt (mm); trunnion kinds only.
    safe_z_mm : float
        Retract height in the machine frame (mm).
    fixture_height_mm : float
        Distance from the C table surface (or the 4th-axis chuck face) to the blade's root
        end in the default set-up (mm).
    vertical_reach_deg : float
        ``"xyz"`` only: a set-up takes a move whose programmed tool axis is within this
        angle of its spindle (+Z), the vertical ball cutting with its side up to its
        equator at 90° (degrees, in (0, 90]).
    """

    name: str
    kind: MachineKind
    dialect: GcodeDialect = GcodeDialect.LINUXCNC
    kinematics: KinematicsMode = KinematicsMode.JOINT
    x_limits_mm: tuple[float, float] = (-500.0, 500.0)
    y_limits_mm: tuple[float, float] = (-500.0, 500.0)
    z_limits_mm: tuple[float, float] = (-500.0, 500.0)
    a_limits_deg: tuple[float, float] = (-_INF, _INF)
    b_limits_deg: tuple[float, float] = (-_INF, _INF)
    c_limits_deg: tuple[float, float] = (-_INF, _INF)
    max_feed_mm_per_min: float = 10000.0
    max_rotary_deg_per_min: float = 7200.0
    pivot_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    c_offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    safe_z_mm: float = 250.0
    fixture_height_mm: float = 30.0
    vertical_reach_deg: float = 90.0
    description: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        kind = _enum(MachineKind, self.kind, name="kind", machine=self.name)
        object.__setattr__(self, "kind", kind)
        dia = _enum(GcodeDialect, self.dialect, name="dialect", machine=self.name)
        object.__setattr__(self, "dialect", dia)
        mode = _enum(KinematicsMode, self.kinematics, name="kinematics", machine=self.name)
        object.__setattr__(self, "kinematics", mode)
        if mode == KinematicsMode.TCP and kind not in _TRT:
            raise BladeCamInputError(
                f"machine {self.name!r}: kinematics 'tcp' needs a trunnion kind "
                f"(xyzac-trt, xyzbc-trt), got {kind.value}"
            )
        for attr in ("x_limits_mm", "y_limits_mm", "z_limits_mm"):
            object.__setattr__(self, attr, _limit_pair(getattr(self, attr), name=attr))
        for attr in ("a_limits_deg", "b_limits_deg", "c_limits_deg"):
            object.__setattr__(self, attr, _limit_pair(getattr(self, attr), name=attr))
        for attr in ("pivot_mm", "c_offset_mm"):
            object.__setattr__(self, attr, _vec3(getattr(self, attr), name=attr))
        for attr in ("max_feed_mm_per_min", "max_rotary_deg_per_min"):
            v = float(getattr(self, attr))
            if not (v > 0 and math.isfinite(v)):
                raise BladeCamInputError(f"{attr}: expected a positive number, got {v}")
            object.__setattr__(self, attr, v)
        for attr in ("safe_z_mm", "fixture_height_mm"):
            v = float(getattr(self, attr))
            if not math.isfinite(v):
                raise BladeCamInputError(f"{attr}: expected a finite number, got {v}")
            object.__setattr__(self, attr, v)
        reach = float(self.vertical_reach_deg)
        if not 0.0 < reach <= 90.0:
            raise BladeCamInputError(
                f"vertical_reach_deg: expected an angle in (0, 90] degrees, got {reach}"
            )
        object.__setattr__(self, "vertical_reach_deg", reach)
        lo, hi = self.z_limits_mm
        if not lo <= self.safe_z_mm <= hi:
            raise BladeCamInputError(
                f"safe_z_mm: {self.safe_z_mm} is outside z_limits_mm ({lo}, {hi})"
            )

    @property
    def n_joints(self) -> int:
        """Number of joint values: 3, 4 (X Y Z A) or 5 (X Y Z A C)."""
        return n_joints(self.kind)

    @property
    def axis_names(self) -> tuple[str, ...]:
        """Letters of the joints, in the order of the joint columns."""
        if self.kind == MachineKind.XYZBC_TRT:
            return ("X", "Y", "Z", "B", "C")
        return ("X", "Y", "Z", "A", "C")[: self.n_joints]

    @property
    def rs274_columns(self) -> list[int]:
        """Columns of rs274's (X, Y, Z, A, B, C) move end points that are this machine's axes."""
        return ["XYZABC".index(a) for a in self.axis_names]

    @property
    def tilt_limits_deg(self) -> tuple[float, float]:
        """Limits of the tilting rotary (A, or B for ``"xyzbc-trt"``)."""
        return self.b_limits_deg if self.kind == MachineKind.XYZBC_TRT else self.a_limits_deg

    @property
    def joint_limits(self) -> np.ndarray:
        """``(n_joints, 2)`` limits, mm for X Y Z and degrees for the rotaries."""
        rows = [self.x_limits_mm, self.y_limits_mm, self.z_limits_mm]
        if self.n_joints >= 4:
            rows.append(self.tilt_limits_deg)
        if self.n_joints == 5:
            rows.append(self.c_limits_deg)
        return np.asarray(rows, dtype=np.float64)

    @property
    def is_tcp(self) -> bool:
        """Whether the controller runs tool-centre-point programs on this machine."""
        return self.kinematics == KinematicsMode.TCP

    def linuxcnc_pins(self) -> dict[str, float]:
        """The trunnion geometry as LinuxCNC's ``xyzac-trt-kins`` / ``xyzbc-trt-kins`` pins.

        ``x/y/z-rot-point`` is the point of the C axis at the table surface
        (``pivot_mm + c_offset_mm``); the offsets go from it to the tilt axis
        (``-c_offset_mm`` without its component along the tilt axis, which a rotation about
        that axis leaves alone).

        Returns
        -------
        dict
            Keys :data:`PIVOT_PINS`, mm.
        """
        if self.kind not in _TRT:
            raise BladeCamInputError(
                f"machine {self.name!r}: LinuxCNC trunnion pins need kind xyzac-trt or "
                f"xyzbc-trt, got {self.kind.value}"
            )
        r = np.asarray(self.pivot_mm) + np.asarray(self.c_offset_mm)
        o = -np.asarray(self.c_offset_mm)
        o[0 if self.kind == MachineKind.XYZAC_TRT else 1] = 0.0
        return dict(zip(PIVOT_PINS, [float(v) + 0.0 for v in (*r, *o)], strict=True))

    def with_dialect(self, dialect: str) -> Machine:
        """Return the same machine with another G-code dialect."""
        return replace(self, dialect=dialect)

    def to_dict(self) -> dict:
        """Plain JSON-able description (``inf`` limits as ``null``)."""

        def lim(p):
            return [None if math.isinf(v) else v for v in p]

        out = {
            "name": self.name,
            "kind": self.kind.value,
            "dialect": self.dialect.value,
            "kinematics": self.kinematics.value,
            "x_limits_mm": lim(self.x_limits_mm),
            "y_limits_mm": lim(self.y_limits_mm),
            "z_limits_mm": lim(self.z_limits_mm),
            "a_limits_deg": lim(self.a_limits_deg),
            "b_limits_deg": lim(self.b_limits_deg),
            "c_limits_deg": lim(self.c_limits_deg),
            "max_feed_mm_per_min": self.max_feed_mm_per_min,
            "max_rotary_deg_per_min": self.max_rotary_deg_per_min,
            "pivot_mm": list(self.pivot_mm),
            "c_offset_mm": list(self.c_offset_mm),
            "safe_z_mm": self.safe_z_mm,
            "fixture_height_mm": self.fixture_height_mm,
            "vertical_reach_deg": self.vertical_reach_deg,
            "description": self.description,
        }
        if self.kind in _TRT:
            out["linuxcnc"] = self.linuxcnc_pins()
        return out


_BUILTIN = {
    "generic-3axis": Machine(
        name="generic-3axis",
        kind="xyz",
        x_limits_mm=(-400.0, 400.0),
        y_limits_mm=(-300.0, 300.0),
        z_limits_mm=(-300.0, 300.0),
        safe_z_mm=250.0,
        fixture_height_mm=0.0,
        description="3-axis vertical mill; the blade lies with its stacking axis along X.",
    ),
    "generic-4axis-a": Machine(
        name="generic-4axis-a",
        kind="xyza",
        x_limits_mm=(-400.0, 400.0),
        y_limits_mm=(-300.0, 300.0),
        z_limits_mm=(-300.0, 300.0),
        pivot_mm=(0.0, 0.0, 0.0),
        safe_z_mm=250.0,
        fixture_height_mm=30.0,
        description="Vertical mill with a 4th-axis A table along X; blade root in the chuck.",
    ),
    "generic-5axis-ac-trt": Machine(
        name="generic-5axis-ac-trt",
        kind="xyzac-trt",
        x_limits_mm=(-400.0, 400.0),
        y_limits_mm=(-400.0, 400.0),
        z_limits_mm=(-300.0, 400.0),
        a_limits_deg=(-120.0, 120.0),
        c_limits_deg=(-_INF, _INF),
        pivot_mm=(0.0, 0.0, 0.0),
        c_offset_mm=(0.0, 0.0, -50.0),
        safe_z_mm=350.0,
        fixture_height_mm=30.0,
        description="Table-table trunnion (A tilt about X, continuous C) with the C table "
        "50 mm below the A axis.",
    ),
}
_BUILTIN["generic-5axis-ac-trt-tcp"] = replace(
    _BUILTIN["generic-5axis-ac-trt"],
    name="generic-5axis-ac-trt-tcp",
    kinematics=KinematicsMode.TCP,
    description="The generic-5axis-ac-trt trunnion under tool-centre-point control "
    "(G43.4, TRAORI, M128, LinuxCNC xyzac-trt-kins).",
)
_BUILTIN["generic-5axis-bc-trt"] = Machine(
    name="generic-5axis-bc-trt",
    kind=MachineKind.XYZBC_TRT,
    x_limits_mm=(-400.0, 400.0),
    y_limits_mm=(-400.0, 400.0),
    z_limits_mm=(-300.0, 400.0),
    b_limits_deg=(-110.0, 110.0),
    c_limits_deg=(-_INF, _INF),
    pivot_mm=(0.0, 0.0, 0.0),
    c_offset_mm=(0.0, 0.0, -50.0),
    safe_z_mm=350.0,
    fixture_height_mm=30.0,
    description="Table-table trunnion (B tilt about Y, continuous C) with the C table "
    "50 mm below the B axis.",
)
_BUILTIN["generic-5axis-bc-trt-tcp"] = replace(
    _BUILTIN["generic-5axis-bc-trt"],
    name="generic-5axis-bc-trt-tcp",
    kinematics=KinematicsMode.TCP,
    description="The generic-5axis-bc-trt trunnion under tool-centre-point control "
    "(G43.4, TRAORI, M128, LinuxCNC xyzbc-trt-kins).",
)


def builtin_machine_names() -> tuple[str, ...]:
    """Names of the built-in machines."""
    return tuple(_BUILTIN)


def _pivot_from_pins(pins, kind, *, where: str) -> dict:
    """``pivot_mm`` and ``c_offset_mm`` from LinuxCNC's trunnion pins (see PIVOT_PINS)."""
    if not isinstance(pins, dict):
        raise BladeCamInputError(
            f"{where}: 'linuxcnc' must be an object of {', '.join(PIVOT_PINS)}"
        )
    unknown = sorted(set(pins) - set(PIVOT_PINS))
    if unknown:
        raise BladeCamInputError(
            f"{where}: unknown 'linuxcnc' pin(s) {', '.join(unknown)}; expected some of "
            + ", ".join(PIVOT_PINS)
        )
    kind = _enum(MachineKind, kind, name="kind", machine=where)
    if kind not in _TRT:
        raise BladeCamInputError(f"{where}: 'linuxcnc' pins need kind xyzac-trt or xyzbc-trt")
    free = "x-offset" if kind == MachineKind.XYZAC_TRT else "y-offset"
    if float(pins.get(free, 0.0)) != 0.0:
        raise BladeCamInputError(
            f"{where}: LinuxCNC's {kind.value}-kins has no {free!r} (it lies along the tilt "
            "axis); give it as 0 and move the rot-point instead"
        )
    v = [pins.get(k, 0.0) for k in PIVOT_PINS]
    r = np.asarray(_vec3(v[:3], name="linuxcnc rot-point"))
    o = np.asarray(_vec3(v[3:], name="linuxcnc offsets"))
    return {"pivot_mm": tuple((r + o).tolist()), "c_offset_mm": tuple((-o).tolist())}


def load_machine(path) -> Machine:
    """Read a machine from a JSON file with the fields of :class:`Machine`.

    Missing fields take the defaults of :class:`Machine`; ``null`` limits are unlimited.
    A trunnion may give its geometry as LinuxCNC's kinematics pins instead of ``pivot_mm``
    / ``c_offset_mm``: ``"linuxcnc": {"x-rot-point": .., "y-rot-point": .., "z-rot-point":
    .., "y-offset": .., "z-offset": ..}`` (xyzac-trt; ``x-offset`` for xyzbc-trt).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise BladeCamInputError(f"{path}: cannot read machine file ({exc})") from None
    except json.JSONDecodeError as exc:
        raise BladeCamInputError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise BladeCamInputError(f"{path}: expected a JSON object describing a machine")
    allowed = set(Machine.__dataclass_fields__) | {"linuxcnc"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise BladeCamInputError(
            f"{path}: unknown machine field(s) {', '.join(unknown)}; expected some of "
            + ", ".join(sorted(allowed))
        )
    for key in ("name", "kind"):
        if key not in data:
            raise BladeCamInputError(f"{path}: machine field {key!r} is missing")
    if "linuxcnc" in data:
        data = dict(data)
        try:
            geo = _pivot_from_pins(data.pop("linuxcnc"), data["kind"], where=str(path))
        except (TypeError, ValueError) as exc:
            raise BladeCamInputError(f"{path}: bad 'linuxcnc' pins ({exc})") from None
        if "pivot_mm" in data or "c_offset_mm" in data:
            # Both given (e.g. a to_dict() file): they must describe the same trunnion.
            given = Machine(**{**data, "name": str(data["name"])})
            ref = Machine(**{**data, **geo, "name": str(data["name"])})
            if not np.allclose(
                list(given.linuxcnc_pins().values()), list(ref.linuxcnc_pins().values()), atol=1e-9
            ):
                raise BladeCamInputError(
                    f"{path}: 'linuxcnc' pins and pivot_mm/c_offset_mm describe different "
                    "trunnions; give one of them"
                )
        else:
            data.update(geo)
    try:
        return Machine(**data)
    except BladeCamInputError as exc:
        raise BladeCamInputError(f"{path}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise BladeCamInputError(f"{path}: bad machine field ({exc})") from None


def get_machine(name_or_path, *, dialect: str | None = None) -> Machine:
    """Return a built-in machine by name, or load one from a ``.json`` file.

    Parameters
    ----------
    name_or_path : str or Path or Machine
        A built-in name (see :func:`builtin_machine_names`), a JSON file, or a machine.
    dialect : GcodeDialect, optional
        Override the machine's dialect.

    Raises
    ------
    BladeCamInputError
        Unknown name (the message lists the valid names) or unknown dialect.
    """
    if dialect is not None and str(dialect).lower() not in DIALECTS:
        raise BladeCamInputError(
            f"dialect: unknown dialect {dialect!r}, expected one of " + ", ".join(DIALECTS)
        )
    if isinstance(name_or_path, Machine):
        machine = name_or_path
    elif str(name_or_path) in _BUILTIN:
        machine = _BUILTIN[str(name_or_path)]
    elif str(name_or_path).lower().endswith(".json"):
        machine = load_machine(name_or_path)
    else:
        raise BladeCamInputError(
            f"machine: unknown machine {str(name_or_path)!r}, expected one of "
            + ", ".join(_BUILTIN)
            + " or a .json file"
        )
    return machine if dialect is None else machine.with_dialect(dialect)


@dataclass(frozen=True, eq=False)
class Setup:
    """Where the workpiece sits in the machine.

    Parameters
    ----------
    workpiece_to_machine : (4, 4) float
        Rigid transform from the workpiece (scan) frame to the machine frame at zero rotary
        angles (for table machines: the table's own frame).
    label : str
        What the set-up is, for reports and G-code comments.
    """

    workpiece_to_machine: np.ndarray
    label: str = ""

    def __post_init__(self) -> None:
        T = np.asarray(self.workpiece_to_machine, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise BladeCamInputError(
                f"workpiece_to_machine: expected a finite (4, 4) transform, got {T.shape}"
            )
        R = T[:3, :3]
        if (
            not np.allclose(R.T @ R, np.eye(3), atol=1e-9)
            or np.linalg.det(R) < 0
            or not np.allclose(T[3], (0, 0, 0, 1))
        ):
            raise BladeCamInputError("workpiece_to_machine: not a rigid transform")
        T = T.copy()
        T.setflags(write=False)
        object.__setattr__(self, "workpiece_to_machine", T)
        object.__setattr__(self, "label", str(self.label))

    @classmethod
    def identity(cls) -> Setup:
        """The workpiece frame is the machine frame."""
        return cls(np.eye(4))

    def machine_axis(self, axis: int) -> np.ndarray:
        """Unit direction of machine axis ``axis`` (0 = X, 1 = Y, 2 = Z) in the workpiece frame.

        Returns
        -------
        (3,) float
        """
        return np.array(self.workpiece_to_machine[axis, :3], dtype=np.float64)


def _root_end_and_axis(vertices: np.ndarray, frame) -> tuple[np.ndarray, np.ndarray]:
    """Unit span axis (root to tip) and the centre of the root end (lowest span level)."""
    tip_dir = np.asarray(frame.span_axis, dtype=np.float64)
    tip_dir = tip_dir / np.linalg.norm(tip_dir)
    root_s = float((vertices @ tip_dir).min())
    centre = vertices.mean(axis=0)
    centre = centre - tip_dir * (float(centre @ tip_dir) - root_s)
    return tip_dir, centre


def _frame_from(tip_dir: np.ndarray, chord: np.ndarray) -> np.ndarray:
    """Rotation whose columns are the chord, the third axis and the span (right-handed)."""
    chord = chord - tip_dir * float(chord @ tip_dir)
    chord = chord / np.linalg.norm(chord)
    third = np.cross(tip_dir, chord)
    return np.column_stack([chord, third, tip_dir])


def default_setup(machine: Machine, vertices, faces, *, frame=None) -> Setup:
    """Place a blade (given in the workpiece frame) in the machine.

    - ``"xyzac-trt"``, ``"xyzbc-trt"``: the blade stands on the C table with its root end
      ``machine.fixture_height_mm`` above the table surface, its stacking axis along the
      C axis (+Z, tip up), its chord along X.
    - ``"xyza"``: the stacking axis lies on the A axis line (+X, tip away from the chuck),
      the root end ``machine.fixture_height_mm`` from the pivot point, the chord along Y.
    - ``"xyz"``: the blade lies with its stacking axis along X and its thickness axis along
      Z, centred on the machine origin.

    Parameters
    ----------
    machine : Machine
    vertices : (n, 3) float
        Blade mesh in the workpiece (scan) frame.
    faces : (m, 3) int
    frame : BladeFrame, optional
        Precomputed :func:`blade_cam.geometry.blade_frame.estimate_blade_frame` result.

    Returns
    -------
    Setup
    """
    from blade_cam.io.validation import as_mesh

    V, F = as_mesh(vertices, faces, name="blade")
    if frame is None:
        from blade_cam.geometry.blade_frame import estimate_blade_frame

        frame = estimate_blade_frame(V, F)
    tip_dir, root_centre = _root_end_and_axis(V, frame)
    chord = np.asarray(frame.chord_axis, dtype=np.float64)
    B = _frame_from(tip_dir, chord)  # workpiece directions: chord, third, span
    pivot = np.asarray(machine.pivot_mm)
    if machine.kind in _TRT:
        M = np.eye(3)  # chord -> X, third -> Y, span -> Z
        target = pivot + np.asarray(machine.c_offset_mm) + (0, 0, machine.fixture_height_mm)
        anchor = root_centre
    elif machine.kind == "xyza":
        M = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])  # chord -> Y, third -> Z, span -> X
        target = pivot + (machine.fixture_height_mm, 0.0, 0.0)
        anchor = root_centre
    else:
        M = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])
        # span along X, chord along Y, third (thickness) along Z; centred on the origin.
        target = np.zeros(3)
        anchor = V.mean(axis=0)
    R = M @ B.T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = target - R @ anchor
    return Setup(T)


def flipped_setup(setup: Setup, vertices, *, axis_machine=(1.0, 0.0, 0.0), label="") -> Setup:
    """The same placement with the part turned 180° about a machine-frame line.

    The line runs along ``axis_machine`` through the centre of the part's bounding box in
    the machine frame, so the part stays where it was, upside down.

    Parameters
    ----------
    setup : Setup
    vertices : (n, 3) float
        Part in the workpiece frame.
    axis_machine : (3,) float
        Direction of the turning line in the machine frame (default X, the span axis of the
        3-axis default set-up).
    label : str

    Returns
    -------
    Setup
    """
    from blade_cam.geometry.rigid import rotation_about_axis

    u = np.asarray(_vec3(axis_machine, name="axis_machine"))
    if np.linalg.norm(u) < 1e-12:
        raise BladeCamInputError("axis_machine: expected a non-zero direction")
    T = setup.workpiece_to_machine
    P = np.asarray(vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
    c = 0.5 * (P.min(axis=0) + P.max(axis=0))
    flip = np.eye(4)
    flip[:3, :3] = rotation_about_axis(u / np.linalg.norm(u), math.pi)
    flip[:3, 3] = c - flip[:3, :3] @ c
    return Setup(flip @ T, label=label)


def machine_setups(machine: Machine, vertices, faces, *, frame=None) -> tuple[Setup, ...]:
    """The set-ups a machine needs to reach the whole blade with its tool axes.

    - ``"xyz"``: two, :func:`default_setup` (set-up 1: span along X, suction side up) and
      set-up 2, the part turned 180° about the span axis (X through the part's centre),
      which brings the other side of the blade under the spindle.
    - ``"xyza"``, trunnions: one, :func:`default_setup`.

    Parameters
    ----------
    machine : Machine
    vertices : (n, 3) float
        Blade in the workpiece (scan) frame.
    faces : (m, 3) int
    frame : BladeFrame, optional

    Returns
    -------
    tuple of Setup
    """
    first = default_setup(machine, vertices, faces, frame=frame)
    if machine.kind != "xyz":
        return (first,)
    one = Setup(first.workpiece_to_machine, label="span along X, as placed")
    two = flipped_setup(
        one,
        vertices,
        axis_machine=(1.0, 0.0, 0.0),
        label="part turned 180 deg about the span axis (machine X)",
    )
    return (one, two)
