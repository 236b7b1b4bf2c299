"""RoboBall II stand, round 3: would a joint law spherectl's model lacks lift the held-out fit? (issue 15;
README's issue-15 block)

Usage::

    python analyses/roboball_stand_extensions.py [none|spring|load|releases ...]

``releases`` (spherectl's own identification, seconds): ``stand_study.toml`` fitted on each release
in turn and validated on the other two, and with each swing started 0.05, 0.1 and 0.2 s after the
detected release (the hand's last touch left out); ``releases-stiction`` and ``releases-regularisation``
the same (no delay) with the stiction and its Stribeck velocity, or the Coulomb regularisation
velocity, free too.

An offline check, *not* spherectl's model: the stand's steer swing as one rigid pendulum about the
tilt axis (the stand chart with the drive locked reduces to this; ``variant none`` reproduces
spherectl's fit, 88.3 % and held out 76.5 / 84.2 %),

    (Ixx_p + Mp d^2) beta'' = -Mp g d sin(beta) - f beta' - Fc tanh(beta' / 0.05) - extra,

with ``extra`` = ``k beta`` (``spring``: a torsional stiffness of the cables across the joint,
k >= 0 [N m/rad]) or ``mu r N tanh(beta' / 0.05)`` (``load``: Coulomb friction proportional to the
bearing load ``N = Mp (g cos(beta) + d beta'^2)``, the weight plus the centripetal pull, ``mu r`` >= 0
[m]). RK4 with 4 steps per 0.02 s sample, as spherectl's identification; Ixx_p, f, Fc, the extra
coefficient, one angle offset and the initial state fitted by scipy ``least_squares`` on release 1
(and on release 3), then the other two releases validated with the parameters fixed (their initial
states and one offset estimated). Prints fit % own / held out. Slow (pure Python, minutes).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from importlib.resources import files

import numpy as np
from scipy.optimize import least_squares

from spherectl.identification.logs import Segment, read_log, resample
from spherectl.identification.output import validate
from spherectl.identification.problem import FreeParameter
from spherectl.identification.solve import identify
from spherectl.identification.study import build_problem, load_study

MASS, G, D, V_EPS = 22.03, 9.81, 0.095, 0.05  # the URDF's bob, gravity, the stand study's regularisation


def simulate(theta, x0, n, variant, dt=0.02, sub=4) -> np.ndarray:
    """The tilt angle at *n* samples from ``x0 = (beta, beta')`` with ``theta = (Ixx_p, f, Fc, extra)``."""
    inertia, f, fc, extra = theta
    inv, mgd = 1.0 / (inertia + MASS * D * D), MASS * G * D

    def acc(b, w):
        torque = -mgd * math.sin(b) - f * w
        level = fc + (extra * MASS * (G * math.cos(b) + D * w * w) if variant == "load" else 0.0)
        torque -= level * math.tanh(w / V_EPS)
        if variant == "spring":
            torque -= extra * b
        return torque * inv

    h, (b, w), out = dt / sub, (float(x0[0]), float(x0[1])), np.empty(n)
    for k in range(n):
        out[k] = b
        for _ in range(sub):
            a1 = acc(b, w)
            b2, w2 = b + h / 2 * w, w + h / 2 * a1
            a2 = acc(b2, w2)
            b3, w3 = b + h / 2 * w2, w + h / 2 * a2
            a3 = acc(b3, w3)
            b4, w4 = b + h * w3, w + h * a3
            a4 = acc(b4, w4)
            b, w = b + h / 6 * (w + 2 * w2 + 2 * w3 + w4), w + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    return out


def fit_percent(y, s) -> float:
    return 100.0 * (1.0 - np.linalg.norm(y - s) / np.linalg.norm(y - y.mean()))


EXTRA_FREE = {"releases": [], "releases-stiction": [FreeParameter("tilt_stiction", 0.1, 0.0, 5.0),
                                                      FreeParameter("stribeck_velocity", 0.1, 0.01, 2.0)],
              "releases-regularisation": [FreeParameter("friction_velocity", 0.05, 0.001, 2.0)]}


def releases(mode: str = "releases") -> None:
    """Fit on each release, validate on the others; and with delayed starts (module docstring)."""
    study = load_study(files("spherectl.data") / "roboball" / "stand_study.toml")
    study = dataclasses.replace(study, free=study.free + EXTRA_FREE[mode])
    for delay in ((0.0, 0.05, 0.1, 0.2) if mode == "releases" else (0.0,)):
        log = read_log(files("spherectl.data") / "roboball" / "stand.toml")
        log.segments = [Segment(s.start + delay, s.end) for s in log.segments]
        parts = []
        for fit_on in range(3):
            s = dataclasses.replace(study, logs=[(log, [fit_on])])
            res = identify(build_problem(s), compiled=True)
            others = [k for k in range(3) if k != fit_on]
            val = validate(build_problem(dataclasses.replace(s, free=[], base=res.params, logs=[(log, others)])))
            values = ", ".join(f"{n} {v:.3g}" for n, v in zip(res.names, res.values) if n in
                               ("tilt_stiction", "stribeck_velocity", "friction_velocity"))
            parts.append(f"fitted on release {fit_on + 1}: own {res.fits[0]['tilt']['fit_percent']:.1f} %, held out "
                         + " / ".join(f"{f['tilt']['fit_percent']:.1f}" for f in val.fits) + " %"
                         + (f" ({values})" if values else ""))
        print(f"{mode}, start + {delay:g} s: " + "; ".join(parts), flush=True)


def main(variants) -> None:
    log = read_log(files("spherectl.data") / "roboball" / "stand.toml")
    segs = []
    for s in log.segments:
        t, v = log.window(s)
        grid, r = resample(t, {"y": v["tilt"]}, 0.02)
        segs.append(r["y"])

    def residual(z, theta, idx, variant):
        k = 0 if theta is not None else 4
        theta = z[:4] if theta is None else theta
        return np.concatenate([segs[i] - simulate(theta, z[k + 1 + 2 * j:k + 3 + 2 * j], len(segs[i]), variant)
                               - z[k] for j, i in enumerate(idx)])

    for variant in variants:
        if variant in EXTRA_FREE:
            releases(variant)
            continue
        extra0, extra_hi = {"none": (0.0, 1e-9), "spring": (1.0, 100.0), "load": (1e-3, 1.0)}[variant]
        for fit_on in (0, 2):
            y0 = segs[fit_on]
            z0 = [0.5, 0.4, 0.4, extra0, -0.03, y0[0], 0.0]
            lower = [0.05, 0.0, 0.0, -1e-9 if variant == "none" else 0.0, -1.0, -3.0, -20.0]
            upper = [3.0, 20.0, 20.0, extra_hi, 1.0, 3.0, 20.0]
            sol = least_squares(residual, z0, bounds=(lower, upper), args=(None, [fit_on], variant), x_scale="jac")
            theta = sol.x[:4]
            own = fit_percent(y0, y0 - residual(sol.x, None, [fit_on], variant))
            others = [i for i in range(3) if i != fit_on]
            zv = [sol.x[4]] + [v for i in others for v in (segs[i][0], 0.0)]
            val = least_squares(residual, zv, args=(theta, others, variant), x_scale="jac")
            r = residual(val.x, theta, others, variant)
            n0 = len(segs[others[0]])
            held = [fit_percent(segs[others[0]], segs[others[0]] - r[:n0]),
                    fit_percent(segs[others[1]], segs[others[1]] - r[n0:])]
            print(f"{variant:<7s} fitted on release {fit_on + 1}: Ixx_p {theta[0]:.4f}, f {theta[1]:.4f}, "
                  f"Fc {theta[2]:.4f}, extra {theta[3]:.4g}; own {own:.1f} %, held out {held[0]:.1f} / {held[1]:.1f} %",
                  flush=True)


if __name__ == "__main__":
    main(sys.argv[1:] or ["none", "spring", "load"])
