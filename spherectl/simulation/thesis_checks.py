"""Checks of the model against the thesis (chapter 5.3) and against closed forms.

Each check runs the real model and returns a :class:`CheckResult` with the measured figures,
the reference they are held to, the tolerance and a pass flag. :func:`run_checks` runs them all;
the ``spherectl check`` command writes the results to ``checks.json`` and plots.
"""

from __future__ import annotations

import math
import platform
from dataclasses import asdict, dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.special import ellipk

from .._version import __version__
from ..exceptions import ParameterError
from ..figures import axes_for, figure_or_file
from ..fileio import atomic_write_json
from ..model import closed_forms
from ..model.charts import PhysicalState
from ..model.integrator import integrate
from ..model.params import RobotParams
from ..model.rotations import np_rot_x, np_rot_y, np_rot_z
from ..model.sphere import ModelSpec, build_model, simulation_model
from ..progress import progress_iter

__all__ = [
    "CheckResult",
    "undamped",
    "pendulum_period",
    "energy_conservation",
    "small_oscillations",
    "chart_agreement",
    "errata_effects",
    "pitch_wobble_frequency",
    "rocking_frequency",
    "linearise_at_rest",
    "run_checks",
    "plot_pendulum_period",
    "plot_energy",
]


@dataclass
class CheckResult:
    """Outcome of one check: figures measured, what they are held to, and whether they pass."""

    name: str
    description: str
    passed: bool
    figures: dict = field(default_factory=dict)
    series: dict = field(default_factory=dict, repr=False)  # time series for plots, not saved

    def to_dict(self) -> dict:
        """The result without its time series, for JSON."""
        d = asdict(self)
        d.pop("series")
        return d


def undamped(params: RobotParams) -> RobotParams:
    """*params* with all four damping coefficients set to zero."""
    return params.replace(drive_damping=0.0, tilt_damping=0.0, rolling_damping=0.0, spin_damping=0.0)


# ---------------------------------------------------------------------- closed forms
def pitch_wobble_frequency(params: RobotParams) -> float:
    """Small-oscillation frequency [rad/s] of the planar pitch wobble at rest, pendulum free.

    The general robot's closed form (:func:`spherectl.model.closed_forms.pitch_wobble_frequency`,
    derived there with hub and shell centre-of-mass offset). Without them: planar rolling ``x = r
    theta`` with the pendulum's absolute pitch ``gamma``, ``T = 1/2 [(Ms + Mp) r^2 + Iyy_s] theta'^2
    - Mp r d theta' gamma' + 1/2 (Iyy_p + Mp d^2) gamma'^2`` and ``V = 1/2 Mp g d gamma^2``; with
    ``M11, M12, M22`` the inertia entries, ``omega^2 = Mp g d M11 / (M11 M22 - M12^2)``.
    """
    return closed_forms.pitch_wobble_frequency(params)


def rocking_frequency(params: RobotParams) -> float:
    """Small-oscillation frequency [rad/s] of the sideways rocking at rest with the tilt locked.

    The general closed form (:func:`spherectl.model.closed_forms.rocking_frequency`). Without hub
    and offset: the shell rolls sideways by the lean ``phi`` (centre moves ``r phi``) carrying the
    pendulum, whose centre of mass then moves ``(r - d) phi``: ``omega^2 = Mp g d / (Ms r^2 + Ixx_s
    + Mp (r - d)^2 + Ixx_p)``.
    """
    return closed_forms.rocking_frequency(params)


def linearise_at_rest(params: RobotParams, spec: ModelSpec) -> np.ndarray:
    """Eigenvalues of the analysis-chart model linearised at rest (pendulum hanging, upright),
    zero inputs; the constants ``c`` are zero (lock angles 0)."""
    if spec.chart != "analysis":
        raise ValueError(f"linearise_at_rest needs the analysis chart, got chart={spec.chart!r}")
    model = build_model(spec)
    x = ca.SX.sym("x", model.nx)
    xdot = model.dynamics(x, ca.DM.zeros(len(model.inputs)), params.to_vector(),
                          ca.DM.zeros(len(model.constants)))
    jacobian = ca.Function("state_jacobian", [x], [ca.jacobian(xdot, x)])
    return np.linalg.eigvals(np.array(jacobian(np.zeros(model.nx))))


