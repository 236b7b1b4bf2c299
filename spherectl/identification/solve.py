"""Solving the identification problem (issue 15 item 4), two ways on the same least squares:

* ``method="gauss-newton"`` (default): single shooting, a trust-region Gauss-Newton (scipy's
  ``least_squares``, ``trf``) given the *exact* Jacobian of the residual (CasADi forward-mode AD
  through the RK4 chain), with the parameters' bounds;
* ``method="ipopt"``: multiple shooting, IPOPT with CasADi's exact first and second derivatives
  (more robust from a poor start: the node states decouple the swing's phase from the parameters).

Then the Gauss-Newton covariance from the exact single-shooting Jacobian.

``compiled=True`` (Gauss-Newton only): where the model's dynamics are SX (the stand), the residual
and its exact Jacobian come from one C Function of *forward sensitivities* run as a C loop
(:mod:`spherectl.identification.sensitivity`: kilobytes of C, built in seconds, cached by the hash of
its source), called through buffers bound to numpy arrays, and solved by a bounded
Levenberg-Marquardt iteration in numpy; elsewhere (the ground's MX analysis chart) through a C build
of the single-shooting Function and scipy's ``trf``. Both give the same ``r`` and ``J`` as the virtual
machine to rounding. Profile (issue 15, stand release 0, 261 samples, 6 unknowns): the C build of the
single-shooting ``jacobian`` cost 4.8 ms per call, the sensitivity loop 1.3 ms; scipy's ``trf`` spent
about as much again per iteration in its SVD and scaling, the numpy iteration a few microseconds; no
Function is rebuilt per iteration.

Standard errors: with the residual ``r(z)`` of all unknowns ``z`` (free parameters, sensor
offsets, initial states) and its exact Jacobian ``J`` at the optimum, ``cov = s^2 (J^T J)^-1`` with
``s^2 = |r|^2 / (N - n_z)`` (the residual variance, so that a mis-stated ``sigma`` does not bias the
errors). Correlations ``cov_ij / sqrt(cov_ii cov_jj)``. Fit per segment and signal: ``NRMSE =
|y - y_model| / |y - mean(y)|``, ``fit % = 100 (1 - NRMSE)``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..exceptions import ParameterError
from ..model.codegen import compile_functions
from ..model.params import RobotParams
from .problem import Problem
from .sensitivity import BoundResidual, levenberg_marquardt, sensitivity_residual, supports_sensitivities

__all__ = ["Identification", "identify", "fit_percent", "covariance", "assemble_result", "residual_function"]


def fit_percent(measured: np.ndarray, simulated: np.ndarray) -> tuple[float, float]:
    """``(NRMSE, fit %)`` of one signal."""
    measured, simulated = np.asarray(measured, dtype=float), np.asarray(simulated, dtype=float)
    spread = np.linalg.norm(measured - measured.mean())
    nrmse = float(np.linalg.norm(measured - simulated) / spread) if spread > 0 else float("inf")
    return nrmse, 100.0 * (1.0 - nrmse)


@dataclass
class Identification:
    """What :func:`identify` found (``to_dict`` is identification.json's content)."""

    params: RobotParams
    names: list[str]
    values: np.ndarray
    standard_errors: np.ndarray
    correlation: np.ndarray
    offsets: dict[str, float]
    offset_errors: dict[str, float]
    x0s: list[np.ndarray]
    fits: list[dict]
    iterations: int
    seconds: float
    status: str
    cost: float
    residual_sigma: float  # RMS of the weighted residuals (r / sigma): about 1 when sigma is the noise
    simulated: list[np.ndarray] = field(default_factory=list)

    def to_dict(self) -> dict:
        """Standard-JSON content of identification.json (non-finite errors as null)."""
        def clean(v):
            return None if not np.isfinite(v) else float(v)
        return {
            "parameters": {n: {"value": float(v), "standard_error": clean(e)}
                           for n, v, e in zip(self.names, self.values, self.standard_errors)},
            "offsets": {s: {"value": v, "standard_error": clean(self.offset_errors[s])} for s, v in self.offsets.items()},
            "correlation": {"names": self.names + [f"offset.{s}" for s in self.offsets],
                            "matrix": [[clean(x) for x in row] for row in self.correlation]},
            "fit": self.fits, "iterations": self.iterations, "seconds": self.seconds, "status": self.status,
            "cost": self.cost, "residual_sigma": self.residual_sigma,
            "initial_states": [[float(x) for x in x0] for x0 in self.x0s],
        }


def residual_function(problem: Problem, compiled: bool = False) -> ca.Function:
    """``z -> (r, J)``: the problem's single-shooting Function, or a compiled C build (cached): of the
    forward-sensitivity Function (:mod:`spherectl.identification.sensitivity`) where the model allows it,
    else of the single-shooting Function."""
    if not compiled:
        return problem.single_shooting()
    if getattr(problem, "_compiled_single", None) is None:
        if supports_sensitivities(problem):
            problem._bound_residual = BoundResidual(sensitivity_residual(problem), compiled=True)
            problem._compiled_single = problem._bound_residual.function
        else:
            fn = problem.single_shooting()
            loaded, _, _ = compile_functions([fn], name="identify_residual")
            problem._compiled_single = loaded[fn.name()]
    return problem._compiled_single


def _evaluate(problem: Problem, z: np.ndarray, compiled: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(r, J)`` at *z* as numpy arrays (copies), through the bound buffers where there are some."""
    fn = residual_function(problem, compiled)
    bound = getattr(problem, "_bound_residual", None) if compiled else None
    if bound is not None:
        r, jac = bound(z)
        return r.copy(), jac.copy()
    r, jac = fn(z)
    return np.asarray(r).ravel(), np.asarray(jac)


def covariance(problem: Problem, theta, offsets, x0s, compiled: bool = False):
    """``(cov of [theta, offsets], s, r)`` from the exact single-shooting Jacobian at the point."""
    z = np.concatenate([np.asarray(theta, float), np.asarray(offsets, float)]
                       + [np.asarray(x0, float)[problem.estimated_states] for x0 in x0s])
    r, jac = _evaluate(problem, z, compiled)
    dof = max(1, r.size - z.size)
    s2 = float(r @ r) / dof
    jtj = jac.T @ jac
    try:
        cov = s2 * np.linalg.inv(jtj)
    except np.linalg.LinAlgError:
        cov = s2 * np.linalg.pinv(jtj)
    k = len(theta) + len(offsets)
    return cov[:k, :k], float(np.sqrt(s2)), r


def identify(problem: Problem, *, method: str = "gauss-newton", max_iter: int = 200, tol: float = 1e-10,
             print_level: int = 0, compiled: bool = False) -> Identification:
    """Fit the free parameters, sensor offsets and initial states of *problem* (module docstring)."""
    start = time.perf_counter()
    if compiled and method != "gauss-newton":
        raise ParameterError(f"compiled = true is not allowed with method = {method!r}: only with gauss-newton")
    if method == "gauss-newton":
        fn = residual_function(problem, compiled)
        z0 = np.concatenate([[f.initial for f in problem.free], np.zeros(len(problem.offsets))]
                            + [seg.x0_guess[problem.estimated_states] for seg in problem.segments])
        nfree = len(problem.free)
        lower = np.concatenate([[f.lower for f in problem.free], np.full(z0.size - nfree, -np.inf)])
        upper = np.concatenate([[f.upper for f in problem.free], np.full(z0.size - nfree, np.inf)])
        if compiled and supports_sensitivities(problem):
            residual_function(problem, compiled=True)
            z, cost, nfev, converged = levenberg_marquardt(problem._bound_residual, z0, lower, upper,
                                                           max_iter=max_iter)
            return _gauss_newton_result(problem, z, nfev, start, cost,
                                        "Solve_Succeeded" if converged else f"no convergence in {nfev} evaluations")
        cache = {}

        def both(z):
            key = z.tobytes()
            if key not in cache:
                cache.clear()
                r, jac = fn(z)
                cache[key] = (np.asarray(r).ravel(), np.asarray(jac))
            return cache[key]

        from scipy.optimize import least_squares  # heavy (0.6 s): imported when a fit runs, not with the CLI

        sol = least_squares(lambda z: both(z)[0], np.clip(z0, lower, upper), jac=lambda z: both(z)[1],
                            bounds=(lower, upper), method="trf", x_scale="jac", xtol=tol, ftol=tol, gtol=tol,
                            max_nfev=max_iter)
        status = "Solve_Succeeded" if sol.status > 0 else f"least_squares status {sol.status}: {sol.message}"
        return _gauss_newton_result(problem, sol.x, int(sol.nfev), start, float(sol.cost), status, compiled)
    if method != "ipopt":
        raise ParameterError(f"method = {method!r} is not allowed: gauss-newton or ipopt")
    nlp, w0, lbw, ubw, lbg, ubg = problem.multiple_shooting()
    opts = {"ipopt.print_level": print_level, "print_time": False, "ipopt.max_iter": max_iter, "ipopt.tol": tol,
            "ipopt.sb": "yes"}
    solver = ca.nlpsol("identify", "ipopt", nlp, opts)
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    w = np.asarray(sol["x"]).ravel()
    theta, off, x0s = problem.unpack(w)
    seconds = time.perf_counter() - start
    return assemble_result(problem, theta, off, x0s, iterations=int(stats.get("iter_count", -1)), seconds=seconds,
                   status=str(stats.get("return_status", "")), cost=float(sol["f"]))


def _gauss_newton_result(problem: Problem, z, nfev, start, cost, status, compiled=True) -> Identification:
    nfree = len(problem.free)
    k = nfree + len(problem.offsets)
    x0s, n = [], len(problem.estimated_states)
    for j, seg in enumerate(problem.segments):
        x0s.append(problem.full_x0(seg, z[k + j * n:k + (j + 1) * n]))
    return assemble_result(problem, z[:nfree], z[nfree:k], x0s, iterations=int(nfev),
                           seconds=time.perf_counter() - start, status=status, cost=float(cost), compiled=compiled)


def assemble_result(problem: Problem, theta, off, x0s, *, iterations, seconds, status, cost,
                    compiled: bool = False) -> Identification:
    """The :class:`Identification` at a solution: covariance, fits, the robot (also for validation)."""
    cov, sigma, r = covariance(problem, theta, off, x0s, compiled)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    # the model's outputs (plus offsets) from the residual just evaluated: r = (y - model - offset) w,
    # segment by segment, signal-major (no second simulation)
    simulated, k = [], 0
    for seg in problem.segments:
        m = seg.y.size
        block = r[k:k + m].reshape(len(problem.signals), -1)
        simulated.append(seg.y - block / problem.weights[:, None])
        k += m
    fits = []
    for seg, sim in zip(problem.segments, simulated):
        entry = {"segment": seg.label, "duration_s": float(seg.t[-1])}
        for k, s in enumerate(problem.signals):
            nrmse, fit = fit_percent(seg.y[k], sim[k])
            entry[s] = {"nrmse": nrmse, "fit_percent": fit}
        fits.append(entry)
    k = len(problem.free)
    try:
        params = RobotParams.from_vector(problem.p_of(theta))
    except ParameterError as exc:
        raise ParameterError(f"the identified parameters are not a valid robot ({exc}); tighten the bounds") from None
    return Identification(
        params=params, names=[f.name for f in problem.free], values=np.asarray(theta, float),
        standard_errors=se[:k], correlation=corr, offsets={s: float(v) for s, v in zip(problem.offsets, off)},
        offset_errors={s: float(e) for s, e in zip(problem.offsets, se[k:])}, x0s=[np.asarray(x) for x in x0s],
        fits=fits, iterations=iterations, seconds=seconds, status=status, cost=cost, residual_sigma=sigma,
        simulated=simulated)
