"""Benchmark: the exported EKF in C against the Python routes, in the same run (issue 17, the estimator).

    python benchmarks/bench_export_ekf.py [--out benchmarks/results] [--repetitions 20] [--duration 5] [--kind steady]

1. Exports ``controllers/lqr_cruise_imu.toml`` (``spherectl export c``: the LQR and its EKF in one
   library) and builds it with its own Makefile (``-O2``, double precision).
2. Runs the output-feedback loop (Python LQR on the Python EKF, the CasADi VM Functions, as
   ``spherectl design`` runs it) on ``cruise_lean`` for ``--duration`` s and logs every filter call.
3. Replays the logged (y, u_prev, u) through ``<prefix>_ekf_step`` (update + predict) in a C
   harness (``benchmarks/export_ekf_harness.c``, ``clock_gettime`` around each call),
   ``--repetitions`` times, and checks its estimates against the Python filter's; replays them
   through the Python filter (``update`` + ``predict``, timed) on the VM Functions and on the
   compiled Functions (``build_filter``'s route, as the output-feedback runs use it: ``compile_filter``,
   CasADi's C of the same Functions, called from Python on buffers).
4. ``size`` of the EKF's objects, host and (with ``arm-none-eabi-gcc``) Cortex-M4F, single and double.
5. The Cortex-M4F step time at 168 MHz, an ESTIMATE (``benchmarks/m4f.py``): the operations of
   ``ekf_update`` and ``ekf_predict`` counted on the same Functions built as SX graphs, times the
   cycles per operation of the M4's FPU (single) and of soft float (double).

``--kind steady`` does the same for the constant-gain filter (the design file with ``kind = "steady"``;
no compiled Python route). Goal: EKF step under 20 us (host). Writes
``benchmarks/results/export_<kind>.json``; :func:`ekf_row` is
the row ``benchmarks/bench_export.py`` adds to its table.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import struct
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import spherectl as sc
from spherectl.control.verification import run_scenario_named
from spherectl.data import builtin_path
from spherectl.estimation.design import build_filter, output_feedback
from spherectl.estimation.filters import ekf_functions
from spherectl.export import CORTEX_M4F_FLAGS, build_library, export_c, object_sizes
from spherectl.fileio import atomic_write_json
from m4f import M4F_CLOCK_HZ, M4F_CYCLES, OPERATION_CLASSES, cycles, sx_operation_counts  # noqa: E402 -- benchmarks/ is the script's folder

HERE = Path(__file__).resolve().parent
DESIGN = "lqr_cruise_imu"


class _Log:
    """The Python filter with its calls logged."""

    def __init__(self, inner):
        self.inner, self.calls = inner, []

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def reset(self, z0, P0):
        self.inner.reset(z0, P0)
        self.calls.append(("reset", np.array(z0), np.array(P0)))

    def update(self, y, u_prev):
        self.inner.update(y, u_prev)
        self.calls.append(("update", np.array(y), np.array(u_prev), self.inner.z.copy()))

    def predict(self, u):
        self.inner.predict(u)
        self.calls.append(("predict", np.array(u)))


def _stats(v) -> dict:
    v = np.asarray(v, dtype=float)
    return {"median_s": float(np.median(v)), "p99_s": float(np.percentile(v, 99)), "max_s": float(np.max(v)),
            "steps": int(v.size)}


def _steps(calls):
    """``(z0, P0, [(y, u_prev, u, z_post)])`` of a logged run (latency 0: update, predict, update, ...)."""
    z0, P0 = calls[0][1], calls[0][2]
    steps = []
    for a, b in zip(calls[1::2], calls[2::2]):
        assert a[0] == "update" and b[0] == "predict", (a[0], b[0])
        steps.append((a[1], a[2], b[1], a[3]))
    return z0, P0, steps


def _time_python(flt, z0, P0, steps) -> np.ndarray:
    flt.reset(z0, P0)
    out = np.empty(len(steps))
    for k, (y, up, u, _) in enumerate(steps):
        t0 = time.perf_counter_ns()
        flt.update(y, up)
        flt.predict(u)
        out[k] = time.perf_counter_ns() - t0
    return out * 1e-9


def _objects(folder: Path, prefix: str, cc: str, flags, precision: str, tmp: Path) -> list:
    defs = [f"-D{prefix.upper()}_SINGLE_PRECISION"] if precision == "single" else []
    objs = []
    for stem in (f"{prefix}_ekf", f"{prefix}_estimator"):
        obj = tmp / f"{Path(cc).name}_{precision}_{stem}.o"
        subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", *flags, *defs, f"-I{folder / 'include'}",
                        f"-I{folder / 'src'}", "-c", str(folder / "src" / f"{stem}.c"), "-o", str(obj)],
                       check=True, capture_output=True, text=True)
        objs.append(obj)
    return objs


def _sizes(objs, tool) -> dict:
    rows = object_sizes(objs, size_tool=tool)
    return {"objects": {r.file: {"text": r.text, "data": r.data, "bss": r.bss} for r in rows},
            "total_bytes": sum(r.total for r in rows)}


def ekf_row(params, tmp: Path, *, repetitions: int = 20, duration: float = 5.0, compiled: bool = True,
            kind: str = "ekf", jacobian: str | None = None) -> dict:
    """The EKF's figures (module docstring) as a dict; *kind* ``"steady"``: the constant-gain filter
    (the design file with ``kind = "steady"``); *jacobian*: the design's ``[estimator]
    transition_jacobian`` replaced by it (``None``: the file's own)."""
    design = builtin_path("controllers", DESIGN)
    if kind != "ekf" or jacobian is not None:
        text = builtin_path("controllers", DESIGN).read_text()
        if kind != "ekf":
            text = text.replace('kind = "ekf"', f'kind = "{kind}"')
            compiled = False
        if jacobian is not None:
            text = re.sub(r'(?m)^transition_jacobian = "[a-z]+"', f'transition_jacobian = "{jacobian}"', text)
            if f'transition_jacobian = "{jacobian}"' not in text:
                text = text.replace("[estimator]\n", f'[estimator]\ntransition_jacobian = "{jacobian}"\n', 1)
        design = tmp / f"{DESIGN}_{kind}_{jacobian}.toml"
        design.write_text(text)
    export = export_c(design, params, tmp / f"{DESIGN}_{kind}_{jacobian}")
    folder, prefix, em = export.folder, export.prefix, export.estimator_model
    config = sc.load_lqr_config(design)
    loop = output_feedback(export.controller, params, config.estimator, speeds=config.speeds, seed=3)
    loop.filter = _Log(loop.filter)
    run_scenario_named("cruise_lean", loop, params, duration=duration)
    z0, P0, steps = _steps(loop.filter.calls)
    n, nz, ny = len(steps), em.nz, len(em.measurement_names)
    inputs = tmp / "ekf.inputs"
    with open(inputs, "wb") as f:
        f.write(struct.pack("<qqq", n, nz, ny))
        f.write(np.asarray(z0, "<f8").tobytes() + np.asarray(P0, "<f8").reshape(-1, order="F").tobytes())
        f.write(np.array([np.concatenate([y, up, u]) for y, up, u, _ in steps], "<f8").tobytes())
    lib = build_library(folder, precision="double")
    exe = tmp / "ekf_harness"
    subprocess.run(["cc", "-std=c99", "-O2", f"-DHARNESS_PREFIX={prefix}", f'-DHARNESS_HEADER="{prefix}_ekf.h"',
                    f"-I{folder / 'include'}", str(HERE / "export_ekf_harness.c"), str(lib), "-lm", "-o", str(exe)],
                   check=True)
    out = tmp / "ekf.out"
    subprocess.run([str(exe), str(inputs), str(out), str(repetitions)], check=True)
    data = np.fromfile(out, dtype="<f8")
    times = data[:n * repetitions].reshape(repetitions, n) * 1e-9
    est = data[n * repetitions:n * repetitions + n * nz].reshape(n, nz)
    row = {"design": DESIGN, "kind": kind, "transition_jacobian": config.estimator.transition_jacobian, "scenario": "cruise_lean", "duration_s": duration, "steps": n, "repetitions": repetitions,
           "c": {**_stats(times.ravel()), "per_step_minimum": _stats(times.min(axis=0)),
                 "build": "make (gcc -O2), double", "api": f"{prefix}_ekf_step (update + predict)",
                 "max_estimate_difference_to_python": float(np.max(np.abs(est - np.array([s[3] for s in steps]))))}}
    vm, _ = build_filter(params, config.estimator, export.controller.sample_time, speeds=config.speeds,
                         compiled=False)
    py = np.array([_time_python(vm, z0, P0, steps) for _ in range(2)])
    row["python_vm"] = {**_stats(py.ravel()), "per_step_minimum": _stats(py.min(axis=0)),
                        "route": "ExtendedKalmanFilter.update + predict, CasADi VM Functions"}
    if compiled:
        cf, _ = build_filter(params, config.estimator, export.controller.sample_time, speeds=config.speeds)
        pc = np.array([_time_python(cf, z0, P0, steps) for _ in range(2)])
        row["python_compiled"] = {**_stats(pc.ravel()), "per_step_minimum": _stats(pc.min(axis=0)),
                                  "route": "ExtendedKalmanFilter on the compile_filter Functions (CasADi's C called "
                                           "from Python on buffers), as the output-feedback runs use it"}
    for key in ("python_vm", "python_compiled"):
        if key in row:
            row[f"median_speedup_c_vs_{key}"] = row[key]["median_s"] / row["c"]["median_s"]
    row["size"] = {"host": {p: _sizes(_objects(folder, prefix, "cc", ["-O2"], p, tmp), "size")
                            for p in ("double", "single")}}
    arm = shutil.which("arm-none-eabi-gcc")
    if arm:
        row["size"]["cortex_m4f"] = {p: _sizes(_objects(folder, prefix, arm, CORTEX_M4F_FLAGS, p, tmp),
                                               "arm-none-eabi-size") for p in ("double", "single")}
        row["size"]["cortex_m4f_flags"] = " ".join(CORTEX_M4F_FLAGS)
    if kind == "ekf":
        row["cortex_m4f_estimate"] = m4f_estimate(em)
    row["goal_step_under_20us"] = {"goal_s": 20e-6, "median_s": row["c"]["median_s"], "p99_s": row["c"]["p99_s"],
                                   "met_median": row["c"]["median_s"] < 20e-6, "met_p99": row["c"]["p99_s"] < 20e-6}
    return row


def m4f_estimate(em) -> dict:
    """The Cortex-M4F ESTIMATE of one EKF step (update + predict) of the estimator model *em*
    (module docstring, item 5)."""
    # the linearised F is an SX Function already (the compiled graphs are these); the exact one, MX calls of
    # SX Functions, is expanded to count it
    step_jacobian = em.step_jacobian if em.step_jacobian.is_a("SXFunction") else em.step_jacobian.expand()
    fns = ekf_functions(em.step, step_jacobian, em.measure, em.measure_jacobian, em.step_noise)
    parts = {name: sx_operation_counts(fns[name]) for name in ("ekf_update", "ekf_predict")}
    total = {k: sum(p[k] for p in parts.values()) for k in OPERATION_CLASSES}
    est = {"ESTIMATE": True, "clock_hz": M4F_CLOCK_HZ, "transition_jacobian": em.jacobian,
           "method": "static operation counts of ekf_update + ekf_predict as SX graphs x cycles per operation "
                     "(benchmarks/m4f.py)", "operations": parts, "operations_total": total,
           "cycles_per_operation": M4F_CYCLES}
    for precision in ("single", "double"):
        c = cycles(total, precision)
        est[precision] = {"cycles": c, "step_s": c / M4F_CLOCK_HZ,
                          "share_of_sample_period": c / M4F_CLOCK_HZ / em.sample_time}
    return est


def summary(row: dict) -> str:
    """One printed line per figure group of :func:`ekf_row`."""
    us = lambda st: f"median {1e6 * st['median_s']:.2f} us, p99 {1e6 * st['p99_s']:.2f} us"  # noqa: E731
    lines = [f"{row['kind']} ({row.get('transition_jacobian')} F) {row['design']}: {row['steps']} steps | C {us(row['c'])} (per-step min {us(row['c']['per_step_minimum'])})"
             f" | max |z_C - z_Python| {row['c']['max_estimate_difference_to_python']:.1e}"]
    for key in ("python_vm", "python_compiled"):
        if key in row:
            lines.append(f"  {key}: {us(row[key])} -> C {row[f'median_speedup_c_vs_{key}']:.0f}x faster (median)")
    for where, by in row["size"].items():
        if isinstance(by, dict):
            lines.append(f"  size {where}: " + ", ".join(f"{p} {v['total_bytes']} B" for p, v in by.items()))
    est = row.get("cortex_m4f_estimate")
    if est:
        lines.append(f"  Cortex-M4F at 168 MHz (ESTIMATE from operation counts, {sum(est['operations_total'].values())} "
                     f"operations): single {1e6 * est['single']['step_s']:.0f} us "
                     f"({100 * est['single']['share_of_sample_period']:.0f} % of the sample period), double (soft float) "
                     f"{1e6 * est['double']['step_s']:.0f} us")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "results")
    ap.add_argument("--repetitions", type=int, default=20)
    ap.add_argument("--duration", type=float, default=5.0, help="[s] of the logged cruise_lean run")
    ap.add_argument("--kind", choices=("ekf", "steady"), default="ekf", help="the EKF or the constant-gain filter")
    ap.add_argument("--no-compiled", action="store_true", help="skip the compiled Python route (a long C compile)")
    ap.add_argument("--jacobian", choices=("exact", "linearised"), default=None,
                    help="the EKF's transition Jacobian (default: the design file's own)")
    args = ap.parse_args()
    load_start = list(os.getloadavg())
    with tempfile.TemporaryDirectory(prefix="bench_export_ekf_") as tmp:
        row = ekf_row(sc.preset(), Path(tmp), repetitions=args.repetitions, duration=args.duration,
                      compiled=not args.no_compiled, kind=args.kind, jacobian=args.jacobian)
    row["machine"] = {"cpus": os.cpu_count(), "load_average_start": load_start, "load_average_end": list(os.getloadavg())}
    print(summary(row))
    suffix = "" if args.jacobian is None else f"_{args.jacobian}"
    path = atomic_write_json(args.out / f"export_{args.kind}{suffix}.json", row, indent=1)
    print("goal:", json.dumps(row["goal_step_under_20us"]))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
