"""Benchmark: symbolic derivation and evaluation cost of the CasADi model against the
sympy.physics.mechanics + lambdify route, measured side by side in one process.

Run:  python benchmarks/bench_model.py [--out benchmarks/results/model.json]

Both routes evaluate the same physics in the same 12-entry state (the analysis chart for
CasADi, Euler angles and rates for sympy) at the same random states; the figures are ratios
sympy / CasADi of the median time per call from Python.

Whole processes (issue 19: what a user waits for, import included): a fresh ``python`` that imports
the package, derives the analysis-chart model and compiles its C library into an empty cache (the
one-off build), the same with the library already cached, and a fresh ``python`` that loads the
sympy route's module alone (numpy and sympy, no spherectl package) and derives, lambdifies and
differentiates it (``build_sympy_route``: Matrix.jacobian + lambdify; spherectl's derivation makes
the Jacobian too), and the same without the symbolic Jacobian (the right-hand side only). The four alternate,
``--processes`` times each; medians and their ratios are reported. The load average is recorded
before and after; the JSON is written atomically.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import casadi as ca
import numpy as np

import spherectl as sc
from spherectl.model.codegen import Evaluator
from spherectl.fileio import atomic_write_json
import spherectl.model.crosscheck as crosscheck
from spherectl.model.crosscheck import build_sympy_route

_DERIVE_AND_BUILD = ("import spherectl as sc\nfrom spherectl.model.codegen import Evaluator\n"
                     "Evaluator(sc.build_model(sc.ModelSpec(chart='analysis')), sc.preset(), compiled=True)\n")
_SYMPY_ROUTE = ("import importlib.util, sys\n"
                "spec = importlib.util.spec_from_file_location('crosscheck', {path!r})\n"
                "mod = importlib.util.module_from_spec(spec); sys.modules['crosscheck'] = mod\n"
                "spec.loader.exec_module(mod)\nassert mod.build_sympy_route({jac}, jacobian_budget_s=float('inf')).jacobian_method == {method!r}\n")


def _process_seconds(code: str, cache: Path) -> float:
    """Wall time of a fresh interpreter running *code* with ``SPHERECTL_CACHE=cache``."""
    env = {**os.environ, "SPHERECTL_CACHE": str(cache)}
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=tempfile.gettempdir(),
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def whole_processes(repeat: int) -> dict:
    """Median whole-process seconds of the three cases of the module docstring, run alternately."""
    sympy_code = _SYMPY_ROUTE.format(path=crosscheck.__file__, jac="True", method="symbolic")
    sympy_rhs_only = _SYMPY_ROUTE.format(path=crosscheck.__file__, jac="False", method="finite-difference")
    runs: dict[str, list[float]] = {"spherectl_derive_and_first_c_build": [], "spherectl_derive_cached_c_library": [],
                                    "sympy_derive_lambdify_symbolic_jacobian": [], "sympy_derive_lambdify_rhs_only": []}
    with tempfile.TemporaryDirectory() as warm:
        _process_seconds(_DERIVE_AND_BUILD, Path(warm))  # fills the warm cache
        for _ in range(repeat):
            with tempfile.TemporaryDirectory() as empty:
                runs["spherectl_derive_and_first_c_build"].append(_process_seconds(_DERIVE_AND_BUILD, Path(empty)))
            runs["spherectl_derive_cached_c_library"].append(_process_seconds(_DERIVE_AND_BUILD, Path(warm)))
            runs["sympy_derive_lambdify_symbolic_jacobian"].append(_process_seconds(sympy_code, Path(warm)))
            runs["sympy_derive_lambdify_rhs_only"].append(_process_seconds(sympy_rhs_only, Path(warm)))
    med = {k: float(np.median(v)) for k, v in runs.items()}
    sym = med["sympy_derive_lambdify_symbolic_jacobian"]
    return {"median_s": med, "runs_s": runs,
            "ratios_sympy_over_spherectl": {"first_c_build": sym / med["spherectl_derive_and_first_c_build"],
                                            "cached_c_library": sym / med["spherectl_derive_cached_c_library"],
                                            "sympy_rhs_only_over_cached_c_library":
                                                med["sympy_derive_lambdify_rhs_only"]
                                                / med["spherectl_derive_cached_c_library"]}}


def _median_call_seconds(fn, repeat: int = 7, number: int = 200) -> float:
    return float(np.median(timeit.repeat(fn, repeat=repeat, number=number)) / number)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/model.json"))
    parser.add_argument("--processes", type=int, default=3, help="whole-process runs of each case (0: none)")
    args = parser.parse_args(argv)
    load_before = list(os.getloadavg())

    params = sc.preset()
    pv = params.to_vector()
    torques = np.array([1.0, 0.5])

    # ---- CasADi: symbolic derivation of every chart (cache cleared), then compilation
    derive = {}
    for chart in ("simulation", "analysis", "thesis"):
        sc.build_model.cache_clear()
        start = time.perf_counter()
        sc.build_model(sc.ModelSpec(chart=chart))
        derive[chart] = time.perf_counter() - start
    model = sc.build_model(sc.ModelSpec(chart="analysis"))
    with tempfile.TemporaryDirectory() as cache:
        start = time.perf_counter()
        compiled = Evaluator(model, params, compiled=True, cache_dir=cache)
        compile_seconds = time.perf_counter() - start
    interpreted = Evaluator(model, params, compiled=False)

    # ---- sympy route
    route = build_sympy_route(jacobian_budget_s=math.inf)  # symbolic even on a loaded machine

    # the same physical state in both routes' coordinates
    state_a = model.from_physical(sc.PhysicalState(np.zeros(2), np.eye(3), np.array([0.3, 4.0, 0.2]),
                                                   0.3, 0.1, 0.5, -0.2), params)
    theta_dot = state_a[8] - state_a[9] * np.tan(state_a[3])
    psi_dot = state_a[9] / np.cos(state_a[3])
    state_s = np.array([*state_a[:5], state_a[5] - state_a[4], state_a[6], psi_dot, state_a[7], theta_dot,
                        state_a[10] - theta_dot, state_a[11]])
    np.testing.assert_allclose(np.asarray(route.rhs(state_s, pv, torques))[2:5], [psi_dot, state_a[7], theta_dot])

    no_c = ca.DM(0, 1)
    dyn, jac = model.dynamics, model.dynamics_jacobian
    t = {
        "casadi_function_call_rhs": _median_call_seconds(lambda: dyn(state_a, torques, pv, no_c)),
        "casadi_function_call_jacobian": _median_call_seconds(lambda: jac(state_a, torques, pv, no_c)),
        "casadi_vm_evaluator_rhs": _median_call_seconds(lambda: interpreted.xdot(state_a, torques), number=2000),
        "casadi_vm_evaluator_jacobian": _median_call_seconds(lambda: interpreted.jacobian(state_a, torques)),
        "casadi_compiled_evaluator_rhs": _median_call_seconds(lambda: compiled.xdot(state_a, torques), number=5000),
        "casadi_compiled_evaluator_jacobian": _median_call_seconds(lambda: compiled.jacobian(state_a, torques),
                                                                   number=5000),
        "sympy_rhs": _median_call_seconds(lambda: route.rhs(state_s, pv, torques), number=200),
        "sympy_jacobian": _median_call_seconds(lambda: route.jacobian(state_s, pv, torques), number=100),
    }
    results = {
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                    "casadi": ca.__version__},
        "seconds": {
            "casadi_derive": derive,
            "casadi_compile_analysis": compile_seconds,
            "sympy_derive": route.derive_seconds,
            "sympy_lambdify_and_jacobian": route.lambdify_seconds,
        },
        "seconds_per_call": t,
        "sympy_jacobian_method": route.jacobian_method,
        "ratios_sympy_over_casadi": {
            "derivation": (route.derive_seconds + route.lambdify_seconds) / derive["analysis"],
            "rhs_vm": t["sympy_rhs"] / t["casadi_vm_evaluator_rhs"],
            "rhs_compiled": t["sympy_rhs"] / t["casadi_compiled_evaluator_rhs"],
            "jacobian_vm": t["sympy_jacobian"] / t["casadi_vm_evaluator_jacobian"],
            "jacobian_compiled": t["sympy_jacobian"] / t["casadi_compiled_evaluator_jacobian"],
            "jacobian_plain_function_call": t["sympy_jacobian"] / t["casadi_function_call_jacobian"],
        },
    }
    if args.processes > 0:
        results["whole_process"] = whole_processes(args.processes)
    results["machine"]["load_average_before"] = load_before
    results["machine"]["load_average_after"] = list(os.getloadavg())
    results["goals"] = {
        "derivation_under_2s": max(derive.values()) < 2.0,
        "jacobian_at_least_50x_cheaper_compiled": results["ratios_sympy_over_casadi"]["jacobian_compiled"] >= 50.0,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out, results, indent=2)
    if "whole_process" in results:
        print("whole processes:", json.dumps({k: results["whole_process"][k] for k in
                                              ("median_s", "ratios_sympy_over_spherectl")}))
    for section in ("seconds", "seconds_per_call", "ratios_sympy_over_casadi"):
        print(f"{section}:")
        for key, value in results[section].items():
            if isinstance(value, dict):
                for sub, v in value.items():
                    print(f"  {key + ' ' + sub:<44s} {v:>12.4g}")
            else:
                print(f"  {key:<44s} {value:>12.4g}")
    print(f"goals: {results['goals']}")
    print(f"wrote {args.out}")
    return results


if __name__ == "__main__":
    main()
