"""RoboBall II end to end (issue 15 item 6): URDF prediction, stand identification and held-out
validation, the ground log.

Usage::

    python analyses/roboball.py --out results/roboball [--skip-ground]

Steps (every number lands in ``roboball.json``, every plot beside it):

1. **Prediction from the URDF alone** (``roboball`` preset, no fitting): each stand release simulated
   from its estimated initial state and a constant angle offset: fit %.
2. **Stand identification** on the first release (``spherectl/data/roboball/stand_study.toml``: steer
   viscous and Coulomb friction, the bob's roll inertia, the angle offset, the initial state), then
   **validation** on the two other releases (held-out fit %, the issue's goal: 90 %), and the
   correlations (what the data cannot separate).
3. **Ground log** (unless ``--skip-ground``) with the URDF robot and with the stand-identified one:
   fit % of ball roll (lean) and steer (tilt) over the first 3 s after release (goal 70 %).
4. The fitted friction beside the source repository's measured values (dynamic 1 N m, static 0.8 N m,
   viscous 0.22 N m s/rad).

Run ``spherectl report --preset roboball --out DIR`` for the toolkit's own analyses of the robot.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from importlib.resources import files
from pathlib import Path

import spherectl as sc
from spherectl.identification.logs import read_log
from spherectl.identification.output import validate, write_identification
from spherectl.identification.solve import identify
from spherectl.identification.study import Study, build_problem, load_study

DATA = files("spherectl.data") / "roboball"
SOURCE_FRICTION = {"dynamic_N_m": 1.0, "static_N_m": 0.8, "viscous_N_m_s_per_rad": 0.22}


def _validation(params, mapping, out, label, offsets=()):
    log = read_log(mapping)
    study = Study(path=Path("."), experiment=log.mapping.experiment, base=params, drive="locked", tilt="passive",
                  dt=0.02, shooting_interval=0.2, substeps=4, offsets=tuple(offsets),
                  fixed_initial=("x", "y", "heading", "spin") if log.mapping.experiment == "ground" else (),
                  signals=None, free=[], sigma={}, logs=[(log, list(range(len(log.segments))))])
    problem = build_problem(study)
    result = validate(problem)
    write_identification(problem, result, out / label, kind="validation")
    return result.fits


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--skip-ground", action="store_true", help="leave the ground log out (the slow part)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    urdf = sc.preset("roboball")
    summary = {"source_friction": SOURCE_FRICTION}
    summary["urdf_stand"] = _validation(urdf, DATA / "stand.toml", args.out, "urdf_stand", offsets=("tilt",))
    study = load_study(DATA / "stand_study.toml")
    problem = build_problem(study)
    fitted = identify(problem)
    write_identification(problem, fitted, args.out / "stand_identification")
    summary["stand_identification"] = fitted.to_dict()
    log = read_log(DATA / "stand.toml")
    held = dataclasses.replace(study, free=[], base=fitted.params, logs=[(log, [1, 2])])
    hp = build_problem(held)
    heldout = validate(hp)
    write_identification(hp, heldout, args.out / "stand_heldout", kind="validation")
    summary["stand_heldout"] = heldout.fits
    if not args.skip_ground:
        summary["urdf_ground"] = _validation(urdf, DATA / "ground.toml", args.out, "urdf_ground")
        summary["fitted_ground"] = _validation(fitted.params, DATA / "ground.toml", args.out, "fitted_ground")
    (args.out / "roboball.json").write_text(json.dumps(summary, indent=1, default=float))
    for key in ("urdf_stand", "stand_heldout", "urdf_ground", "fitted_ground"):
        for fit in summary.get(key, []):
            signals = [s for s in fit if isinstance(fit[s], dict)]
            print(f"{key:<14s} {fit['segment']:<12s} "
                  + ", ".join(f"{s} {fit[s]['fit_percent']:.1f} %" for s in signals))
    print("stand fit: " + ", ".join(f"{n} = {v:.4g} +- {e:.2g}" for n, v, e in
                                     zip(fitted.names, fitted.values, fitted.standard_errors)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
