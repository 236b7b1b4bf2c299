"""The report's page: one self-contained HTML file, readable offline.

:func:`render_html` turns a :class:`~spherectl.report.Report` into ``index.html``: the summary
table on top (stages, onset speeds, controllers side by side, mobility limits, every criterion
with its verdict), then one section per stage with its tables and figures. Images are embedded
as base64 ``data:`` URIs (PNG, and the GIF animation), the style sheet is inline. Interactive
figures (the 3D replays, :mod:`spherectl.simulation.replay`) are drawn by plotly.js, embedded
once in the page's head from the installed ``plotly`` package; the page loads nothing from the
network and opens from the file.
"""

from __future__ import annotations

import base64
import datetime
import html
import math

from .._version import __version__
from ..fileio import flatten
from ..simulation.replay import REPLAY_MIME, plotly_script, replay_html
from .plots import mpc_solve_time_spec, verification_spec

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
figure{margin:1em 0;display:inline-block;max-width:100%}figure.interactive{display:block;width:100%}figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.85em;color:#555}.meta{color:#555;font-size:.9em}
nav a{margin-right:1em}details{margin:.5em 0 1em}details>summary{cursor:pointer;color:#0645ad;font-weight:600}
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


def _verdict(passed, not_applicable: str | None = None) -> str:
    if not_applicable:
        return f'<span class="neutral">not applicable: {html.escape(not_applicable)}</span>'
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


def _images(record, *, interactive: bool) -> str:
    out = []
    for image in record.output.images:
        if (image.mime == REPLAY_MIME) != interactive:
            continue
        if image.mime == REPLAY_MIME:
            out.append(f'<figure class="interactive" id="fig_{record.name}_{image.name}">'
                       f'{replay_html(image.data, f"plot_{record.name}_{image.name}")}'
                       f"<figcaption>{html.escape(image.title)}</figcaption></figure>")
            continue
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
                        [(c["stage"], c["name"], c["criterion"], _Raw(_verdict(c["passed"], c.get("not_applicable"))))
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


# ---------------------------------------------------------------------- answers (the README's results table)
def _answers(records) -> str:
    """The one-screen answer to each question of the README's results table, from this run."""
    by = {r.name: r.output.data for r in records if r.status == "completed" and r.output}
    crit = {(r.name, c["name"]): c for r in records if r.output for c in r.output.criteria}
    rows = []

    def row(question, answer, verdict, where):
        rows.append((question, _Raw(answer), _Raw(verdict), where))

    def v(*keys):
        cs = [crit[k] for k in keys if k in crit]
        if not cs:
            return _verdict(None)
        na = [c for c in cs if c.get("not_applicable")]
        if len(na) == len(cs):
            return _verdict(None, na[0]["not_applicable"])
        return _verdict(all(c["passed"] is not False for c in cs if not c.get("not_applicable")))

    missing = "<span class='neutral'>stage did not complete</span>"
    checks = {c["name"]: c for c in by.get("checks", {}).get("checks", [])}
    if "pendulum_period" in checks:
        f = checks["pendulum_period"]["figures"]
        row("pendulum period, thesis 5.3.1 (quoted 2.40 s)",
            f"{f['measured_period_s']:.6g} s; amplitude-corrected formula {f['amplitude_corrected_formula_s']:.6g} s "
            f"({f['relative_error_vs_amplitude_corrected']:.1g})",
            v(("checks", "check pendulum_period (closed form)"), ("checks", "check pendulum_period (thesis 2.40 s)")),
            "checks")
    if "energy_conservation" in checks:
        f = checks["energy_conservation"]["figures"]
        row(f"energy drift, undamped 3D motion over {f['duration_s']:g} s", f"{f['max_relative_energy_drift']:.2g} "
            "relative", v(("checks", "check energy_conservation")), "checks")
    if "small_oscillations" in checks:
        f = checks["small_oscillations"]["figures"]
        err = max(f["pitch_wobble"]["relative_error"], f["sideways_rocking"]["relative_error"])
        row("small oscillations at rest against hand-derived closed forms",
            f"pitch {f['pitch_wobble']['closed_form_rad_s']:.6g} rad/s, rocking "
            f"{f['sideways_rocking']['closed_form_rad_s']:.6g} rad/s, error {err:.1g}",
            v(("checks", "check small_oscillations")), "checks")
    if "errata_effects" in checks:
        f = checks["errata_effects"]["figures"]
        row("what the thesis errata change", f"pendulum c.o.m. off by "
            f"{1e3 * f['pendulum_inertia']['max_pendulum_com_deviation_m']:.3g} mm (inertia frame) and "
            f"{1e3 * f['spin_damping']['max_pendulum_com_deviation_m']:.3g} mm (spin damping)",
            v(("checks", "check errata_effects")), "checks")
    sweep = by.get("sweep")
    if sweep:
        parts = []
        for mode, e in sweep["tilt_modes"].items():
            o = e["first_loss"]
            parts.append(f"{html.escape(mode)} " + ("none on the grid" if o is None else
                                                    f"{o['speed']:.4g} m/s ({html.escape(o['label'])})"))
        row("nutation onset speed of straight rolling", ", ".join(parts), _verdict(None), "sweep")
    else:
        row("nutation onset speed of straight rolling", missing, _verdict(None), "sweep")
    row("which load drives it", "<span class='neutral'>not computed by the report: "
        "<code>python analyses/nutation_sweep.py --out DIR</code></span>", _verdict(None), "-")
    scen = {x["scenario"]: x for x in by.get("scenarios", {}).get("scenarios", [])}
    if "nutation" in scen:
        f = {x["name"]: x["value"] for x in scen["nutation"]["figures"]}
        row("nutation scenario (1 deg lean, -10 N m): the axle flips",
            f"passes 45 deg at {_e(f.get('time_axle_45deg'))} s, the vertical at {_e(f.get('time_axle_vertical'))} s "
            "(thesis: 1.0-2.5 s with an unstated torque); replayed in 3D below", _verdict(None), "scenarios")
    for name, label in (("lqr", "gain-scheduled LQR"), ("mpc", "linear MPC")):
        r = next((x for x in records if x.name == name), None)
        if r is None:
            continue
        if name not in by:
            row(label, f"<span class='fail'>unavailable</span>: {html.escape(r.reason)}", _verdict(False), name)
            continue
        c = by[name]["controller"]
        passed = [k for k, x in c["scenarios"].items() if x["passed"]]
        rng = c["stabilised_speed_range_m_s"]
        text = (f"frozen-speed closed loop stable {_e(rng[0])} to {_e(rng[1])} m/s; " if rng else "no stable speed; ")
        text += f"{len(passed)} of {len(c['scenarios'])} nonlinear verification scenarios pass"
        if name == "mpc" and by[name].get("limit_scenarios"):
            ls = by[name]["limit_scenarios"]
            kept = sum(bool(x["mpc"]["hard_limits_honoured"]) for x in ls.values())
            broke = sum(not x["lqr"]["hard_limits_honoured"] for x in ls.values())
            tilt = max(x["mpc"]["peak_tilt_deg"] for x in ls.values())
            pitch = max(x["mpc"]["peak_pendulum_pitch_deg"] for x in ls.values())
            lim = by[name]["design"]["limits"]
            text += (f"; limit scenarios: the MPC keeps the hard limits in {kept} of {len(ls)} (the LQR breaks them "
                     f"in {broke}): peak tilt {tilt:.4g} deg (limit {lim['tilt_deg']:g}), pendulum pitch "
                     f"{pitch:.4g} deg (limit {lim['pendulum_pitch_deg']:g})")
        if name == "mpc":
            t = c["tracking"]
            text += (f"; solve median up to {t['solver_max_median_solve_ms']:.3g} ms, p95 up to "
                     f"{t['solver_max_p95_solve_ms']:.3g} ms, fallbacks {html.escape(t['solver_fallbacks'])}")
        row(label, text, _verdict(r.passed), name)
    mob = by.get("mobility", {}).get("limits")
    if mob:
        row("steepest incline / tallest step from rest", f"{mob['max_incline_deg']:.3g} deg / "
            f"{100 * mob['max_step']:.3g} cm", _verdict(None), "mobility")
    nl = by.get("mpc", {}).get("nonlinear")
    if nl:
        scen = nl["verification"]["scenarios"]
        stats = list(nl["solver"].values())
        steps, fallbacks = sum(x["steps"] for x in stats), sum(x["fallbacks"] for x in stats)
        row("nonlinear MPC", f"{sum(x['passed'] for x in scen)} of {len(scen)} verification scenarios pass "
            f"({html.escape(', '.join(x['name'] for x in scen))}); solve median up to "
            f"{1e3 * max(x['median_s'] for x in stats):.3g} ms, p95 up to {1e3 * max(x['p95_s'] for x in stats):.3g} ms "
            f"(sample period {1e3 / nl['design']['sample_rate_hz']:g} ms), fallbacks {fallbacks} of {steps}",
            _verdict(all(x["passed"] for x in scen) and fallbacks == 0), "mpc")
    for question, command in (("CMG climbs, prototype preset", "spherectl mobility --preset prototype --out DIR"),
                              *([] if nl else [("nonlinear MPC",
                                                "spherectl design mpc controllers/nmpc_track.toml --out DIR")]),
                              ("LQR and MPC under +-20 % parameter samples",
                               "python analyses/robustness.py --out DIR")):
        row(question, f"<span class='neutral'>not computed by the report: <code>{html.escape(command)}</code></span>",
            _verdict(None), "-")
    return _table(["question (README results table)", "answer (this robot, this run)", "verdict", "stage"], rows)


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
             _Raw("-" if f["reference"] is None else _verdict(f["passed"], f.get("not_applicable"))))
            for f in s["figures"]]))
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
        out.append(_solver_table(data["solver"]))
    if data.get("limit_scenarios"):
        lim = d.get("limits", {}) if d else {}
        out.append("<h3>Limit scenarios: the MPC beside the saturated LQR (the figures show the limits dotted)</h3>")
        cols = [("peak_tilt_deg", "tilt_deg"), ("peak_pendulum_pitch_deg", "pendulum_pitch_deg"),
                ("peak_drive_torque_rate_nm_s", "drive_torque_rate"), ("peak_tilt_torque_rate_nm_s", "tilt_torque_rate")]
        rows = [("limit", "-", *[lim.get(k) for _, k in cols], "-")]
        for name, pair in data["limit_scenarios"].items():
            for ctrl in ("lqr", "mpc"):
                m = pair[ctrl]
                rows.append((name, ctrl.upper(), *[m.get(k) for k, _ in cols],
                             _Raw(_verdict(bool(m.get("hard_limits_honoured"))))))
        out.append(_table(["scenario", "controller", "peak tilt [deg]", "peak pendulum pitch [deg]",
                           "peak drive torque rate [N m/s]", "peak tilt torque rate [N m/s]", "hard limits honoured"],
                          rows))
    out.append(_verification(data.get("verification")))
    nl = data.get("nonlinear")
    if nl:
        out.append(f"<h3>Nonlinear MPC ({html.escape(nl['design']['design_file'])}), a short run: "
                   f"{nl['seconds']:.1f} s of this stage</h3>")
        out.append(_table(["design", "value"], list(nl["design"].items())))
        out.append(_solver_table(nl["solver"]))
        out.append(_verification(nl["verification"]))
    return "\n".join(out)


