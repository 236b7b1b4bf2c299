"""Upper bounds on the size of a job, so a typo cannot ask for unbounded work or memory.

Each bound has a default far above every shipped analysis and is raised with an environment
variable (``SPHERECTL_MAX_DURATION=7200``), which the error message names. A bound is read when
it is checked, so a test or a user can set it per process.
"""

from __future__ import annotations

import math
import os

from .exceptions import ParameterError

__all__ = ["BOUNDS", "bound", "check_bound"]

BOUNDS: dict[str, tuple[float, str]] = {
    "duration": (3600.0, "s of simulated time in one scenario"),
    "points": (20000.0, "points in one speed grid or --param axis"),
    "map_points": (250000.0, "points of an onset map (product of its axes and speeds)"),
    "frames": (400.0, "frames in one animation"),
    "samples": (2e6, "output samples of one simulated trajectory"),
    "workers": (256.0, "worker processes of one command"),
}
"""Name -> (default, what it counts); the variable is ``SPHERECTL_MAX_<NAME>``."""


def bound(name: str) -> float:
    """The bound *name* (:data:`BOUNDS`), from ``SPHERECTL_MAX_<NAME>`` when set."""
    default, _ = BOUNDS[name]
    variable = f"SPHERECTL_MAX_{name.upper()}"
    text = os.environ.get(variable)
    if text is None:
        return default
    try:
        value = float(text)
    except ValueError:
        raise ParameterError(f"{variable}={text!r} must be a number") from None
    if not (math.isfinite(value) and value > 0):
        raise ParameterError(f"{variable}={text!r} must be a finite number > 0")
    return value


def check_bound(name: str, value: float, what: str) -> None:
    """Raise :class:`ParameterError` naming *what* when *value* exceeds :func:`bound` *name*."""
    limit = bound(name)
    if value > limit:
        raise ParameterError(f"{what} = {value:g} exceeds the bound of {limit:g} {BOUNDS[name][1]}; "
                             f"set SPHERECTL_MAX_{name.upper()} to raise it")
