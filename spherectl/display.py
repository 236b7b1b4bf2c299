"""Short text and HTML faces of result objects, for a terminal and a notebook.

A result's ``repr`` is one line (what it is, its size, its verdict), never its arrays; its
``_repr_html_`` a small table that Jupyter shows in place of the repr. :func:`one_line` and
:func:`html_table` are the two helpers the result classes use.
"""

from __future__ import annotations

import html

__all__ = ["one_line", "html_table"]


def one_line(kind: str, **fields) -> str:
    """``kind(a=1, b='x')`` with the fields that are not None; floats to 4 significant digits."""
    parts = []
    for k, v in fields.items():
        if v is None:
            continue
        parts.append(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v!r}")
    return f"{kind}({', '.join(parts)})"


def html_table(title: str, rows, header=("", "")) -> str:
    """A small HTML table: *title* as its caption, *rows* of cells (escaped; floats to 4 digits)."""
    def cell(v):
        return html.escape(f"{v:.4g}" if isinstance(v, float) else str(v))

    head = "".join(f"<th style='text-align:left'>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td style='text-align:left'>{cell(c)}</td>" for c in row) + "</tr>"
                   for row in rows)
    return f"<table><caption style='text-align:left'><b>{html.escape(title)}</b></caption><tr>{head}</tr>{body}</table>"
