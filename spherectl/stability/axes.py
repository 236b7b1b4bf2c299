"""The axes of parameter sweeps and studies, and the tilt modes an open-loop sweep takes.

A parameter axis is a :class:`~spherectl.model.params.RobotParams` entry (a vector field by
component, e.g. ``pendulum_inertia_yy``) or a derived axis that moves several fields together
(:data:`PARAMETER_AXES`); :func:`apply_parameter` sets one.
"""

from __future__ import annotations

from ..exceptions import ParameterError, did_you_mean
from ..model.params import PARAM_NAMES, RobotParams

__all__ = ["SWEEP_TILT_MODES", "PARAMETER_AXES", "apply_parameter", "check_axis_name", "axis_meaning", "axis_label"]

SWEEP_TILT_MODES: tuple[str, ...] = ("locked", "passive", "servo")
"""Tilt joint modes of an open-loop stability sweep (``torque`` is for control design: ``linearise``)."""

_DERIVED_AXES = {
    "mass_ratio": "pendulum_mass / shell_mass [-], at constant total mass",
    "shell_inertia_ratio": "shell Iyy / Ixx [-] (axial over transverse), Ixx = Izz held fixed",
    "shell_inertia_transverse": "shell Ixx = Izz [kg m^2] together (keeps the shell axisymmetric)",
    "pendulum_inertia_transverse": "pendulum Ixx = Izz [kg m^2] together",
}
PARAMETER_AXES: tuple[str, ...] = tuple(
    [n for n in PARAM_NAMES] + list(_DERIVED_AXES))
"""Names a parameter sweep accepts: every entry of :data:`~spherectl.PARAM_NAMES` (a vector
field by component, e.g. ``pendulum_inertia_yy``) and the derived axes ``mass_ratio``,
``shell_inertia_ratio``, ``shell_inertia_transverse`` and ``pendulum_inertia_transverse``."""


def apply_parameter(params: RobotParams, name: str, value: float) -> RobotParams:
    """*params* with the axis *name* (one of :data:`PARAMETER_AXES`) set to *value* (validated)."""
    check_axis_name(name)
    p = params
    if name == "mass_ratio":
        if not value > 0:
            raise ParameterError(f"mass_ratio = {value!r} must be > 0 (pendulum_mass / shell_mass)")
        total = p.total_mass
        return p.replace(shell_mass=total / (1 + value), pendulum_mass=total * value / (1 + value))
    if name == "shell_inertia_ratio":
        ixx, _, izz = p.shell_inertia
        return p.replace(shell_inertia=(ixx, value * ixx, izz))
    if name == "shell_inertia_transverse":
        return p.replace(shell_inertia=(value, p.shell_inertia[1], value))
    if name == "pendulum_inertia_transverse":
        return p.replace(pendulum_inertia=(value, p.pendulum_inertia[1], value))
    for vector in ("shell_inertia", "pendulum_inertia"):
        if name.startswith(vector + "_"):
            i = "xyz".index(name[-1])
            comps = list(getattr(p, vector))
            comps[i] = value
            return p.replace(**{vector: tuple(comps)})
    return p.replace(**{name: value})


def check_axis_name(name) -> None:
    """Raise :class:`~spherectl.exceptions.ParameterError` unless *name* is one of :data:`PARAMETER_AXES`."""
    if name not in PARAMETER_AXES:
        raise ParameterError(f"unknown parameter axis {name!r}{did_you_mean(str(name), PARAMETER_AXES)}; "
                             f"axes: {', '.join(PARAMETER_AXES)}")


def axis_meaning(name: str) -> str:
    """What the axis *name* varies, in words with its unit."""
    return _DERIVED_AXES.get(name, f"RobotParams entry {name} (SI units)")


def axis_label(name: str) -> str:
    """A plot label for the axis *name*."""
    return name.replace("_", " ")
