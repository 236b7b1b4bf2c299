"""Plots of a study's results: static PNGs for the CLI, matplotlib Figures for a notebook, and an
interactive page (``study.html``) through the report's one plotting layer (:class:`~spherectl.figures.PlotSpec`).

Three views of the records (:mod:`spherectl.studies.results`), each a function that draws on a
given ``Axes``/``Figure`` or a new one and returns the ``Figure``:

- :func:`plot_study_histograms`: the distribution of every numeric figure;
- :func:`plot_study_scatter`: every figure against every parameter (the scatter matrix);
- :func:`plot_failure_region`: the samples in parameter space by outcome (evaluated, criterion
  holds or not, failed, invalid).

:func:`study_specs` describes the same views as PlotSpecs: figures against each parameter (one
panel per figure, shared x), a histogram per figure, the failure region per parameter pair; the
hover text of every point names the sample and gives each value with its unit (the figure's unit
from its task, the parameter's SI unit from :data:`~spherectl.model.params.PARAM_UNITS`).
:func:`write_study_page` writes them as one self-contained page, plotly.js embedded from the
installed package, readable offline. :func:`plot_study` writes the PNGs and the page, as
``spherectl batch`` does.
"""

from __future__ import annotations

import html
import math
import re
from pathlib import Path
from typing import Iterable

import numpy as np

from ..figures import PlotSpec, Series, axes_for, save_figure
from ..fileio import atomic_write_text
from ..model.params import PARAM_UNITS
from ..simulation.replay import plotly_script, replay_html
from ..stability.axes import axis_meaning
from .study import Study

__all__ = ["plot_study_histograms", "plot_study_scatter", "plot_failure_region", "study_specs", "write_study_page",
           "plot_study"]

_STYLES = {"evaluated": ("tab:green", "o"), "holds": ("tab:green", "o"), "does not hold": ("tab:orange", "s"),
           "failed": ("tab:red", "x"), "invalid": ("0.5", "+")}
_CSS_OF = {"0.5": "#808080"}


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _figure_unit(study: Study, name: str) -> str:
    meaning = study.figure_units.get(name, "")
    unit = meaning.split(":", 1)[0] if ":" in meaning else ""
    return unit if unit and unit not in ("-", "bool") else ""


def _label(study: Study, name: str) -> str:
    unit = _figure_unit(study, name)
    return f"{name} [{unit}]" if unit else name


def _axis_unit(name: str) -> str:
    if name in PARAM_UNITS:
        return PARAM_UNITS[name]
    found = re.search(r"\[([^\]]+)\]", axis_meaning(name))
    return found.group(1) if found else ""


def _axis_label(name: str) -> str:
    unit = _axis_unit(name)
    return f"{name} [{unit}]" if unit else name


def _outcome(record: dict, criterion: str | None) -> str:
    if record["status"] != "ok":
        return record["status"]
    if criterion is None:
        return "evaluated"
    return "holds" if record["figures"].get(criterion) is True else "does not hold"


def _prepared(study: Study, records: Iterable[dict], max_panels: int):
    records = sorted(records, key=lambda r: r["index"])
    ok = [r for r in records if r["status"] == "ok"]
    numeric = []
    for r in ok:
        for k, v in r["figures"].items():
            if _is_number(v) and k not in numeric:
                numeric.append(k)
    return records, ok, numeric[:max_panels], study.axes[:max_panels]


def _pairs(axes: list) -> list:
    return ([(a, b) for i, a in enumerate(axes) for b in axes[i + 1:]] or [(axes[0], None)])[:9]


# ---------------------------------------------------------------------- matplotlib
def plot_study_histograms(study: Study, records: Iterable[dict], *, max_panels: int = 6, ax=None):
    """Histogram of each numeric figure over the evaluated samples (at most *max_panels*); the
    Figure, or None when no figure is numeric. *ax*: a ``Figure`` (its grid added) or the grid's
    ``Axes`` (``rows x min(3, figures)``, row order)."""
    records, ok, numeric, _ = _prepared(study, records, max_panels)
    if not numeric:
        return None
    cols = min(3, len(numeric))
    rows = math.ceil(len(numeric) / cols)
    fig, grid = axes_for(ax, rows, cols, figsize=(4 * cols, 3 * rows), what="plot_study_histograms", squeeze=False)
    for a, name in zip(grid.flat, numeric):
        vals = [r["figures"][name] for r in ok if _is_number(r["figures"].get(name))]
        a.hist(vals, bins=min(40, max(5, int(math.sqrt(len(vals))))), color="tab:blue", alpha=0.8)
        a.set_xlabel(_label(study, name))
        a.set_ylabel("samples")
    for a in list(grid.flat)[len(numeric):]:
        a.axis("off")
    fig.suptitle(f"{study.name}: {len(ok)} of {len(records)} samples evaluated")
    return fig


