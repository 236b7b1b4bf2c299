"""The report's interactive plots, each described once as a :class:`~spherectl.figures.PlotSpec` and
rendered to plotly for the page (zoom, hover with values and units, series toggled from the legend)
and to matplotlib for a PNG or a notebook: the eigenvalue sweeps (hover: mode label, frequency,
damping ratio), the verification runs with the LQR and the MPC overlaid (limits dotted, the
criterion band of the lean and heading scenarios shaded), and the MPC's solve-time histograms.
"""

from __future__ import annotations

import math

import numpy as np

from ..figures import Guide, PlotSpec, Series, axes_for

__all__ = ["PANEL_OF_SIGNAL", "sweep_spec", "run_series", "verification_spec", "solve_time_histogram", "solve_time_spec",
           "mpc_solve_time_spec", "plot_stability_scan", "plot_mode_shape"]

_TRACK_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:gray", "black")
_MAX_POINTS = 400


def sweep_spec(sweep, mode: str) -> PlotSpec:
    """Real part of every tracked eigenvalue of straight rolling over speed (*sweep*: a
    :class:`~spherectl.stability.sweep.SpeedSweep`); hover: mode label, frequency, damping ratio."""
    v = np.asarray(sweep.speeds, dtype=float)
    ev = np.asarray(sweep.eigenvalues)
    series = []
    labels = sweep.mode_labels
    for j in range(ev.shape[1]):
        lam = ev[:, j]
        if j > 0 and np.allclose(lam, np.conj(ev[:, j - 1]), atol=1e-12) and labels[j] == labels[j - 1]:
            continue  # the conjugate of the previous track: the same real part
        wn = np.abs(lam)
        with np.errstate(invalid="ignore", divide="ignore"):
            zeta = np.where(wn > 1e-12, -lam.real / wn, np.nan)
        hover = [f"{labels[j]}<br>speed {a:.4g} m/s<br>real part {b.real:.4g} 1/s<br>frequency {abs(b.imag):.4g} "
                 f"rad/s<br>damping ratio {z:.3g}" for a, b, z in zip(v, lam, zeta)]
        series.append(Series(v, lam.real, f"{labels[j]} (track {j})", color=_TRACK_COLOURS[j % len(_TRACK_COLOURS)],
                             hover=hover))
    return PlotSpec(f"tilt {mode}: real part of the eigenvalues of straight rolling (hover: mode, frequency, damping)",
                    "forward speed [m/s]", ["real part [1/s]"], series, [Guide(0.0, "stability boundary", dash="dash")])


def run_series(outcome) -> dict:
    """The first run of a verification outcome, decimated to at most 400 samples, for the page:
    ``{"t", "forward_speed_m_s", "heading_deg", "lean_deg", "tilt_deg", "pendulum_pitch_deg",
    "drive_torque_nm", "tilt_torque_nm", "bands"}`` (``bands``: the scenario's criterion bands,
    :attr:`~spherectl.control.verification.ScenarioOutcome.bands`)."""
    traj = next(iter(outcome.trajectories.values()))
    keep = np.unique(np.linspace(0, len(traj.t) - 1, min(_MAX_POINTS, len(traj.t))).astype(int))
    s = traj.signals

    def r(values, digits=4):
        return [round(float(x), digits) for x in np.asarray(values)[keep]]

    out = {"t": r(traj.t, 3), "forward_speed_m_s": r(s["forward_speed"]), "heading_deg": r(np.degrees(s["heading"])),
           "lean_deg": r(np.degrees(s["lean"])), "tilt_deg": r(np.degrees(s["tilt"])),
           "pendulum_pitch_deg": r(np.degrees(np.angle(np.exp(1j * s["pendulum_pitch"])))),
           "drive_torque_nm": r(traj.u[:, 0]), "tilt_torque_nm": r(traj.u[:, 1]),
           "bands": [dict(b) for b in getattr(outcome, "bands", [])]}
    out.update(_reference_series(getattr(traj, "reference", None), keep))
    return out


def _reference_series(reference, keep) -> dict:
    """``reference_speed_m_s`` and (when the heading was given at every sample, not held)
    ``reference_heading_deg`` at the samples *keep* of a run's
    :attr:`~spherectl.simulation.trajectory.Trajectory.reference` (empty without one)."""
    if not reference:
        return {}
    speed, heading = np.asarray(reference["speed"])[keep], np.asarray(reference["heading"])[keep]
    out = {"reference_speed_m_s": [round(float(v), 4) for v in speed]}
    if np.all(np.isfinite(heading)):
        out["reference_heading_deg"] = [round(math.degrees(float(h)), 4) for h in heading]
    return out