def small_oscillations(params: RobotParams) -> CheckResult:
    """Linearised eigenfrequencies at rest against the two closed forms above."""
    ref = undamped(params)
    description = ("Small-oscillation frequencies at rest (damping off, pendulum free, tilt locked) from the "
                   "linearised analysis chart against the closed forms of spherectl.model.closed_forms (hub and "
                   "axial shell centre-of-mass offset included); tolerance 1e-9 relative")
    try:
        closed_forms.check_axial_shell_com(ref)
    except ParameterError as exc:
        return CheckResult("small_oscillations", description, False, {"not_applicable": str(exc)})
    eig = linearise_at_rest(ref, ModelSpec(chart="analysis", drive="passive", tilt="locked"))
    freqs = np.sort(np.abs(eig.imag[eig.imag > 1e-9]))
    expected = {"pitch_wobble": pitch_wobble_frequency(ref), "sideways_rocking": rocking_frequency(ref)}
    figures, passed = {}, True
    for name, value in expected.items():
        nearest = float(freqs[np.argmin(np.abs(freqs - value))]) if freqs.size else float("nan")
        err = abs(nearest - value) / value
        passed &= err < 1e-9
        figures[name] = {"closed_form_rad_s": value, "linearised_rad_s": nearest, "relative_error": err,
                         "period_s": 2 * math.pi / value}
    return CheckResult("small_oscillations", description, bool(passed), figures)


# ---------------------------------------------------------------------- thesis 5.3.1
def pendulum_period(params: RobotParams, *, amplitude_deg: float = 10.0,
                    held_shell_mass: float = 1.0e6, periods: int = 3) -> CheckResult:
    """Thesis 5.3.1: the shell held by a very large mass, pendulum released ``amplitude_deg`` up
    in front, no damping or torque. Measured period from the zero crossings of its angle, against
    the compound pendulum of hub and bob about the axle, amplitude-corrected
    (:func:`spherectl.model.closed_forms.stand_drive_frequency`: ``I_d alpha'' = -K_d sin alpha``)."""
    # the held shell's own centre of mass plays no part (an off-centre one would only roll the
    # million-kilogram shell into another rest pose), so it is put at the centre
    p = undamped(params).replace(shell_mass=held_shell_mass, shell_com_offset=(0.0, 0.0, 0.0))
    model = simulation_model(drive="passive", tilt="locked")
    amp = math.radians(amplitude_deg)
    # hub and bob swing together about the axle: a compound pendulum (closed_forms, item 1)
    inertia = closed_forms.stand_drive_inertia(p)
    t0 = 2 * math.pi / closed_forms.stand_drive_frequency(p)
    t_amp = t0 * 2.0 / math.pi * float(ellipk(math.sin(amp / 2) ** 2))
    state = PhysicalState(np.zeros(2), np.eye(3), np.zeros(3), -amp, 0.0, 0.0, 0.0)
    times = np.linspace(0.0, (periods + 0.5) * t_amp, 400 * periods + 1)
    sol = integrate(model, model.from_physical(state, p), times, p, c=[0.0], rtol=1e-11, atol=1e-12)
    com = sol.evaluate("geometry", "pendulum_com") - sol.evaluate("geometry", "centre")
    angle = np.arctan2(com[:, 0], -com[:, 2])  # pendulum angle from the downward vertical about y
    crossings = _zero_crossings(times, angle)
    measured = float(2 * np.mean(np.diff(crossings)))
    err0 = abs(measured - 2.40) / 2.40
    err_amp = abs(measured - t_amp) / t_amp
    figures = {
        "measured_period_s": measured,
        "thesis_quoted_period_s": 2.40,
        "small_amplitude_formula_s": t0,
        "amplitude_corrected_formula_s": t_amp,
        "relative_error_vs_2.40": err0,
        "relative_error_vs_amplitude_corrected": err_amp,
        "amplitude_deg": amplitude_deg,
        "held_shell_mass_kg": held_shell_mass,
        "inertia_about_axle_kg_m2": inertia,
    }
    return CheckResult("pendulum_period", "Thesis 5.3.1 (figure 5-2): period within 0.5 % of 2.40 s "
                       "and of the amplitude-corrected compound-pendulum period (hub + bob)",
                       bool(err0 < 5e-3 and err_amp < 5e-3), figures,
                       {"t": times, "pendulum_angle_deg": np.degrees(angle)})


def _zero_crossings(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    idx = np.nonzero(np.sign(y[:-1]) * np.sign(y[1:]) < 0)[0]
    return t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])


# ---------------------------------------------------------------------- thesis 5.3.2
COMPLEX_MOTION = PhysicalState(
    centre=np.array([0.0, 0.0]),
    shell_rotation=np_rot_z(0.3) @ np_rot_x(0.4) @ np_rot_y(0.7),
    shell_omega=np.array([1.3, 4.0, -2.4]),
    alpha=0.8, beta=0.3, alpha_dot=1.5, beta_dot=-1.3,
)
"""A tumbling initial state (axle leans up to 86 degrees) for the undamped energy test."""


