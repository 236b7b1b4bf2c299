"""Side-view drawings and a GIF animation of a step climb (a :class:`~spherectl.mobility.stepclimb.StepClimbResult`).

The view is the planar model's: world X forward to the right, Z up, the step's edge at ``(0, h)``.
The shell is a circle with a spoke that turns with it, the pendulum a line to its centre of mass,
and the CMG pair's net momentum ``2 L sin(delta)`` an arrow along the axle drawn as a bar.
Headless: matplotlib's own ``Figure`` (no pyplot), the user's backend left as it is; nothing here blocks.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..exceptions import ParameterError
from ..figures import axes_for, figure_or_axes, new_figure
from ..fileio import atomic_path
from .stepclimb import StepClimbResult

__all__ = ["draw_climb_frame", "animate_climb", "plot_climb_snapshots"]


def draw_climb_frame(ax, result: StepClimbResult, index: int) -> None:
    """Draw the robot and the step at sample *index* of *result* on *ax* (cleared first).

    Parameters
    ----------
    ax : matplotlib Axes
        Target axes.
    result : StepClimbResult
        A simulated climb.
    index : int
        Sample index, ``0 <= index < len(result.time)``.
    """
    n = len(result.time)
    if not 0 <= index < n:
        raise ParameterError(f"index = {index!r} must satisfy 0 <= index < {n}")
    p = result.params
    r, h, d = p.shell_radius, result.step_height, p.pendulum_offset
    cx, cz = result.centre[index]
    theta, gamma, delta = result.state[index, :3]
    ax.clear()
    ax.plot([-3.2 * r, 0.0, 0.0, 1.6 * r], [0.0, 0.0, h, h], "k", lw=2)
    phi = np.linspace(0.0, 2.0 * math.pi, 120)
    ax.plot(cx + r * np.cos(phi), cz + r * np.sin(phi), "C0", lw=2)
    # a spoke fixed in the shell: rotation about +Y turns +Z towards +X
    ax.plot([cx, cx + r * math.sin(theta)], [cz, cz + r * math.cos(theta)], "C0", lw=1)
    px, pz = cx - d * math.sin(gamma), cz - d * math.cos(gamma)
    ax.plot([cx, px], [cz, pz], "C1", lw=3)
    ax.plot([px], [pz], "o", color="C1", ms=9)
    if result.setup.cmg is not None:
        share = math.sin(delta)
        ax.plot([px - 0.5 * r * share, px + 0.5 * r * share], [pz + 0.02 * r, pz + 0.02 * r], "C3", lw=4)
    ax.set_xlim(-3.2 * r, 1.6 * r)
    ax.set_ylim(-0.2 * r, h + 2.3 * r)
    ax.set_aspect("equal")
    ax.set_title(f"t = {result.time[index]:.2f} s ({result.phase[index]})", fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])


def animate_climb(result: StepClimbResult, path: str | Path, *, frames: int = 40, fps: int = 20) -> Path:
    """Write a GIF of the climb (matplotlib's PillowWriter), atomically.

    Parameters
    ----------
    result : StepClimbResult
        A simulated climb.
    path : str or Path
        Destination ``.gif``; its folder is created.
    frames : int
        Number of frames, ``2 <= frames <= 1000``, spread evenly over the samples.
    fps : int
        Frames per second of the GIF, ``1 <= fps <= 100``.

    Returns
    -------
    Path
        The written file.
    """
    from matplotlib.animation import FuncAnimation, PillowWriter  # heavy (matplotlib): only for an animation

    if not (isinstance(frames, int) and 2 <= frames <= 1000):
        raise ParameterError(f"frames = {frames!r} must be an integer in [2, 1000]")
    if not (isinstance(fps, int) and 1 <= fps <= 100):
        raise ParameterError(f"fps = {fps!r} must be an integer in [1, 100]")
    path = Path(path)
    indices = np.unique(np.linspace(0, len(result.time) - 1, frames).round().astype(int))
    fig, ax = new_figure(figsize=(4.5, 3.5))
    anim = FuncAnimation(fig, lambda k: draw_climb_frame(ax, result, int(indices[k])), frames=len(indices))
    with atomic_path(path) as tmp:
        anim.save(tmp, writer=PillowWriter(fps=fps))
    return path


def plot_climb_snapshots(result: StepClimbResult, ax=None, *, count: int = 6, fig=None):
    """Snapshots at evenly spaced times, as the thesis's figures 3-6 and 3-7.

    Parameters
    ----------
    result : StepClimbResult
        A simulated climb.
    count : int
        Number of snapshots, ``1 <= count <= 20``.
    ax : *count* matplotlib Axes or a Figure, optional
        Where to draw (a Figure without axes gets one row of *count*); a new figure if None.
    fig : matplotlib Figure, optional
        The older name of *ax* for a Figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not (isinstance(count, int) and 1 <= count <= 20):
        raise ParameterError(f"count = {count!r} must be an integer in [1, 20]")
    fig, axes = axes_for(figure_or_axes(ax, fig), 1, count, figsize=(2.6 * count, 2.6), what="plot_climb_snapshots",
                         squeeze=False)
    axes = axes.ravel()
    for ax, index in zip(axes, np.linspace(0, len(result.time) - 1, count).round().astype(int)):
        draw_climb_frame(ax, result, int(index))
    return fig