PANEL_OF_SIGNAL = {"forward_speed_m_s": 0, "heading_deg": 1, "lean_deg": 2, "tilt_deg": 3, "pendulum_pitch_deg": 3,
                   "drive_torque_nm": 4, "tilt_torque_nm": 4}
"""The panel of :func:`verification_spec` that shows each signal of :func:`run_series`."""


def verification_spec(name: str, runs: dict, limits: dict) -> PlotSpec:
    """One verification scenario with each controller's run overlaid (*runs*: ``{label:
    run_series(...)}``); the hard limits of the design (*limits*: ``tilt_deg``,
    ``pendulum_pitch_deg``, ``drive_torque``, ``tilt_torque``, as an MPC design file's
    ``[limits]``; a missing or infinite one is not drawn) dotted at +- the limit with one label
    each, the scenario's criterion bands (the ``bands`` of the runs, from the scenario's
    criterion) shaded, and the reference speed and heading (:func:`run_series`) dotted black."""
    panels = ["forward speed [m/s]", "heading [deg]", "lean [deg]", "tilt / pendulum pitch [deg]", "torque [N m]"]
    series, guides = [], []
    colours = {"LQR": "tab:blue", "MPC": "tab:orange", "NMPC": "tab:green"}
    for label, s in runs.items():
        c = colours.get(label)
        for panel, key, dash, text in ((0, "forward_speed_m_s", None, "speed"), (1, "heading_deg", None, "heading"),
                                       (2, "lean_deg", None, "lean"), (3, "tilt_deg", None, "tilt"),
                                       (3, "pendulum_pitch_deg", "dash", "pendulum pitch"),
                                       (4, "drive_torque_nm", None, "drive torque"),
                                       (4, "tilt_torque_nm", "dash", "tilt torque")):
            series.append(Series(s["t"], s[key], f"{label} {text}", dash=dash, color=c, panel=panel, group=label))
    ref = next((r for r in runs.values() if "reference_speed_m_s" in r), None)
    if ref is not None:  # what the runs were asked to do, once (the scenario's reference is the same for all)
        for panel, key in ((0, "reference_speed_m_s"), (1, "reference_heading_deg")):
            if key in ref:
                series.append(Series(ref["t"], ref[key], "reference", dash="dot", color="black", panel=panel,
                                     group="reference"))
    guides += _limit_guides(limits)
    bands = next((r["bands"] for r in runs.values() if r.get("bands")), [])
    for b in bands:
        if b["signal"] in PANEL_OF_SIGNAL:
            guides.append(Guide(b["low"], b["label"], y1=b["high"], panel=PANEL_OF_SIGNAL[b["signal"]], x0=b.get("t0")))
    return PlotSpec(f"{name}: {' and '.join(runs)} overlaid (dotted: hard limits; shaded: criterion)", "time [s]",
                    panels, series, guides, height_per_panel=1.9)


def _limit_guides(limits: dict) -> list:
    """One dotted guide (drawn at +- the limit) per finite limit, each labelled once; the drive and
    tilt torque limits share one guide when they are equal."""
    def finite(key):
        v = limits.get(key)
        return float(v) if v is not None and math.isfinite(float(v)) else None

    out = [Guide(v, f"|{text}| limit {v:g} {unit}", panel=3, mirror=True, color=colour)
           for key, text, unit, colour in (("tilt_deg", "tilt", "deg", "black"),
                                           ("pendulum_pitch_deg", "pendulum pitch", "deg", "tab:gray"))
           if (v := finite(key)) is not None]
    drive, tilt = finite("drive_torque"), finite("tilt_torque")
    if drive is not None and drive == tilt:
        out.append(Guide(drive, f"|drive and tilt torque| limit {drive:g} N m", panel=4, mirror=True))
    else:
        out += [Guide(v, f"|{text} torque| limit {v:g} N m", panel=4, mirror=True, color=colour)
                for v, text, colour in ((drive, "drive", "black"), (tilt, "tilt", "tab:gray")) if v is not None]
    return out


def solve_time_histogram(log, bins: int = 30) -> dict:
    """Histogram of the MPC's per-step solve times [ms] of *log* (a
    :class:`~spherectl.control.mpc.records.SolveLog`), log-spaced bins: ``{"edges_ms", "counts"}``."""
    t = np.array([r.solve_seconds for r in log.records], dtype=float) * 1e3
    t = t[np.isfinite(t) & (t > 0)]
    if t.size == 0:
        return {"edges_ms": [], "counts": []}
    edges = np.geomspace(t.min(), t.max() * (1 + 1e-9), bins + 1) if t.max() > t.min() else np.array([t.min(), t.min() * 1.01])
    counts, edges = np.histogram(t, bins=edges)
    return {"edges_ms": [round(float(e), 5) for e in edges], "counts": counts.astype(int).tolist()}


