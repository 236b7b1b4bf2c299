"""What a report run is asked to do: its settings and the built-in designs it uses by default."""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

from ..control.lqr_config import LqrConfig, load_lqr_config
from ..control.verification import SCENARIOS
from ..data import builtin_path
from ..exceptions import ParameterError

__all__ = ["DEFAULT_LQR_DESIGN", "DEFAULT_MPC_DESIGN", "DEFAULT_NMPC_DESIGN", "ReportSettings"]

DEFAULT_LQR_DESIGN = builtin_path("controllers", "lqr_cruise")
"""The LQR design file the report uses unless told otherwise."""

DEFAULT_MPC_DESIGN = builtin_path("controllers", "mpc_cruise")
"""The MPC design file of the report's ``mpc`` stage (its contents and its LQR file's are part of
the stage's cache key)."""

DEFAULT_NMPC_DESIGN = builtin_path("controllers", "nmpc_track")
"""The nonlinear MPC design file run in the report's ``mpc`` stage (``nmpc_scenarios``; its contents
are part of the stage's cache key)."""


@dataclass(frozen=True)
class ReportSettings:
    """What the report computes, and on which grids.

    Attributes
    ----------
    sweep_speeds : (float, float, int)
        ``(start, stop, n)`` [m/s] of the eigenvalue sweeps (default 0 to 10 m/s, 401 speeds).
    servo_kp, servo_kd : float
        Tilt servo gains of the ``servo`` sweep [N m/rad], [N m s/rad] (default 20, 1).
    lqr_design : LqrConfig or None
        The LQR design; None reads :data:`DEFAULT_LQR_DESIGN`.
    scenarios : tuple of str
        Verification scenarios run for each controller (default: all of
        :data:`~spherectl.control.verification.SCENARIOS`).
    stability_speeds : (float, float, int)
        ``(start, stop, n)`` [m/s] of the frozen-speed scan for the speed range a controller
        stabilises (default 0 to 30 m/s, 121 speeds).
    margins : bool
        Compute the LQR loop margins per grid speed (about 10 s).
    checks : {"full", "quick"}
        ``full``: the checks exactly as ``spherectl check`` runs them; ``quick``: the energy and
        errata runs shortened to 2 s and 1 s.
    thesis_scenarios : bool
        Run the five chapter-5.3 scenarios.
    animation_seconds : float
        Length of the closed-loop nutation-case animation [s] (0: none).
    animation_fps : float
        Its frame rate [1/s].
    limit_scenarios : bool
        Run the MPC beside the saturated LQR in the scenarios where the hard limits bind
        (:data:`~spherectl.control.mpc.design.LIMIT_SCENARIOS`: tilt, torque and pendulum-pitch
        limits; 28 s of simulated time per controller).
    nmpc_scenarios : tuple of str
        Verification scenarios run with the nonlinear MPC of :data:`DEFAULT_NMPC_DESIGN` in the
        ``mpc`` stage, overlaid on the LQR's and the linear MPC's runs, with its solve times (default
        ``cruise_lean``, the nutation case: a short run; ``()``: no nonlinear MPC).
    replays : bool
        Interactive 3D replays in the page (:mod:`spherectl.simulation.replay`): the nutation flip
        (with the thesis scenarios), the closed-loop cruise and a verification scenario (LQR).
    """

    sweep_speeds: tuple = (0.0, 10.0, 401)
    servo_kp: float = 20.0
    servo_kd: float = 1.0
    lqr_design: object = None
    scenarios: tuple = ("cruise_lean", "speed_steps", "heading_step", "figure_eight", "push", "mismatch")
    stability_speeds: tuple = (0.0, 30.0, 121)
    margins: bool = True
    checks: str = "full"
    thesis_scenarios: bool = True
    animation_seconds: float = 4.0
    animation_fps: float = 8.0
    limit_scenarios: bool = True
    nmpc_scenarios: tuple = ("cruise_lean",)
    replays: bool = True

    def __post_init__(self) -> None:
        for name in ("sweep_speeds", "stability_speeds"):
            object.__setattr__(self, name, _grid(name, getattr(self, name)))
        for name in ("servo_kp", "servo_kd", "animation_seconds", "animation_fps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value < 0 or (name == "animation_fps" and value == 0):
                raise ParameterError(f"{name} = {value!r} is not allowed: it must be a finite number >= 0"
                                     + (" (> 0 for animation_fps)" if name == "animation_fps" else ""))
        if self.checks not in ("full", "quick"):
            raise ParameterError(f"checks = {self.checks!r} is not one of 'full', 'quick'")
        for name in ("scenarios", "nmpc_scenarios"):
            value = getattr(self, name)
            if isinstance(value, str) or not isinstance(value, (list, tuple)):
                raise ParameterError(f"{name} = {value!r} is not allowed: give a list of verification scenarios "
                                     f"({', '.join(SCENARIOS)})")
            unknown = [s for s in value if s not in SCENARIOS]
            if unknown:
                raise ParameterError(f"{name} {unknown!r} are not verification scenarios; they are "
                                     f"{', '.join(SCENARIOS)}")
            object.__setattr__(self, name, tuple(value))
        design = self.lqr_design
        if design is None:
            design = load_lqr_config(DEFAULT_LQR_DESIGN)
        elif isinstance(design, (str, Path)):
            design = load_lqr_config(design)
        elif not isinstance(design, LqrConfig):
            raise ParameterError(f"lqr_design = {type(design).__name__}: give an LqrConfig, a TOML path or None")
        object.__setattr__(self, "lqr_design", design)

    @classmethod
    def quick(cls, **changes) -> "ReportSettings":
        """A reduced configuration for tests and a first look (tens of seconds): 61-speed
        sweeps, quick checks, no thesis scenarios, verification ``cruise_lean`` and
        ``heading_step`` only, a 21-speed stability scan, no margins, a 2 s animation at 4 fps, no MPC limit scenarios, no nonlinear MPC."""
        base = dict(sweep_speeds=(0.0, 10.0, 61), checks="quick", thesis_scenarios=False,
                    scenarios=("cruise_lean", "heading_step"), stability_speeds=(0.0, 30.0, 21), margins=False,
                    animation_seconds=2.0, animation_fps=4.0, limit_scenarios=False, nmpc_scenarios=())
        base.update(changes)
        return cls(**base)

    def to_dict(self) -> dict:
        """Plain dict (the LQR design as its TOML tables)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["lqr_design"] = self.lqr_design.to_mapping()
        for k in ("sweep_speeds", "stability_speeds", "scenarios", "nmpc_scenarios"):
            out[k] = list(out[k])
        return out

    def for_stage(self, stage: str) -> dict:
        """The settings *stage* reads (part of its cache key)."""
        d = self.to_dict()
        used = {"model": (), "mobility": (), "checks": ("checks",), "scenarios": ("thesis_scenarios", "replays"),
                "sweep": ("sweep_speeds", "servo_kp", "servo_kd"),
                "lqr": ("lqr_design", "scenarios", "stability_speeds", "margins", "animation_seconds",
                        "animation_fps", "replays"),
                "mpc": ("scenarios", "stability_speeds", "limit_scenarios", "nmpc_scenarios"), "estimation": ("scenarios",)}[stage]
        out = {k: d[k] for k in used}
        if stage == "mpc":
            out["design_files"] = {p.name: (hashlib.sha256(p.read_bytes()).hexdigest() if p.exists() else "missing")
                                   for p in (DEFAULT_MPC_DESIGN, DEFAULT_LQR_DESIGN, DEFAULT_NMPC_DESIGN)}
        if stage == "estimation":
            path = builtin_path("controllers", "lqr_cruise_imu")
            out["design_files"] = {path.name: hashlib.sha256(path.read_bytes()).hexdigest() if path.exists() else "missing"}
        return out


def _grid(name, value) -> tuple:
    try:
        start, stop, n = value
        start, stop = float(start), float(stop)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} must be (start, stop, n) in m/s") from None
    if isinstance(n, bool) or not isinstance(n, int) or n < 2 or not (math.isfinite(start) and math.isfinite(stop)) \
            or start < 0 or stop <= start:
        raise ParameterError(f"{name} = {value!r} is not allowed: need 0 <= start < stop (finite) and an integer "
                             "n >= 2")
    return (start, stop, n)


