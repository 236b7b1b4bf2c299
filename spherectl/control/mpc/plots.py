"""Plots of an MPC design run: the limit scenarios beside the LQR, the solve times."""

from __future__ import annotations

import math

import numpy as np

from ...figures import axes_for
from .limits import MpcLimits

__all__ = ["plot_limit_comparison", "plot_solve_times"]


def plot_limit_comparison(name: str, result: dict, limits: MpcLimits, *, ax=None):
    """The MPC beside the saturated LQR in one limit scenario (*result*: an entry of
    :func:`~spherectl.control.mpc.design.compare_on_limits`); returns the Figure (drawn on *ax*, four
    ``Axes`` or a ``Figure``, when given)."""
    fig, axes = axes_for(ax, 4, 1, figsize=(9, 9), what="plot_limit_comparison", sharex=True)
    for label, traj in result["trajectories"].items():
        s = traj.signals
        axes[0].plot(traj.t, s["forward_speed"], label=label)
        axes[1].plot(traj.t, np.degrees(s["tilt"]), label=label)
        axes[2].plot(traj.t, np.degrees(np.angle(np.exp(1j * s["pendulum_pitch"]))), label=label)
        axes[3].plot(traj.t, traj.u[:, 0], label=f"{label} drive")
        axes[3].plot(traj.t, traj.u[:, 1], "--", label=f"{label} tilt")
    for ax, lim in ((axes[1], limits.tilt_deg), (axes[2], limits.pendulum_pitch_deg), (axes[3], limits.drive_torque)):
        if math.isfinite(lim):
            ax.axhline(lim, color="k", lw=0.8, ls=":")
            ax.axhline(-lim, color="k", lw=0.8, ls=":")
    axes[0].set_ylabel("forward speed [m/s]")
    axes[1].set_ylabel("tilt [deg]")
    axes[2].set_ylabel("pendulum pitch [deg]")
    axes[3].set_ylabel("torque [N m]")
    axes[3].set_xlabel("time [s]")
    axes[0].legend()
    axes[3].legend(fontsize=7, ncol=2)
    axes[0].set_title(f"{name}: MPC beside the saturated LQR (dotted: hard limits)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig


def plot_solve_times(comparison: dict, sample_time: float, *, ax=None):
    """Median, p95 and largest solve time per limit scenario against the sample period; returns the
    Figure (drawn on *ax*, an ``Axes`` or a ``Figure``, when given)."""
    fig, ax = axes_for(ax, figsize=(8, 4), what="plot_solve_times")
    for name, v in comparison.items():
        st = v["mpc"].get("solve_time", {})
        ax.bar(name, 1e3 * st.get("median_s", math.nan), alpha=0.6, label=f"{name} median")
        ax.plot([name], [1e3 * st.get("p95_s", math.nan)], "kv")
        ax.plot([name], [1e3 * st.get("max_s", math.nan)], "r^")
    ax.axhline(1e3 * sample_time, color="k", ls=":", label="sample period")
    ax.set_ylabel("solve time [ms] (bar median, v p95, ^ max)")
    ax.set_yscale("log")
    ax.grid(True, alpha=0.3)
    return fig