def energy_conservation(params: RobotParams, *, duration: float = 10.0, rtol: float = 1e-12) -> CheckResult:
    """Thesis 5.3.2: no damping, no torque, complex 3D motion: relative energy drift < 1e-8."""
    p = undamped(params)
    model = simulation_model()
    times = np.linspace(0.0, duration, 401)
    sol = integrate(model, model.from_physical(COMPLEX_MOTION, p), times, p, u=[0.0, 0.0],
                    rtol=rtol, atol=rtol, method="adams")
    energy = sol.evaluate("energy", "energy")
    drift = float(np.max(np.abs(energy - energy[0])) / abs(energy[0]))
    qnorm = np.linalg.norm(sol.x[:, 2:6], axis=1)
    lean = np.degrees(np.arcsin(np.clip(sol.evaluate("geometry", "shell_rotation")[:, 2, 1], -1, 1)))
    figures = {"initial_energy_J": float(energy[0]), "max_relative_energy_drift": drift,
               "max_quaternion_norm_drift": float(np.max(np.abs(qnorm - 1))),
               "max_abs_axle_lean_deg": float(np.max(np.abs(lean))), "duration_s": duration,
               "integrator": f"CVODES Adams, rtol=atol={rtol:g}"}
    return CheckResult("energy_conservation", "Thesis 5.3.2 (figures 5-3, 5-4): undamped complex "
                       "motion, relative energy drift below 1e-8 over the run", drift < 1e-8, figures,
                       {"t": times, "energy_J": energy, "lean_deg": lean})


# ---------------------------------------------------------------------- charts
AGREEMENT_STATE = PhysicalState(
    centre=np.array([0.1, -0.2]),
    shell_rotation=np_rot_z(0.3) @ np_rot_x(0.2) @ np_rot_y(0.7),
    shell_omega=np.array([0.3, 2.0, -0.4]),
    alpha=0.4, beta=0.1, alpha_dot=0.5, beta_dot=-0.3,
)


def chart_agreement(params: RobotParams, state: PhysicalState = AGREEMENT_STATE, *, duration: float = 1.0,
                    torques=(1.0, 0.3), errata: tuple[str, ...] = ()) -> dict:
    """Integrate the same physical state in each chart (the thesis chart with *errata*) and
    return the largest deviation from the simulation chart of the shell rotation matrix and of
    the pendulum centre of mass [m] after *duration*."""
    times = np.array([0.0, duration])
    finals = {}
    for chart in ("simulation", "analysis", "thesis"):
        spec = ModelSpec(chart=chart, errata=errata if chart == "thesis" else ())
        model = build_model(spec)
        sol = integrate(model, model.from_physical(state, params), times, params, u=list(torques),
                        rtol=1e-12, atol=1e-12)
        finals[chart] = (sol.evaluate("geometry", "shell_rotation")[-1],
                         sol.evaluate("geometry", "pendulum_com")[-1])
    ref = finals["simulation"]
    return {chart: {"rotation": float(np.max(np.abs(r - ref[0]))), "pendulum_com_m": float(np.max(np.abs(c - ref[1])))}
            for chart, (r, c) in finals.items() if chart != "simulation"}


