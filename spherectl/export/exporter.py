"""``spherectl export c``: design a controller from its design file and write it as a C99 library.

:func:`export_c` reads an LQR design file (``[design]`` and ``[weights]``, e.g.
``controllers/lqr_cruise.toml``) or a linear-MPC design file (``[design]`` with ``kind = "linear"``,
``route = "condensed"``, and ``[limits]``, e.g. ``controllers/mpc_cruise.toml``), designs the
controller exactly as ``spherectl design`` does (the same functions: the LQR schedule; the MPC with
its schedule at the MPC's sample rate) and writes into the output folder::

    include/<prefix>.h          the API, with units and sign conventions at the interface
    src/*.c, src/*.h            the controller, its tables as const arrays (and the QP for an MPC)
    Makefile, CMakeLists.txt    two ways to build lib<prefix>.a (PRECISION=single / -D..._SINGLE_PRECISION=ON)
    design.json                 the design as `spherectl design` writes it (gain tables, operating points; for
                                an MPC its QP written out, without the check steps that only the design run makes)
    export.json                 what was exported: kind, prefix, sample time, modules, files, versions
    README.md                   how to build, call and check it

With an ``[estimator]`` table (issue 16) the design's extended Kalman filter is in the same library:
``include/<prefix>_ekf.h`` and its sources (:mod:`spherectl.export.ekf_c`), and ``export.json``
names it under ``estimator``.

Every file is written atomically. An export is built of :class:`~spherectl.export.ccode.CModule`
parts that the build files list; a later estimator (issue 16) is one more module -- its named CasADi
Functions through :func:`~spherectl.export.ccode.casadi_module` -- and one more call in the header's
firmware loop.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from .._version import __version__
from ..control import ScheduledLqr, design_schedule, load_lqr_config
from ..control.mpc import design_mpc, load_mpc_config, qp_description
from ..exceptions import ParameterError
from ..fileio import atomic_write_json, atomic_write_text, read_toml
from ..model.params import RobotParams
from ..model.sphere import simulation_model
from ..simulation.controller import Controller
from .ccode import CModule, c_identifier, render_template
from .ekf_c import estimator_modules
from .lqr_c import lqr_module
from .mpc_c import mpc_module

__all__ = ["EXPORT_KINDS", "ExportResult", "design_kind", "export_c", "write_library"]

EXPORT_KINDS: tuple[str, ...] = ("lqr", "mpc")
"""What can be exported: the gain-scheduled LQR and the linear MPC (condensed route)."""


@dataclass
class ExportResult:
    """What :func:`export_c` designed and wrote.

    Attributes
    ----------
    kind : str
        One of :data:`EXPORT_KINDS`.
    prefix : str
        The C prefix of every symbol (``<prefix>_step``).
    folder : Path
    controller : Controller
        The Python controller the C computes (for the software-in-the-loop comparison).
    schedule : GainSchedule
        The LQR schedule (for the MPC: at its sample rate).
    manifest : dict
        The content of ``export.json``.
    files : list of Path
    """

    kind: str
    prefix: str
    folder: Path
    controller: Controller
    schedule: object
    manifest: dict
    files: list = field(default_factory=list)
    estimator: object = None
    estimator_model: object = None

    @property
    def header(self) -> Path:
        """The public header."""
        return self.folder / "include" / f"{self.prefix}.h"


def design_kind(path: str | Path) -> str:
    """``"lqr"`` or ``"mpc"``: which kind of design file *path* is (by its tables)."""
    path = Path(path)
    data = read_toml(path, "design file", ParameterError)
    if "weights" in data:
        return "lqr"
    if "limits" in data:
        kind = data.get("design", {}).get("kind")
        if kind != "linear":
            raise ParameterError(f"design file {path.name}: kind = {kind!r} cannot be exported to C: only a linear MPC "
                                 "(kind = \"linear\", route = \"condensed\") or an LQR design")
        return "mpc"
    raise ParameterError(f"design file {path.name} is neither an LQR design ([design] and [weights]) nor an MPC design "
                         "([design] and [limits])")


def write_library(folder: str | Path, modules: list[CModule], *, prefix: str, manifest: dict) -> list[Path]:
    """Write *modules* and the build files into *folder* (atomically, file by file)."""
    folder = Path(folder)
    files = []
    for mod in modules:
        for name, text in mod.headers.items():
            files.append(atomic_write_text(folder / "include" / name, text))
        for name, text in mod.sources.items():
            files.append(atomic_write_text(folder / "src" / name, text))
    sources = [f"src/{name}" for mod in modules for name in mod.c_files]
    values = {"PREFIX": prefix, "UPREFIX": prefix.upper(), "VERSION": __version__, "SOURCES": " ".join(sources),
              "CMAKE_SOURCES": " ".join(sources), "DESIGN": manifest["design"], "KIND": manifest["kind"],
              "SAMPLE_TIME": manifest["sample_time"]}
    files.append(atomic_write_text(folder / "Makefile", render_template("Makefile", values)))
    files.append(atomic_write_text(folder / "CMakeLists.txt", render_template("CMakeLists.txt", values)))
    files.append(atomic_write_text(folder / "README.md", render_template(f"README_{manifest['kind']}.md", values)))
    manifest = {**manifest, "modules": [m.name for m in modules], "sources": sources,
                "headers": [f"include/{n}" for m in modules for n in m.headers]}
    files.append(atomic_write_json(folder / "export.json", manifest, indent=1))
    return files


def export_c(design_file: str | Path, params: RobotParams, out: str | Path, *, prefix: str | None = None) -> ExportResult:
    """Design the controller of *design_file* for *params* and write it as C into folder *out*.

    Parameters
    ----------
    design_file : str or Path
        An LQR or linear-MPC design file (module docstring).
    params : RobotParams
        The robot it is designed for.
    out : str or Path
        Output folder (created).
    prefix : str, optional
        C prefix of the symbols; default the design's name.

    Raises
    ------
    ParameterError
        For a design file that cannot be exported (a nonlinear MPC, a route other than
        ``condensed``) or a prefix that is not a C identifier.

    Examples
    --------
    >>> import spherectl as sc
    >>> from spherectl.export import export_c
    >>> result = export_c("controllers/lqr_cruise.toml", sc.preset(), "out/lqr_c")  # doctest: +SKIP
    >>> result.header.name  # doctest: +SKIP
    'lqr_cruise.h'
    """
    path, out = Path(design_file), Path(out)
    kind = design_kind(path)
    if kind == "lqr":
        config = load_lqr_config(path)
        prefix = c_identifier(prefix or config.name.lower().replace("-", "_"))
        schedule = design_schedule(params, config)
        controller: Controller = ScheduledLqr(schedule.table(), simulation_model())
        modules = [lqr_module(schedule.table(), prefix=prefix, design=config.name, source=path.name,
                              description=config.description)]
        design_json = schedule.save(out / "design.json")
        extra = {"anti_windup": config.anti_windup}
    else:
        config = load_mpc_config(path)
        if config.route != "condensed":
            raise ParameterError(f"design file {path.name}: route = {config.route!r} cannot be exported to C: the C MPC "
                                 "is the condensed QP (route = \"condensed\")")
        prefix = c_identifier(prefix or config.name.lower().replace("-", "_"))
        schedule, controller = design_mpc(params, config)
        modules = [mpc_module(controller, prefix=prefix, design=config.name, source=path.name,
                              description=config.description)]
        design = {"format": "spherectl.mpc_design", "format_version": 2, "config": config.to_dict(),
                  "controller": type(controller).__name__, "sample_time": controller.sample_time,
                  "params": params.to_dict(), "lqr_schedule": schedule.to_dict(),
                  "qp": {**qp_description(controller), "check_steps": None}}  # check steps: spherectl design mpc
        design_json = atomic_write_json(out / "design.json", design, indent=1)
        extra = {"horizon": controller.horizon, "constraint_tail": controller.constraint_tail,
                 "max_iter": controller.max_iter}
    flt = em = None
    estimator = getattr(config, "estimator", None)
    if estimator is not None:  # the [estimator] table: the EKF in the same library (ekf_c.py)
        ekf_mods, flt, em = estimator_modules(estimator, params, float(controller.sample_time), prefix=prefix,
                                              design=config.name, source=path.name,
                                              output_feedback=kind,
                                              speeds=tuple(config.speeds) if kind == "lqr" else tuple(schedule.speeds))
        modules += ekf_mods
        extra["estimator"] = {"kind": estimator.kind, "header": f"include/{prefix}_ekf.h", "n_states": em.nz,
                              "states": list(em.state_names), "measurements": list(em.measurement_names),
                              "config": estimator.to_dict()}
    manifest = {"format": "spherectl.c_export", "format_version": 1, "kind": kind, "prefix": prefix,
                "design": config.name, "design_file": str(path), "sample_time": float(controller.sample_time),
                "spherectl_version": __version__, "precisions": ["double", "single"],
                "header": f"include/{prefix}.h", "library": f"build/lib{prefix}.a", **extra}
    files = [design_json] + write_library(out, modules, prefix=prefix, manifest=manifest)
    manifest = json.loads((out / "export.json").read_text())
    return ExportResult(kind, prefix, out, controller, schedule, manifest, files, flt, em)
