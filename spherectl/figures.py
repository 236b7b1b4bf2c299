"""One figure helper for every plot: matplotlib's object-oriented API, never pyplot.

:func:`new_figure` makes a :class:`matplotlib.figure.Figure` that belongs to no pyplot state
machine, so spherectl never switches the user's backend, never leaves figures open, and works
the same in a script, on a headless server and in a notebook (a notebook shows a returned
``Figure`` itself). :func:`save_figure` writes it atomically (a temporary name beside the target,
then a rename).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["new_figure", "save_figure", "figure_bytes"]


def new_figure(nrows: int = 1, ncols: int = 1, *, figsize=(8, 5), **subplot_kw):
    """A new ``(Figure, axes)`` pair, as :func:`matplotlib.pyplot.subplots` returns, without pyplot.

    Parameters
    ----------
    nrows, ncols : int
        The grid of axes; ``axes`` is one ``Axes`` for 1 x 1, else an array (``squeeze`` as pyplot).
    figsize : tuple of float
        [inch].
    **subplot_kw
        Passed to :meth:`matplotlib.figure.Figure.subplots` (``sharex``, ``subplot_kw``, ...).
    """
    from matplotlib.figure import Figure  # heavy (0.2 s): only where a plot is made

    fig = Figure(figsize=figsize)
    axes = fig.subplots(nrows, ncols, **subplot_kw)
    return fig, axes


def save_figure(fig, path: str | Path, *, dpi: int = 100, tight: bool = True) -> Path:
    """Write *fig* to *path* atomically (format from the suffix; parent folders created); return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    if tight:
        fig.tight_layout()
    try:
        fig.savefig(tmp, dpi=dpi)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def figure_bytes(fig, *, fmt: str = "png", dpi: int = 100, tight: bool = True) -> bytes:
    """*fig* encoded as *fmt* (for pages that embed their images)."""
    import io

    if tight:
        fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi)
    return buf.getvalue()
