"""The report's PlotSpec plots take their criterion bands from the scenario's criterion and their
limits from the design's limits, each limit labelled once (spherectl.report.plots, spherectl.figures)."""

from __future__ import annotations

import io
import pickle

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

import spherectl as sc
from spherectl.control.verification import plot_outcome, run_scenario_named
from spherectl.figures import figure_bytes, new_figure
from spherectl.report.plots import run_series, verification_spec
from spherectl.simulation.controller import Controller


class _NoTorque(Controller):
    """Both torques zero: a run cheap enough for a plot test (the criterion's numbers do not depend on it)."""

    sample_time = 0.02

    def __call__(self, t, x, reference):
        return np.zeros(2)


@pytest.fixture(scope="module")
def outcomes():
    p = sc.preset("thesis")
    return {"cruise_lean": run_scenario_named("cruise_lean", _NoTorque(), p, duration=0.4, lean_deg=8.0),
            "heading_step": run_scenario_named("heading_step", _NoTorque(), p, duration=1.6, step_deg=45.0,
                                               settle_s=0.5)}


LIMITS = {"tilt_deg": 11.0, "pendulum_pitch_deg": 27.0, "drive_torque": 9.0, "tilt_torque": 7.0}


def _rects(fig: dict) -> list:
    return [s for s in fig["layout"]["shapes"] if s["type"] == "rect"]


def test_bands_come_from_the_scenarios_criterion(outcomes):
    # cruise_lean: 5 % of the starting lean (8 deg here, not the default 5): |lean| <= 0.4 deg
    lean = outcomes["cruise_lean"].bands
    assert lean == [{"signal": "lean_deg", "low": -0.4, "high": 0.4, "t0": None,
                     "label": "criterion: |lean| within 0.4 deg"}]
    fig = verification_spec("cruise_lean", {"LQR": run_series(outcomes["cruise_lean"])}, LIMITS).to_plotly()
    (rect,) = _rects(fig)
    assert rect["yref"] == "y3" and (rect["y0"], rect["y1"]) == pytest.approx((-0.4, 0.4))  # the lean panel
    # heading_step: 2 % of the 45 deg step, from settle_s (0.5 s) after the step at 1 s on
    fig = verification_spec("heading_step", {"MPC": run_series(outcomes["heading_step"])}, LIMITS).to_plotly()
    (rect,) = _rects(fig)
    assert rect["yref"] == "y2" and (rect["y0"], rect["y1"]) == pytest.approx((44.1, 45.9))
    assert rect["xref"] == "x" and rect["x0"] == pytest.approx(1.5) and rect["x1"] == pytest.approx(1.6, abs=0.02)


def test_limits_come_from_the_design_and_each_is_labelled_once(outcomes):
    spec = verification_spec("cruise_lean", {"LQR": run_series(outcomes["cruise_lean"])}, LIMITS)
    fig = spec.to_plotly()
    lines = sorted((s["yref"], s["y0"]) for s in fig["layout"]["shapes"] if s["type"] == "line")
    assert lines == sorted([("y4", 11.0), ("y4", -11.0), ("y4", 27.0), ("y4", -27.0), ("y5", 9.0), ("y5", -9.0),
                            ("y5", 7.0), ("y5", -7.0)])
    texts = [a["text"] for a in fig["layout"]["annotations"]]
    assert sorted(t for t in texts if "limit" in t) == sorted(
        ["|tilt| limit 11 deg", "|pendulum pitch| limit 27 deg", "|drive torque| limit 9 N m",
         "|tilt torque| limit 7 N m"])
    mpl = spec.to_matplotlib()
    labels = [lab for a in mpl.axes for lab in a.get_legend_handles_labels()[1]]
    assert labels.count("|tilt| limit 11 deg") == 1 and labels.count("|drive torque| limit 9 N m") == 1
    # both limit lines drawn on the tilt panel (a horizontal line at each of +-11 and +-27)
    ys = sorted(round(float(line.get_ydata()[0]), 6) for line in mpl.axes[3].get_lines()
                if len(set(line.get_ydata())) == 1 and line.get_linestyle() == ":")
    assert ys == [-27.0, -11.0, 11.0, 27.0]
    # equal torque limits: one guide for both, still drawn at + and -
    same = verification_spec("cruise_lean", {"LQR": run_series(outcomes["cruise_lean"])},
                             {"drive_torque": 10.0, "tilt_torque": 10.0}).to_plotly()
    assert [a["text"] for a in same["layout"]["annotations"] if "limit" in a["text"]] == \
        ["|drive and tilt torque| limit 10 N m"]
    assert sorted(s["y0"] for s in same["layout"]["shapes"] if s["type"] == "line") == [-10.0, 10.0]
    # no limit given, none drawn (none invented in the plot code)
    bare = verification_spec("cruise_lean", {"LQR": run_series(outcomes["cruise_lean"])}, {}).to_plotly()
    assert not [s for s in bare["layout"]["shapes"] if s["type"] == "line"]


