"""One figure helper for every plot: matplotlib's object-oriented API, never pyplot.

:func:`new_figure` makes a :class:`matplotlib.figure.Figure` that belongs to no pyplot state
machine, so spherectl never switches the user's backend, never leaves figures open, and works
the same in a script, on a headless server and in a notebook (a notebook shows a returned
``Figure`` itself). :func:`save_figure` writes it atomically (:func:`spherectl.fileio.atomic_path`),
:func:`figure_bytes` encodes it for a page that embeds its images.

The plot functions of spherectl follow one convention: ``plot_x(..., path=None)`` returns the
``Figure``, or, given a path, writes it there and returns the path.
"""

from __future__ import annotations

import io
from pathlib import Path

from .fileio import atomic_path

__all__ = ["new_figure", "save_figure", "figure_bytes", "figure_or_file"]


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


def figure_bytes(fig, *, fmt: str = "png", dpi: int = 100, tight: bool = True, palette: int | None = None) -> bytes:
    """*fig* encoded as *fmt* (for pages that embed their images).

    *palette*: for a PNG, quantise to at most that many colours (Pillow, a matplotlib dependency):
    line plots look the same at about a third of the bytes (measured over the report's figures)."""
    if tight:
        fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi)
    if palette is None or fmt != "png":
        return buf.getvalue()
    from PIL import Image  # heavy (Pillow): only where a page's PNG is compacted

    buf.seek(0)
    out = io.BytesIO()
    Image.open(buf).convert("RGB").quantize(colors=int(palette), method=Image.Quantize.MEDIANCUT).save(
        out, format="PNG", optimize=True)
    return out.getvalue()
