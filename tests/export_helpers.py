"""Shared by the export tests: is there a toolchain, the scenario runs, the metric comparison."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from spherectl.control import verification
from spherectl.control.mpc import design as mpc_design
from spherectl.fileio import flatten

HAVE_TOOLCHAIN = bool(shutil.which("make") and (shutil.which("cc") or shutil.which("gcc")))
needs_toolchain = pytest.mark.skipif(not HAVE_TOOLCHAIN, reason="no C compiler or make on this machine")


def run_named(name: str, controller, params, limits=None):
    """``(passed, metrics, trajectory)`` of a verification or a limit scenario."""
    if name in mpc_design.LIMIT_SCENARIOS:
        metrics, traj = mpc_design._run_one(controller, params, name, limits)
        return bool(metrics["hard_limits_honoured"] and metrics["status"] == "completed"), metrics, traj
    outcome = verification.run_scenario_named(name, controller, params)
    return outcome.passed, outcome.metrics, next(iter(outcome.trajectories.values()))


def metric_differences(a: dict, b: dict, *, rel: float = 1e-6, absolute: float = 1e-9) -> list[str]:
    """Every numeric figure of *a* that differs from *b* beyond the tolerances (and every other that
    is not equal), as ``"key: a vs b"``; the solve-time statistics (wall times) are left out."""
    fa = {k: v for k, v in flatten(a) if not k.startswith("solve_time.")}
    fb = {k: v for k, v in flatten(b) if not k.startswith("solve_time.")}
    out = [f"{k}: missing" for k in set(fa) ^ set(fb)]
    for k in sorted(set(fa) & set(fb)):
        x, y = fa[k], fb[k]
        if isinstance(x, (float, int, np.floating)) and not isinstance(x, bool) and isinstance(y, (float, int, np.floating)):
            x, y = float(x), float(y)
            if not (x == y or (math.isnan(x) and math.isnan(y)) or math.isclose(x, y, rel_tol=rel, abs_tol=absolute)):
                out.append(f"{k}: {x!r} vs {y!r}")
        elif x != y:
            out.append(f"{k}: {x!r} vs {y!r}")
    return out