def plot_study_scatter(study: Study, records: Iterable[dict], *, max_panels: int = 6, ax=None):
    """Every numeric figure (rows) against every parameter (columns) over the evaluated samples;
    the Figure, or None when no figure is numeric. *ax*: a ``Figure`` or the ``figures x
    parameters`` ``Axes`` (row order)."""
    records, ok, numeric, axes = _prepared(study, records, max_panels)
    if not numeric or not axes:
        return None
    fig, grid = axes_for(ax, len(numeric), len(axes), figsize=(3 * len(axes), 2.6 * len(numeric)),
                         what="plot_study_scatter", squeeze=False)
    for i, name in enumerate(numeric):
        for j, axis in enumerate(axes):
            pts = [(r["parameters"][axis], r["figures"][name]) for r in ok if _is_number(r["figures"].get(name))]
            a = grid[i, j]
            if pts:
                x, y = zip(*pts)
                a.plot(x, y, ".", ms=3, alpha=0.6)
            if i == len(numeric) - 1:
                a.set_xlabel(_axis_label(axis))
            if j == 0:
                a.set_ylabel(_label(study, name))
    fig.suptitle(f"{study.name}: figures against parameters")
    return fig


def plot_failure_region(study: Study, records: Iterable[dict], *, criterion: str | None = None,
                        max_panels: int = 6, ax=None):
    """The samples over each pair of parameters (one parameter: along a line), marked by outcome
    (*criterion*: a boolean figure, ``does not hold`` where it is false); the Figure, or None for a
    study without parameters. *ax*: a ``Figure`` or the grid's ``Axes`` (``rows x min(3, pairs)``)."""
    records, _, _, axes = _prepared(study, records, max_panels)
    if not axes:
        return None
    outcome = [_outcome(r, criterion) for r in records]
    pairs = _pairs(axes)
    cols = min(3, len(pairs))
    rows = math.ceil(len(pairs) / cols)
    fig, grid = axes_for(ax, rows, cols, figsize=(4 * cols, 3.4 * rows), what="plot_failure_region", squeeze=False)
    for a, (p, q) in zip(grid.flat, pairs):
        for label, (color, marker) in _STYLES.items():
            sel = [r for r, o in zip(records, outcome) if o == label]
            if not sel:
                continue
            x = [r["parameters"][p] for r in sel]
            y = [r["parameters"][q] for r in sel] if q else [0.0] * len(sel)
            a.scatter(x, y, s=10, c=color, marker=marker, label=f"{label} ({len(sel)})", alpha=0.7)
        a.set_xlabel(_axis_label(p))
        a.set_ylabel(_axis_label(q) if q else "")
    for a in list(grid.flat)[len(pairs):]:
        a.axis("off")
    grid.flat[0].legend(fontsize=7)
    fig.suptitle(f"{study.name}: failure region" + (f" ({criterion})" if criterion else ""))
    return fig


# ---------------------------------------------------------------------- PlotSpecs and the page
def _hover(study: Study, r: dict, axes: list, figure: str | None = None) -> str:
    parts = [f"sample {r['index']} ({r['status']})"]
    parts += [f"{a} = {r['parameters'][a]:.5g} {_axis_unit(a)}".rstrip() for a in axes]
    if figure is not None:
        parts.append(f"{figure} = {r['figures'][figure]:.5g} {_figure_unit(study, figure)}".rstrip())
    return "<br>".join(parts)


