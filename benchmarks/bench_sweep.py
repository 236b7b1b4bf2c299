"""Benchmark: a 1000-speed eigenvalue sweep and a 50 x 50 onset map, beside the same sweep through
the sympy.physics.mechanics route (symbolic Jacobian, and finite differences), in one process.

Run:  python benchmarks/bench_sweep.py [--out benchmarks/results/sweep.json] [--baseline-speeds 1000]
      python benchmarks/bench_sweep.py --bound-only     # the sweep against its compiled lower bound

The compiled lower bound (issue 19, :func:`compiled_bound`): one evaluation of the mapped compiled
state derivative and Jacobian at the 1000 steady motions into bound buffers, plus one batched
eigen-decomposition, timed alternately with ``speed_sweep`` in this process.

Per speed, both routes do the same work: steady straight rolling (the closed-form guess, then
Newton's method), the linearisation and the eigenvalues of the reduced system, with the tilt
joint passive (the tilt mode the sympy route has without adding a constraint). spherectl uses
the compiled model's exact Jacobians mapped over all speeds at once; the baseline uses the
lambdified sympy equations, central finite differences for every Jacobian (Newton's and the
linearisation's) and numpy's eigvals per speed. The fair peer (issue 19) is the route a sympy
user picks: the lambdified symbolic Jacobian (``Matrix.jacobian`` + ``lambdify``,
:meth:`~spherectl.model.crosscheck.SympyRoute.jacobian`) for the linearisation and for Newton's
pitch column, the torque column as one difference of the accelerations (exact: they are affine in
the motor torque). The ratios against both baselines are reported; the load average is recorded
before and after. The compiled code is cached on disk; the
one-time compilation is reported apart. Goals (issue 4): 1000 speeds in under 0.2 s and at
least 50 times faster than the baseline.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import casadi as ca
import numpy as np

import spherectl as sc
from spherectl.fileio import atomic_write_json
from spherectl.model.crosscheck import (
    build_sympy_route,
    finite_difference_jacobian,
    route_reduced_jacobian,
    route_state_from_analysis,
)
from spherectl.stability.steady import straight_guess
from spherectl.stability.modes import largest_growth as _growth
from spherectl.stability.rolling_batch import reduced_jacobians as _reduced_jacobians
from spherectl.stability.rolling_batch import straight_rolling_batch as _straight_batch


def _best(fn, repeat=5):
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def spherectl_core(params, speeds):
    """Steady motion + linearisation + eigenvalues at every speed (the baseline's work)."""
    pv = np.broadcast_to(params.to_vector(), (speeds.size, params.to_vector().size))
    x, u, c, _ = _straight_batch(pv, speeds, "passive", None, None)
    return np.linalg.eigvals(_reduced_jacobians(x, u, c, pv, "passive"))


def sympy_route_sweep(route, params, speeds):
    """The same sweep through the sympy route with finite differences (passive tilt: the
    route's tilt torque M2 = 0, its tilt damping f2 acting)."""
    pv = params.to_vector()
    out = []
    for v in speeds:
        pitch, torque = straight_guess(params, v)
        w2 = v / params.shell_radius
        state = route_state_from_analysis([0, 0, 0, 0, 0, pitch, 0, 0, w2, 0, 0, 0])
        z = np.array([state[5], torque])  # alpha and the drive torque

        def residual(zz):
            s = state.copy()
            s[5] = zz[0]
            return route.rhs(s, pv, [zz[1], 0.0])[[9, 10]]  # theta and alpha accelerations

        for _ in range(8):
            f = residual(z)
            if np.max(np.abs(f)) < 1e-12:
                break
            jac = np.column_stack([(residual(z + h) - residual(z - h)) / 2e-6 for h in np.eye(2) * 1e-6])
            z = z - np.linalg.solve(jac, f)
        state[5] = z[0]
        full = finite_difference_jacobian(route.rhs, state, pv, [z[1], 0.0])
        block, _ = route_reduced_jacobian(full)
        out.append(np.linalg.eigvals(block))
    return np.array(out)


def compiled_bound(params, speeds, repeat=7) -> dict:
    """The sweep against its compiled lower bound (issue 19), alternating in this process, best of
    *repeat*: the bound is one evaluation of the mapped compiled state derivative and one of its
    Jacobian at every speed (already at the steady motion, the inputs in bound buffers: no Newton
    iterations, no conversion) and one batched eigen-decomposition of the reduced matrices."""
    from spherectl.stability.batched import batch_model
    from spherectl.stability.linearisation import reduced_indices

    bm = batch_model("passive")
    pv = np.broadcast_to(params.to_vector(), (speeds.size, params.to_vector().size))
    x, u, c, _ = _straight_batch(pv, speeds, "passive", None, None)
    red = reduced_indices(bm.model.state_names)
    a_red = _reduced_jacobians(x, u, c, pv, "passive")
    dyn = bm._bound("dynamics", speeds.size)[0]
    jac = bm._bound("jacobian", speeds.size)[0]
    bm._evaluate("dynamics", x, u, pv, c, 0, speeds.size)
    bm._evaluate("jacobian", x, u, pv, c, 0, speeds.size)

    def bound():
        dyn()
        jac()
        np.linalg.eig(a_red)

    times = {"bound": [], "speed_sweep": []}
    cpu = {"bound": [], "speed_sweep": []}  # process CPU time: what a loaded machine's waits leave out
    for _ in range(repeat):
        for name, fn in (("bound", bound), ("speed_sweep", lambda: sc.speed_sweep(params, speeds, "passive"))):
            start, start_cpu = time.perf_counter(), time.process_time()
            fn()
            times[name].append(time.perf_counter() - start)
            cpu[name].append(time.process_time() - start_cpu)
    best = {k: min(v) for k, v in times.items()}
    best_cpu = {k: min(v) for k, v in cpu.items()}
    ratio = best["speed_sweep"] / best["bound"]
    return {"seconds": best, "cpu_seconds": best_cpu, "ratio_sweep_over_bound": ratio,
            "cpu_ratio_sweep_over_bound": best_cpu["speed_sweep"] / best_cpu["bound"],
            "reduced_states": len(red), "goal_within_1.5x": ratio <= 1.5}


def sympy_symbolic_route_sweep(route, params, speeds):
    """The same sweep through the sympy route with its lambdified symbolic Jacobian (module docstring)."""
    pv = params.to_vector()
    out = []
    for v in speeds:
        pitch, torque = straight_guess(params, v)
        w2 = v / params.shell_radius
        state = route_state_from_analysis([0, 0, 0, 0, 0, pitch, 0, 0, w2, 0, 0, 0])
        z = np.array([state[5], torque])  # alpha and the drive torque
        for _ in range(8):
            state[5] = z[0]
            f = route.rhs(state, pv, [z[1], 0.0])[[9, 10]]  # theta and alpha accelerations
            if np.max(np.abs(f)) < 1e-12:
                break
            d_alpha = route.jacobian(state, pv, [z[1], 0.0])[[9, 10], 5]
            d_torque = route.rhs(state, pv, [z[1] + 1.0, 0.0])[[9, 10]] - f  # affine in the torque: exact
            z = z - np.linalg.solve(np.column_stack([d_alpha, d_torque]), f)
        state[5] = z[0]
        block, _ = route_reduced_jacobian(route.jacobian(state, pv, [z[1], 0.0]))
        out.append(np.linalg.eigvals(block))
    return np.array(out)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/sweep.json"))
    parser.add_argument("--baseline-speeds", type=int, default=1000,
                        help="speeds the baseline runs (its time is scaled to 1000 if fewer)")
    parser.add_argument("--bound-only", action="store_true",
                        help="only the sweep against its compiled lower bound (compiled_bound), printed")
    args = parser.parse_args(argv)
    if args.bound_only:
        load = [os.getloadavg()[0]]
        result = compiled_bound(sc.preset(), np.linspace(0.0, 10.0, 1000))
        result["load_average_1min"] = load + [os.getloadavg()[0]]
        print(json.dumps(result, indent=2))
        return result
    params = sc.preset()
    speeds = np.linspace(0.0, 10.0, 1000)
    load_before = list(os.getloadavg())

    start = time.perf_counter()
    from spherectl.stability.batched import batch_model

    batch_model("passive")
    setup = time.perf_counter() - start  # derivation + compilation (or loading the cached library)
    spherectl_core(params, speeds[:10])

    core = _best(lambda: spherectl_core(params, speeds))
    full = _best(lambda: sc.speed_sweep(params, speeds, "passive"))
    sweep = sc.speed_sweep(params, speeds, "passive")

    route = build_sympy_route(jacobian_budget_s=math.inf)  # the fair peer: never the FD fallback
    if route.jacobian_method != "symbolic":  # the fair peer needs it (built within its time budget)
        raise SystemExit(f"the sympy route's Jacobian is {route.jacobian_method!r}, not symbolic: no fair peer")
    n_base = max(2, min(1000, args.baseline_speeds))
    base_speeds = np.linspace(0.0, 10.0, n_base)
    start = time.perf_counter()
    base_ev = sympy_route_sweep(route, params, base_speeds)
    baseline = (time.perf_counter() - start) * 1000 / n_base
    ours_ev = spherectl_core(params, base_speeds)
    agreement = float(max(np.max(np.abs(np.sort_complex(a) - np.sort_complex(b))) for a, b in zip(base_ev, ours_ev)))
    growth_gap = float(np.max(np.abs(_growth(base_ev) - _growth(ours_ev))))
    start = time.perf_counter()
    sym_ev = sympy_symbolic_route_sweep(route, params, base_speeds)
    symbolic = (time.perf_counter() - start) * 1000 / n_base
    sym_agreement = float(max(np.max(np.abs(np.sort_complex(a) - np.sort_complex(b))) for a, b in zip(sym_ev, ours_ev)))

    axes = {"pendulum_offset": np.linspace(0.025, 0.2, 50), "mass_ratio": np.linspace(2.0, 30.0, 50)}
    map_speeds = np.linspace(0.0, 10.0, 40)
    start = time.perf_counter()
    result = sc.parameter_sweep(params, axes, map_speeds, "passive")
    map_seconds = time.perf_counter() - start

    bound = compiled_bound(params, speeds)
    report = {
        "compiled_bound": bound,
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                    "casadi": ca.__version__, "numpy": np.__version__},
        "seconds": {
            "setup_derive_and_compile_or_load": setup,
            "spherectl_1000_speeds_steady_linearise_eig": core,
            "spherectl_1000_speeds_full_speed_sweep": full,
            "sympy_fd_route_1000_speeds": baseline,
            "sympy_symbolic_jacobian_route_1000_speeds": symbolic,
            "spherectl_map_50x50_onset_speeds": map_seconds,
        },
        "baseline_speeds_run": n_base,
        "ratios": {"sympy_symbolic_over_spherectl_same_work": symbolic / core,
                   "sympy_symbolic_over_spherectl_full_sweep": symbolic / full,
                   "sympy_fd_over_spherectl_same_work": baseline / core,
                   "sympy_fd_over_spherectl_full_sweep": baseline / full},
        "agreement": {"max_eigenvalue_difference_1_s": agreement,
                      "max_eigenvalue_difference_symbolic_route_1_s": sym_agreement, "max_growth_rate_difference_1_s": growth_gap},
        "results": {"onset_speeds_m_s": sweep.onset_speeds,
                    "map_points_with_onset": int(np.isfinite(result.onset_speed).sum())},
        "goals": {"1000_speeds_under_0.2_s": full < 0.2,
                  "at_least_50x_faster_same_work": baseline / core >= 50,
                  "at_least_50x_faster_full_sweep": baseline / full >= 50,
                  "at_least_50x_faster_than_symbolic_route_full_sweep": symbolic / full >= 50},
    }
    report["machine"]["load_average_before"] = load_before
    report["machine"]["load_average_after"] = list(os.getloadavg())
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out, report, indent=2)
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