def _solver_table(solver: dict) -> str:
    return "<h3>Solver statistics per scenario (its last run)</h3>" + _table(
        ["scenario", "steps", "fallbacks", "median solve [ms]", "95th percentile [ms]", "max [ms]",
         "steps over the sample period", "fallback reasons"],
        [(k, v["steps"], v["fallbacks"], 1e3 * v["median_s"], 1e3 * v["p95_s"], 1e3 * v["max_s"],
          f"{100 * v['share_over_sample_period']:.3g} %" if v["steps"] else "-",
          "; ".join(f"{r} ({c})" for r, c in v["fallback_reasons"].items()) or "none") for k, v in solver.items()])


def _verification(ver) -> str:
    if not ver:
        return ""
    out = [f"<h3>Closed-loop verification on the nonlinear model: {html.escape(ver['controller'])}</h3>"]
    for s in ver["scenarios"]:
        out.append(f"<h4>{html.escape(s['name'])} {_verdict(s['passed'])}</h4><p>{html.escape(s['description'])}."
                   f" Criterion: {html.escape(s['criterion'])}</p>")
        out.append(_mismatch_grid(s["metrics"]) if s["name"] == "mismatch" else
                   _table(["metric", "value"], list(flatten(s["metrics"]))))
    return "\n".join(out)