def study_specs(study: Study, records: Iterable[dict], *, criterion: str | None = None,
                max_panels: int = 6) -> dict:
    """The study's interactive plots as :class:`~spherectl.figures.PlotSpec`, by name:
    ``figures_vs_<parameter>`` (one panel per numeric figure), ``histogram_<figure>`` and
    ``failure_region_<p>[_<q>]``; each point's hover names the sample, its parameters and the
    figure with units."""
    records, ok, numeric, axes = _prepared(study, records, max_panels)
    specs = {}
    for axis in axes if numeric else []:
        series = []
        for i, name in enumerate(numeric):
            sel = [r for r in ok if _is_number(r["figures"].get(name))]
            series.append(Series([r["parameters"][axis] for r in sel], [r["figures"][name] for r in sel], name,
                                 kind="markers", color="tab:blue", panel=i,
                                 hover=[_hover(study, r, axes, name) for r in sel]))
        specs[f"figures_vs_{axis}"] = PlotSpec(f"{study.name}: figures against {axis} ({len(ok)} evaluated samples)",
                                               _axis_label(axis), [_label(study, n) for n in numeric], series,
                                               height_per_panel=2.0)
    for name in numeric:
        vals = np.array([r["figures"][name] for r in ok if _is_number(r["figures"].get(name))], dtype=float)
        counts, edges = np.histogram(vals, bins=min(40, max(5, int(math.sqrt(len(vals))))))
        unit = _figure_unit(study, name)
        hover = [f"{name} {a:.5g} to {b:.5g} {unit}: {n} samples" for a, b, n in zip(edges[:-1], edges[1:], counts)]
        specs[f"histogram_{name}"] = PlotSpec(f"{study.name}: distribution of {name}", _label(study, name), ["samples"],
                                              [Series(0.5 * (edges[:-1] + edges[1:]), counts, name, kind="bar",
                                                      color="tab:blue", hover=hover)])
    outcome = [_outcome(r, criterion) for r in records]
    for p, q in _pairs(axes) if axes else []:
        series = []
        for label, (color, _) in _STYLES.items():
            sel = [r for r, o in zip(records, outcome) if o == label]
            if sel:
                series.append(Series([r["parameters"][p] for r in sel],
                                     [r["parameters"][q] if q else 0.0 for r in sel], f"{label} ({len(sel)})",
                                     kind="markers", color=_CSS_OF.get(color, color),
                                     hover=[_hover(study, r, axes) for r in sel]))
        specs[f"failure_region_{p}" + (f"_{q}" if q else "")] = PlotSpec(
            f"{study.name}: outcome of each sample" + (f" ({criterion})" if criterion else ""), _axis_label(p),
            [_axis_label(q) if q else "-"], series)
    return specs


def write_study_page(study: Study, records: Iterable[dict], path: str | Path, *, criterion: str | None = None,
                     max_panels: int = 6) -> Path:
    """Write the interactive plots of :func:`study_specs` as one self-contained HTML page to *path*
    (atomic; plotly.js embedded, no network); return the path."""
    records = list(records)
    specs = study_specs(study, records, criterion=criterion, max_panels=max_panels)
    ok = sum(r["status"] == "ok" for r in records)
    body = []
    for name, spec in specs.items():
        fig = spec.to_plotly()
        body.append(f'<figure id="fig_{name}">{replay_html(fig, f"plot_{name}", height=fig["layout"]["height"])}'
                    f"<figcaption>{html.escape(spec.title)}</figcaption></figure>")
    page = ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>"
            f"{html.escape(study.name)}: study results</title>"
            "<style>body{font-family:system-ui,sans-serif;max-width:1100px;margin:0 auto;padding:1em 2em}"
            "figure{margin:1em 0}figcaption{font-size:.85em;color:#555}</style>"
            f"{plotly_script()}</head><body><h1>{html.escape(study.name)}</h1>"
            f"<p>{ok} of {len(records)} samples evaluated; parameters {html.escape(', '.join(study.axes))}. "
            "Interactive: zoom, hover a point for the sample and its values with units, click the legend.</p>"
            + "\n".join(body) + "</body></html>")
    return atomic_write_text(Path(path), page)


def plot_study(study: Study, records: Iterable[dict], out_dir: str | Path, *, criterion: str | None = None,
               max_panels: int = 6, page: bool = True) -> dict[str, Path]:
    """Histograms, a scatter matrix of figures against parameters, and the failure region as PNGs in
    *out_dir*, and (*page*) their interactive versions as ``study.html`` (:func:`write_study_page`).

    Parameters
    ----------
    study : Study
    records : iterable of dict
    out_dir : str or Path
    criterion : str, optional
        A boolean figure: the failure region marks the samples where it does not hold (besides
        those that failed or were invalid).
    max_panels : int
        At most this many figures and parameters are drawn.
    page : bool
        Also write ``study.html``.

    Returns
    -------
    dict
        ``"histograms"``, ``"scatter_matrix"``, ``"failure_region"`` -> the PNG files written (a
        plot with nothing to show is left out), ``"page"`` -> ``study.html``.
    """
    out = Path(out_dir)
    records = list(records)
    paths: dict[str, Path] = {}
    for key, fig in (("histograms", plot_study_histograms(study, records, max_panels=max_panels)),
                     ("scatter_matrix", plot_study_scatter(study, records, max_panels=max_panels)),
                     ("failure_region", plot_failure_region(study, records, criterion=criterion,
                                                            max_panels=max_panels))):
        if fig is not None:
            paths[key] = save_figure(fig, out / f"{key}.png")
    if page:
        paths["page"] = write_study_page(study, records, out / "study.html", criterion=criterion, max_panels=max_panels)
    return paths