def errata_effects(params: RobotParams, *, duration: float = 5.0) -> CheckResult:
    """Effect of each thesis erratum on a thesis scenario.

    Scenario: appendix C (pendulum released from alpha = 45 deg, all at rest, damping on, tilt
    locked) with the tilt locked at 10 deg instead of 0, so that the motion is 3D; the rocking
    keeps the thesis chart away from its theta = 90 deg singularity. Reported per erratum: the
    largest deviation of the pendulum centre of mass from the correct model over the run and
    the final heading difference; and, undamped, the drift of the true energy along the
    erratum model's motion (the erratum model conserves only its own, wrong, energy).
    """
    lock = math.radians(10.0)
    state = PhysicalState(np.zeros(2), np.eye(3), np.zeros(3), math.pi / 4, lock, 0.0, 0.0)
    times = np.linspace(0.0, duration, 201)
    variants = {"none": (), "pendulum_inertia": ("pendulum_inertia",), "spin_damping": ("spin_damping",),
                "both": ("pendulum_inertia", "spin_damping")}
    correct = build_model(ModelSpec(chart="thesis", drive="passive", tilt="locked"))

    def run(errata, p):
        model = build_model(ModelSpec(chart="thesis", drive="passive", tilt="locked", errata=errata))
        return integrate(model, model.from_physical(state, p), times, p, c=[lock], rtol=1e-11, atol=1e-11)

    base = run((), params)
    base_com = base.evaluate("geometry", "pendulum_com")
    figures = {}
    for label, errata in variants.items():
        sol = run(errata, params)
        com = sol.evaluate("geometry", "pendulum_com")
        heading = lambda s: math.atan2(s.evaluate("geometry", "shell_rotation")[-1][1, 1],  # noqa: E731
                                       s.evaluate("geometry", "shell_rotation")[-1][0, 1])
        free = run(errata, undamped(params))
        true_energy = np.asarray(correct.energy.map(len(times))(free.x.T, undamped(params).to_vector(), lock)[0]).ravel()
        figures[label] = {
            "max_pendulum_com_deviation_m": float(np.max(np.linalg.norm(com - base_com, axis=1))),
            "final_axle_heading_difference_deg": math.degrees(heading(sol) - heading(base)),
            "undamped_true_energy_relative_drift": float(np.max(np.abs(true_energy - true_energy[0])) / abs(true_energy[0])),
        }
    agree_correct = chart_agreement(params)
    agree_errata = chart_agreement(params, errata=("pendulum_inertia", "spin_damping"))
    figures["chart_agreement_after_1s"] = {"errata_off": agree_correct, "errata_on": agree_errata}
    passed = (agree_correct["thesis"]["rotation"] < 1e-8 and agree_correct["analysis"]["rotation"] < 1e-8
              and agree_errata["thesis"]["rotation"] > 1e-6
              and figures["none"]["undamped_true_energy_relative_drift"] < 1e-8)
    return CheckResult("errata_effects", "Thesis errata 1 and 2 on the appendix C release with a "
                       f"10 deg locked tilt, {duration:g} s; and chart agreement (errata off: < 1e-8; "
                       "on: they differ)", bool(passed), figures)


# ---------------------------------------------------------------------- all
def run_checks(params: RobotParams, *, progress: bool = True) -> list[CheckResult]:
    """Run every check (with a progress bar unless *progress* is False)."""
    steps = [pendulum_period, energy_conservation, small_oscillations, errata_effects]
    results = []
    for step in progress_iter(steps, desc="thesis checks", unit="check", disable=not progress):
        results.append(step(params))
    return results


def write_checks(results: list[CheckResult], params: RobotParams, out_dir: str | Path) -> Path:
    """Write ``checks.json`` (atomically) and the plots ``pendulum_period.png`` and
    ``energy.png`` into *out_dir*."""
    out = Path(out_dir)
    payload = {
        "spherectl_version": __version__,
        "casadi_version": ca.__version__,
        "python": platform.python_version(),
        "parameters": params.to_dict(),
        "derived": {"total_mass_kg": params.total_mass, "com_displacement_m": params.com_displacement},
        "all_passed": all(r.passed for r in results),
        "checks": [r.to_dict() for r in results],
    }
    atomic_write_json(out / "checks.json", payload, indent=2)
    by_name = {r.name: r for r in results}
    if "pendulum_period" in by_name:
        plot_pendulum_period(by_name["pendulum_period"], out / "pendulum_period.png")
    if "energy_conservation" in by_name:
        plot_energy(by_name["energy_conservation"], out / "energy.png")
    return out / "checks.json"


def plot_pendulum_period(result: CheckResult, path: str | Path | None = None, *, ax=None):
    """The pendulum angle of the period test (thesis figure 5-2), from :func:`pendulum_period`: the
    Figure, or written to *path* and the path returned; drawn on *ax* (``Axes`` or ``Figure``) when given."""
    s = result.series
    fig, ax = axes_for(ax, figsize=(7, 3.5), what="plot_pendulum_period")
    ax.plot(s["t"], s["pendulum_angle_deg"])
    ax.set(xlabel="time [s]", ylabel="pendulum angle [deg]",
           title=f"Pendulum period test (thesis fig. 5-2): T = {result.figures['measured_period_s']:.4f} s")
    ax.grid(True)
    return figure_or_file(fig, path, dpi=110)


def plot_energy(result: CheckResult, path: str | Path | None = None, *, ax=None):
    """The relative energy change of the undamped complex motion (thesis figure 5-4), from
    :func:`energy_conservation`: the Figure, or written to *path* and the path returned; drawn on
    *ax* (``Axes`` or ``Figure``) when given."""
    s = result.series
    fig, ax = axes_for(ax, figsize=(7, 3.5), what="plot_energy")
    ax.plot(s["t"], (s["energy_J"] - s["energy_J"][0]) / s["energy_J"][0])
    ax.set(xlabel="time [s]", ylabel="relative energy change [-]", title="Undamped complex motion (thesis fig. 5-4)")
    ax.grid(True)
    return figure_or_file(fig, path, dpi=110)
