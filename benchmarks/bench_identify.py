"""Benchmark: identification time, Gauss-Newton with the exact Jacobian from compiled C (and, for
comparison, the same through CasADi's virtual machine, and optionally IPOPT multiple shooting) against
a scipy ``least_squares`` single-shooting fit with finite-difference Jacobians, on the same problem,
in the same run (issue 15).

    python benchmarks/bench_identify.py [--segment 0] [--repeat 3] [--ipopt]

The C build of the compiled route's Function is made (or loaded from the cache) once before the
timed runs; its one-off build time is printed separately. The compiled route
(:mod:`spherectl.identification.sensitivity`): residual and exact Jacobian by forward sensitivities
in one C loop, called through bound numpy buffers, a bounded Levenberg-Marquardt in numpy; its time
includes the covariance, fits and result (``identify``), the baselines' only ``least_squares``.

The problem is ``spherectl/data/roboball/stand_study.toml`` (RoboBall's stand log, one free swing:
steer viscous and Coulomb friction, the bob's roll inertia, the sensor offset and the swing's initial
state). The baseline minimises the same residual (the same RK4 model, evaluated numerically through
the CasADi single-shooting Function, no derivatives) from the same starting point with
``scipy.optimize.least_squares(method="trf", jac="2-point")`` and the same bounds, twice: with the
compiled route's stopping rule (relative step 1e-8, cost change 1e-15, gradient 1e-10: the same
optimum, the primary ratio) and with the study's tolerances of 1e-10 (which stop on the cost change
while the correlated friction pair is still about 1e-6 from its optimum). It prints the times, their
ratios, the costs and the parameters (same optimum?), and the load average.
"""

from __future__ import annotations

import argparse
import os
import time
from importlib.resources import files

import numpy as np
from scipy.optimize import least_squares

from spherectl.identification.solve import identify, residual_function
from spherectl.identification.study import build_problem, load_study


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--segment", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--substeps", type=int, default=None,
                        help="RK4 steps per sample (default: the study's); the step of 0.02 s is already far "
                             "below the swing's period of about 1 s")
    parser.add_argument("--ipopt", action="store_true", help="time IPOPT multiple shooting too (slow)")
    args = parser.parse_args()
    study = load_study(files("spherectl.data") / "roboball" / "stand_study.toml")
    study.logs = [(study.logs[0][0], [args.segment])]
    if args.substeps is not None:
        study.substeps = args.substeps
    problem = build_problem(study)
    fn = problem.single_shooting()
    residual = fn.factory("r_only", ["z"], ["r"])
    seg = problem.segments[0]
    z0 = np.concatenate([[f.initial for f in problem.free], np.zeros(len(problem.offsets)),
                         seg.x0_guess[problem.estimated_states]])
    lower = np.concatenate([[f.lower for f in problem.free], np.full(z0.size - len(problem.free), -np.inf)])
    upper = np.concatenate([[f.upper for f in problem.free], np.full(z0.size - len(problem.free), np.inf)])
    print(f"load average before: {os.getloadavg()}")
    start = time.perf_counter()
    residual_function(problem, compiled=True)
    print(f"C build of the residual+Jacobian (or cache load): {time.perf_counter() - start:.1f} s (one-off)")
    t_ipopt, t_gn, t_c, t_scipy, t_loose = [], [], [], [], []
    ours = None
    for _ in range(args.repeat):
        if args.ipopt:
            start = time.perf_counter()
            ours = identify(problem, method="ipopt")
            t_ipopt.append(time.perf_counter() - start)
        start = time.perf_counter()
        comp = identify(problem, method="gauss-newton", compiled=True)
        t_c.append(time.perf_counter() - start)
        start = time.perf_counter()
        gn = identify(problem, method="gauss-newton")
        t_gn.append(time.perf_counter() - start)
        start = time.perf_counter()
        base = least_squares(lambda z: np.asarray(residual(z)).ravel(), z0, bounds=(lower, upper), method="trf",
                             jac="2-point", x_scale="jac", xtol=1e-8, ftol=1e-15, gtol=1e-10, max_nfev=2000)
        t_scipy.append(time.perf_counter() - start)
        start = time.perf_counter()
        loose = least_squares(lambda z: np.asarray(residual(z)).ravel(), z0, bounds=(lower, upper), method="trf",
                              jac="2-point", x_scale="jac", xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=2000)
        t_loose.append(time.perf_counter() - start)
    names = [f.name for f in problem.free] + [f"offset.{s}" for s in problem.offsets]
    runs = [("SS GN C exact J", comp, t_c, comp.iterations), ("SS GN VM exact J", gn, t_gn, gn.iterations)]
    if ours is not None:
        runs.append(("MS IPOPT exact", ours, t_ipopt, ours.iterations))
    baselines = [("SS scipy FD", base, t_scipy), ("scipy FD tol 1e-10", loose, t_loose)]
    print(f"{'':<22s} " + " ".join(f"{n:>17s}" for n, *_ in runs) + "".join(f" {n:>18s}" for n, *_ in baselines))
    print(f"{'time [s] (best)':<22s} " + " ".join(f"{min(t):>17.3f}" for _, _, t, _ in runs)
          + "".join(f" {min(t):>18.3f}" for *_, t in baselines))
    print(f"{'cost 0.5|r|^2':<22s} " + " ".join(f"{r.cost:>17.8f}" for _, r, _, _ in runs)
          + "".join(f" {b.cost:>18.8f}" for _, b, _ in baselines))
    print(f"{'iterations / nfev':<22s} " + " ".join(f"{k:>17d}" for *_, k in runs)
          + "".join(f" {b.nfev:>18d}" for _, b, _ in baselines))
    zs = [np.concatenate([r.values, list(r.offsets.values())]) for _, r, _, _ in runs]
    for j, n in enumerate(names):
        print(f"{n:<22s} " + " ".join(f"{z[j]:>17.8g}" for z in zs)
              + "".join(f" {b.x[j]:>18.8g}" for _, b, _ in baselines))
    for label, b, t in baselines:
        rel = np.max(np.abs(zs[0] - b.x[:len(names)]) / np.maximum(np.abs(b.x[:len(names)]), 1e-12))
        print(f"{label}: largest relative parameter difference from C GN {rel:.2e}; "
              f"ratio {label} / C GN: {min(t) / min(t_c):.2f}x")
    print(f"ratio scipy FD / VM GN: {min(t_scipy) / min(t_gn):.2f}x"
          + (f"; scipy FD / IPOPT: {min(t_scipy) / min(t_ipopt):.2f}x" if t_ipopt else "")
          + f" (best of {args.repeat}); load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
