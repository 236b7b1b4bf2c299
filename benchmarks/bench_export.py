"""Benchmark: the exported C controllers against the Python routes, in the same run (issue 17).

    python benchmarks/bench_export.py [--out benchmarks/results] [--repetitions 20] [--quick]

1. Exports ``controllers/lqr_cruise.toml`` and ``controllers/mpc_cruise.toml`` (``spherectl export c``)
   and builds each with its own Makefile (``-O2``, double precision).
2. Runs the verification scenarios (LQR: cruise_lean, speed_steps, heading_step, figure_eight, push;
   MPC: the same and the three limit scenarios) with the *Python* controller in the loop, timing every
   call (``time.perf_counter_ns`` around ``__call__``: measurement, references, QP, fallback, clips), and
   records every step's inputs (state as the header's measurement, reference, the MPC's preview).
3. Replays those inputs through the C library in a small C harness (``benchmarks/export_harness.c``,
   ``clock_gettime`` around each ``step``), ``--repetitions`` times, and checks the C torques against
   the Python ones; replays them through the Python controller ``--python-repetitions`` more times.
   Step time: median, p99 and worst over all scenarios' steps and repetitions, and the same of each
   step's minimum over its repetitions (the step's own cost, without the preemptions a shared
   machine adds; the step is deterministic, so its repetitions differ only by those).
4. Code and data size: ``size`` of the object files, host (gcc) and Cortex-M4F (``arm-none-eabi-gcc
   -O2 -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard``), single and double precision,
   with the caller-owned state (``sizeof(<prefix>_state)``, the RAM of one controller).
5. What single precision costs: the float build replayed on the same inputs (torque difference to
   the Python controller per step) and run in closed loop on every scenario (pass or fail, beside
   the double build's).
6. Cortex-M4F step time at 168 MHz, an ESTIMATE: the step's arithmetic counted exactly (the
   library compiled as C++ with a counting number type, ``benchmarks/export_opcount.hpp``, on the
   same inputs) and weighted with cycle costs per operation taken from the Cortex-M4 Technical
   Reference Manual's FPU timings (ARM DDI 0439B, table 7-1: VADD/VSUB/VMUL 1 cycle, VMLA 3,
   VDIV/VSQRT 14, VLDR 2) for each operation *with its operand loads and loop overhead*, as the
   compiled inner loops show them (``benchmarks/m4f.py``). Double precision has no FPU on the M4F
   (software floating point): its estimate uses the cycle costs of libgcc's soft-float routines,
   rougher still.

7. The EKF of ``controllers/lqr_cruise_imu.toml`` (``benchmarks/bench_export_ekf.py``, its row here):
   ``<prefix>_ekf_step`` in C against the Python filter on the same logged inputs, and its sizes.

Goals: LQR step under 2 us; EKF step under 20 us; condensed MPC step under 200 us median and at least 5x faster than the
Python condensed route; MPC object size on the Cortex-M4F under 256 KB. Writes
``benchmarks/results/export.json`` (atomically).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import spherectl as sc
from spherectl.control import Reference, verification
from spherectl.control.mpc import PreviewReference
from spherectl.control.mpc import design as mpc_design
from spherectl.data import builtin_path
from spherectl.export import (CORTEX_M4F_FLAGS, ExportedLqr, ExportedMpc, RecordingController, ShadowedController,
                              build_library, export_c, object_sizes)
from spherectl.fileio import atomic_write_json, to_jsonable
from spherectl.model.sphere import simulation_model

from bench_export_ekf import ekf_row, summary  # noqa: E402 -- benchmarks/ is the script's folder
from m4f import M4F_CLOCK_HZ, M4F_CYCLES  # noqa: E402

HERE = Path(__file__).resolve().parent
SCENARIOS = ("cruise_lean", "speed_steps", "heading_step", "figure_eight", "push")
LIMIT_SCENARIOS = ("tilt_limit_turn", "torque_limit_acceleration", "pendulum_swing")
MEASURED = ("quat_w", "quat_x", "quat_y", "quat_z", "omega_x", "omega_y", "omega_z", "drive_angle", "tilt",
            "drive_rate", "tilt_rate")



# ---------------------------------------------------------------------- recording
def _rows(records, model, horizon: int, sample_time: float) -> np.ndarray:
    """The harness's input rows of recorded calls (module docstring of export_harness.c)."""
    idx = [model.index(n) for n in MEASURED]
    rows = []
    for r in records:
        ref = Reference.parse(r.reference)
        pv = np.zeros(4 * horizon)
        has_preview = bool(horizon and isinstance(ref, PreviewReference) and ref.preview is not None)
        if has_preview:
            for k in range(1, horizon + 1):
                pv[4 * k - 4:4 * k] = _ref_values(ref.at(r.t + k * sample_time))
        rows.append(np.concatenate([[1.0 if r.reset else 0.0, r.t], r.x[idx], _ref_values(ref),
                                    [1.0 if has_preview else 0.0], pv, r.torque]))
    return np.array(rows)