def _mismatch_grid(metrics: dict) -> str:
    """The parameter corners as a grid: one row per corner, one column per figure (with units)."""
    corners = {k: v for k, v in metrics.items() if isinstance(v, dict)}
    if not corners:
        return _table(["metric", "value"], list(flatten(metrics)))
    columns = list(dict.fromkeys(k for v in corners.values() for k in v))
    head = ["corner (masses, inertias, dampers)"] + [_with_unit(c) for c in columns]
    rows = [(k.replace("_", " "), *[_Raw(_verdict(v.get(c))) if isinstance(v.get(c), bool) else v.get(c)
                                    for c in columns]) for k, v in corners.items()]
    rest = {k: v for k, v in metrics.items() if k not in corners}
    return (f"<p>{_e(rest.get('stable_corners'))} of {_e(rest.get('corners'))} corners stable.</p>"
            + _table(head, rows))


def _with_unit(key: str) -> str:
    for suffix, unit in (("_m_s", "m/s"), ("_nm", "N m"), ("_deg", "deg"), ("_pct", "%"), ("_s", "s")):
        if key.endswith(suffix):
            return f"{key[:-len(suffix)].replace('_', ' ')} [{unit}]"
    return key.replace("_", " ")


_RENDERERS = {"model": _model, "mobility": _mobility, "checks": _checks, "scenarios": _scenarios, "sweep": _sweep,
              "lqr": _controller, "mpc": _controller}


