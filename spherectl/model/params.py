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
    "EXTENSION_DEFAULTS",
    "preset",
    "load_params",
    "save_params",
    "parse_assignment",
    "apply_assignments",
    "robot_from_sources",
]

VECTOR_FIELDS = ("shell_inertia", "pendulum_inertia", "hub_inertia", "shell_com_offset")
INERTIA_FIELDS = ("shell_inertia", "pendulum_inertia")

EXTENSION_DEFAULTS: dict[str, Any] = {
    "hub_mass": 0.0, "hub_offset": 0.0, "hub_inertia": (0.0, 0.0, 0.0), "shell_com_offset": (0.0, 0.0, 0.0),
    "drive_coulomb": 0.0, "tilt_coulomb": 0.0, "drive_stiction": 0.0, "tilt_stiction": 0.0,
    "friction_velocity": 0.01, "stribeck_velocity": 0.1,
    "tilt_lower": -math.pi, "tilt_upper": math.pi, "tilt_stop_stiffness": 0.0, "tilt_stop_damping": 0.0,
}
"""The real-robot extension (issue 15): two-stage pendulum (hub), shell centre-of-mass offset, joint
friction and tilt end stops. At these defaults every extension term is exactly zero, so a parameter
file without them means today's model bit for bit; :meth:`RobotParams.to_dict` leaves fields at their
default out, so existing files, reports and figures read as before."""

