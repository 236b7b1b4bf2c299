"""Physical parameters of a pendulum-driven spherical robot: one frozen dataclass, presets, TOML.

Every field is in SI units. The shell frame S has its y axis along the drive shaft; the
pendulum frame P is the shell frame turned by the drive angle about y and then by the tilt angle
about the new x. All sweeps make variants with :func:`dataclasses.replace` (or
:meth:`RobotParams.replace`), which re-runs the validation.

The numeric vector handed to the symbolic model is :meth:`RobotParams.to_vector` (inverse:
:meth:`RobotParams.from_vector`), in the order of :data:`PARAM_NAMES` with :data:`PARAM_UNITS`; the
model is built once with these as symbolic inputs, each a CasADi symbol named after its parameter.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import tomli_w

from ..exceptions import ParameterError, did_you_mean
from ..fileio import atomic_write_text, read_toml

__all__ = [
    "RobotParams",
    "PRESETS",
    "PARAM_NAMES",
    "PARAM_UNITS",
    "preset",
    "load_params",
    "save_params",
    "parse_assignment",
    "apply_assignments",
    "robot_from_sources",
]

VECTOR_FIELDS = ("shell_inertia", "pendulum_inertia")


@dataclass(frozen=True)
class RobotParams:
    """Parameters of the shell-and-pendulum robot (thesis chapter 4, appendix C).

    Attributes
    ----------
    shell_mass : float
        ``Ms`` [kg], mass of the spherical shell; its centre of mass is the geometric centre.
    shell_radius : float
        ``r`` [m], radius of the shell (the centre rides at height ``r`` on flat ground).
    shell_inertia : tuple of 3 floats
        ``(Ixx, Iyy, Izz)s`` [kg m^2], principal inertias of the shell about its centre in the
        shell frame; ``y`` is the drive axis. Steady rolling is an equilibrium only if
        ``Ixx == Izz`` (a shell axisymmetric about its axle).
    pendulum_mass : float
        ``Mp`` [kg], mass of the pendulum.
    pendulum_offset : float
        ``d`` [m], distance from the shell centre to the pendulum's centre of mass, along the
        pendulum's -z axis; ``0 <= d < r``.
    pendulum_inertia : tuple of 3 floats
        ``(Ixx, Iyy, Izz)p`` [kg m^2], principal inertias of the pendulum about its own centre
        of mass, in the pendulum frame.
    gravity : float
        ``g`` [m/s^2], gravitational acceleration, acting along the world -Z axis.
    drive_damping : float
        ``f1`` [N m s/rad], viscous damping on the drive joint rate (alpha-dot).
    tilt_damping : float
        ``f2`` [N m s/rad], viscous damping on the tilt joint rate (beta-dot).
    rolling_damping : float
        ``f3`` [N s/m], viscous force on the velocity of the shell centre (rolling resistance).
    spin_damping : float
        ``f4`` [N m s/rad], viscous torque on the shell's angular velocity about the vertical.
    """

    shell_mass: float
    shell_radius: float
    shell_inertia: tuple[float, float, float]
    pendulum_mass: float
    pendulum_offset: float
    pendulum_inertia: tuple[float, float, float]
    gravity: float
    drive_damping: float
    tilt_damping: float
    rolling_damping: float
    spin_damping: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in VECTOR_FIELDS:
                object.__setattr__(self, f.name, _as_vector(f.name, value))
            else:
                object.__setattr__(self, f.name, _as_scalar(f.name, value))
        for name in ("shell_mass", "shell_radius", "pendulum_mass", "gravity"):
            if getattr(self, name) <= 0.0:
                raise ParameterError(
                    f"{name} = {getattr(self, name)!r} is not allowed: it must be > 0"
                )
        for name in ("drive_damping", "tilt_damping", "rolling_damping", "spin_damping"):
            if getattr(self, name) < 0.0:
                raise ParameterError(
                    f"{name} = {getattr(self, name)!r} is not allowed: a damping coefficient "
                    "must be >= 0 (use 0 for none)"
                )
        for name in VECTOR_FIELDS:
            _check_inertia(name, getattr(self, name))
        d, r = self.pendulum_offset, self.shell_radius
        if d < 0.0:
            raise ParameterError(
                f"pendulum_offset = {d!r} is not allowed: it is the distance of the pendulum's "
                "centre of mass below the shell centre, 0 <= pendulum_offset < shell_radius"
            )
        if d >= r:
            raise ParameterError(
                f"pendulum_offset = {d!r} m puts the pendulum's centre of mass outside the shell "
                f"(shell_radius = {r!r} m): it must satisfy 0 <= pendulum_offset < shell_radius"
            )

    # ------------------------------------------------------------------ conversions
    def to_vector(self) -> np.ndarray:
        """The 15 numbers the symbolic model takes, in the order of :data:`PARAM_NAMES`."""
        return np.array(
            [
                self.shell_mass,
                self.shell_radius,
                *self.shell_inertia,
                self.pendulum_mass,
                self.pendulum_offset,
                *self.pendulum_inertia,
                self.gravity,
                self.drive_damping,
                self.tilt_damping,
                self.rolling_damping,
                self.spin_damping,
            ],
            dtype=float,
        )

    @classmethod
    def from_vector(cls, vector) -> "RobotParams":
        """Inverse of :meth:`to_vector`: the parameters of a 15-vector in :data:`PARAM_NAMES` order
        (validated like any construction: a bad entry raises :class:`ParameterError` naming it)."""
        try:
            values = np.asarray(vector, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"parameter vector {vector!r} must be {len(PARAM_NAMES)} numbers in the order "
                                 f"of PARAM_NAMES ({', '.join(PARAM_NAMES)})") from None
        if values.shape != (len(PARAM_NAMES),):
            raise ParameterError(f"parameter vector has shape {values.shape}; it must be {len(PARAM_NAMES)} numbers "
                                 f"in the order of PARAM_NAMES ({', '.join(PARAM_NAMES)})")
        for name, value in zip(PARAM_NAMES, values):
            if not math.isfinite(value):
                raise ParameterError(f"{name} = {value!r} (parameter vector entry {PARAM_NAMES.index(name)}) is not "
                                     "allowed: it must be a finite number")
        v = [float(x) for x in values]
        return cls(shell_mass=v[0], shell_radius=v[1], shell_inertia=tuple(v[2:5]), pendulum_mass=v[5],
                   pendulum_offset=v[6], pendulum_inertia=tuple(v[7:10]), gravity=v[10], drive_damping=v[11],
                   tilt_damping=v[12], rolling_damping=v[13], spin_damping=v[14])

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (lists for the vector fields), as written to TOML and JSON."""
        return {
            f.name: list(getattr(self, f.name)) if f.name in VECTOR_FIELDS else getattr(self, f.name)
            for f in fields(self)
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "parameters") -> "RobotParams":
        """Build from a mapping; unknown or missing keys raise :class:`ParameterError`."""
        known = [f.name for f in fields(cls)]
        for key in data:
            if key not in known:
                raise ParameterError(
                    f"unknown parameter {key!r} in {source}{did_you_mean(key, known)}; "
                    f"known parameters: {', '.join(known)}"
                )
        missing = [k for k in known if k not in data]
        if missing:
            raise ParameterError(
                f"{source} is missing {', '.join(missing)}; give every parameter or start from a "
                f"preset (preset = \"thesis\" in a file, --preset on the command line)"
            )
        return cls(**dict(data))

    def replace(self, **changes: Any) -> "RobotParams":
        """A validated copy with *changes* applied (names are checked, with a "did you mean")."""
        known = [f.name for f in fields(self)]
        for key in changes:
            if key not in known:
                raise ParameterError(f"unknown parameter {key!r}{did_you_mean(key, known)}")
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ derived quantities
    @property
    def total_mass(self) -> float:
        """Ms + Mp [kg]."""
        return self.shell_mass + self.pendulum_mass

    @property
    def com_displacement(self) -> float:
        """Distance of the whole robot's centre of mass below the shell centre [m]."""
        return self.pendulum_mass * self.pendulum_offset / self.total_mass

    @property
    def axisymmetric_shell(self) -> bool:
        """True when Ixx,s == Izz,s (steady rolling is then an equilibrium of the reduced state)."""
        ixx, _, izz = self.shell_inertia
        return math.isclose(ixx, izz, rel_tol=1e-12, abs_tol=0.0)