def _ref_values(r: Reference) -> list[float]:
    return [r.speed, 0.0 if r.heading is None else r.heading, r.yaw_rate, 1.0 if r.heading is None else 0.0]


def _run_scenarios(controller, params, limits=None):
    out = {}
    for name in SCENARIOS:
        out[name] = verification.run_scenario_named(name, controller, params).passed
    if limits is not None:
        for name in LIMIT_SCENARIOS:
            metrics, _ = mpc_design._run_one(controller, params, name, limits)
            out[name] = bool(metrics["hard_limits_honoured"] and metrics["status"] == "completed")
    return out


def _write_inputs(path: Path, rows, horizon: int) -> None:
    arr = np.asarray(rows, dtype=float)
    with open(path, "wb") as f:
        f.write(struct.pack("<qq", len(arr), horizon))
        f.write(arr.astype("<f8").tobytes())


# ---------------------------------------------------------------------- the harness
def _harness(folder: Path, prefix: str, kind: str, lib: Path, tmp: Path, *, count: bool = False) -> Path:
    exe = tmp / f"harness_{prefix}{'_count' if count else ''}"
    defs = [f"-DHARNESS_PREFIX={prefix}", f'-DHARNESS_HEADER="{prefix}.h"'] + (["-DHARNESS_MPC"] if kind == "mpc" else [])
    if count:
        cxx = shutil.which("g++") or shutil.which("c++")
        srcs = sorted((folder / "src").glob("*.c"))
        cmd = [cxx, "-std=c++17", "-O1", "-x", "c++", "-include", str(HERE / "export_opcount.hpp"), "-DHARNESS_COUNT",
               f"-D{prefix.upper()}_REAL=opcount::Real", *defs, f"-I{folder / 'include'}", f"-I{folder / 'src'}",
               str(HERE / "export_harness.c"), *map(str, srcs), "-o", str(exe)]
    else:
        cmd = ["cc", "-std=c99", "-O2", *defs, f"-I{folder / 'include'}", str(HERE / "export_harness.c"), str(lib), "-lm",
               "-o", str(exe)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


def _replay(exe: Path, inputs: Path, n: int, reps: int, tmp: Path, *, count: bool = False):
    out = tmp / (exe.name + ".out")
    subprocess.run([str(exe), str(inputs), str(out), str(reps)], check=True, capture_output=True, text=True)
    data = np.fromfile(out, dtype="<f8")
    width = 6 if count else 1
    times = data[:n * reps * width].reshape(reps, n, width) if count else data[:n * reps].reshape(reps, n)
    torques = data[n * reps * width:].reshape(n, 2)
    return times, torques


def _stats(values_s) -> dict:
    v = np.asarray(values_s, dtype=float)
    return {"median_s": float(np.median(v)), "p99_s": float(np.percentile(v, 99)), "max_s": float(np.max(v)),
            "mean_s": float(np.mean(v)), "steps": int(v.size)}


# ---------------------------------------------------------------------- sizes
def _m4f_objects(folder: Path, prefix: str, precision: str, tmp: Path) -> list:
    cc = shutil.which("arm-none-eabi-gcc")
    if cc is None:
        return []
    objs = []
    defs = [f"-D{prefix.upper()}_SINGLE_PRECISION"] if precision == "single" else []
    for src in sorted((folder / "src").glob("*.c")):
        obj = tmp / f"m4f_{precision}_{src.stem}.o"
        subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", *CORTEX_M4F_FLAGS, *defs,
                        f"-I{folder / 'include'}", f"-I{folder / 'src'}", "-c", str(src), "-o", str(obj)],
                       check=True, capture_output=True, text=True)
        objs.append(obj)
    probe = tmp / f"m4f_{precision}_{prefix}_state.c"
    probe.write_text(f'#include "{prefix}.h"\n{prefix}_state {prefix}_instance;\n')
    obj = tmp / f"m4f_{precision}_{prefix}_state.o"
    subprocess.run([cc, "-std=c99", *CORTEX_M4F_FLAGS, "-fno-common", *defs, f"-I{folder / 'include'}", "-c", str(probe),
                    "-o", str(obj)], check=True, capture_output=True, text=True)
    return objs + [obj]