def solve_time_spec(histograms: dict, sample_time_ms: float) -> PlotSpec:
    """The solve-time histograms of every scenario (*histograms*: ``{label:``
    :func:`solve_time_histogram` ``}``), the sample period *sample_time_ms* [ms] marked."""
    series = []
    peak = max((max(h["counts"]) for h in histograms.values() if h["counts"]), default=1)
    for j, (name, h) in enumerate(histograms.items()):
        e = np.asarray(h["edges_ms"])
        if e.size < 2:
            continue
        centres = np.sqrt(e[:-1] * e[1:])
        hover = [f"{name}<br>{a:.3g} to {b:.3g} ms: {n} steps" for a, b, n in zip(e[:-1], e[1:], h["counts"])]
        series.append(Series(centres, h["counts"], name, kind="line", color=_TRACK_COLOURS[j % 8], hover=hover))
    series.append(Series([sample_time_ms, sample_time_ms], [0, peak], f"sample period {sample_time_ms:g} ms",
                         dash="dot", color="black"))
    return PlotSpec(f"MPC solve time per step (histograms; dotted: the sample period, {sample_time_ms:g} ms)",
                    "solve time [ms] (log-spaced bins, centres)", ["steps per bin"], series, [], xlog=True)


def mpc_solve_time_spec(mpc: dict) -> PlotSpec:
    """The solve-time histograms of the ``mpc`` stage's data *mpc*: the linear MPC per scenario and,
    when it ran, the nonlinear MPC per scenario, in one figure (the page's and the PNG's)."""
    hist = {f"linear MPC, {k}": v for k, v in mpc.get("solve_time_histograms", {}).items()}
    hist.update({f"nonlinear MPC, {k}": v for k, v in mpc.get("nonlinear", {}).get("solve_time_histograms", {}).items()})
    return solve_time_spec(hist, mpc["sample_time_ms"])


def plot_stability_scan(scan: dict, label: str, top_speed: float, *, ax=None):
    """The largest real part of the frozen-speed closed loop (*label*, e.g. ``"LQR"``) beside the
    open loop's against speed, the speeds where the closed loop is not stable marked (*scan*: the
    report's ``stability_scan`` data), the top of the design grid *top_speed* [m/s] dotted; the
    Figure (drawn on *ax*, an ``Axes`` or a ``Figure``, when given)."""
    fig, ax = axes_for(ax, figsize=(7, 3.5), what="plot_stability_scan")
    ax.plot(scan["speeds"], scan["max_real_open_loop"], "x-", color="tab:red", ms=3, label="open loop")
    ax.plot(scan["speeds"], scan["max_real_continuous"], "o-", color="tab:blue", ms=3, label=f"closed loop ({label})")
    unstable = [v for v, s in zip(scan["speeds"], scan["stable"]) if not s]
    if unstable:
        ax.plot(unstable, [0.0] * len(unstable), "|", color="k", ms=12, label="closed loop not stable (incl. discrete)")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axvline(top_speed, color="0.5", ls=":", label="top of the design grid")
    ax.set(xlabel="forward speed [m/s]", ylabel="largest real part [1/s]",
           title="frozen-speed closed loop: largest real part")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    return fig


def plot_mode_shape(onset, mode: str, *, ax=None):
    """The shape of the mode of an *onset* (:class:`~spherectl.stability.onset.Onset`) as bars of
    the component moduli (largest 1), each labelled with its phase [deg]; the Figure (drawn on *ax*,
    an ``Axes`` or a ``Figure``, when given)."""
    names = list(onset.shape)
    mods = [onset.shape[k][0] for k in names]
    phases = [onset.shape[k][1] for k in names]
    fig, ax = axes_for(ax, figsize=(7, 3.2), what="plot_mode_shape")
    bars = ax.bar(names, mods, color="tab:purple")
    for b, ph, mo in zip(bars, phases, mods):
        if mo > 0.01:
            ax.annotate(f"{ph:.0f} deg", (b.get_x() + b.get_width() / 2, mo), ha="center", va="bottom", fontsize=8)
    ax.set(ylabel="|component| (largest = 1)", title=f"tilt {mode}: {onset.label} mode at {onset.speed:.4g} m/s, "
           f"{abs(onset.eigenvalue.imag):.3g} rad/s (phase labelled)")
    ax.tick_params(axis="x", rotation=30, labelsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    return fig
