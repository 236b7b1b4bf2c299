"""Verification with the estimator in the loop: full state beside output feedback, consistency, latency sweep.

:func:`verify_output_feedback` runs the verification scenarios (:mod:`spherectl.control.verification`)
twice -- the controller on the true state, and the same controller on the estimate of the design's
``[estimator]`` and ``[sensors]`` (:func:`spherectl.estimation.design.output_feedback`) -- and
puts every criterion and metric side by side with what output feedback loses (``loss = output -
full``). Per scenario it adds the filter's consistency over the run: mean NEES per state and mean
NIS per measurement (1 for a consistent filter) and the fraction of updates whose NEES and NIS lie
inside their single-update chi-square 95 % interval (0.95 for a consistent filter).

:func:`monte_carlo_consistency` is the standard test over independent runs: at each update the
NEES (NIS) averaged over ``M`` runs, times ``M``, is chi-square with ``M n`` (``M m``) degrees of
freedom; the fraction of updates inside the two-sided 95 % interval is reported.

:func:`latency_sweep` runs scenarios over a grid of sensor latencies and sample rates and reports
where each criterion first fails.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..estimation.config import EstimatorConfig
from ..estimation.design import output_feedback
from ..estimation.filters import chi2_quantile
from ..model.params import RobotParams
from ..simulation.controller import Controller
from .verification import SCENARIOS, ScenarioOutcome, run_scenario_named

__all__ = ["OutputFeedbackReport", "verify_output_feedback", "consistency", "monte_carlo_consistency",
           "consistency_run", "monte_carlo_summary", "latency_sweep"]


@dataclass
class OutputFeedbackReport:
    """Both modes' outcomes per scenario, side by side, with the filter's consistency."""

    controller: str
    estimator: dict
    full_state: list[ScenarioOutcome]
    output: list[ScenarioOutcome]
    consistency: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """Every scenario passed with the estimator in the loop."""
        return all(o.passed for o in self.output)

    def side_by_side(self) -> list[dict]:
        """Per scenario: criterion, both pass flags, and every metric as ``{full, output, loss}``."""
        rows = []
        for full, out in zip(self.full_state, self.output):
            metrics = {}
            for key, value in full.metrics.items():
                other = out.metrics.get(key)
                if isinstance(value, (int, float)) and isinstance(other, (int, float)):
                    loss = other - value if math.isfinite(value) and math.isfinite(other) else None
                    metrics[key] = {"full": _finite(value), "output": _finite(other), "loss": _finite(loss)}
            rows.append({"scenario": full.name, "criterion": full.criterion, "passed_full_state": full.passed,
                         "passed_output_feedback": out.passed, "metrics": metrics,
                         "consistency": self.consistency.get(full.name)})
        return rows

    def to_dict(self) -> dict:
        """Plain dict (``output_feedback.json``)."""
        return {"controller": self.controller, "estimator": self.estimator, "passed": self.passed,
                "all_full_state_passed": all(o.passed for o in self.full_state),
                "scenarios": self.side_by_side()}

    def summary(self) -> str:
        """One line per scenario: full state and output feedback pass/fail."""
        lines = [f"{self.controller}: full state vs output feedback ({self.estimator['kind']})"]
        for row in self.side_by_side():
            c = row["consistency"] or {}
            lines.append(f"  {row['scenario']:<14s} full {'pass' if row['passed_full_state'] else 'FAIL'}  "
                         f"output {'pass' if row['passed_output_feedback'] else 'FAIL'}"
                         + (f"  NEES/n {c['mean_nees_per_state']:.2f} NIS/m {c['mean_nis_per_measurement']:.2f}"
                            if c.get("mean_nees_per_state") is not None else ""))
        return "\n".join(lines)


def consistency(log, n_states: int, n_measurements: int) -> dict:
    """Mean NEES/n, mean NIS/m and the fractions of updates inside the single-update 95 % chi-square
    intervals, from an :class:`~spherectl.estimation.loop.EstimationLog`."""
    a = log.arrays()
    nees, nis = a["nees"], a["nis"]
    if nees.size == 0 or not np.all(np.isfinite(nees)):
        return {"updates": int(nees.size), "mean_nees_per_state": None, "mean_nis_per_measurement": None,
                "nees_inside_95": None, "nis_inside_95": None}
    lo_n, hi_n = chi2_quantile([0.025, 0.975], n_states)
    lo_m, hi_m = chi2_quantile([0.025, 0.975], n_measurements)
    return {"updates": int(nees.size), "mean_nees_per_state": float(nees.mean() / n_states),
            "mean_nis_per_measurement": float(nis.mean() / n_measurements),
            "nees_inside_95": float(np.mean((nees >= lo_n) & (nees <= hi_n))),
            "nis_inside_95": float(np.mean((nis >= lo_m) & (nis <= hi_m)))}


def verify_output_feedback(controller: Controller, params: RobotParams, estimator: EstimatorConfig, *,
                           scenarios=SCENARIOS, speeds=(0.0, 1.0, 2.0, 3.0), seed: int = 0,
                           full_state: list[ScenarioOutcome] | None = None,
                           description: str = "") -> OutputFeedbackReport:
    """Run *scenarios* with *controller* on the true state (unless *full_state* outcomes are given)
    and on the estimate of *estimator* (module docstring)."""
    loop = output_feedback(controller, params, estimator, speeds=speeds, seed=seed)
    full = list(full_state) if full_state is not None else [run_scenario_named(s, controller, params)
                                                               for s in scenarios]
    outputs, cons = [], {}
    for name in scenarios:
        outputs.append(run_scenario_named(name, loop, params))
        cons[name] = consistency(loop.log, len(loop.em.nees_indices), loop.em.ny)
    return OutputFeedbackReport(description or type(controller).__name__, estimator.to_dict(), full, outputs, cons)


def monte_carlo_consistency(controller: Controller, params: RobotParams, estimator: EstimatorConfig, *,
                            scenario: str = "cruise_lean", runs: int = 10, speeds=(0.0, 1.0, 2.0, 3.0),
                            plant_process_noise: float = 0.0, **options) -> dict:
    """The Monte Carlo NEES/NIS test of the module docstring over *runs* seeds of *scenario*
    (keyword *options* shorten it, e.g. ``duration=3``). *plant_process_noise* [rad/s^2/sqrt(Hz)]
    jumps the plant's speeds between samples (:class:`~spherectl.estimation.noise.ProcessNoise`): at
    the estimator's own ``process_noise`` the truth follows the filter's model, the textbook check.
    The same as :func:`monte_carlo_summary` of :func:`consistency_run` for the seeds 1000, 1001, ...
    (which the report's estimation stage runs on its pool)."""
    return monte_carlo_summary([consistency_run(controller, params, estimator, scenario=scenario, seed=1000 + seed,
                                                speeds=speeds, plant_process_noise=plant_process_noise, **options)
                                for seed in range(runs)], scenario=scenario, plant_process_noise=plant_process_noise)


def consistency_run(controller: Controller, params: RobotParams, estimator: EstimatorConfig, *, scenario: str,
                    seed: int, speeds=(0.0, 1.0, 2.0, 3.0), plant_process_noise: float = 0.0, **options) -> dict:
    """One seeded run of :func:`monte_carlo_consistency`: the NEES and NIS of every update (arrays) and the
    numbers of states and measurements."""
    loop = output_feedback(controller, params, estimator, speeds=speeds, seed=seed,
                           plant_process_noise=plant_process_noise)
    run_scenario_named(scenario, loop, params, **options)
    a = loop.log.arrays()
    return {"nees": a["nees"], "nis": a["nis"], "n_states": len(loop.em.nees_indices), "n_measurements": loop.em.ny}


def monte_carlo_summary(runs: list[dict], *, scenario: str, plant_process_noise: float = 0.0) -> dict:
    """The Monte Carlo test of the module docstring on the :func:`consistency_run` results *runs*: the
    ANEES and ANIS per update (over the updates all runs have), their 95 % bounds, means and the fractions
    of updates inside."""
    nees, nis = [r["nees"] for r in runs], [r["nis"] for r in runs]
    n, m, count = runs[-1]["n_states"], runs[-1]["n_measurements"], len(runs)
    k = min(len(x) for x in nees)
    anees = np.mean([x[:k] for x in nees], axis=0)
    anis = np.mean([x[:k] for x in nis], axis=0)
    lo_n, hi_n = chi2_quantile([0.025, 0.975], count * n) / count
    lo_m, hi_m = chi2_quantile([0.025, 0.975], count * m) / count
    return {"scenario": scenario, "runs": count, "updates": k, "n_states": n, "n_measurements": m,
            "plant_process_noise": float(plant_process_noise),
            "nees_bounds": [float(lo_n), float(hi_n)], "nis_bounds": [float(lo_m), float(hi_m)],
            "mean_anees": float(anees.mean()), "mean_anis": float(anis.mean()),
            "anees_inside_95": float(np.mean((anees >= lo_n) & (anees <= hi_n))),
            "anis_inside_95": float(np.mean((anis >= lo_m) & (anis <= hi_m))),
            "anees": anees.tolist(), "anis": anis.tolist()}


def latency_sweep(controller: Controller, params: RobotParams, estimator: EstimatorConfig, *,
                  latencies=(0.0, 0.01, 0.02, 0.04), sample_rates=None, scenarios=("cruise_lean", "heading_step"),
                  speeds=(0.0, 1.0, 2.0, 3.0), seed: int = 0) -> dict:
    """Pass/fail of *scenarios* with the estimator in the loop over the grid of sensor *latencies* [s] and
    *sample_rates* [Hz] (default: the design's rate only); per scenario the smallest failing latency at
    each rate (``None``: none failed)."""
    sensors = estimator.sensors
    rates = (sensors.sample_rate,) if sample_rates is None else tuple(sample_rates)
    grid = []
    for rate in rates:
        for latency in latencies:
            cfg = dataclasses.replace(estimator, sensors=dataclasses.replace(sensors, sample_rate=float(rate),
                                                                             latency=float(latency)))
            loop = output_feedback(controller, params, cfg, speeds=speeds, seed=seed)
            outcomes = {s: run_scenario_named(s, loop, params) for s in scenarios}
            grid.append({"sample_rate": float(rate), "latency": float(latency),
                         "passed": {s: o.passed for s, o in outcomes.items()},
                         "metrics": {s: {k: _finite(v) for k, v in o.metrics.items() if isinstance(v, (int, float))}
                                     for s, o in outcomes.items()}})
    first_fail = {s: {str(rate): next((g["latency"] for g in grid if g["sample_rate"] == float(rate)
                                       and not g["passed"][s]), None) for rate in rates} for s in scenarios}
    return {"controller": type(controller).__name__, "grid": grid, "first_failing_latency": first_fail}


def _finite(value):
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None

