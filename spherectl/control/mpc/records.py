"""What an MPC records of every step: a :class:`StepRecord` each, gathered in a :class:`SolveLog`.

Every call of a linear or nonlinear MPC appends one record -- the solve time, the solver's own
time, status and iterations, whether it fell back to the saturated LQR and why, and the largest
prediction slack of the tilt and pendulum-pitch limits -- so solve-time statistics, fallbacks and
the use of the softened limits can be read after a run (:meth:`SolveLog.statistics`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["StepRecord", "SolveLog"]


@dataclass(frozen=True)
class StepRecord:
    """One controller step.

    Attributes
    ----------
    time : float
        [s] simulation time of the step.
    solve_seconds : float
        Wall time of the optimisation (parameter updates, solver, reading the solution).
    solver_seconds : float
        The solver's own reported time (NaN when it reports none).
    status : str
        Solver status (``"optimal"``, ``"infeasible"``, ...).
    iterations : int
    fallback : bool
        Whether the step used the saturated LQR instead.
    reason : str
        Why it fell back (empty otherwise).
    state_slack : float
        [rad] the largest slack of the tilt and pendulum-pitch limits along the predicted horizon
        (0: the prediction honours the tightened hard limits; NaN on a fallback).
    """

    time: float
    solve_seconds: float
    solver_seconds: float
    status: str
    iterations: int
    fallback: bool
    reason: str = ""
    state_slack: float = 0.0


class SolveLog:
    """Per-step solve records of an MPC and their statistics.

    Parameters
    ----------
    sample_time : float
        [s] the controller's period, to count the steps whose solve took longer.
    """

    def __init__(self, sample_time: float):
        self.sample_time = float(sample_time)
        self.records: list[StepRecord] = []

    def append(self, record: StepRecord) -> None:
        """Add one step."""
        self.records.append(record)

    def clear(self) -> None:
        """Forget all steps."""
        self.records.clear()

    def __len__(self) -> int:
        return len(self.records)

    @property
    def fallbacks(self) -> list[StepRecord]:
        """The steps that fell back to the LQR."""
        return [r for r in self.records if r.fallback]

    def statistics(self) -> dict:
        """Solve-time statistics [s]: ``median``, ``p95``, ``max``, ``mean``, ``share_over_sample_period``
        (fraction of steps whose solve took longer than the sample time), ``steps``, ``fallbacks``,
        ``fallback_reasons`` (reason -> count), ``statuses`` (status -> count), ``median_iterations``,
        ``max_iterations``, ``max_state_slack_rad`` (largest tilt/pitch prediction slack of the solved
        steps) and ``steps_with_state_slack`` (solved steps whose slack exceeded 1e-6 rad)."""
        t = np.array([r.solve_seconds for r in self.records], dtype=float)
        it = np.array([r.iterations for r in self.records], dtype=float)
        reasons: dict[str, int] = {}
        statuses: dict[str, int] = {}
        for r in self.records:
            statuses[r.status] = statuses.get(r.status, 0) + 1
            if r.fallback:
                reasons[r.reason] = reasons.get(r.reason, 0) + 1
        if not len(t):
            return {"steps": 0, "fallbacks": 0, "median_s": math.nan, "p95_s": math.nan, "max_s": math.nan,
                    "mean_s": math.nan, "share_over_sample_period": math.nan, "sample_time_s": self.sample_time,
                    "fallback_reasons": {}, "statuses": {}, "median_iterations": math.nan, "max_iterations": 0,
                    "max_state_slack_rad": 0.0, "steps_with_state_slack": 0}
        slack = np.array([r.state_slack for r in self.records if not r.fallback], dtype=float)
        return {"steps": int(len(t)), "fallbacks": int(sum(r.fallback for r in self.records)),
                "median_s": float(np.median(t)), "p95_s": float(np.percentile(t, 95)), "max_s": float(np.max(t)),
                "mean_s": float(np.mean(t)), "share_over_sample_period": float(np.mean(t > self.sample_time)),
                "sample_time_s": self.sample_time, "fallback_reasons": reasons, "statuses": statuses,
                "median_iterations": float(np.median(it)), "max_iterations": int(np.max(it)),
                "max_state_slack_rad": float(np.max(slack)) if len(slack) else 0.0,
                "steps_with_state_slack": int(np.sum(slack > 1e-6))}
