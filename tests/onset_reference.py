"""Onset speeds found independently of the speed sweep: the sign change of the growth rate (the
largest real part of the non-neutral eigenvalues of the linearisation about straight rolling),
bracketed on a grid and refined by Brent's method. No mode tracking, labels or onset refinement of
:mod:`spherectl.stability.sweep` is involved."""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

import spherectl as sc

NEUTRAL = 1e-8
"""[1/s] eigenvalues of smaller modulus belong to the family of steady motions (left out)."""


def growth_rate(params, speed: float, tilt: str, **gains) -> float:
    """[1/s] the largest real part of the non-neutral eigenvalues at *speed*."""
    ev = np.linalg.eigvals(sc.linearise(sc.straight_rolling(params, float(speed)), tilt, **gains).A)
    return float(np.max(ev[np.abs(ev) > NEUTRAL].real))


def onset_crossings(params, tilt: str, low: float, high: float, n: int = 60, **gains) -> list[tuple[float, str]]:
    """Every sign change of the growth rate on ``[low, high]`` (*n* grid speeds), refined to 1e-10
    m/s: ``(speed, "loses stability" | "regains stability")``."""
    speeds = np.linspace(low, high, n)
    g = np.array([growth_rate(params, v, tilt, **gains) for v in speeds])
    out = []
    for k in np.nonzero(np.sign(g[:-1]) != np.sign(g[1:]))[0]:
        v = brentq(lambda s: growth_rate(params, s, tilt, **gains), speeds[k], speeds[k + 1], xtol=1e-10)
        out.append((v, "loses stability" if g[k + 1] > 0 else "regains stability"))
    return out


def first_onset(params, tilt: str, high: float, **gains) -> float:
    """The lowest speed below *high* at which straight rolling loses stability."""
    return next(v for v, d in onset_crossings(params, tilt, 0.002, high, **gains) if d == "loses stability")
