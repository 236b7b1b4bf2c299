"""Benchmark: the gain-scheduled LQR -- 10 s of closed-loop simulation at 200 Hz and the design of
the whole schedule -- as ratios against 10 s of open-loop simulation, all in the same process.

Run:  python benchmarks/bench_lqr.py [--out benchmarks/results/lqr.json] [--repeat 5]

Cases (thesis preset, ``controllers/lqr_cruise.toml``; simulation chart, torque drive and tilt,
CVODES Adams, rtol = atol = 1e-8, output every 5 ms):

1. ``open_loop``: cruising at 3 m/s from a 5 degree lean with the steady drive torque held and no
   tilt torque (the nutation grows), 10 s.
2. ``closed_loop``: the same start with the scheduled LQR at 200 Hz (zero-order hold), 10 s.
3. ``design``: :func:`spherectl.design_schedule` over the file's 15 grid speeds.
4. ``stability``: the frozen-speed checks at 29 speeds (grid and midpoints).
5. ``controller_call``: one call of the controller (mapping, scheduling, saturation).

Each figure is the median of ``--repeat`` runs; first-call (compilation) costs are excluded.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import casadi as ca
import numpy as np
import scipy

import spherectl as sc
from spherectl.fileio import atomic_write_json

DURATION = 10.0


def _median(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/lqr.json"))
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    load_before = list(os.getloadavg())
    params = sc.preset("thesis")
    config = sc.load_lqr_config(Path(__file__).resolve().parents[1] / "controllers" / "lqr_cruise.toml")
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    options = sc.SimulationOptions(method="adams", rtol=1e-8, atol=1e-8, output_step=0.005)
    sim = sc.Simulator(model, params, options=options)
    x0 = sc.InitialCondition(speed=3.0, lean_deg=5.0).state(model, params)
    u_open = [sc.straight_rolling(params, 3.0).drive_torque, 0.0]
    schedule = sc.design_schedule(params, config)
    ctrl = sc.ScheduledLqr(schedule.table(), model)
    ref = sc.Reference(3.0, 0.0)
    outcome = {"open_loop": sim.run(x0, DURATION, u_open), "closed_loop": sim.run(x0, DURATION, ctrl, reference=ref)}
    seconds = {
        "open_loop": _median(lambda: sim.run(x0, DURATION, u_open), args.repeat),
        "closed_loop": _median(lambda: sim.run(x0, DURATION, ctrl, reference=ref), args.repeat),
        "design": _median(lambda: sc.design_schedule(params, config), args.repeat),
        "stability": _median(lambda: sc.design_schedule(params, config).stability(), max(1, args.repeat // 2)),
    }
    calls = 2000
    seconds["controller_call"] = _median(lambda: [ctrl(0.0, x0, ref) for _ in range(calls)], args.repeat) / calls
    result = {
        "machine": {"python": platform.python_version(), "processor": platform.machine(), "casadi": ca.__version__,
                    "scipy": scipy.__version__, "numpy": np.__version__},
        "duration_s": DURATION, "sample_rate_hz": 1.0 / config.sample_time, "grid_speeds": len(config.speeds),
        "seconds": seconds,
        "ratios_to_open_loop": {k: seconds[k] / seconds["open_loop"] for k in ("closed_loop", "design", "stability")},
        "controller_share_of_closed_loop": seconds["controller_call"] * DURATION / config.sample_time
        / seconds["closed_loop"],
        "outcome": {k: {"status": t.status, "final_lean_deg": float(np.degrees(t.signal("lean")[-1])),
                        "peak_lean_deg": float(np.degrees(np.max(np.abs(t.signal("lean")))))}
                    for k, t in outcome.items()},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    result["load_average"] = {"before": load_before, "after": list(os.getloadavg())}
    atomic_write_json(args.out, result, indent=2)
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
