"""Benchmark: one EKF predict+update step of the robot, compiled, against filterpy's ExtendedKalmanFilter (issue 16).

    python benchmarks/bench_ekf.py [--out benchmarks/results] [--steps 300]

Both filters run the same model and the same Jacobians: the estimator model of
``controllers/lqr_cruise_imu.toml`` as ``build_filter`` makes it (15 states: the analysis chart without
the position, three gyro biases, the two encoders' rounding errors; 8 measurements), its Runge-Kutta
step ``f``, the exact ``F = df/dz``, the state-dependent noise of the rounding-error states (given to
filterpy's ``Q`` at each prediction), the measurement ``h`` and ``H = dh/dz`` -- compiled to C once (:func:`spherectl.model.codegen.compile_functions`), so filterpy calls
compiled model Functions too and the comparison is of the filter around them:

* ``spherectl compiled``: ``ekf_step`` (update with the Joseph form, then predict) as *one* generated C
  Function (:func:`spherectl.estimation.filters.compile_filter`: the update and the prediction as
  straight-line SX code, :func:`spherectl.estimation.filters.ekf_functions`), one call per step on
  preallocated buffers (:class:`spherectl.estimation.filters.BufferedEkfStep`);
* ``spherectl compiled, plain call``: the same Function called with numpy arguments (each call converts
  the eight inputs);
* ``filterpy``: ``ExtendedKalmanFilter`` (Joseph-form update as well) with ``predict_x`` overridden to the
  model step and ``F`` set from the compiled Jacobian at each step, ``update(y, HJacobian, Hx)``;
* ``spherectl CasADi VM``: the same ``ekf_step`` Function uncompiled, for reference.

Both are checked to compute the same step (state and covariance to 1e-9 relative) before timing. Each
route runs ``--steps`` consecutive steps on measurements of a straight-rolling motion; the figure is the
median of the per-step times (``time.perf_counter_ns``) and the ratio filterpy / compiled, measured in the
same process one route after the other. Goals: 20x faster than filterpy and under 50 us a step. Writes
``benchmarks/results/ekf.json`` (atomically) with the load average.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

import spherectl as sc
from spherectl.estimation.filters import BufferedEkfStep, compile_filter, ekf_functions
from spherectl.estimation.model import estimator_model, spin_is_cyclic
from spherectl.fileio import atomic_write_json
from spherectl.model.codegen import compile_functions


class _ModelEkf(ExtendedKalmanFilter):
    """filterpy's EKF with the model's nonlinear step as its prediction (filterpy's documented way)."""

    def __init__(self, step, step_jacobian, p, dim_x, dim_z, step_noise=None, Q=None):
        super().__init__(dim_x, dim_z)
        self._step, self._jac, self._p = step, step_jacobian, p
        self._noise, self._Q = step_noise, Q
        self.u = np.zeros(2)

    def predict_x(self, u=0):
        self.F = np.asarray(self._jac(self.x.ravel(), self.u, self._p)[0])
        if self._noise is not None:  # the rounding-error states' noise depends on the state (filterpy adds self.Q)
            self.Q = self._Q + np.asarray(self._noise(self.x.ravel(), self.u, self._p))
        self.x = np.asarray(self._step(self.x.ravel(), self.u, self._p)).reshape(-1, 1)


def _time(fn, n: int) -> np.ndarray:
    times = np.empty(n)
    for k in range(n):
        t0 = time.perf_counter_ns()
        fn(k)
        times[k] = time.perf_counter_ns() - t0
    return times / 1e3  # us


def _measure(config, params, jacobian: str, steps: int) -> dict:
    """Both filters on the estimator model whose transition Jacobian is *jacobian*; the timings."""
    # the model build_filter gives the design (the spin left out of the dynamics: the thesis shell is axisymmetric)
    model = estimator_model(config.estimator.sensors, config.sample_time, jacobian=jacobian,
                            cyclic_spin=spin_is_cyclic(params), quantisation=config.estimator.encoder_quantisation)
    fns = ekf_functions(model.step, model.step_jacobian, model.measure, model.measure_jacobian, model.step_noise)
    t0 = time.perf_counter()
    compiled = compile_filter({"ekf_step": fns["ekf_step"]}, name=f"bench_ekf_{jacobian}_{model.quantisation}")
    noise = [] if model.step_noise is None else [model.step_noise]
    parts, _, _ = compile_functions([model.step, model.step_jacobian, model.measure, model.measure_jacobian] + noise,
                                    name=f"bench_ekf_model_{jacobian}_{model.quantisation}", flags=("-O2",))
    compile_s = time.perf_counter() - t0
    pv = params.to_vector()
    Q, R = model.process_covariance(config.estimator.process_noise), model.measurement_covariance()
    x, u, _ = sc.straight_rolling(params, 2.0).vectors("torque")
    z0 = model.from_analysis(x)
    P0 = model.initial_covariance(config.estimator)
    rng = np.random.default_rng(0)
    y_true = np.asarray(model.measure(z0, u, pv)).ravel()
    ys = y_true + np.sqrt(np.diag(R)) * rng.standard_normal((steps, y_true.size))

    # --- the same step by both routes
    ours = [np.asarray(m) for m in compiled["ekf_step"](z0, P0, ys[0], u, u, pv, Q, R)[:2]]
    check = BufferedEkfStep(compiled["ekf_step"], pv, Q, R)
    check.z[:], check.P[:], check.y[:], check.u_prev[:], check.u[:] = z0, P0, ys[0], u, u
    check()
    if not (np.allclose(check.z_next, ours[0].ravel(), rtol=1e-12, atol=0)
            and np.allclose(check.P_next, ours[1], rtol=1e-12, atol=1e-300)):
        raise SystemExit("the buffered step differs from the plain call")
    fp = _ModelEkf(parts["estimator_step"], parts["estimator_step_jacobian"], pv, model.nz, model.ny,
                   parts.get("quantisation_noise"), Q)
    fp.x, fp.P, fp.Q, fp.R, fp.u = z0.reshape(-1, 1).copy(), P0.copy(), Q, R, u
    hj = parts["estimator_measure_jacobian"]
    hx = parts["estimator_measure"]
    H_of = lambda zz: np.asarray(hj(zz.ravel(), u, pv))  # noqa: E731
    h_of = lambda zz: np.asarray(hx(zz.ravel(), u, pv)).reshape(-1, 1)  # noqa: E731
    fp.update(ys[0].reshape(-1, 1), H_of, h_of)
    fp.predict()
    agree_z = float(np.max(np.abs(fp.x.ravel() - ours[0].ravel())) / np.max(np.abs(ours[0])))
    agree_P = float(np.max(np.abs(fp.P - ours[1])) / np.max(np.abs(ours[1])))
    if max(agree_z, agree_P) > 1e-9:
        raise SystemExit(f"the two filters disagree after one step: state {agree_z:.3g}, covariance {agree_P:.3g}")

    # --- timing, one route after the other in this process
    state = {"z": z0.copy(), "P": P0.copy()}

    buffered = BufferedEkfStep(compiled["ekf_step"], pv, Q, R)
    buffered.u_prev[:], buffered.u[:] = u, u

    def ours_step(k):
        buffered.y[:] = ys[k]
        buffered()
        buffered.z[:], buffered.P[:] = buffered.z_next, buffered.P_next

    def plain_step(k, fn=compiled["ekf_step"]):
        out = fn(state["z"], state["P"], ys[k], u, u, pv, Q, R)
        state["z"], state["P"] = np.asarray(out[0]).ravel(), np.asarray(out[1])

    def vm_step(k, fn=fns["ekf_step"]):
        out = fn(state["z"], state["P"], ys[k], u, u, pv, Q, R)
        state["z"], state["P"] = np.asarray(out[0]).ravel(), np.asarray(out[1])

    def filterpy_step(k):
        fp.update(ys[k].reshape(-1, 1), H_of, h_of)
        fp.predict()

    load_before = os.getloadavg()
    results = {}
    for name, fn in (("spherectl_compiled", ours_step), ("filterpy", filterpy_step),
                     ("spherectl_compiled_plain_call", plain_step), ("spherectl_casadi_vm", vm_step)):
        state["z"], state["P"] = z0.copy(), P0.copy()
        buffered.z[:], buffered.P[:] = z0, P0
        fp.x, fp.P = z0.reshape(-1, 1).copy(), P0.copy()
        fn(0)
        t = _time(fn, steps)
        results[name] = {"median_us": float(np.median(t)), "p90_us": float(np.percentile(t, 90)),
                         "min_us": float(t.min())}
    ratio = results["filterpy"]["median_us"] / results["spherectl_compiled"]["median_us"]
    return {"transition_jacobian": jacobian, "routes": results, "ratio_filterpy_over_compiled": ratio,
            "goals": {"ratio_at_least": 20.0, "compiled_median_under_us": 50.0,
                      "ratio_met": ratio >= 20.0, "time_met": results["spherectl_compiled"]["median_us"] < 50.0},
            "one_step_agreement": {"state": agree_z, "covariance": agree_P}, "compile_seconds": compile_s,
            "states": model.nz, "measurements": model.ny, "encoder_quantisation": model.quantisation,
            "load_average": {"before": list(load_before), "after": list(os.getloadavg())}}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--jacobian", choices=("exact", "linearised", "both"), default="both",
                        help="the estimator model's transition Jacobian (spherectl.estimation.model)")
    args = parser.parse_args(argv)
    params = sc.preset()
    config = sc.load_lqr_config("controllers/lqr_cruise_imu.toml")
    kinds = ("exact", "linearised") if args.jacobian == "both" else (args.jacobian,)
    cases = {kind: _measure(config, params, kind, args.steps) for kind in kinds}
    out = {"benchmark": "ekf_step", "steps": args.steps, "cases": cases,
           "cpus": os.cpu_count(), "machine": platform.processor() or platform.machine()}
    path = atomic_write_json(Path(args.out) / "ekf.json", out, indent=1)
    for kind, case in cases.items():
        print(f"transition Jacobian {kind!r}:")
        for name, r in case["routes"].items():
            print(f"  {name:<30s} median {r['median_us']:9.1f} us  p90 {r['p90_us']:9.1f} us  min {r['min_us']:9.1f} us")
        print(f"  filterpy / compiled: {case['ratio_filterpy_over_compiled']:.2f}x (goal 20x); load average "
              f"{case['load_average']['before']} -> {case['load_average']['after']}")
    print(f"wrote {path}")
    return out


if __name__ == "__main__":
    main()
