"""Benchmark: batch-study throughput per backend and worker count, and the Dask backend's overhead.

Run:  python benchmarks/bench_study.py [--out benchmarks/results/study.json] [--light 400] [--heavy 60]

Two studies, each a Latin hypercube over the pendulum mass, offset and spin damping:

* ``light``: task ``onset_speed`` on 11 speeds (a few milliseconds a sample: the engine's own
  overhead shows);
* ``heavy``: task ``speed_hold``, a 2 s closed-loop simulation with SpeedHoldPD (tens of
  milliseconds a sample: the work dominates).

For each backend (in-process; process pool with 1 and 2 workers; Dask ``LocalCluster`` on
loopback with 1 and 2 workers) it measures

* ``end_to_end``: :func:`spherectl.run_study` into a fresh folder (start the workers, run every
  sample, stream the records with fsync, summary; no plots): samples per second of wall time;
* ``steady``: on a started backend, after every worker has run a few samples (imports and
  compiled code loaded), the rate of the remaining samples through ``map_unordered``; and
  ``startup_s``, the time to start the backend and warm its workers.

The Dask overhead is the ratio of process-pool to Dask throughput with 2 workers (end to end
and steady). The machine's load average is recorded: other work on a shared machine slows
every number.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import spherectl as sc
from spherectl.studies.run import evaluate_sample, jobs_for

CONFIGS = (("inprocess", 1), ("processes", 1), ("processes", 2), ("dask", 1), ("dask", 2))


def study(kind: str, n: int) -> sc.Study:
    """The benchmark study *kind* ("light" or "heavy") with *n* samples."""
    task = ({"kind": "onset_speed", "speeds": {"start": 0.0, "stop": 1.0, "num": 11}} if kind == "light"
            else {"kind": "speed_hold", "duration": 2.0, "window": 0.5})
    return sc.study_from_dict({
        "name": f"bench_{kind}",
        "space": {"method": "latin_hypercube", "samples": n, "seed": 3, "parameters": {
            "pendulum_mass": {"relative": 0.2}, "pendulum_offset": {"relative": 0.2},
            "spin_damping": {"relative": 0.2}}},
        "task": task}, source=f"bench:{kind}")


def measure(st: sc.Study, backend: str, workers: int) -> dict:
    """End-to-end and steady-state throughput of *st* on one backend configuration."""
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        run = sc.run_study(st, tmp, backend=backend, workers=workers, progress=False, plots=False)
        wall = time.perf_counter() - t
    statuses = run.summary["counts"]
    jobs = jobs_for(st)
    warm = 3 * workers
    engine = sc.make_backend(backend, workers=workers)
    t0 = time.perf_counter()
    with engine:
        list(engine.map_unordered(evaluate_sample, jobs[:warm]))
        t1 = time.perf_counter()
        list(engine.map_unordered(evaluate_sample, jobs[warm:]))
        t2 = time.perf_counter()
    return {"backend": backend, "workers": workers, "samples": st.n_samples, "counts": statuses,
            "end_to_end_s": wall, "end_to_end_samples_per_s": st.n_samples / wall,
            "startup_s": t1 - t0, "steady_samples_per_s": (len(jobs) - warm) / (t2 - t1),
            "seconds_per_sample_in_worker": sum(r["elapsed_s"] for r in run.records) / len(run.records)}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/study.json"))
    parser.add_argument("--light", type=int, default=400, help="samples of the light study")
    parser.add_argument("--heavy", type=int, default=60, help="samples of the heavy study")
    args = parser.parse_args(argv)
    results = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                           "usable_cpus": sc.studies.backends.default_workers(),
                           "load_average_before": os.getloadavg()}, "studies": {}}
    for kind, n in (("light", args.light), ("heavy", args.heavy)):
        st = study(kind, n)
        rows = []
        for backend, workers in CONFIGS:
            row = measure(st, backend, workers)
            rows.append(row)
            print(f"{kind:5s} {backend:9s} x{workers}: end to end {row['end_to_end_samples_per_s']:7.1f} samples/s "
                  f"({row['end_to_end_s']:.2f} s), steady {row['steady_samples_per_s']:7.1f} samples/s, "
                  f"startup {row['startup_s']:.2f} s, {1e3 * row['seconds_per_sample_in_worker']:.1f} ms/sample "
                  "in the worker", flush=True)
        pool = next(r for r in rows if r["backend"] == "processes" and r["workers"] == 2)
        dask = next(r for r in rows if r["backend"] == "dask" and r["workers"] == 2)
        one = next(r for r in rows if r["backend"] == "processes" and r["workers"] == 1)
        results["studies"][kind] = {
            "rows": rows,
            "dask_overhead_end_to_end": pool["end_to_end_samples_per_s"] / dask["end_to_end_samples_per_s"],
            "dask_overhead_steady": pool["steady_samples_per_s"] / dask["steady_samples_per_s"],
            "dask_extra_startup_s": dask["startup_s"] - pool["startup_s"],
            "pool_speedup_2_vs_1_steady": pool["steady_samples_per_s"] / one["steady_samples_per_s"],
        }
        s = results["studies"][kind]
        print(f"{kind}: process pool 2 vs 1 workers (steady) x{s['pool_speedup_2_vs_1_steady']:.2f}; Dask overhead "
              f"(pool / Dask throughput, 2 workers): end to end x{s['dask_overhead_end_to_end']:.2f}, steady "
              f"x{s['dask_overhead_steady']:.2f}, extra startup {s['dask_extra_startup_s']:.2f} s", flush=True)
    results["machine"]["load_average_after"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(args.out.name + ".tmp")
    tmp.write_text(json.dumps(results, indent=1) + "\n")
    tmp.replace(args.out)
    print(f"wrote {args.out}")
    return results


if __name__ == "__main__":
    main()