def _sizes(objs, tool: str) -> dict:
    rows = object_sizes(objs, size_tool=tool)
    state = [r for r in rows if r.file.endswith("_state.o")]
    code = [r for r in rows if not r.file.endswith("_state.o")]
    return {"objects": {r.file: {"text": r.text, "data": r.data, "bss": r.bss} for r in code},
            "library_bytes": sum(r.total for r in code), "state_bytes": sum(r.total for r in state),
            "total_bytes": sum(r.total for r in rows)}


def _host_objects(folder: Path, prefix: str, precision: str, tmp: Path) -> list:
    build_library(folder, precision=precision, build=f"build-size-{precision}")
    objs = sorted((folder / f"build-size-{precision}").glob("*.o"))
    probe = tmp / f"host_{precision}_{prefix}_state.c"
    probe.write_text(f'#include "{prefix}.h"\n{prefix}_state {prefix}_instance;\n')
    obj = tmp / f"host_{precision}_{prefix}_state.o"
    defs = [f"-D{prefix.upper()}_SINGLE_PRECISION"] if precision == "single" else []
    subprocess.run(["cc", "-std=c99", "-O2", "-fno-common", *defs, f"-I{folder / 'include'}", "-c", str(probe), "-o",
                    str(obj)], check=True)
    return objs + [obj]


# ---------------------------------------------------------------------- the two candidate solvers
def _solver_comparison(params, qrqp_iterations: int = 50) -> dict:
    """The condensed QPs of ``tilt_limit_turn`` (mpc_cruise) given to DAQP through its Python binding
    (its own setup and solve timers) and one of them to CasADi's qrqp (the solver CasADi generates code
    for), capped at *qrqp_iterations*: the numbers behind the choice in spherectl/export/mpc_c.py."""
    import casadi as ca  # only this comparison needs them
    import daqp

    from spherectl.control.mpc import CondensedQp, load_mpc_config

    cfg = load_mpc_config(builtin_path("controllers", "mpc_cruise"))
    _, mpc = sc.design_mpc(params, cfg)
    qps = []
    original = CondensedQp.solve_qp

    def keep(self, values):
        qps.append(self.data(values))
        return original(self, values)
    CondensedQp.solve_qp = keep
    try:
        mpc_design._run_one(mpc, params, "tilt_limit_turn", cfg.limits)
    finally:
        CondensedQp.solve_qp = original
    setup, solve, iterations = [], [], []
    for h, g, a, lo, hi in qps:
        lo, hi = np.maximum(lo, -1e30), np.minimum(hi, 1e30)
        _, _, flag, info = daqp.solve(h, g, a, hi, lo, np.zeros(len(hi), dtype=np.int32), primal_tol=1e-9)
        setup.append(info["setup_time"])
        solve.append(info["solve_time"])
        iterations.append(info["iterations"])
    hardest = int(np.argmax(iterations))  # the QP with the most active-set changes
    h, g, a, lo, hi = qps[hardest]
    ns = len(lo) - a.shape[0]  # the slacks' simple bounds come first
    solver = ca.conic("qp", "qrqp", {"h": ca.Sparsity.dense(*h.shape), "a": ca.Sparsity.dense(*a.shape)},
                      {"max_iter": qrqp_iterations, "print_iter": False, "print_header": False, "print_info": False,
                       "error_on_fail": False})
    lbx = np.concatenate([lo[:ns], np.full(h.shape[0] - ns, -np.inf)])
    ubx = np.concatenate([hi[:ns], np.full(h.shape[0] - ns, np.inf)])
    start = time.perf_counter()
    solver(h=h, g=g, a=a, lba=lo[ns:], uba=hi[ns:], lbx=lbx, ubx=ubx)
    seconds = time.perf_counter() - start
    stats = solver.stats()
    return {"qps": len(qps), "variables": int(h.shape[0]), "constraints": int(len(lo)),
            "daqp_cold_primal_tol_1e-9": {"setup_median_s": float(np.median(setup)), "solve_median_s": float(np.median(solve)),
                                          "median_iterations": float(np.median(iterations))},
            "qrqp_hardest_qp": {"qp": hardest, "iterations": int(stats.get("iter_count", qrqp_iterations)), "success": bool(stats["success"]),
                              "seconds": seconds, "seconds_per_iteration": seconds / max(1, int(stats.get("iter_count", 1))),
                              "iteration_cap": qrqp_iterations}}


