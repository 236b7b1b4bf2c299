"""RoboBall II stand: what else lifts the held-out fit? (issue 15, round 2; README's issue-15 block)

Usage::

    python analyses/roboball_stand_checks.py

Each variant of ``spherectl/data/roboball/stand_study.toml`` is fitted on release 1 and validated on
releases 2 and 3 (their initial states and one angle offset estimated); then each release is fitted on
its own (the model's ceiling, and whether the inertia depends on amplitude), all three jointly, and the
held-out releases validated with an angle offset each.
"""

from __future__ import annotations

import dataclasses
from importlib.resources import files

import numpy as np

from spherectl.identification.logs import read_log
from spherectl.identification.output import validate
from spherectl.identification.problem import FreeParameter
from spherectl.identification.solve import identify
from spherectl.identification.study import build_problem, load_study

DATA = files("spherectl.data") / "roboball"


def _fits(result):
    return " / ".join(f"{f['tilt']['fit_percent']:.1f}" for f in result.fits) + " %"


def _values(result):
    return ", ".join(f"{n} = {v:.4g} +- {e:.2g}" for n, v, e in zip(result.names, result.values,
                                                                     result.standard_errors))


def main() -> int:
    study = load_study(DATA / "stand_study.toml")
    log = read_log(DATA / "stand.toml")
    variants = {"study as is": [], "+ tilt_stiction": [FreeParameter("tilt_stiction", 0.2, 0.0, 20.0)],
                "+ friction_velocity": [FreeParameter("friction_velocity", 0.05, 0.002, 1.0)],
                "+ pendulum_offset": [FreeParameter("pendulum_offset", 0.095, 0.03, 0.2)]}
    for name, extra in variants.items():
        res = identify(build_problem(dataclasses.replace(study, free=list(study.free) + extra)))
        held = validate(build_problem(dataclasses.replace(study, free=[], base=res.params, logs=[(log, [1, 2])])))
        print(f"{name:<22s} fit {_fits(res)}, held out {_fits(held)}; {_values(res)}")
    base = identify(build_problem(study))
    for k in (1, 2):
        held = validate(build_problem(dataclasses.replace(study, free=[], base=base.params, logs=[(log, [k])])))
        print(f"release {k + 1} held out with its own offset ({held.offsets['tilt']:.4f} rad): {_fits(held)}")
    for k in range(3):
        problem = build_problem(dataclasses.replace(study, logs=[(log, [k])]))
        res = identify(problem)
        amplitude = np.max(np.abs(problem.segments[0].y[0] - res.offsets["tilt"]))
        print(f"release {k + 1} alone: amplitude {amplitude:.3f} rad, fit {_fits(res)}, offset "
              f"{res.offsets['tilt']:.4f} rad; {_values(res)}")
    res = identify(build_problem(dataclasses.replace(study, logs=[(log, [0, 1, 2])])))
    print(f"all three jointly: fit {_fits(res)}; {_values(res)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
