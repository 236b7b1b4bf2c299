"""Notebook helpers: ``spherectl.show(obj)`` draws a result as a matplotlib ``Figure`` (on new axes
or the given ``ax``), ``spherectl.show_replay(trajectory)`` the interactive 3D replay.

A notebook shows a returned ``Figure`` itself; every result object also has a one-line ``repr``
and a small ``_repr_html_`` table (:mod:`spherectl.display`).
"""

from __future__ import annotations

import html
from pathlib import Path

from ..control.verification import ScenarioOutcome, plot_outcome
from ..exceptions import ParameterError
from ..figures import Guide, PlotSpec, Series
from ..simulation.replay import plotly_js, replay_figure, replay_html, write_replay
from ..simulation.trajectory import Trajectory
from ..stability.sweep import SpeedSweep
from .plots import sweep_spec
from .records import ReportDisplay

__all__ = ["show", "show_replay", "Replay"]


def show(obj, ax=None, **options):
    """A matplotlib ``Figure`` of *obj*.

    Parameters
    ----------
    obj : Trajectory, SpeedSweep, ScenarioOutcome, PlotSpec or Report
        A trajectory: its time histories; a sweep: the real parts of its eigenvalues over speed
        (:func:`~spherectl.report.plots.sweep_spec`); a verification outcome: its time histories;
        a :class:`~spherectl.figures.PlotSpec`: itself; a report: the LQR's frozen-speed scan
        (open loop against closed loop) from its ``lqr`` stage.
    ax : matplotlib Axes, sequence of Axes or Figure, optional
        Draw there instead of on a new figure (a trajectory: six Axes, 3 x 2; an outcome: four;
        a sweep or a report: one; a PlotSpec: one per panel).
    """
    if isinstance(obj, PlotSpec):
        return obj.to_matplotlib(ax)
    if isinstance(obj, SpeedSweep):
        return sweep_spec(obj, obj.tilt_mode).to_matplotlib(ax)
    if isinstance(obj, Trajectory):
        return obj.plot_time_histories(ax=ax)
    if isinstance(obj, ScenarioOutcome):
        return plot_outcome(obj, ax=ax)
    if isinstance(obj, ReportDisplay):
        return _scan_spec(obj).to_matplotlib(ax)
    raise ParameterError(f"show({type(obj).__name__}) is not supported: give a Trajectory, SpeedSweep, "
                         "ScenarioOutcome, PlotSpec or Report")


def _scan_spec(report) -> PlotSpec:
    rec = next((r for r in report.records if r.name == "lqr" and r.status == "completed"), None)
    if rec is None:
        raise ParameterError("show(report): the report has no completed lqr stage to plot")
    scan = rec.output.data["stability_scan"]
    v = scan["speeds"]
    return PlotSpec("frozen-speed closed loop (LQR) against the open loop", "forward speed [m/s]",
                    ["largest real part [1/s]"],
                    [Series(v, scan["max_real_open_loop"], "open loop", color="tab:red"),
                     Series(v, scan["max_real_continuous"], "closed loop (LQR)", color="tab:blue")],
                    [Guide(0.0, "stability boundary", dash="dash")])


class Replay:
    """An interactive 3D replay (:func:`~spherectl.simulation.replay.replay_figure`): shown in a
    notebook in place (an ``iframe`` holding plotly.js, so it works offline), saved with :meth:`save`."""

    def __init__(self, trajectory: Trajectory, **options):
        self.trajectory = trajectory
        self.options = options
        self.figure = replay_figure(trajectory, **options)

    def __repr__(self) -> str:
        meta = self.figure["meta"]["spherectl_replay"]
        return f"Replay(frames={meta['frames']}, fps={meta['fps']:.4g}, duration_s={meta['duration_s']:.4g})"

    def _repr_html_(self) -> str:
        page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><script>{plotly_js()}</script></head>"
                f"<body style='margin:0'>{replay_html(self.figure, 'replay')}</body></html>")
        return f'<iframe srcdoc="{html.escape(page)}" style="width:100%;height:640px;border:0"></iframe>'

    def save(self, path) -> Path:
        """Write a self-contained ``replay.html`` (:func:`~spherectl.simulation.replay.write_replay`)."""
        return write_replay(self.trajectory, path, **self.options)


def show_replay(trajectory: Trajectory, **options) -> Replay:
    """The interactive 3D replay of *trajectory* (options of
    :func:`~spherectl.simulation.replay.replay_figure`: ``title``, ``max_frames``, ``fps``)."""
    return Replay(trajectory, **options)