# ---------------------------------------------------------------------- main
def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "results")
    ap.add_argument("--repetitions", type=int, default=20, help="replays of the recorded steps through the C")
    ap.add_argument("--python-repetitions", type=int, default=2,
                    help="replays of the recorded steps through the Python controller (timed) after the closed-loop run")
    ap.add_argument("--quick", action="store_true", help="two scenarios per controller, 3 repetitions")
    ap.add_argument("--no-ekf", action="store_true", help="leave out the EKF row (bench_export_ekf.py)")
    ap.add_argument("--solvers", action="store_true", help="also time DAQP's setup and CasADi's qrqp on the MPC's QPs")
    args = ap.parse_args()
    global SCENARIOS, LIMIT_SCENARIOS
    if args.quick:
        SCENARIOS, LIMIT_SCENARIOS, args.repetitions = ("cruise_lean", "heading_step"), ("tilt_limit_turn",), 3
        args.python_repetitions = 1
    params = sc.preset()
    model = simulation_model()
    results = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": sys.version.split()[0],
                           "load_average_start": list(os.getloadavg())},
               "scenarios": {"lqr": list(SCENARIOS), "mpc": list(SCENARIOS + LIMIT_SCENARIOS)},
               "repetitions": args.repetitions, "controllers": {}}
    with tempfile.TemporaryDirectory(prefix="bench_export_") as tmpname:
        tmp = Path(tmpname)
        for design in ("lqr_cruise", "mpc_cruise"):
            export = export_c(builtin_path("controllers", design), params, tmp / design)
            kind, prefix, folder = export.kind, export.prefix, export.folder
            horizon = int(export.manifest.get("horizon", 0))
            limits = export.controller.limits if kind == "mpc" else None
            entry = results["controllers"][design] = {"kind": kind}
            # Python in the loop, timed and recorded
            rec = RecordingController(export.controller)
            passed_python = _run_scenarios(rec, params, limits)
            rows = _rows(rec.records, model, horizon, export.controller.sample_time)
            inputs = tmp / f"{design}.inputs"
            _write_inputs(inputs, rows, horizon)
            n = len(rows)
            python_torques = rows[:, -2:]
            # the Python route timed again on the same calls (replayed), per-step minimum over all timings
            python_times = [np.array([r.seconds for r in rec.records])]
            for _ in range(args.python_repetitions):
                again = RecordingController(export.controller)
                for r in rec.records:
                    if r.reset:
                        again.reset()
                    again(r.t, r.x, r.reference)
                python_times.append(np.array([r.seconds for r in again.records]))
            python_times = np.array(python_times)
            entry["python"] = _stats(python_times.ravel())
            entry["python"]["per_step_minimum"] = _stats(python_times.min(axis=0))
            entry["python"]["route"] = "ScheduledLqr" if kind == "lqr" else "LinearMpc condensed (DAQP)"
            # C replay, timed
            lib = build_library(folder, precision="double")
            exe = _harness(folder, prefix, kind, lib, tmp)
            times, torques = _replay(exe, inputs, n, args.repetitions, tmp)
            entry["c"] = _stats(times.ravel() * 1e-9)
            entry["c"]["per_step_minimum"] = _stats(times.min(axis=0) * 1e-9)  # the step's cost without preemption
            entry["c"]["build"] = "make (gcc -O2), double"
            entry["c"]["max_torque_difference_to_python_nm"] = float(np.max(np.abs(torques - python_torques)))
            entry["median_speedup_c_vs_python"] = entry["python"]["median_s"] / entry["c"]["median_s"]
            entry["median_speedup_per_step_minimum"] = (entry["python"]["per_step_minimum"]["median_s"]
                                                        / entry["c"]["per_step_minimum"]["median_s"])
            low, plow = entry["c"]["per_step_minimum"], entry["python"]["per_step_minimum"]
            us = lambda st: (f"median {1e6 * st['median_s']:.2f} us, p99 {1e6 * st['p99_s']:.2f} us, "  # noqa: E731
                             f"worst {1e6 * st['max_s']:.1f} us")
            print(f"{design}: {n} steps | C {us(entry['c'])} (per-step minimum of {args.repetitions}: {us(low)}) | "
                  f"Python {us(entry['python'])} (per-step minimum of {1 + args.python_repetitions}: {us(plow)}) | "
                  f"median speed-up {entry['median_speedup_c_vs_python']:.0f}x (per-step minima "
                  f"{entry['median_speedup_per_step_minimum']:.0f}x) | "
                  f"max |u_C - u_Python| {entry['c']['max_torque_difference_to_python_nm']:.2e} N m", flush=True)
            # single precision: replayed, and in the loop
            lib_single = build_library(folder, precision="single", shared=True)
            exe_single = tmp / f"harness_{prefix}_single"
            defs = [f"-DHARNESS_PREFIX={prefix}", f'-DHARNESS_HEADER="{prefix}.h"', f"-D{prefix.upper()}_SINGLE_PRECISION"]
            defs += ["-DHARNESS_MPC"] if kind == "mpc" else []
            subprocess.run(["cc", "-std=c99", "-O2", *defs, f"-I{folder / 'include'}", str(HERE / "export_harness.c"),
                            str(build_library(folder, precision="single")), "-lm", "-o", str(exe_single)], check=True)
            _, torques_single = _replay(exe_single, inputs, n, 1, tmp)
            cls = ExportedLqr if kind == "lqr" else ExportedMpc
            extra = {} if kind == "lqr" else {"horizon": horizon}
            c_single = cls(lib_single, prefix, model, export.controller.sample_time, precision="single", **extra)
            shadow = ShadowedController(c_single, export.controller)
            passed_single = _run_scenarios(shadow, params, limits)
            entry["single_precision"] = {
                "replayed_max_torque_difference_nm": float(np.max(np.abs(torques_single - python_torques))),
                "replayed_median_torque_difference_nm": float(np.median(np.max(np.abs(torques_single - python_torques),
                                                                               axis=1))),
                "closed_loop_max_torque_difference_nm": float(max(shadow.differences)),
                "closed_loop_passed": passed_single, "python_passed": passed_python,
                "fallbacks": int(sum(i["fallback"] for i in getattr(c_single, "infos", []))),
            }
            print(f"  single precision: replayed max |u_float - u_Python| "
                  f"{entry['single_precision']['replayed_max_torque_difference_nm']:.2e} N m, in the loop "
                  f"{entry['single_precision']['closed_loop_max_torque_difference_nm']:.2e} N m; scenarios passed "
                  f"{sum(passed_single.values())}/{len(passed_single)} (Python {sum(passed_python.values())}/"
                  f"{len(passed_python)})", flush=True)
            # sizes
            entry["size"] = {"host": {p: _sizes(_host_objects(folder, prefix, p, tmp), "size")
                                      for p in ("double", "single")}}
            if shutil.which("arm-none-eabi-gcc"):
                entry["size"]["cortex_m4f"] = {p: _sizes(_m4f_objects(folder, prefix, p, tmp), "arm-none-eabi-size")
                                              for p in ("double", "single")}
                entry["size"]["cortex_m4f_flags"] = " ".join(CORTEX_M4F_FLAGS)
            for where, by in entry["size"].items():
                if isinstance(by, dict):
                    print(f"  size {where}: " + ", ".join(f"{p} library {v['library_bytes']} B + state "
                                                          f"{v['state_bytes']} B" for p, v in by.items()))
            # operation counts -> the M4F estimate
            if shutil.which("g++") or shutil.which("c++"):
                exe_count = _harness(folder, prefix, kind, lib, tmp, count=True)
                counts, torques_count = _replay(exe_count, inputs, n, 1, tmp, count=True)
                counts = counts[0]
                names = ("add", "mul", "div", "sqrt", "cmp", "libm")
                est = {}
                for precision, costs in M4F_CYCLES.items():
                    cycles = counts @ np.array([costs[k] for k in names])
                    est[precision] = {"median_s": float(np.median(cycles)) / M4F_CLOCK_HZ,
                                      "p99_s": float(np.percentile(cycles, 99)) / M4F_CLOCK_HZ,
                                      "max_s": float(np.max(cycles)) / M4F_CLOCK_HZ,
                                      "median_cycles": float(np.median(cycles))}
                entry["cortex_m4f_estimate"] = {
                    "ESTIMATE": True, "clock_hz": M4F_CLOCK_HZ, "method": "exact operation counts x cycles per operation "
                    "(benchmarks/m4f.py M4F_CYCLES)", "cycles_per_operation": M4F_CYCLES,
                    "operations_median": {k: float(np.median(counts[:, i])) for i, k in enumerate(names)},
                    "operations_max": {k: float(np.max(counts[:, i])) for i, k in enumerate(names)},
                    "counting_build_max_torque_difference_nm": float(np.max(np.abs(torques_count - torques))),
                    **est}
                print(f"  Cortex-M4F at 168 MHz (ESTIMATE from operation counts): single median "
                      f"{1e6 * est['single']['median_s']:.0f} us, p99 {1e6 * est['single']['p99_s']:.0f} us, worst "
                      f"{1e6 * est['single']['max_s']:.0f} us; double (soft float) median "
                      f"{1e6 * est['double']['median_s']:.0f} us, p99 {1e6 * est['double']['p99_s']:.0f} us, worst "
                      f"{1e6 * est['double']['max_s']:.0f} us", flush=True)
        if not args.no_ekf:
            row = results["controllers"]["lqr_cruise_imu_ekf"] = ekf_row(
                params, tmp, repetitions=args.repetitions, duration=2.0 if args.quick else 5.0, compiled=not args.quick)
            print(summary(row), flush=True)
    if args.solvers:
        results["solver_comparison"] = cmp_ = _solver_comparison(params)
        d, q = cmp_["daqp_cold_primal_tol_1e-9"], cmp_["qrqp_hardest_qp"]
        print(f"candidate solvers on {cmp_['qps']} QPs ({cmp_['variables']} variables, {cmp_['constraints']} constraints): "
              f"DAQP setup median {1e6 * d['setup_median_s']:.0f} us, solve {1e6 * d['solve_median_s']:.0f} us (cold, "
              f"{d['median_iterations']:.0f} iterations); qrqp {q['iterations']} iterations in {q['seconds']:.2f} s "
              f"({1e3 * q['seconds_per_iteration']:.1f} ms an iteration), converged: {q['success']}", flush=True)
    lqr, mpc = results["controllers"]["lqr_cruise"], results["controllers"]["mpc_cruise"]
    m4f = mpc["size"].get("cortex_m4f", {})
    results["goals"] = {
        "lqr_step_under_2us": {"goal_s": 2e-6, "median_s": lqr["c"]["median_s"], "p99_s": lqr["c"]["p99_s"],
                               "met_median": lqr["c"]["median_s"] < 2e-6},
        **({"ekf_step_under_20us": results["controllers"]["lqr_cruise_imu_ekf"]["goal_step_under_20us"]}
           if "lqr_cruise_imu_ekf" in results["controllers"] else {}),
        "mpc_median_under_200us": {"goal_s": 200e-6, "median_s": mpc["c"]["median_s"],
                                   "met": mpc["c"]["median_s"] < 200e-6},
        "mpc_5x_faster_than_python_condensed": {"speedup": mpc["median_speedup_c_vs_python"],
                                                "speedup_per_step_minimum": mpc["median_speedup_per_step_minimum"],
                                                "met": min(mpc["median_speedup_c_vs_python"],
                                                           mpc["median_speedup_per_step_minimum"]) >= 5.0},
        "mpc_m4f_object_under_256KB": {p: {"library_bytes": v["library_bytes"], "with_state_bytes": v["total_bytes"],
                                           "met_library": v["library_bytes"] < 256 * 1024,
                                           "met_with_state": v["total_bytes"] < 256 * 1024} for p, v in m4f.items()},
    }
    results["machine"]["load_average_end"] = list(os.getloadavg())
    path = atomic_write_json(args.out / "export.json", results, indent=1)
    print("goals:", json.dumps(to_jsonable(results["goals"])))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
