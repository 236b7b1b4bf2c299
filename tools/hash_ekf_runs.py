"""SHA-256 of EKF output-feedback runs, to check that a change to the loop leaves every bit of them alone.

    PYTHONPATH=TREE python tools/hash_ekf_runs.py [--stage DIR] [--runs cruise_lean,push,mismatch]

Runs the report's output-feedback LQR design (``controllers/lqr_cruise_imu.toml``, thesis parameters)
with the EKF in the loop on each scenario (seed 0, as the report's ``estimation`` stage does), and one
seeded Monte Carlo push run with the plant driven by the filter's process noise (seed 1000, the stage's
shortened push, :data:`spherectl.report.estimation.PUSH_MONTE_CARLO`), and prints one SHA-256 per run
over: every array of ``loop.log.arrays()``, every trajectory's ``t``, ``x``, ``u`` and the metrics
(their ``repr``, sorted by name) -- and one over all. Run it with ``PYTHONPATH`` naming each tree and
compare the lines. ``--stage DIR`` also runs the whole ``estimation`` stage and writes its data and
criteria as ``DIR/report.json`` (``{"stages": {"estimation": ...}}``), for ``tools/compare_reports.py``.
"""

from __future__ import annotations

import argparse
import hashlib
import time
from pathlib import Path

import numpy as np

import spherectl
from spherectl.control.lqr_config import load_lqr_config
from spherectl.control.output_feedback import consistency_run
from spherectl.control.schedule import design_schedule
from spherectl.control.scheduled_lqr import ScheduledLqr
from spherectl.control.verification import run_scenario_named
from spherectl.estimation.design import output_feedback
from spherectl.fileio import atomic_write_json
from spherectl.model.params import preset
from spherectl.model.sphere import simulation_model
from spherectl.report.estimation import DEFAULT_IMU_DESIGN, PUSH_MONTE_CARLO, estimation_stage
from spherectl.report.settings import ReportSettings


def _feed(h, value) -> None:
    a = np.ascontiguousarray(np.asarray(value, dtype=float))
    h.update(repr(a.shape).encode())
    h.update(a.tobytes())


def hash_run(loop, outcome=None) -> str:
    h = hashlib.sha256()
    for key, value in sorted(loop.log.arrays().items()):
        h.update(key.encode())
        _feed(h, value)
    if outcome is not None:
        for name, traj in sorted(outcome.trajectories.items()):
            h.update(name.encode())
            for part in (traj.t, traj.x, traj.u):
                _feed(h, part)
        h.update(repr(sorted((k, repr(v)) for k, v in outcome.metrics.items())).encode())
        h.update(repr(outcome.passed).encode())
    return h.hexdigest()


class _Quiet:
    scenario_workers = 1

    def total(self, n):
        pass

    def step(self, text=""):
        pass


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="cruise_lean,push,mismatch")
    ap.add_argument("--stage", type=Path, default=None)
    ap.add_argument("--dump", type=Path, default=None, help="also save each run's log arrays as DIR/NAME.npz")
    args = ap.parse_args()
    print(f"spherectl from {spherectl.__file__}")
    params = preset("thesis")
    config = load_lqr_config(DEFAULT_IMU_DESIGN)
    est = config.estimator
    controller = ScheduledLqr(design_schedule(params, config).table(), simulation_model())
    total = hashlib.sha256()
    for name in [n for n in args.runs.split(",") if n]:
        t0 = time.process_time()
        loop = output_feedback(controller, params, est, speeds=tuple(config.speeds), seed=0)
        outcome = run_scenario_named(name, loop, params)
        digest = hash_run(loop, outcome)
        if args.dump is not None:
            args.dump.mkdir(parents=True, exist_ok=True)
            np.savez(args.dump / f"{name}.npz", **loop.log.arrays(),
                     **{f"traj_{k}_{part}": getattr(tr, part) for k, tr in outcome.trajectories.items()
                        for part in ("t", "x", "u")})
        total.update(digest.encode())
        print(f"{name:<12s} {digest}  ({len(loop.log.arrays()['t'])} updates, "
              f"CPU {time.process_time() - t0:.1f} s)", flush=True)
    options = {k: v for k, v in PUSH_MONTE_CARLO.items() if k != "runs"}
    t0 = time.process_time()
    run = consistency_run(controller, params, est, scenario="push", seed=1000, speeds=tuple(config.speeds),
                          plant_process_noise=est.process_noise, **options)
    h = hashlib.sha256()
    for key in ("nees", "nis"):
        _feed(h, run[key])
    total.update(h.hexdigest().encode())
    print(f"{'push MC 1000':<12s} {h.hexdigest()}  (CPU {time.process_time() - t0:.1f} s)")
    print(f"{'all':<12s} {total.hexdigest()}")
    if args.stage is not None:
        t0 = time.process_time()
        out = estimation_stage(params, ReportSettings(), _Quiet())
        path = atomic_write_json(args.stage / "report.json",
                                 {"stages": {"estimation": {"data": out.data, "criteria": out.criteria}}})
        print(f"estimation stage: {sum(bool(c['passed']) for c in out.criteria)} of {len(out.criteria)} criteria "
              f"passed, CPU {time.process_time() - t0:.1f} s; wrote {path}")


if __name__ == "__main__":
    main()
