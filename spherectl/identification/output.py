"""Outputs of ``spherectl identify`` and ``spherectl validate``: identified.toml (usable as ``--params``),
identification.json / validation.json, plots of measured vs simulated signals and of the residuals."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..figures import axes_for, figure_or_file
from ..fileio import atomic_write_json
from ..model.params import save_params
from .problem import Problem
from .solve import Identification, assemble_result, identify

__all__ = ["write_identification", "plot_fit", "validate"]


def plot_fit(problem: Problem, result: Identification, path: str | Path | None = None, title: str = "", *, ax=None):
    """Measured and simulated signals of every segment (top) and the residuals (bottom): written to
    *path* (returned) when given, else the Figure; drawn on *ax* (``2 x segments`` ``Axes`` in row
    order, or a ``Figure``) when given."""
    n = len(problem.segments)
    fig, axes = axes_for(ax, 2, n, figsize=(4.5 * n, 6), what="plot_fit", squeeze=False, sharex="col")
    for j, (seg, sim, fit) in enumerate(zip(problem.segments, result.simulated, result.fits)):
        top, bottom = axes[0, j], axes[1, j]
        for k, s in enumerate(problem.signals):
            line = top.plot(seg.t, seg.y[k], label=f"{s} measured")[0]
            top.plot(seg.t, sim[k], "--", color=line.get_color(),
                     label=f"{s} model ({fit[s]['fit_percent']:.1f} %)")
            bottom.plot(seg.t, seg.y[k] - sim[k], color=line.get_color(), label=s)
        top.set_title(f"{seg.label}")
        top.set_ylabel("signal [rad or rad/s]")
        top.legend(fontsize=7)
        bottom.set_xlabel("time from segment start [s]")
        bottom.set_ylabel("residual")
        bottom.axhline(0.0, color="0.6", lw=0.8)
    if title:
        fig.suptitle(title)
    return figure_or_file(fig, path)


def write_identification(problem: Problem, result: Identification, out: str | Path, *, kind: str = "identification",
                         extra: dict | None = None) -> dict[str, Path]:
    """Write identified.toml (identification only), ``<kind>.json`` and ``<kind>.png`` into *out*."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    if kind == "identification":
        paths["params"] = save_params(result.params, out / "identified.toml")
    data = result.to_dict()
    data.update({"experiment": problem.model.spec.chart, "signals": list(problem.signals), "dt": problem.dt,
                 "shooting_interval": problem.dt * problem.ns, "substeps": problem.substeps,
                 "parameters_used": result.params.to_dict()})
    data.update(extra or {})
    paths["json"] = atomic_write_json(out / f"{kind}.json", data, indent=1)
    paths["plot"] = plot_fit(problem, result, out / f"{kind}.png", title=kind)
    return paths


def validate(problem: Problem, *, estimate_initial: bool = True) -> Identification:
    """The fit of *problem*'s segments with its parameters fixed (nothing free): from each segment's
    estimated initial state (and sensor offsets, when the problem has them), or, with
    ``estimate_initial=False``, from the measured first sample (rates from the angles' slope)."""
    if problem.free:
        raise ValueError("validate takes a problem with no free parameters")
    if estimate_initial:
        return identify(problem)
    x0s = [seg.x0_guess for seg in problem.segments]
    return assemble_result(problem, np.zeros(0), np.zeros(len(problem.offsets)), x0s, iterations=0, seconds=0.0,
                   status="simulated from the measured initial state", cost=float("nan"))