PARAM_NAMES: tuple[str, ...] = (
    "shell_mass",
    "shell_radius",
    "shell_inertia_xx",
    "shell_inertia_yy",
    "shell_inertia_zz",
    "pendulum_mass",
    "pendulum_offset",
    "pendulum_inertia_xx",
    "pendulum_inertia_yy",
    "pendulum_inertia_zz",
    "gravity",
    "drive_damping",
    "tilt_damping",
    "rolling_damping",
    "spin_damping",
)

PARAM_UNITS: dict[str, str] = {
    "shell_mass": "kg", "shell_radius": "m", "shell_inertia_xx": "kg m^2", "shell_inertia_yy": "kg m^2",
    "shell_inertia_zz": "kg m^2", "pendulum_mass": "kg", "pendulum_offset": "m", "pendulum_inertia_xx": "kg m^2",
    "pendulum_inertia_yy": "kg m^2", "pendulum_inertia_zz": "kg m^2", "gravity": "m/s^2",
    "drive_damping": "N m s/rad", "tilt_damping": "N m s/rad", "rolling_damping": "N s/m",
    "spin_damping": "N m s/rad",
}
"""The SI unit of each entry of the parameter vector (:data:`PARAM_NAMES`), as :class:`RobotParams` documents."""


# ---------------------------------------------------------------------- helpers
def _as_scalar(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(
            f"{name} = {value!r} is a {type(value).__name__}; it must be a real number"
        )
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name} = {value!r} is not allowed: it must be a finite number")
    return value


