"""Notebook-ready plots: every plot function of the package draws on a matplotlib Axes (or Figure)
it is given and returns that Figure (a function that ignores ``ax`` and makes its own figure fails
here: the returned figure is not the given one, and the given axes stay empty)."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.lqr_design import plot_eigenvalues
from spherectl.control.mpc.design import load_mpc_config
from spherectl.control.mpc.plots import plot_limit_comparison, plot_solve_times
from spherectl.control.verification import plot_outcome, run_scenario_named
from spherectl.data import builtin_path
from spherectl.figures import PlotSpec, Series, axes_for, new_figure
from spherectl.identification.output import plot_fit
from spherectl.mobility.climbanim import plot_climb_snapshots
from spherectl.mobility.limits import mobility_limits, plot_limit_geometry, plot_mobility_limits
from spherectl.mobility.stepclimb import StepClimbSetup, simulate_step_climb
from spherectl.report.estimation import plot_estimation_error
from spherectl.report.plots import plot_mode_shape, plot_stability_scan
from spherectl.simulation import thesis_checks
from spherectl.simulation.controller import Controller
from spherectl.simulation.replay import plotly_script
from spherectl.stability.onset_map import parameter_sweep
from .browser_helpers import Browser, chromium, open_page
from spherectl.studies.plots import (plot_failure_region, plot_study, plot_study_histograms, plot_study_scatter,
                                     study_specs)


class _NoTorque(Controller):
    sample_time = 0.02

    def __call__(self, t, x, reference):
        return np.zeros(2)


def _drawn(ax) -> int:
    """How many data artists an Axes holds."""
    return len(ax.lines) + len(ax.collections) + len(ax.patches) + len(ax.images)


def _check(fig, axes, result):
    assert result is fig, "the plot made its own figure instead of drawing on the given axes"
    flat = list(np.asarray(axes, dtype=object).ravel())
    empty = [i for i, a in enumerate(flat) if _drawn(a) == 0 and a.axison]
    assert not empty, f"given axes {empty} left empty"


@pytest.fixture(scope="module")
def sweep():
    return sc.speed_sweep(sc.preset(), np.linspace(0.0, 1.0, 11), "locked")


@pytest.fixture(scope="module")
def trajectory():
    return run_scenario_named("cruise_lean", _NoTorque(), sc.preset(), duration=0.3).trajectories["cruise"]


@pytest.fixture(scope="module")
def study_records():
    study = sc.study_from_dict({"space": {"method": "grid", "parameters": {"pendulum_mass": {"values": [12.0, 15.0]},
                                                                            "pendulum_offset": {"values": [0.08, 0.1]}}},
                                "task": {"kind": "onset_speed", "speeds": [0.0, 0.5, 1.0]}}, source="test.toml")
    records = [{"index": i, "parameters": {"pendulum_mass": m, "pendulum_offset": d}, "status": "ok",
                "figures": {"onset_speed": 0.05 + 0.01 * i, "stable_over_range": i % 2 == 0}, "error": None}
               for i, (m, d) in enumerate([(12.0, 0.08), (12.0, 0.1), (15.0, 0.08), (15.0, 0.1)])]
    records.append({"index": 4, "parameters": {"pendulum_mass": 16.0, "pendulum_offset": 0.1}, "status": "failed",
                    "figures": {}, "error": "SteadyMotionError"})
    return study, records


def test_axes_for_shapes_and_errors():
    fig, axes = new_figure(2, 1)
    f, got = axes_for(axes, 2, 1)
    assert f is fig and list(got) == list(axes)
    f, got = axes_for(fig, 2, 1)  # a Figure with the right axes: those
    assert f is fig and list(got) == list(axes)
    fresh, _ = new_figure(0, 0)
    f, got = axes_for(fresh, 3, 2)  # a Figure without axes: the grid added to it
    assert f is fresh and got.shape == (3, 2) and len(fresh.axes) == 6
    with pytest.raises(ValueError, match=r"ax has 2 axes; plot_x draws on 4 \(4 x 1\)"):
        axes_for(axes, 4, 1, what="plot_x")
    with pytest.raises(ValueError, match="ax = str: give a matplotlib Axes"):
        axes_for("axes", 1, 1)


def test_stability_plots_draw_on_given_axes(sweep):
    for method in (sweep.plot_eigenvalues, sweep.plot_loci):
        fig, ax = new_figure()
        _check(fig, ax, method(ax=ax))
    onset = sweep.onsets[0]
    fig, ax = new_figure()
    _check(fig, ax, plot_mode_shape(onset, "locked", ax=ax))
    grid = parameter_sweep(sc.preset(), {"pendulum_mass": [12.0, 15.0]}, np.linspace(0.0, 0.5, 6))
    fig, ax = new_figure()
    _check(fig, ax, grid.plot_map(ax=ax))
    scan = {"speeds": [0.0, 1.0, 2.0], "max_real_open_loop": [0.0, 1.0, 2.0], "max_real_continuous": [-1.0, -1.0, 0.5],
            "stable": [True, True, False]}
    fig, ax = new_figure()
    _check(fig, ax, plot_stability_scan(scan, "LQR", 1.5, ax=ax))
    checks = [SimpleNamespace(speed=v, eigenvalues_open_loop=np.array([0.5 + 1j, 0.5 - 1j]),
                              eigenvalues_continuous=np.array([-1 + 2j, -1 - 2j])) for v in (0.0, 1.0)]
    fig, _ = new_figure(0, 0)
    result = plot_eigenvalues(checks, fig=fig)  # the older name, a Figure
    _check(fig, fig.axes, result)
    fig, axes = new_figure(2, 1)
    _check(fig, axes, plot_eigenvalues(checks, axes))
    with pytest.raises(sc.ParameterError, match="ax and fig are both given"):
        plot_eigenvalues(checks, axes, fig=fig)
    with pytest.raises(sc.ParameterError, match="draws on 2"):
        plot_eigenvalues(checks, axes[0])


def test_simulation_plots_draw_on_given_axes(trajectory):
    fig, axes = new_figure(3, 2)
    _check(fig, axes, trajectory.plot_time_histories(ax=axes))
    fig, axes = new_figure(3, 2)
    _check(fig, axes, sc.show(trajectory, ax=axes))  # the notebook helper passes ax on
    fig, ax = new_figure()
    _check(fig, ax, trajectory.plot_path(ax=ax))
    fig, axes = new_figure(2, 1)
    _check(fig, axes, trajectory.plot_energy(ax=axes))
    t = np.linspace(0.0, 1.0, 20)
    period = SimpleNamespace(series={"t": t, "pendulum_angle_deg": np.cos(t)}, figures={"measured_period_s": 2.4})
    energy = SimpleNamespace(series={"t": t, "energy_J": 1.0 + 1e-9 * t})
    for fn, result in ((thesis_checks.plot_pendulum_period, period), (thesis_checks.plot_energy, energy)):
        fig, ax = new_figure()
        _check(fig, ax, fn(result, ax=ax))
    fig, _ = new_figure(0, 0)  # a Figure: the plot adds its own axes to it
    out = thesis_checks.plot_energy(energy, ax=fig)
    assert out is fig and len(fig.axes) == 1 and _drawn(fig.axes[0]) == 1


def test_control_plots_draw_on_given_axes(trajectory):
    outcome = run_scenario_named("heading_step", _NoTorque(), sc.preset(), duration=1.2, settle_s=0.1)
    fig, axes = new_figure(4, 1)
    _check(fig, axes, plot_outcome(outcome, ax=axes))
    fig, axes = new_figure(4, 1)
    _check(fig, axes, sc.show(outcome, ax=axes))
    limits = load_mpc_config(builtin_path("controllers", "mpc_cruise")).limits
    fig, axes = new_figure(4, 1)
    _check(fig, axes, plot_limit_comparison("tilt_limit_turn", {"trajectories": {"mpc": trajectory, "lqr": trajectory}},
                                            limits, ax=axes))
    comparison = {"tilt_limit_turn": {"mpc": {"solve_time": {"median_s": 1e-3, "p95_s": 2e-3, "max_s": 5e-3}}}}
    fig, ax = new_figure()
    _check(fig, ax, plot_solve_times(comparison, 0.02, ax=ax))
    spec = PlotSpec("t", "x [s]", ["a [m]", "b [m]"], [Series([0, 1], [0, 1], "a"), Series([0, 1], [1, 0], "b", panel=1)])
    fig, axes = new_figure(2, 1)
    _check(fig, axes, spec.to_matplotlib(list(axes)))


def test_mobility_identification_and_estimation_plots_draw_on_given_axes():
    p = sc.preset("prototype")
    fig, ax = new_figure()
    _check(fig, ax, plot_mobility_limits(mobility_limits(p), ax=ax))
    fig, _ = new_figure(0, 0)
    _check(fig, fig.axes, plot_limit_geometry(p.com_displacement, p.shell_radius, fig=fig))
    fig, axes = new_figure(1, 2)
    _check(fig, axes, plot_limit_geometry(p.com_displacement, p.shell_radius, axes))
    climb = simulate_step_climb(p, StepClimbSetup(step_height=0.01))
    fig, _ = new_figure(0, 0)
    result = climb.plot(fig=fig)
    assert result is fig and all(_drawn(a) for a in fig.axes[:4])
    fig, axes = new_figure(4, 1)
    _check(fig, axes, climb.plot(axes))
    fig, _ = new_figure(0, 0)
    _check(fig, fig.axes, plot_climb_snapshots(climb, count=2, fig=fig))
    fig, axes = new_figure(1, 3)
    _check(fig, axes, plot_climb_snapshots(climb, axes, count=3))
    t = np.linspace(0.0, 1.0, 10)
    seg = SimpleNamespace(t=t, y=np.vstack([np.sin(t), np.cos(t)]), label="segment 1")
    problem = SimpleNamespace(segments=[seg], signals=["lean", "lean_rate"])
    fit = SimpleNamespace(simulated=[seg.y * 0.9], fits=[{"lean": {"fit_percent": 90.0}, "lean_rate": {"fit_percent": 80.0}}])
    fig, axes = new_figure(2, 1)
    _check(fig, axes, plot_fit(problem, fit, ax=axes))
    names = ["lean", "tilt"]
    em = SimpleNamespace(state_names=names, index=names.index)
    log = SimpleNamespace(arrays=lambda: {"t": t, "sigma": np.full((10, 2), 0.01), "error": np.full((10, 2), 0.001)})
    fig, _ = new_figure(0, 0)
    _check(fig, fig.axes, plot_estimation_error(SimpleNamespace(log=log, em=em), states=names, fig=fig))
    fig, axes = new_figure(2, 1)
    _check(fig, axes, plot_estimation_error(SimpleNamespace(log=log, em=em), states=names, ax=axes))


def test_study_plots_draw_on_given_axes(study_records):
    study, records = study_records
    fig, grid = new_figure(1, 1, squeeze=False)  # one numeric figure: a 1 x 1 grid
    _check(fig, grid, plot_study_histograms(study, records, ax=grid))
    fig, grid = new_figure(1, 2, squeeze=False)  # onset_speed against each of the two parameters
    _check(fig, grid, plot_study_scatter(study, records, ax=grid))
    fig, grid = new_figure(1, 1, squeeze=False)  # one pair of parameters
    _check(fig, grid, plot_failure_region(study, records, criterion="stable_over_range", ax=grid))


def test_study_results_are_interactive_with_values_and_units(study_records, tmp_path):
    study, records = study_records
    specs = study_specs(study, records, criterion="stable_over_range")
    assert set(specs) == {"figures_vs_pendulum_mass", "figures_vs_pendulum_offset", "histogram_onset_speed",
                          "failure_region_pendulum_mass_pendulum_offset"}
    vs_mass = specs["figures_vs_pendulum_mass"].to_plotly()
    assert vs_mass["layout"]["xaxis"]["title"]["text"] == "pendulum_mass [kg]"
    assert vs_mass["layout"]["yaxis"]["title"]["text"] == "onset_speed [m/s]"
    (trace,) = vs_mass["data"]
    assert trace["x"] == [12.0, 12.0, 15.0, 15.0] and trace["y"] == pytest.approx([0.05, 0.06, 0.07, 0.08])
    assert trace["text"][1] == "sample 1 (ok)<br>pendulum_mass = 12 kg<br>pendulum_offset = 0.1 m<br>onset_speed = 0.06 m/s"
    region = specs["failure_region_pendulum_mass_pendulum_offset"].to_plotly()
    by = {t["name"]: t for t in region["data"]}
    assert set(by) == {"holds (2)", "does not hold (2)", "failed (1)"}
    assert by["failed (1)"]["x"] == [16.0] and by["failed (1)"]["text"][0].startswith("sample 4 (failed)")
    hist = specs["histogram_onset_speed"].to_plotly()["data"][0]
    assert sum(hist["y"]) == 4 and hist["type"] == "bar" and " m/s: " in hist["text"][0]
    files = plot_study(study, records, tmp_path, criterion="stable_over_range")
    assert set(files) == {"histograms", "scatter_matrix", "failure_region", "page"}
    page = files["page"].read_text()
    # self-contained: plotly.js embedded (packed) from the installed package, nothing loaded from elsewhere
    assert page.count('class="plotly-graph-div"') == 4 and "<script src=" not in page and plotly_script() in page
    assert json.loads(json.dumps(vs_mass)) == vs_mass and not math.isnan(sum(trace["y"]))


@pytest.mark.skipif(chromium() is None, reason="chromium is not installed (apt-get install chromium; .ci/run does)")
def test_study_page_draws_offline_in_headless_chromium(study_records, tmp_path):
    study, records = study_records
    files = plot_study(study, records, tmp_path, criterion="stable_over_range")
    browser = Browser(chromium())
    try:
        session = open_page(browser, files["page"])
        state = browser.evaluate(session, """({plots: document.querySelectorAll('.plotly-graph-div').length,
            drawn: Array.from(document.querySelectorAll('.plotly-graph-div')).filter(d => d.dataset.ready === '1'
                && d.querySelector('.main-svg')).length,
            hover: document.getElementById('plot_figures_vs_pendulum_mass').data[0].text[1]})""")
    finally:
        browser.close()
    assert state["plots"] == state["drawn"] == 4
    assert state["hover"].endswith("onset_speed = 0.06 m/s")
    assert not browser.errors(), browser.errors()
    assert not [u for u in browser.requests() if not u.startswith(("file:", "data:", "blob:"))]


def _plot_callables():
    """Every public function or method named ``plot*`` in the package that draws a figure (those that
    take an output folder write files and are left out), as ``(qualified name, callable)``."""
    import importlib
    import inspect
    import pkgutil

    found = {}
    for info in pkgutil.walk_packages(sc.__path__, "spherectl."):
        if info.name.startswith("spherectl.cli") or info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if getattr(obj, "__module__", None) != module.__name__ or name.startswith("_"):
                continue
            members = [(name, obj)] if inspect.isfunction(obj) else (
                [(f"{name}.{m}", f) for m, f in vars(obj).items() if inspect.isfunction(f)] if inspect.isclass(obj) else [])
            for qual, fn in members:
                short = qual.rsplit(".", 1)[-1]
                params = inspect.signature(fn).parameters
                if short.startswith("plot") and not short.startswith("plotly") and "out_dir" not in params:
                    found[f"{module.__name__}.{qual}"] = params
    return found


def test_every_plot_function_takes_ax():
    found = _plot_callables()
    assert len(found) >= 20, sorted(found)  # the walk found the package's plot functions
    missing = sorted(name for name, params in found.items() if "ax" not in params)
    assert not missing, f"plot functions without an ax parameter: {missing}"
