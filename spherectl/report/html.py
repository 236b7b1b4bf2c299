"""The report's page: one self-contained HTML file, readable offline.

:func:`render_html` turns a :class:`~spherectl.report.Report` into ``index.html``: the summary
table on top (stages, onset speeds, controllers side by side, mobility limits, every criterion
with its verdict), then one section per stage with its tables and figures. Images are embedded
as base64 ``data:`` URIs (PNG, and the GIF animation), the style sheet is inline, and the page
has no scripts and loads nothing from the network.
"""

from __future__ import annotations

import base64
import datetime
import html
import math

from .._version import __version__
from ..fileio import flatten

__all__ = ["render_html", "format_value"]

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:0 auto;max-width:1100px;
padding:1em 2em;color:#222;line-height:1.4}
h1{margin-bottom:.2em}h2{border-bottom:2px solid #ddd;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;margin:.6em 0 1em 0;font-size:.92em}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:left;vertical-align:top}
th{background:#f3f3f3}td.num{text-align:right;font-variant-numeric:tabular-nums}
.pass{color:#176d2c;font-weight:bold}.fail{color:#b00020;font-weight:bold}.neutral{color:#666}
.reason{background:#fff0f0;border-left:4px solid #b00020;padding:.5em 1em;white-space:pre-wrap}
figure{margin:1em 0;display:inline-block;max-width:100%}figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.85em;color:#555}.meta{color:#555;font-size:.9em}
nav a{margin-right:1em}
"""


def format_value(value) -> str:
    """A number or value for the page: 4 significant digits for floats, ``inf``, ``-``."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return str(value)


def _e(value) -> str:
    return html.escape(format_value(value) if not isinstance(value, str) else value)


def _verdict(passed) -> str:
    if passed is None:
        return '<span class="neutral">compare</span>'
    return '<span class="pass">PASS</span>' if passed else '<span class="fail">FAIL</span>'


def _table(header, rows) -> str:
    out = ["<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>"]
    for row in rows:
        cells = []
        for cell in row:
            if isinstance(cell, _Raw):
                cells.append(f"<td>{cell.text}</td>")
            elif isinstance(cell, (int, float)) and not isinstance(cell, bool):
                cells.append(f'<td class="num">{_e(cell)}</td>')
            else:
                cells.append(f"<td>{_e(cell)}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


class _Raw:
    """Cell content that is already HTML."""

    def __init__(self, text: str):
        self.text = text


def _images(record) -> str:
    out = []
    for image in record.output.images:
        data = base64.b64encode(image.data).decode("ascii")
        out.append(f'<figure><img alt="{html.escape(image.title)}" src="data:{image.mime};base64,{data}">'
                   f"<figcaption>{html.escape(image.title)}</figcaption></figure>")
    return "\n".join(out)


# ---------------------------------------------------------------------- summary
def _stage_verdict(status: str, passed: bool, n_criteria: int) -> str:
    if status != "completed":
        return '<span class="fail">FAILED</span>'
    if n_criteria == 0:
        return '<span class="neutral">done (no criteria)</span>'
    return _verdict(passed)


def _summary(summary: dict) -> str:
    parts = ["<h2 id='summary'>Summary</h2>"]
    counts = {}
    for c in summary["criteria"]:
        counts[c["stage"]] = counts.get(c["stage"], 0) + 1
    parts.append(_table(["stage", "status", "verdict", "seconds", "reused from cache", "reason"], [
        (s["name"], s["status"], _Raw(_stage_verdict(s["status"], s["passed"], counts.get(s["name"], 0))),
         s["seconds"], s["cached"], s["reason"] or "") for s in summary["stages"]]))
    if "onsets" in summary:
        parts.append("<h3>Onset of instability of straight rolling</h3>")
        rows = []
        for mode, o in summary["onsets"].items():
            rows.append((mode, "none on the grid" if o is None else o["speed"], "-" if o is None else o["label"],
                         None if o is None else o["frequency_rad_s"]))
        parts.append(_table(["tilt mode", "first onset speed [m/s]", "mode", "frequency at onset [rad/s]"], rows))
    ctrl = summary.get("controllers", {})
    if ctrl:
        parts.append("<h3>Controllers</h3>")
        names = list(ctrl)
        keys = []
        for c in ctrl.values():
            for section in ("tracking", "limits"):
                for k in c.get(section, {}):
                    if (section, k) not in keys:
                        keys.append((section, k))
        rows = [("status", *[_Raw("available") if "unavailable" not in ctrl[n] else
                             _Raw(f'<span class="fail">unavailable</span>: {html.escape(ctrl[n]["unavailable"])}')
                             for n in names])]
        rows.append(("stabilised speed range [m/s] (frozen speed, continuous and discrete)",
                     *[_range(ctrl[n]) for n in names]))
        for section, k in keys:
            rows.append((f"{section}: {k}", *[ctrl[n].get(section, {}).get(k) for n in names]))
        scen = []
        for c in ctrl.values():
            scen += [s for s in c.get("scenarios", {}) if s not in scen]
        for s in scen:
            rows.append((f"scenario {s}", *[_Raw(_verdict(ctrl[n]["scenarios"][s]["passed"]))
                                            if s in ctrl[n].get("scenarios", {}) else "-" for n in names]))
        parts.append(_table(["figure", *[ctrl[n].get("label", n) for n in names]], rows))
    if "mobility" in summary:
        parts.append("<h3>Mobility limits (thesis 2.6)</h3>")
        parts.append(_table(["figure", "value"], list(summary["mobility"].items())))
    parts.append("<h3>Criteria</h3>")
    parts.append(_table(["stage", "criterion", "what must hold", "verdict"],
                        [(c["stage"], c["name"], c["criterion"], _Raw(_verdict(c["passed"])))
                         for c in summary["criteria"]]))
    return "\n".join(parts)


def _range(c: dict):
    if "unavailable" in c:
        return "-"
    r = c.get("stabilised_speed_range_m_s")
    scan = c.get("scan_m_s")
    text = "none" if r is None else f"{r[0]:.4g} to {r[1]:.4g}"
    if scan:
        text += f" (scan {scan[0]:g} to {scan[1]:.4g} m/s, {scan[2]} speeds)"
    return text


# ---------------------------------------------------------------------- stages
def _model(data: dict) -> str:
    rows = [(k, v if not isinstance(v, list) else format_value(v), data["units"].get(k, ""))
            for k, v in data["parameters"].items()]
    return (_table(["parameter", "value", "unit"], rows) + "<h3>Derived</h3>"
            + _table(["quantity", "value"], list(data["derived"].items())))


def _mobility(data: dict) -> str:
    return _table(["limit", "value"], list(data["limits"].items()))


def _checks(data: dict) -> str:
    out = [f"<p class='meta'>mode: {html.escape(data['mode'])}</p>"]
    for c in data["checks"]:
        out.append(f"<h3>{html.escape(c['name'])} {_verdict(c['passed'])}</h3><p>{html.escape(c['description'])}</p>")
        out.append(_table(["figure", "value"], list(flatten(c["figures"]))))
    return "\n".join(out)


def _scenarios(data: dict) -> str:
    if not data["run"]:
        return "<p>Not run in this configuration (thesis_scenarios = false).</p>"
    out = []
    for s in data["scenarios"]:
        out.append(f"<h3>{html.escape(s['scenario'])}: {html.escape(s['title'])} (thesis {html.escape(s['thesis'])})"
                   f"</h3><p class='meta'>run {html.escape(s['status'])}: {html.escape(s['reason'])}</p>")
        out.append(_table(["figure", "measured", "unit", "reference", "source", "verdict"], [
            (f["name"], f["value"], f["unit"], f["reference"], f["source"],
             _Raw("-" if f["reference"] is None else _verdict(f["passed"]))) for f in s["figures"]]))
    return "\n".join(out)


def _sweep(data: dict) -> str:
    a, b, n = data["speeds_m_s"]
    out = [f"<p class='meta'>speeds {a:g} to {b:g} m/s, {n} points; servo kp = {data['servo_gains']['kp']:g} "
           f"N m/rad, kd = {data['servo_gains']['kd']:g} N m s/rad</p>"]
    for mode, entry in data["tilt_modes"].items():
        out.append(f"<h3>tilt {html.escape(mode)}</h3>")
        out.append(_table(["onset speed [m/s]", "direction", "mode", "frequency [rad/s]"], [
            (o["speed"], o["direction"], o["label"], o["frequency_rad_s"]) for o in entry["onsets"]])
            if entry["onsets"] else "<p>No onset on the grid.</p>")
        out.append(f"<p>growth rate at {b:g} m/s: {_e(entry['growth_rate_at_highest_speed'])} 1/s; stable at "
                   f"{a:g} m/s: {_e(entry['stable_at_lowest_speed'])}</p>")
        first = entry["first_loss"]
        if first:
            out.append(f"<p>Shape of the {html.escape(first['label'])} mode at {first['speed']:.6g} m/s "
                       "(eigenvector, largest component 1):</p>")
            out.append(_table(["state", "modulus", "phase [deg]"], [(k, v[0], v[1]) for k, v in first["shape"].items()]))
    return "\n".join(out)


def _controller(data: dict) -> str:
    out = []
    d = data.get("design")
    if d:
        out.append(_table(["design", "value"], list(d.items())))
    if data.get("margin_summary"):
        rows = [(k, v["min_phase_margin_deg"], v["min_disk_margin"]) for k, v in data["margin_summary"].items()]
        out.append("<h3>Loop margins (least over the grid speeds, each loop broken at the plant input)</h3>")
        out.append(_table(["input", "least phase margin [deg]", "least disk margin"], rows))
    if data.get("solver"):
        out.append("<h3>Solver statistics per scenario (its last run)</h3>")
        out.append(_table(["scenario", "steps", "fallbacks", "median solve [ms]", "95th percentile [ms]", "max [ms]",
                           "fallback reasons"],
                          [(k, v["steps"], v["fallbacks"], 1e3 * v["median_s"], 1e3 * v["p95_s"], 1e3 * v["max_s"],
                            "; ".join(f"{r} ({c})" for r, c in v["fallback_reasons"].items()) or "none")
                           for k, v in data["solver"].items()]))
    ver = data.get("verification")
    if ver:
        out.append(f"<h3>Closed-loop verification on the nonlinear model: {html.escape(ver['controller'])}</h3>")
        for s in ver["scenarios"]:
            out.append(f"<h4>{html.escape(s['name'])} {_verdict(s['passed'])}</h4><p>{html.escape(s['description'])}."
                       f" Criterion: {html.escape(s['criterion'])}</p>")
            out.append(_table(["metric", "value"], list(flatten(s["metrics"]))))
    return "\n".join(out)


_RENDERERS = {"model": _model, "mobility": _mobility, "checks": _checks, "scenarios": _scenarios, "sweep": _sweep,
              "lqr": _controller, "mpc": _controller}


def render_html(report, summary: dict) -> str:
    """The page for *report* (a :class:`~spherectl.report.Report`) with its *summary*
    (:func:`~spherectl.report.summarise`)."""
    p = report.params
    when = datetime.datetime.now().isoformat(timespec="seconds")
    nav = " ".join(f'<a href="#{r.name}">{html.escape(r.name)}</a>' for r in report.records)
    verdict = _verdict(summary["all_passed"])
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        "<title>spherectl report</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>spherectl report {verdict}</h1>",
        f"<p class='meta'>spherectl {html.escape(__version__)}, written {when}; robot: total mass "
        f"{p.total_mass:g} kg, shell radius {p.shell_radius:g} m, pendulum offset {p.pendulum_offset:g} m. "
        f"This run: {report.wall_seconds:.1f} s; computed {html.escape(', '.join(report.ran) or 'none')}; reused "
        f"{html.escape(', '.join(report.reused) or 'none')}.</p>",
        f"<nav>{nav}</nav>",
        _summary(summary),
    ]
    for r in report.records:
        n = len(r.output.criteria) if r.output else 0
        parts.append(f"<h2 id='{r.name}'>{html.escape(r.name)}: {html.escape(r.title)} "
                     f"{_stage_verdict(r.status, r.passed, n)}</h2>")
        parts.append(f"<p class='meta'>{html.escape(r.status)} in {r.seconds:.2f} s"
                     f"{' (reused from the cache)' if r.cached else ''}</p>")
        if r.status != "completed":
            parts.append(f"<div class='reason'>stage failed: {html.escape(r.reason)}</div>")
            continue
        parts.append(_RENDERERS.get(r.name, lambda d: _table(["key", "value"], list(flatten(d))))(r.output.data))
        parts.append(_images(r))
    parts.append("</body></html>")
    return "\n".join(parts)