def _as_vector(name: str, value: Any) -> tuple[float, float, float]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise ParameterError(
            f"{name} = {value!r} must be three numbers (Ixx, Iyy, Izz) in kg m^2"
        )
    if len(value) != 3:
        raise ParameterError(
            f"{name} = {value!r} must be three numbers (Ixx, Iyy, Izz), got {len(value)}"
        )
    return tuple(_as_scalar(f"{name}[{i}]", v) for i, v in enumerate(value))  # type: ignore[return-value]


def _check_inertia(name: str, inertia: tuple[float, float, float]) -> None:
    for i, value in enumerate(inertia):
        if value <= 0.0:
            raise ParameterError(f"{name}[{i}] = {value!r} is not allowed: inertias must be > 0")
    ixx, iyy, izz = inertia
    for a, b, c, label in ((ixx, iyy, izz, "Ixx + Iyy >= Izz"), (iyy, izz, ixx, "Iyy + Izz >= Ixx"),
                           (izz, ixx, iyy, "Izz + Ixx >= Iyy")):
        if a + b < c * (1.0 - 1e-12):
            raise ParameterError(
                f"{name} = {inertia!r} violates the triangle inequality {label}: no rigid body "
                "has these principal inertias"
            )


# ---------------------------------------------------------------------- presets
_THESIS = RobotParams(
    shell_mass=1.0,
    shell_radius=0.25,
    shell_inertia=(0.25, 0.15, 0.25),
    pendulum_mass=15.0,
    pendulum_offset=0.1,
    pendulum_inertia=(2.0, 2.0, 3.0),
    gravity=9.81,
    drive_damping=0.1,
    tilt_damping=0.1,
    rolling_damping=0.2,
    spin_damping=10.0,
)

# Chapter 3.2: 0.46 m diameter, 15 kg in all, centre of mass displaced R/3 = 0.08 m.
# ASSUMED (the thesis does not give them): the split 3 kg shell / 12 kg pendulum (the two 2.2 kg
# flywheels ride on the pendulum), hence d = 0.08 * 15 / 12 = 0.10 m; a thin uniform shell,
# I = 2/3 Ms r^2 about every axis; the pendulum as a uniform solid cylinder of radius 0.12 m and
# length 0.20 m along the axle (Iyy = m a^2 / 2, Ixx = Izz = m (3 a^2 + L^2) / 12); and the
# damping coefficients of appendix C.
_PROTO_R = 0.23
_PROTO_MS, _PROTO_MP = 3.0, 12.0
_PROTO_SHELL_I = 2.0 / 3.0 * _PROTO_MS * _PROTO_R**2
_PROTO_A, _PROTO_L = 0.12, 0.20
_PROTOTYPE = RobotParams(
    shell_mass=_PROTO_MS,
    shell_radius=_PROTO_R,
    shell_inertia=(_PROTO_SHELL_I, _PROTO_SHELL_I, _PROTO_SHELL_I),
    pendulum_mass=_PROTO_MP,
    pendulum_offset=0.08 * (_PROTO_MS + _PROTO_MP) / _PROTO_MP,
    pendulum_inertia=(
        _PROTO_MP * (3 * _PROTO_A**2 + _PROTO_L**2) / 12.0,
        _PROTO_MP * _PROTO_A**2 / 2.0,
        _PROTO_MP * (3 * _PROTO_A**2 + _PROTO_L**2) / 12.0,
    ),
    gravity=9.81,
    drive_damping=0.1,
    tilt_damping=0.1,
    rolling_damping=0.2,
    spin_damping=10.0,
)

PRESETS: dict[str, RobotParams] = {"thesis": _THESIS, "prototype": _PROTOTYPE}
"""Built-in parameter sets: ``thesis`` (appendix C, the default) and ``prototype`` (chapter 3.2,
with the assumed values listed in this module's source and in docs/parameters.md)."""