UPPER_LIMITS: dict[str, tuple[float, str]] = {
    "shell_mass": (1e6, "kg"), "pendulum_mass": (1e6, "kg"), "shell_radius": (100.0, "m"),
    "pendulum_offset": (100.0, "m"), "shell_inertia": (1e8, "kg m^2"), "pendulum_inertia": (1e8, "kg m^2"),
    "gravity": (1000.0, "m/s^2"), "drive_damping": (1e6, "N m s/rad"), "tilt_damping": (1e6, "N m s/rad"),
    "rolling_damping": (1e6, "N s/m"), "spin_damping": (1e6, "N m s/rad"),
    "hub_mass": (1e6, "kg"), "hub_offset": (100.0, "m"), "hub_inertia": (1e8, "kg m^2"),
    "shell_com_offset": (100.0, "m"), "drive_coulomb": (1e6, "N m"), "tilt_coulomb": (1e6, "N m"),
    "drive_stiction": (1e6, "N m"), "tilt_stiction": (1e6, "N m"), "friction_velocity": (1e3, "rad/s"),
    "stribeck_velocity": (1e3, "rad/s"), "tilt_lower": (10.0, "rad"), "tilt_upper": (10.0, "rad"),
    "tilt_stop_stiffness": (1e9, "N m/rad"), "tilt_stop_damping": (1e9, "N m s/rad^2"),
}
"""The largest value each field may take: far beyond any robot, small enough that every derived
quantity (total mass, inertia sums, torques ``M g d``) stays finite (1e308 kg would make them inf)."""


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
        pendulum's -z axis; ``0 < d < r`` (at ``d = 0`` the pendulum exerts no gravity torque: no
        drive, and the stability and climbing formulas divide by ``d``).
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

    The real-robot extension (all optional, defaults :data:`EXTENSION_DEFAULTS`, at which the model
    is today's one exactly; docs/model.md "Real-robot extension"):

    hub_mass, hub_offset, hub_inertia
        The pendulum's first stage, the hub: turns with the drive angle only (frame
        ``H = S Ry(alpha)``), centre of mass ``hub_offset`` [m] along ``-z_H``, principal inertias
        [kg m^2] about it in H (zero allowed). The ``pendulum_*`` fields are then the bob (second
        stage), which also tilts.
    shell_com_offset
        The shell's centre of mass relative to its geometric centre, shell-frame components [m];
        ``shell_inertia`` stays about that centre of mass.
    drive_coulomb, tilt_coulomb, drive_stiction, tilt_stiction, friction_velocity, stribeck_velocity
        Joint friction ``tau_f = f v + (Fc + Fs exp(-(v/v_s)^2)) tanh(v/v_eps)`` on each joint rate
        ``v`` (viscous ``f`` = drive_damping / tilt_damping): Coulomb level ``Fc`` [N m], stiction
        excess ``Fs`` [N m] (static friction = Fc + Fs), regularisation ``v_eps`` =
        friction_velocity [rad/s], Stribeck velocity ``v_s`` [rad/s].
    tilt_lower, tilt_upper, tilt_stop_stiffness, tilt_stop_damping
        Tilt end stops [rad]: beyond a limit, by the penetration ``e``, a Hunt-Crossley torque
        ``-(k e + c e beta_dot)`` (stiffness ``k`` [N m/rad], damping ``c`` [N m s/rad^2]); the spring
        part is conservative (potential ``k e^2 / 2``).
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
    hub_mass: float = 0.0
    hub_offset: float = 0.0
    hub_inertia: tuple[float, float, float] = (0.0, 0.0, 0.0)
    shell_com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drive_coulomb: float = 0.0
    tilt_coulomb: float = 0.0
    drive_stiction: float = 0.0
    tilt_stiction: float = 0.0
    friction_velocity: float = 0.01
    stribeck_velocity: float = 0.1
    tilt_lower: float = -math.pi
    tilt_upper: float = math.pi
    tilt_stop_stiffness: float = 0.0
    tilt_stop_damping: float = 0.0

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
        for name in ("drive_damping", "tilt_damping", "rolling_damping", "spin_damping", "hub_mass",
                     "drive_coulomb", "tilt_coulomb", "drive_stiction", "tilt_stiction", "tilt_stop_stiffness",
                     "tilt_stop_damping"):
            if getattr(self, name) < 0.0:
                what = ("a damping coefficient" if name.endswith("damping") else
                        "a mass" if name.endswith("mass") else
                        "a friction torque" if name.endswith(("coulomb", "stiction")) else "a stiffness")
                raise ParameterError(
                    f"{name} = {getattr(self, name)!r} is not allowed: {what} must be >= 0 (use 0 for none)"
                )
        for name, (limit, unit) in UPPER_LIMITS.items():
            values = getattr(self, name)
            for i, value in enumerate(values if name in VECTOR_FIELDS else (values,)):
                label = f"{name}[{i}]" if name in VECTOR_FIELDS else name
                if abs(value) > limit if name in _SIGNED else value > limit:
                    raise ParameterError(
                        f"{label} = {value!r} {unit} is not allowed: it must be <= {limit:g} {unit} "
                        "(the range the model is checked for)"
                    )
        for name in INERTIA_FIELDS:
            _check_inertia(name, getattr(self, name))
        _check_inertia("hub_inertia", self.hub_inertia, allow_zero=True)
        for name in ("friction_velocity", "stribeck_velocity"):
            if getattr(self, name) <= 0.0:
                raise ParameterError(f"{name} = {getattr(self, name)!r} rad/s is not allowed: it must be > 0 "
                                     "(it divides the joint rate in the friction law)")
        if not self.tilt_lower < self.tilt_upper:
            raise ParameterError(f"tilt_lower = {self.tilt_lower!r} rad is not allowed: it must be < tilt_upper "
                                 f"= {self.tilt_upper!r} rad")
        for name, value in (("hub_offset", abs(self.hub_offset)),
                            ("shell_com_offset", math.sqrt(sum(x * x for x in self.shell_com_offset)))):
            if value >= self.shell_radius:
                raise ParameterError(f"{name} = {getattr(self, name)!r} m is not allowed: its length must be < "
                                     f"shell_radius = {self.shell_radius!r} m (inside the shell)")
        d, r = self.pendulum_offset, self.shell_radius
        if d <= 0.0:
            raise ParameterError(
                f"pendulum_offset = {d!r} is not allowed: it is the distance of the pendulum's "
                "centre of mass below the shell centre, 0 < pendulum_offset < shell_radius (at 0 the "
                "pendulum cannot drive the robot)"
            )
        if d >= r:
            raise ParameterError(
                f"pendulum_offset = {d!r} m puts the pendulum's centre of mass outside the shell "
                f"(shell_radius = {r!r} m): it must satisfy 0 < pendulum_offset < shell_radius"
            )

    # ------------------------------------------------------------------ conversions
    def to_vector(self) -> np.ndarray:
        """The numbers the symbolic model takes, in the order of :data:`PARAM_NAMES`."""
        out: list[float] = []
        for f in fields(self):
            value = getattr(self, f.name)
            out.extend(value if f.name in VECTOR_FIELDS else (value,))
        return np.array(out, dtype=float)

    @classmethod
    def from_vector(cls, vector) -> "RobotParams":
        """Inverse of :meth:`to_vector`: the parameters of a vector in :data:`PARAM_NAMES` order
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
        kwargs: dict[str, Any] = {}
        i = 0
        for f in fields(cls):
            if f.name in VECTOR_FIELDS:
                kwargs[f.name], i = tuple(v[i:i + 3]), i + 3
            else:
                kwargs[f.name], i = v[i], i + 1
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (lists for the vector fields), as written to TOML and JSON; an extension field
        at its default (:data:`EXTENSION_DEFAULTS`) is left out, so today's robots read as before."""
        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in EXTENSION_DEFAULTS and value == EXTENSION_DEFAULTS[f.name]:
                continue
            out[f.name] = list(value) if f.name in VECTOR_FIELDS else value
        return out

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
        missing = [k for k in known if k not in data and k not in EXTENSION_DEFAULTS]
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
        """Ms + Mp (+ the hub's mass) [kg]."""
        return self.shell_mass + self.pendulum_mass + self.hub_mass

    @property
    def com_displacement(self) -> float:
        """Distance of the whole robot's centre of mass below the shell centre [m]."""
        return (self.pendulum_mass * self.pendulum_offset + self.hub_mass * self.hub_offset
                - self.shell_mass * self.shell_com_offset[2]) / self.total_mass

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
    "hub_mass",
    "hub_offset",
    "hub_inertia_xx",
    "hub_inertia_yy",
    "hub_inertia_zz",
    "shell_com_x",
    "shell_com_y",
    "shell_com_z",
    "drive_coulomb",
    "tilt_coulomb",
    "drive_stiction",
    "tilt_stiction",
    "friction_velocity",
    "stribeck_velocity",
    "tilt_lower",
    "tilt_upper",
    "tilt_stop_stiffness",
    "tilt_stop_damping",
)