def _key_plot(records) -> str:
    """The key plot under the answers: the LQR's frozen-speed scan (open loop against closed loop)."""
    for r in records:
        if r.name == "lqr" and r.output:
            for image in r.output.images:
                if image.name == "stability_scan":
                    data = base64.b64encode(image.data).decode("ascii")
                    return (f'<figure><img alt="key plot: {html.escape(image.title)}" src="data:{image.mime};base64,'
                            f'{data}"><figcaption>{html.escape(image.title)}: the nutation mode is unstable in open '
                            "loop from a walking pace on; the LQR stabilises it</figcaption></figure>")
    return ""


def _interactive_figure(spec, div_id: str, caption: str) -> str:
    fig = spec.to_plotly()
    return (f'<figure class="interactive" id="fig_{div_id}">{replay_html(fig, div_id, height=fig["layout"]["height"])}'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def _controllers_overlaid(records) -> str:
    """The verification runs with the LQR and the MPC overlaid (limits dotted, criterion bands
    shaded) and the MPC's solve-time histograms: interactive, under the MPC stage."""
    by = {r.name: r.output.data for r in records if r.status == "completed" and r.output}
    runs = {label: by[name].get("series", {}) for name, label in (("lqr", "LQR"), ("mpc", "MPC")) if name in by}
    if by.get("mpc", {}).get("nonlinear"):
        runs["NMPC"] = by["mpc"]["nonlinear"]["series"]
    if not runs:
        return ""
    limits = by.get("mpc", {}).get("design", {}).get("limits", {})
    if not limits and "lqr" in by:
        drive, tilt = by["lqr"]["design"]["torque_limits_nm"]
        limits = {"drive_torque": drive, "tilt_torque": tilt}  # the LQR file's; the state limits are the MPC file's
    out = [f"<h3>Verification runs, {' and '.join(runs)} overlaid (interactive: zoom, hover, click the legend)</h3>"]
    for name in dict.fromkeys(n for r in runs.values() for n in r):
        these = {label: r[name] for label, r in runs.items() if name in r}
        out.append(_interactive_figure(verification_spec(name, these, limits), f"overlay_{name}",
                                       f"{name}: {', '.join(these)}"))
    if by.get("mpc", {}).get("solve_time_histograms"):
        out.append(_interactive_figure(mpc_solve_time_spec(by["mpc"]), "solve_times",
                                       "solve time per step of the linear and the nonlinear MPC, per scenario"))
    return "\n".join(out)


def _interactive(report) -> bool:
    return any(i.mime == REPLAY_MIME for r in report.records if r.output for i in r.output.images) or any(
        r.name in ("lqr", "mpc") and r.status == "completed" for r in report.records)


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
        f"<style>{_CSS}</style>",
        *([plotly_script()] if _interactive(report) else []),
        "</head><body>",
        f"<h1>spherectl report {verdict}</h1>",
        f"<p class='meta'>spherectl {html.escape(__version__)}, written {when}; robot: total mass "
        f"{p.total_mass:g} kg, shell radius {p.shell_radius:g} m, pendulum offset {p.pendulum_offset:g} m. "
        f"This run: {report.wall_seconds:.1f} s; computed {html.escape(', '.join(report.ran) or 'none')}; reused "
        f"{html.escape(', '.join(report.reused) or 'none')}.</p>",
        f"<nav>{nav}</nav>",
        "<h2 id='summary'>Summary: the answers</h2>",
        _answers(report.records),
        _key_plot(report.records),
        "<details><summary>every stage and criterion</summary>",
        _summary(summary).replace("<h2 id='summary'>Summary</h2>", ""),
        "</details>",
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
        parts.append(_images(r, interactive=True))
        if r.name == "mpc" or (r.name == "lqr" and not any(x.name == "mpc" and x.status == "completed"
                                                           for x in report.records)):
            parts.append(_controllers_overlaid(report.records))
        parts.append("<details><summary>tables and figures</summary>")
        parts.append(_RENDERERS.get(r.name, lambda d: _table(["key", "value"], list(flatten(d))))(r.output.data))
        parts.append(_images(r, interactive=False))
        parts.append("</details>")
    parts.append("</body></html>")
    return "\n".join(parts)
