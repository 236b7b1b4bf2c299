"""Two robots' reports side by side: ``spherectl report --compare DIR_A DIR_B --out DIR``.

:func:`compare_reports` reads the two ``report.json`` files and lines up what the summary of each
answers: the parameters, the onset speeds of straight rolling per tilt mode, each controller's
stabilised speed range, tracking and limit figures, the mobility limits and every criterion's
verdict. A row differs when its values are not equal (numbers: relative difference above 1e-9);
:func:`render_comparison` highlights those rows, :func:`write_comparison` writes
``compare.html`` (self-contained, no scripts) and ``compare.json`` atomically.
"""

from __future__ import annotations

import datetime
import html
import json
import math
from pathlib import Path

from ..exceptions import ParameterError
from ..fileio import atomic_write_bytes, atomic_write_json
from .html import format_value

__all__ = ["compare_reports", "render_comparison", "write_comparison"]


def _load(folder) -> dict:
    path = Path(folder) / "report.json"
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise ParameterError(f"--compare {str(folder)!r}: no report there ({path.name}: {exc.strerror}); run "
                             "`spherectl report --out DIR` first") from None
    except json.JSONDecodeError as exc:
        raise ParameterError(f"--compare {str(folder)!r}: {path.name} is not JSON ({exc.msg})") from None
    if data.get("format") != "spherectl.report":
        raise ParameterError(f"--compare {str(folder)!r}: {path.name} is not a spherectl report")
    return data


def _differs(a, b) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool) \
            and not isinstance(b, bool):
        if math.isnan(a) and math.isnan(b):
            return False
        return abs(a - b) > 1e-9 * max(abs(a), abs(b), 1e-300) if a != b else False
    return a != b


def compare_reports(dir_a, dir_b) -> dict:
    """The rows of the comparison: ``{"a", "b", "sections": [{"title", "rows": [{"name", "unit", "a",
    "b", "differs"}]}], "differences"}``."""
    a, b = _load(dir_a), _load(dir_b)
    sa, sb = a["summary"], b["summary"]
    sections = []

    def section(title, rows):
        out = [{"name": n, "unit": u, "a": va, "b": vb, "differs": _differs(va, vb)} for n, u, va, vb in rows]
        sections.append({"title": title, "rows": out})

    units = a.get("stages", {}).get("model", {}).get("data", {}).get("units", {})
    pa, pb = a["parameters"], b["parameters"]
    section("parameters", [(k, units.get(k, ""), pa.get(k), pb.get(k)) for k in dict.fromkeys([*pa, *pb])])
    rows = []
    for mode in dict.fromkeys([*sa.get("onsets", {}), *sb.get("onsets", {})]):
        oa, ob = sa.get("onsets", {}).get(mode), sb.get("onsets", {}).get(mode)
        rows.append((f"{mode}: first onset speed", "m/s", oa and oa["speed"], ob and ob["speed"]))
        rows.append((f"{mode}: mode at onset", "", oa and oa["label"], ob and ob["label"]))
    section("onset of instability of straight rolling", rows)
    for name in dict.fromkeys([*sa.get("controllers", {}), *sb.get("controllers", {})]):
        ca, cb = sa["controllers"].get(name, {}), sb["controllers"].get(name, {})
        rows = [("stabilised speed range", "m/s", ca.get("stabilised_speed_range_m_s"),
                 cb.get("stabilised_speed_range_m_s"))]
        for part in ("tracking", "limits"):
            for k in dict.fromkeys([*ca.get(part, {}), *cb.get(part, {})]):
                rows.append((k, _unit(k), ca.get(part, {}).get(k), cb.get(part, {}).get(k)))
        for k in dict.fromkeys([*ca.get("scenarios", {}), *cb.get("scenarios", {})]):
            rows.append((f"scenario {k} passed", "", ca.get("scenarios", {}).get(k, {}).get("passed"),
                         cb.get("scenarios", {}).get(k, {}).get("passed")))
        section(f"controller {name.upper()}", rows)
    ma, mb = sa.get("mobility", {}), sb.get("mobility", {})
    section("mobility limits (thesis 2.6)", [(k, _unit(k), ma.get(k), mb.get(k)) for k in dict.fromkeys([*ma, *mb])])
    crit_a = {(c["stage"], c["name"]): _verdict(c) for c in sa.get("criteria", [])}
    crit_b = {(c["stage"], c["name"]): _verdict(c) for c in sb.get("criteria", [])}
    section("criteria", [(f"{s}: {n}", "", crit_a.get((s, n), "-"), crit_b.get((s, n), "-"))
                         for s, n in dict.fromkeys([*crit_a, *crit_b])])
    return {"a": str(dir_a), "b": str(dir_b), "sections": sections,
            "differences": sum(r["differs"] for s in sections for r in s["rows"])}


def _verdict(c: dict) -> str:
    if c.get("not_applicable"):
        return f"not applicable: {c['not_applicable']}"
    return {True: "PASS", False: "FAIL", None: "compare"}[c["passed"]]


def _unit(key: str) -> str:
    for suffix, unit in (("_m_s", "m/s"), ("_nm", "N m"), ("_deg", "deg"), ("_s", "s"), ("_pct", "%"),
                         ("_ms", "ms"), ("_ratio", "1"), ("_fraction", "1"), ("_step", "m")):
        if key.endswith(suffix):
            return unit
    return ""


def render_comparison(comparison: dict) -> str:
    """The comparison as one self-contained HTML page, differing rows highlighted."""
    e = html.escape
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8"><title>spherectl report comparison'
             "</title><style>body{font-family:system-ui,sans-serif;max-width:1100px;margin:0 auto;padding:1em 2em}"
             "table{border-collapse:collapse;margin:.5em 0 1.5em}th,td{border:1px solid #ccc;padding:.2em .6em}"
             "th{background:#f3f3f3}tr.diff td{background:#fff3c4}td.num{text-align:right}"
             "</style></head><body>",
             f"<h1>Two robots side by side</h1><p>A: <code>{e(comparison['a'])}</code>; B: "
             f"<code>{e(comparison['b'])}</code>. {comparison['differences']} row(s) differ (highlighted). "
             f"Written {datetime.datetime.now().isoformat(timespec='seconds')}.</p>"]
    for s in comparison["sections"]:
        parts.append(f"<h2>{e(s['title'])}</h2><table><tr><th>figure</th><th>unit</th><th>A</th><th>B</th></tr>")
        for r in s["rows"]:
            cells = "".join(f"<td class='num'>{e(format_value(v))}</td>" for v in (r["a"], r["b"]))
            mark = ' class="diff"' if r["differs"] else ""
            parts.append(f"<tr{mark}><td>{e(r['name'])}</td>"
                         f"<td>{e(r['unit'])}</td>{cells}</tr>")
        parts.append("</table>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_comparison(dir_a, dir_b, out) -> tuple[Path, Path]:
    """Write ``compare.html`` and ``compare.json`` of :func:`compare_reports` into *out*."""
    comparison = compare_reports(dir_a, dir_b)
    out = Path(out)
    page = atomic_write_bytes(out / "compare.html", render_comparison(comparison).encode("utf-8"))
    data = atomic_write_json(out / "compare.json", comparison, indent=1)
    return page, data