PARAM_UNITS: dict[str, str] = {
    "shell_mass": "kg", "shell_radius": "m", "shell_inertia_xx": "kg m^2", "shell_inertia_yy": "kg m^2",
    "shell_inertia_zz": "kg m^2", "pendulum_mass": "kg", "pendulum_offset": "m", "pendulum_inertia_xx": "kg m^2",
    "pendulum_inertia_yy": "kg m^2", "pendulum_inertia_zz": "kg m^2", "gravity": "m/s^2",
    "drive_damping": "N m s/rad", "tilt_damping": "N m s/rad", "rolling_damping": "N s/m",
    "spin_damping": "N m s/rad", "hub_mass": "kg", "hub_offset": "m", "hub_inertia_xx": "kg m^2",
    "hub_inertia_yy": "kg m^2", "hub_inertia_zz": "kg m^2", "shell_com_x": "m", "shell_com_y": "m", "shell_com_z": "m",
    "drive_coulomb": "N m", "tilt_coulomb": "N m", "drive_stiction": "N m", "tilt_stiction": "N m",
    "friction_velocity": "rad/s", "stribeck_velocity": "rad/s", "tilt_lower": "rad", "tilt_upper": "rad",
    "tilt_stop_stiffness": "N m/rad", "tilt_stop_damping": "N m s/rad^2",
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
            f"{name} = {value!r} must be three numbers ({_VECTOR_MEANING.get(name, '(Ixx, Iyy, Izz) in kg m^2')})"
        )
    if len(value) != 3:
        raise ParameterError(
            f"{name} = {value!r} must be three numbers ({_VECTOR_MEANING.get(name, '(Ixx, Iyy, Izz) in kg m^2')}), "
            f"got {len(value)}"
        )
    return tuple(_as_scalar(f"{name}[{i}]", v) for i, v in enumerate(value))  # type: ignore[return-value]


_VECTOR_MEANING = {"shell_com_offset": "x, y, z in m, shell frame"}
_SIGNED = ("hub_offset", "shell_com_offset", "tilt_lower", "tilt_upper")


def _check_inertia(name: str, inertia: tuple[float, float, float], allow_zero: bool = False) -> None:
    for i, value in enumerate(inertia):
        if value < 0.0 or (value == 0.0 and not allow_zero):
            raise ParameterError(f"{name}[{i}] = {value!r} is not allowed: inertias must be "
                                 + (">= 0" if allow_zero else "> 0"))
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

# RoboBall II (Texas A&M), spherectl.model.urdf.import_urdf of the shipped
# spherectl/data/roboball/RoboBall_URDF.urdf (MIT, mjoo-man/Modeling_RoboBall_with_Drake); its
# assumptions (no joint friction, no rolling losses, stops off) in docs/parameters.md. ASSUMED beyond
# the URDF: spin_damping = 0.5 N m s (a URDF has no contact losses; with none the heading at rest is
# a neutral mode no input reaches, and no LQR exists). tests/test_urdf.py checks that the import
# gives exactly this but for that one field.
_ROBOBALL = RobotParams(
    shell_mass=16.53649, shell_radius=0.305, shell_inertia=(1.04, 0.64074, 1.04), pendulum_mass=22.03,
    pendulum_offset=0.095, pendulum_inertia=(0.44235, 0.49888, 0.32633), gravity=9.81, drive_damping=0.0,
    tilt_damping=0.0, rolling_damping=0.0, spin_damping=0.5, hub_mass=2.77934, hub_offset=0.05,
    hub_inertia=(0.01841, 0.00754, 0.01442), tilt_lower=-1.57, tilt_upper=1.0,
)

PRESETS: dict[str, RobotParams] = {"thesis": _THESIS, "prototype": _PROTOTYPE, "roboball": _ROBOBALL}
"""Built-in parameter sets: ``thesis`` (appendix C, the default), ``prototype`` (chapter 3.2,
with the assumed values listed in this module's source and in docs/parameters.md) and ``roboball``
(RoboBall II from its URDF, issue 15)."""


def preset(name: str = "thesis") -> RobotParams:
    """Return the named preset (``"thesis"``, ``"prototype"`` or ``"roboball"``)."""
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
        if not isinstance(table, Mapping):
            raise ParameterError(f"a parameter table must be a table of field = value, got {table!r}")
        table = dict(table)
        name = table.pop("preset", None)
        if name is not None:
            if not isinstance(name, str):
                raise ParameterError(f"preset = {name!r} must be a preset name string")
            robot = globals()["preset"](name)
        if table:
            robot = robot.replace(**{k: tuple(v) if isinstance(v, list) else v for k, v in table.items()})
    return apply_assignments(robot, list(assignments))
