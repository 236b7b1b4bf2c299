"""A model's CasADi Functions saved for plain CasADi (``Function.save``), with a JSON index of their names.

:func:`save_casadi` writes, into one folder, every Function of a built model (``dynamics``,
``dynamics_jacobian``, ``energy``, ``power``, ``constraint``, ``geometry``, ``kinematics``,
``parameters`` and, with the CMG pair, ``cmg``) as ``<name>.casadi`` -- CasADi's own serialisation,
read back by ``casadi.Function.load`` in any CasADi 3.6+ process, no spherectl needed -- and
``model.json``, which lists the names, units and meanings of the state ``x``, the inputs ``u``,
the constants ``c`` and the parameters ``p`` (in their vector order), each Function's inputs and
outputs, and a parameter set by name. The Functions themselves carry the names too: ``p`` is a
vector of symbols named after the parameters (``Function.load("dynamics.casadi").sx_in("p")``),
and ``parameters.casadi`` builds ``p`` from one named input per parameter.

``spherectl model --export DIR`` runs it; ``docs/guide/casadi.md`` builds an optimal-control
problem with CasADi's ``Opti`` on the saved files.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca

from .._version import __version__
from ..exceptions import EnvironmentFailure
from ..fileio import write_json
from ..model.params import PARAM_NAMES, PARAM_UNITS, RobotParams
from ..model.sphere import SphereModel

__all__ = ["CASADI_FUNCTIONS", "save_casadi"]

CASADI_FUNCTIONS: tuple[str, ...] = ("dynamics", "dynamics_jacobian", "energy", "power", "constraint", "geometry",
                                     "kinematics", "parameters", "cmg")
"""The Functions :func:`save_casadi` writes (``cmg`` only for a model with the CMG pair)."""


def save_casadi(model: SphereModel, folder: str | Path, params: RobotParams) -> list[Path]:
    """Write *model*'s Functions and ``model.json`` into *folder* (module docstring).

    Parameters
    ----------
    model : SphereModel
    folder : str or Path
        Created if missing; existing files of the same names are replaced.
    params : RobotParams
        The parameter set written into ``model.json`` (``parameter_values``, by name).

    Returns
    -------
    list of Path
        ``model.json`` first, then one ``.casadi`` file per Function.
    """
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    functions = {name: getattr(model, name) for name in CASADI_FUNCTIONS if getattr(model, name, None) is not None}
    files = []
    for name, fn in functions.items():
        path = out / f"{name}.casadi"
        tmp = out / f".{name}.casadi.tmp"
        try:
            # CasADi's writer does not report a short write (a full disk leaves a truncated file):
            # the file is loaded back before it takes the real name
            fn.save(str(tmp))
            ca.Function.load(str(tmp))
            tmp.replace(path)
        except RuntimeError:
            raise EnvironmentFailure(f"could not write {path} completely: the disk is full or the folder is not "
                                     "writable") from None
        finally:
            tmp.unlink(missing_ok=True)
        files.append(path)
    spec = model.spec
    variables = lambda vs: [{"name": v.name, "unit": v.unit, "description": v.description} for v in vs]  # noqa: E731
    index = {
        "format": "spherectl.casadi_model", "format_version": 1,
        "spherectl_version": __version__, "casadi_version": ca.__version__,
        "spec": {"chart": spec.chart, "drive": spec.drive, "tilt": spec.tilt, "errata": list(spec.errata),
                 "cmg": spec.cmg, "incline": spec.incline},
        "state": variables(model.state), "inputs": variables(model.inputs), "constants": variables(model.constants),
        "parameters": [{"name": n, "unit": PARAM_UNITS[n]} for n in PARAM_NAMES],
        "parameter_values": dict(zip(PARAM_NAMES, params.to_vector().tolist())),
        "functions": {name: {"file": f"{name}.casadi", "inputs": fn.name_in(), "outputs": fn.name_out()}
                      for name, fn in functions.items()},
    }
    return [write_json(out / "model.json", index)] + files
