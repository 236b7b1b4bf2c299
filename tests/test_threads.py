"""spherectl.threads: one BLAS thread inside a control step, the caller's count restored after."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np  # noqa: F401  (loads OpenBLAS, whose threads are counted)
from threadpoolctl import threadpool_info, threadpool_limits

import spherectl as sc
import spherectl.control.mpc.base as base
from spherectl.threads import BLAS_THREAD_VARIABLES, one_blas_thread


def _blas_threads():
    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


def test_one_thread_inside_and_the_callers_count_after():
    with threadpool_limits(limits=2, user_api="blas"):  # as on a 2-core machine, whatever this one has
        before = _blas_threads()
        # a BLAS loaded after OPENBLAS_NUM_THREADS=1 was set (the CLI's main() run in this process by
        # another test) cannot go above 1: at least one library must be at 2 for the test to mean anything
        assert before and max(before) == 2
        with one_blas_thread():
            assert all(n == 1 for n in _blas_threads())
        assert _blas_threads() == before
        try:
            with one_blas_thread():
                raise KeyError("x")
        except KeyError:
            pass
        assert _blas_threads() == before  # restored when the block raises too


def test_the_command_line_sets_the_variables_unless_the_user_did():
    code = ("import os, sys; from spherectl.threads import prefer_one_blas_thread; prefer_one_blas_thread(); "
            f"print([os.environ.get(n) for n in {BLAS_THREAD_VARIABLES!r}])")
    env = {k: v for k, v in os.environ.items() if k not in BLAS_THREAD_VARIABLES}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert out.strip() == str(["1"] * len(BLAS_THREAD_VARIABLES))
    env["OPENBLAS_NUM_THREADS"] = "3"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert out.strip() == str(["3"] + [None] * (len(BLAS_THREAD_VARIABLES) - 1))


def test_an_mpc_step_runs_on_one_thread(monkeypatch):
    """The linear MPC's solve runs inside one_blas_thread (spherectl.control.mpc.base)."""
    seen = []
    original = base.LinearMpc._solve

    def watched(self, *args):
        seen.append(_blas_threads())
        return original(self, *args)

    monkeypatch.setattr(base.LinearMpc, "_solve", watched)
    cfg = dataclasses.replace(sc.load_lqr_config("controllers/lqr_cruise.toml"), sample_rate=50.0)
    schedule = sc.design_schedule(sc.preset(), cfg)
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    mpc = sc.LinearMpc(schedule, model, sc.MpcLimits(10.0, 10.0), horizon=5)
    with threadpool_limits(limits=2, user_api="blas"):
        outside = _blas_threads()
        assert max(outside) == 2  # see test_one_thread_inside_and_the_callers_count_after
        mpc(0.0, sc.InitialCondition(speed=2.0).state(model, sc.preset()), sc.Reference(2.0, 0.0))
        assert _blas_threads() == outside
    assert seen and all(n == 1 for n in seen[0])