def preset(name: str = "thesis") -> RobotParams:
    """Return the named preset (``"thesis"`` or ``"prototype"``)."""
    if name not in PRESETS:
        raise ParameterError(
            f"unknown preset {name!r}{did_you_mean(name, PRESETS)}; presets: {', '.join(PRESETS)}"
        )
    return PRESETS[name]


# ---------------------------------------------------------------------- TOML
def load_params(path: str | Path) -> RobotParams:
    """Read a TOML parameter file.

    The file holds the fields of :class:`RobotParams` at top level, or under a ``[robot]``
    table. An optional ``preset = "thesis"`` key names the set that the other keys modify;
    without it every field must be given.
    """
    path = Path(path)
    data = read_toml(path, "parameter file", ParameterError)
    if "robot" in data and isinstance(data["robot"], dict):
        extra = [k for k in data if k != "robot"]
        if extra:
            raise ParameterError(
                f"{path}: keys {extra} stand outside the [robot] table; put them inside it"
            )
        data = data["robot"]
    data = dict(data)
    base = data.pop("preset", None)
    if base is not None:
        if not isinstance(base, str):
            raise ParameterError(f"{path}: preset = {base!r} must be a preset name string")
        merged = preset(base).to_dict()
        known = list(merged)
        for key in data:
            if key not in known:
                raise ParameterError(
                    f"unknown parameter {key!r} in {path}{did_you_mean(key, known)}; "
                    f"known parameters: {', '.join(known)}"
                )
        merged.update(data)
        data = merged
    return RobotParams.from_dict(data, source=str(path))


def save_params(params: RobotParams, path: str | Path) -> Path:
    """Write *params* as TOML (atomically: a temporary file renamed into place)."""
    text = "# spherectl robot parameters, SI units (see spherectl.RobotParams)\n"
    text += tomli_w.dumps({"robot": params.to_dict()})
    return atomic_write_text(path, text)


# ---------------------------------------------------------------------- command-line --set
def parse_assignment(text: str) -> tuple[str, Any]:
    """Parse ``field=value`` (vector fields as ``field=a,b,c``) into ``(field, value)``."""
    known = [f.name for f in fields(RobotParams)]
    if "=" not in text:
        raise ParameterError(
            f"--set {text!r} must look like field=value, e.g. --set pendulum_mass=12 or "
            "--set pendulum_inertia=0.05,0.05,0.05"
        )
    key, _, raw = text.partition("=")
    key = key.strip()
    if key not in known:
        raise ParameterError(f"--set: unknown parameter {key!r}{did_you_mean(key, known)}")
    parts = [p.strip() for p in raw.split(",")]
    try:
        numbers = [float(p) for p in parts]
    except ValueError:
        raise ParameterError(f"--set {key}={raw!r}: {raw!r} is not a number") from None
    if key in VECTOR_FIELDS:
        if len(numbers) != 3:
            raise ParameterError(
                f"--set {key}={raw}: {key} takes three numbers Ixx,Iyy,Izz, got {len(numbers)}"
            )
        return key, tuple(numbers)
    if len(numbers) != 1:
        raise ParameterError(f"--set {key}={raw}: {key} takes one number, got {len(numbers)}")
    return key, numbers[0]


def apply_assignments(params: RobotParams, assignments) -> RobotParams:
    """Apply a list of ``field=value`` strings to *params*."""
    changes = dict(parse_assignment(a) for a in assignments)
    return params.replace(**changes) if changes else params


def robot_from_sources(base: RobotParams | None = None, *, preset: str | None = None, file: str | Path | None = None,
                       tables=(), assignments=()) -> RobotParams:
    """The robot a command, scenario or study describes -- the one precedence rule of spherectl.

    In order, each later source overriding the earlier: *base* (or the *preset* named, default
    ``"thesis"``); the parameter *file*, when given, which replaces it (it may name its own
    preset); each mapping of *tables* (a scenario's ``[parameters]``, a study's ``[robot]``), where
    a ``preset`` key restarts from that preset; then the ``field=value`` *assignments* (``--set``).
    """
    if base is not None and preset is not None:
        raise ValueError("give base or preset, not both")
    robot = base if base is not None else globals()["preset"](preset or "thesis")
    if file is not None:
        robot = load_params(file)
    for table in tables:
        table = dict(table)
        name = table.pop("preset", None)
        if name is not None:
            if not isinstance(name, str):
                raise ParameterError(f"preset = {name!r} must be a preset name string")
            robot = globals()["preset"](name)
        if table:
            robot = robot.replace(**{k: tuple(v) if isinstance(v, list) else v for k, v in table.items()})
    return apply_assignments(robot, list(assignments))