def test_plot_outcome_shades_the_band_on_given_axes(outcomes):
    fig, axes = new_figure(4, 1)
    out = plot_outcome(outcomes["heading_step"], ax=axes)
    assert out is fig
    assert "criterion: heading within 2 % of 45 deg from 0.5 s after the step" in axes[1].get_legend_handles_labels()[1]
    assert len(axes[1].collections) == 1 and len(axes[0].lines) == 1
    with pytest.raises(ValueError, match="ax has 1 axes; plot_outcome draws on 4"):
        plot_outcome(outcomes["heading_step"], ax=[axes[0]])


def test_the_reference_is_drawn_from_the_run_itself(outcomes):
    # heading_step: the reference heading steps by 45 deg at 1 s (the scenario's step time) and the speed
    # reference holds; the series come from the reference the run was given, sampled at the plotted times
    s = run_series(outcomes["heading_step"])
    t, heading, speed = np.array(s["t"]), np.array(s["reference_heading_deg"]), np.array(s["reference_speed_m_s"])
    assert heading[t < 0.99] == pytest.approx(0.0) and heading[t > 1.01] == pytest.approx(45.0)
    assert np.all(speed == speed[0]) and speed[0] > 0
    fig = verification_spec("heading_step", {"MPC": s, "LQR": s}, LIMITS).to_plotly()
    refs = [d for d in fig["data"] if d.get("name") == "reference"]
    assert len(refs) == 2 and {d["yaxis"] for d in refs} == {"y", "y2"}  # once per panel, not per controller
    (on_heading,) = [d for d in refs if d["yaxis"] == "y2"]
    assert list(on_heading["y"]) == pytest.approx(list(heading))
    # cruise_lean: 3 m/s straight on (heading 0), whatever the run did (no torque here: it slows down)
    c = run_series(outcomes["cruise_lean"])
    assert set(c["reference_speed_m_s"]) == {3.0} and set(c["reference_heading_deg"]) == {0.0}
    assert c["forward_speed_m_s"][-1] < 2.99
    # the reference is kept as samples, so an outcome still crosses a process pool's pipe
    back = pickle.loads(pickle.dumps(outcomes["heading_step"]))
    assert run_series(back)["reference_heading_deg"] == s["reference_heading_deg"]


@pytest.mark.parametrize("size, dpi", [((8.0, 5.0), 100), ((6.3, 4.1), 90), ((7.77, 3.33), 100)])
def test_page_png_is_the_quantised_png_bytes_from_the_rendered_pixels(size, dpi):
    """figure_bytes(palette=...) quantises Agg's RGBA buffer directly instead of a PNG written and read
    back: the same bytes as that route, also for a size whose canvas is truncated to whole pixels."""
    def figure():
        fig = Figure(figsize=size)
        ax = fig.subplots()
        t = np.linspace(0.0, 10.0, 1500)
        for k in range(1, 5):
            ax.plot(t, np.sin(k * t), label=f"sin {k}t")
        ax.fill_between(t, -0.5, 0.5, alpha=0.2)
        ax.legend()
        ax.set_title("a figure of the page")
        return fig

    fig = figure()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    buf.seek(0)
    out = io.BytesIO()
    image = Image.open(buf)
    quantised = image.convert("RGB").quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    quantised.save(out, format="PNG", compress_level=8)
    ours = figure_bytes(figure(), dpi=dpi, palette=128)
    assert ours == out.getvalue()
    assert Image.open(io.BytesIO(ours)).size == image.size
    # the zlib level changes the bytes, never the pixels: level 9 (optimize=True) decodes to the same image
    best = io.BytesIO()
    quantised.save(best, format="PNG", optimize=True)
    assert np.array_equal(np.asarray(Image.open(io.BytesIO(ours)).convert("RGB")),
                          np.asarray(Image.open(best).convert("RGB")))
    assert len(best.getvalue()) <= len(ours) <= 1.1 * len(best.getvalue())
