"""One figure helper for every plot: matplotlib's object-oriented API, never pyplot.

:func:`new_figure` makes a :class:`matplotlib.figure.Figure` that belongs to no pyplot state
machine, so spherectl never switches the user's backend, never leaves figures open, and works
the same in a script, on a headless server and in a notebook (a notebook shows a returned
``Figure`` itself). :func:`save_figure` writes it atomically (:func:`spherectl.fileio.atomic_path`),
:func:`figure_bytes` encodes it for a page that embeds its images.

The plot functions of spherectl follow one convention: ``plot_x(..., path=None, ax=None)`` returns
the ``Figure``, or, given a path, writes it there and returns the path; given *ax* (an ``Axes``, a
sequence of them, or a ``Figure``, as :func:`axes_for` takes them) it draws there, so a notebook
can place a plot in its own figure.

:class:`PlotSpec` is the one plotting layer of the report's interactive plots: a plot described
once (series, limits dotted, criterion bands, panels with units, hover text) and rendered both to
matplotlib (:meth:`PlotSpec.to_matplotlib`: the PNGs, a notebook's ``Figure``) and to plotly
(:meth:`PlotSpec.to_plotly`: the page's zoom, hover and legend toggles).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .exceptions import ParameterError
from .fileio import atomic_path

__all__ = ["new_figure", "axes_for", "figure_or_axes", "save_figure", "figure_bytes", "figure_or_file", "Series", "Guide", "PlotSpec"]


def new_figure(nrows: int = 1, ncols: int = 1, *, figsize=(8, 5), **subplot_kw):
    """A new ``(Figure, axes)`` pair, as :func:`matplotlib.pyplot.subplots` returns, without pyplot.

    Parameters
    ----------
    nrows, ncols : int
        The grid of axes; ``axes`` is one ``Axes`` for 1 x 1, else an array (``squeeze`` as pyplot);
        ``0, 0`` adds no axes (``axes`` is None: for a caller that adds its own, e.g. a 3-D one).
    figsize : tuple of float
        [inch].
    **subplot_kw
        Passed to :meth:`matplotlib.figure.Figure.subplots` (``sharex``, ``subplot_kw``, ...);
        ``dpi`` goes to the ``Figure``.
    """
    from matplotlib.figure import Figure  # heavy (0.2 s): only where a plot is made

    fig = Figure(figsize=figsize, dpi=subplot_kw.pop("dpi", None))
    axes = fig.subplots(nrows, ncols, **subplot_kw) if nrows and ncols else None
    return fig, axes


def figure_or_axes(ax, fig):
    """The one drawing target of a plot function that takes both ``ax`` and its older name ``fig``
    (a Figure): whichever is given, None when neither is.

    Raises
    ------
    ParameterError
        Both are given.
    """
    if fig is None:
        return ax
    if ax is not None:
        raise ParameterError("ax and fig are both given: give one (fig is the older name of ax for a Figure)")
    return fig


def axes_for(ax, nrows: int = 1, ncols: int = 1, *, figsize=(8, 5), what: str = "this plot", **subplot_kw):
    """The ``(Figure, axes)`` a plot function draws on: :func:`new_figure` when *ax* is None, else
    from *ax*, shaped as :func:`new_figure` would return them.

    Parameters
    ----------
    ax : None, Axes, sequence of Axes or Figure
        One ``Axes`` (a 1 x 1 plot); ``nrows * ncols`` ``Axes`` (flattened in row order); or a
        ``Figure``: its own axes when it has exactly ``nrows * ncols``, new subplots on it when it has none.
    nrows, ncols : int
    figsize : tuple of float
        [inch], for a new figure only.
    what : str
        The plot's name, for the error message.
    **subplot_kw
        As :func:`new_figure` (``sharex``, ``squeeze``, ...).

    Raises
    ------
    ParameterError
        *ax* holds another number of axes, or is not an ``Axes`` or ``Figure``.
    """
    if ax is None:
        return new_figure(nrows, ncols, figsize=figsize, **subplot_kw)
    n = nrows * ncols
    squeeze = subplot_kw.get("squeeze", True)
    if hasattr(ax, "add_subplot"):  # a Figure (or SubFigure)
        fig = ax
        if not fig.axes:
            kw = {k: v for k, v in subplot_kw.items() if k != "dpi"}
            return fig, fig.subplots(nrows, ncols, **kw)
        flat = list(fig.axes)
    elif hasattr(ax, "plot") and hasattr(ax, "figure"):
        flat = [ax]
        fig = ax.figure
    else:
        try:
            flat = list(np.asarray(ax, dtype=object).ravel())
        except TypeError:
            flat = []
        if not flat or not all(hasattr(a, "plot") and hasattr(a, "figure") for a in flat):
            raise ParameterError(f"ax = {type(ax).__name__}: give a matplotlib Axes, {n} of them or a Figure "
                                 f"for {what}, or None")
        fig = flat[0].figure
    if len(flat) != n:
        raise ParameterError(f"ax has {len(flat)} axes; {what} draws on {n} ({nrows} x {ncols}): give {n} Axes, "
                             "a Figure without axes, or None")
    if n == 1 and squeeze:
        return fig, flat[0]
    grid = np.empty(n, dtype=object)
    grid[:] = flat
    if squeeze and (nrows == 1 or ncols == 1):
        return fig, grid
    return fig, grid.reshape(nrows, ncols)


def save_figure(fig, path: str | Path, *, dpi: int = 100, tight: bool = True) -> Path:
    """Write *fig* to *path* atomically (format from the suffix; parent folders created); return the path."""
    path = Path(path)
    if tight:
        fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    return path


def figure_or_file(fig, path: str | Path | None, *, dpi: int = 100, tight: bool = True):
    """*fig* itself when *path* is None, else :func:`save_figure` to *path* (the plot functions' convention)."""
    return fig if path is None else save_figure(fig, path, dpi=dpi, tight=tight)


def figure_bytes(fig, *, fmt: str = "png", dpi: int = 100, tight: bool = True, palette: int | None = None,
                 compress_level: int = 8) -> bytes:
    """*fig* encoded as *fmt* (for pages that embed their images).

    *palette*: for a PNG, quantise to at most that many colours (Pillow, a matplotlib dependency):
    line plots look the same at about a third of the bytes (measured over the report's figures).
    *compress_level*: zlib's level for the quantised PNG (the pixels are the same at every level):
    8 writes the report's figures 2.3 % larger than 9 (Pillow's ``optimize=True``) in about 40 % of
    the time (two 900 x 900 verification figures: 38-48 ms at 9, 16-20 ms at 8, 7-8 ms at 6 for 17 %
    more bytes).

    A figure without a canvas of its own (:func:`new_figure`'s) is given matplotlib's Agg canvas
    first, so that the layout pass and the drawing share one renderer and its cache of text extents
    (otherwise each makes its own; the pixels are the same)."""
    from matplotlib.backend_bases import FigureCanvasBase  # heavy (matplotlib): only where a figure is encoded
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # heavy (matplotlib): as above

    if type(fig.canvas) is FigureCanvasBase:
        FigureCanvasAgg(fig)
    if tight:
        fig.tight_layout()
    buf = io.BytesIO()
    if palette is None or fmt != "png":
        fig.savefig(buf, format=fmt, dpi=dpi)
        return buf.getvalue()
    from PIL import Image  # heavy (Pillow): only where a page's PNG is compacted

    # the rendered pixels themselves (Agg's RGBA buffer, which a PNG would hold losslessly): no PNG
    # written and read back before the quantisation, the same bytes out
    fig.savefig(buf, format="rgba", dpi=dpi)
    width, height = (int(v) for v in fig.get_size_inches() * dpi)  # Agg's canvas: the size truncated
    raw = buf.getvalue()
    if len(raw) == 4 * width * height:
        image = Image.frombuffer("RGBA", (width, height), raw, "raw", "RGBA", 0, 1)
    else:  # not the canvas size expected: through a PNG
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        buf.seek(0)
        image = Image.open(buf)
    out = io.BytesIO()
    image.convert("RGB").quantize(colors=int(palette), method=Image.Quantize.MEDIANCUT).save(
        out, format="PNG", compress_level=int(compress_level))
    return out.getvalue()


# ---------------------------------------------------------------------- one description, two renderers
@dataclass
class Series:
    """One data series of a :class:`PlotSpec`.

    Attributes
    ----------
    x, y : sequence of float
    label : str
        Legend entry (series with the same *group* toggle together in plotly).
    kind : {"line", "markers", "bar"}
    dash : {None, "dot", "dash"}
    color : str, optional
        A matplotlib/CSS colour name or ``#rrggbb``.
    hover : sequence of str, optional
        Per-point hover text (plotly), e.g. the mode label, frequency and damping.
    panel : int
        Which stacked panel (0 on top).
    group : str, optional
    """

    x: list
    y: list
    label: str = ""
    kind: str = "line"
    dash: str | None = None
    color: str | None = None
    hover: list | None = None
    panel: int = 0
    group: str | None = None


@dataclass
class Guide:
    """A horizontal line (a limit: dotted) or band (a criterion: shaded from *y* to *y1*) on a panel,
    labelled once.

    Attributes
    ----------
    y : float
    label : str
        One legend entry / annotation for the guide, however many lines it draws.
    y1 : float, optional
        The band's other edge (None: a line).
    panel : int
    dash : {"dot", "dash"}
    color : str
    mirror : bool
        A line also drawn at ``-y`` (a symmetric limit ``|q| <= y``), under the same one label.
    x0, x1 : float, optional
        Where a band starts and ends on the x axis (None: the panel's edge), e.g. after a step.
    """

    y: float
    label: str = ""
    y1: float | None = None
    panel: int = 0
    dash: str = "dot"
    color: str = "black"
    mirror: bool = False
    x0: float | None = None
    x1: float | None = None


@dataclass
class PlotSpec:
    """A plot described once, rendered by :meth:`to_matplotlib` (PNG, notebooks, docs) and by
    :meth:`to_plotly` (the interactive page: zoom, hover with values and units, series toggled from
    the legend). Panels share the x axis; labels carry their units.
    """

    title: str
    xlabel: str
    ylabels: list
    series: list = field(default_factory=list)
    guides: list = field(default_factory=list)
    ylog: bool = False
    xlog: bool = False
    height_per_panel: float = 2.6

    def to_matplotlib(self, ax=None):
        """The plot on matplotlib axes: new ones (a ``Figure`` returned) or the given *ax* (one
        ``Axes`` or a sequence, one per panel; its figure returned)."""
        n = len(self.ylabels)
        if ax is None:
            fig, axes = new_figure(n, 1, figsize=(9, 1.0 + self.height_per_panel * n), sharex=True, squeeze=False)
            axes = list(axes[:, 0])
        else:
            axes = list(ax) if isinstance(ax, (list, tuple)) or hasattr(ax, "__len__") else [ax]
            fig = axes[0].figure
        for s in self.series:
            a = axes[s.panel]
            ls = {"dot": ":", "dash": "--", None: "-"}[s.dash]
            if s.kind == "bar":
                a.bar(s.x, s.y, label=s.label or None, color=s.color, alpha=0.7)
            elif s.kind == "markers":
                a.plot(s.x, s.y, ".", ms=3, label=s.label or None, color=s.color)
            else:
                a.plot(s.x, s.y, ls, lw=1.1, label=s.label or None, color=s.color)
        for g in self.guides:
            a = axes[g.panel]
            if g.y1 is None:
                for k, y in enumerate((g.y, -g.y) if g.mirror else (g.y,)):
                    a.axhline(y, color=g.color, lw=0.9, ls=":" if g.dash == "dot" else "--",
                              label=(g.label or None) if k == 0 else None)
            elif g.x0 is None and g.x1 is None:
                a.axhspan(g.y, g.y1, color="tab:green", alpha=0.15, label=g.label or None)
            else:
                lo, hi = a.get_xlim() if (g.x0 is None or g.x1 is None) else (g.x0, g.x1)
                a.fill_between([lo if g.x0 is None else g.x0, hi if g.x1 is None else g.x1], g.y, g.y1,
                               color="tab:green", alpha=0.15, lw=0, label=g.label or None)
        for a, label in zip(axes, self.ylabels):
            a.set_ylabel(label)
            a.grid(True, alpha=0.3)
            if self.ylog:
                a.set_yscale("log")
            if self.xlog:
                a.set_xscale("log")
            if a.get_legend_handles_labels()[0]:
                a.legend(fontsize=7, ncol=2)
        axes[-1].set_xlabel(self.xlabel)
        axes[0].set_title(self.title)
        return fig

    def to_plotly(self) -> dict:
        """The plot as a plotly figure dict (JSON-ready): stacked panels sharing x."""
        n = len(self.ylabels)
        gap = 0.06
        height = (1.0 - gap * (n - 1)) / n
        layout = {"title": {"text": self.title, "font": {"size": 14}}, "height": int(120 + 230 * n),
                  "margin": {"l": 70, "r": 20, "t": 50, "b": 50}, "hovermode": "closest",
                  "legend": {"orientation": "h", "y": -0.08}, "shapes": []}
        for i, label in enumerate(self.ylabels):
            top = 1.0 - i * (height + gap)
            key = "yaxis" if i == 0 else f"yaxis{i + 1}"
            layout[key] = {"title": {"text": label}, "domain": [max(0.0, top - height), top],
                           **({"type": "log"} if self.ylog else {}), "anchor": "x"}
        layout["xaxis"] = {"title": {"text": self.xlabel}, "anchor": "y" if n == 1 else f"y{n}",
                           **({"type": "log"} if self.xlog else {})}
        data = []
        for s in self.series:
            axis = "y" if s.panel == 0 else f"y{s.panel + 1}"
            trace = {"x": _plain(s.x), "y": _plain(s.y), "name": s.label, "yaxis": axis, "xaxis": "x",
                     "showlegend": bool(s.label)}
            if s.group:
                trace["legendgroup"] = s.group
            if s.kind == "bar":
                trace.update(type="bar", opacity=0.7)
            else:
                trace.update(type="scatter", mode="markers" if s.kind == "markers" else "lines")
                style = {"width": 1.5, **({"dash": s.dash} if s.dash else {})}
                if s.color:
                    style["color"] = _css(s.color)
                trace["line" if s.kind == "line" else "marker"] = style if s.kind == "line" else \
                    {"size": 4, **({"color": _css(s.color)} if s.color else {})}
            if s.hover is not None:
                trace["text"] = list(s.hover)
                trace["hovertemplate"] = "%{text}<extra>%{fullData.name}</extra>"
            data.append(trace)
        for g in self.guides:
            yref = "y" if g.panel == 0 else f"y{g.panel + 1}"
            if g.y1 is None:
                for y in (g.y, -g.y) if g.mirror else (g.y,):
                    layout["shapes"].append({"type": "line", "xref": "paper", "x0": 0, "x1": 1, "yref": yref, "y0": y,
                                             "y1": y, "line": {"dash": g.dash, "width": 1, "color": _css(g.color)}})
            else:
                span = {"xref": "paper", "x0": 0, "x1": 1} if g.x0 is None and g.x1 is None else {
                    "xref": "x", "x0": g.x0 if g.x0 is not None else self._x_edge(min),
                    "x1": g.x1 if g.x1 is not None else self._x_edge(max)}
                layout["shapes"].append({"type": "rect", **span, "yref": yref, "y0": g.y, "y1": g.y1,
                                         "fillcolor": "rgba(44,160,44,0.15)", "line": {"width": 0}})
            if g.label:
                layout.setdefault("annotations", []).append(
                    {"xref": "paper", "x": 1.0, "xanchor": "right", "yref": yref, "y": g.y if g.y1 is None else g.y1,
                     "text": g.label, "showarrow": False, "font": {"size": 10, "color": "#555"}})
        return {"data": data, "layout": layout}

    def _x_edge(self, pick) -> float:
        """The smallest (*pick* = min) or largest x of all series (a band's open edge in plotly)."""
        values = [float(v) for s in self.series for v in s.x if math.isfinite(float(v))]
        return pick(values) if values else 0.0


def _plain(values) -> list:
    out = []
    for v in values:
        f = float(v)
        out.append(round(f, 6) if math.isfinite(f) else None)
    return out


_COLOURS = {"black": "#000000", "k": "#000000", "tab:blue": "#1f77b4", "tab:orange": "#ff7f0e", "tab:green": "#2ca02c",
            "tab:red": "#d62728", "tab:purple": "#9467bd", "tab:brown": "#8c564b", "tab:gray": "#7f7f7f",
            "0.5": "#808080"}


def _css(colour: str) -> str:
    return _COLOURS.get(colour, colour)
