"""Task functions for the batch-study tests (importable by worker processes as tests.study_helpers)."""

from __future__ import annotations

import os
import time

import numpy as np

import spherectl as sc


def slow_onset(params, settings):
    """The onset speed over a few speeds, after sleeping ``settings["sleep"]`` seconds."""
    time.sleep(settings["sleep"])
    sweep = sc.speed_sweep(params, np.asarray(settings["speeds"], dtype=float), "locked")
    return {"onset_speed": sweep.onset_speeds[0] if sweep.onset_speeds else None}


def flaky(params, settings):
    """Raise for a pendulum heavier than ``settings["limit"]``; else return two figures."""
    if params.pendulum_mass > settings["limit"]:
        raise RuntimeError(f"pendulum_mass = {params.pendulum_mass:.3f} is over the limit")
    return {"mass": params.pendulum_mass, "light": bool(params.pendulum_mass < 14.0), "array": np.float64(1.5)}


def die(params, settings):
    """End the worker process abruptly for a pendulum heavier than ``settings["limit"]``."""
    if params.pendulum_mass > settings["limit"]:
        os._exit(13)
    return {"mass": params.pendulum_mass}
