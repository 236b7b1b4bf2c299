"""Headless 3D animation of a trajectory, as the thesis's simulation program (5.1, appendix D).

A translucent sphere drawn as meridians and parallels that turn with the shell (so rolling is
visible), the pendulum as a cylinder hanging from the centre (radius ``r/10``, length
``4r/5``, as in appendix D), a ground grid of spacing ``r``, the path traced on the ground and
an elapsed-time label. As the thesis did, the trajectory is resampled at the chosen frame rate
by cubic splines (here of the whole simulation-chart state; the interpolated quaternion is
renormalised). The camera follows the sphere. The GIF is always written (matplotlib's
PillowWriter); an MP4 as well when ``ffmpeg`` is on the PATH. No display is needed: the figure is matplotlib's own ``Figure``, no pyplot, and the user's
backend is left as it is.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from ..exceptions import SimulationError
from ..figures import new_figure
from ..fileio import atomic_path
from .trajectory import Trajectory

__all__ = ["animate", "frame_states"]


def frame_states(trajectory: Trajectory, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Frame times ``0, 1/fps, ...`` up to the end of the run and the spline-interpolated
    states at those times (quaternions renormalised)."""
    if not (math.isfinite(fps) and fps > 0):
        raise SimulationError(f"fps = {fps!r} must be a finite number > 0")
    t = trajectory.t
    if len(t) < 2:
        raise SimulationError(f"cannot animate a trajectory of {len(t)} sample(s); it needs at least 2")
    times = np.arange(0.0, t[-1] + 1e-12, 1.0 / fps)
    keep = np.concatenate([[True], np.diff(t) > 0])
    states = CubicSpline(t[keep], trajectory.x[keep], axis=0)(times)
    q = trajectory.model.index("quat_w")
    states[:, q:q + 4] /= np.linalg.norm(states[:, q:q + 4], axis=1, keepdims=True)
    return times, states


def animate(trajectory: Trajectory, path, *, fps: float = 12.0, size: tuple[float, float] = (4.0, 3.2),
            dpi: int = 80, view_half_width: float | None = None, max_frames: int = 400) -> list[Path]:
    """Render *trajectory* to ``path`` (a ``.gif``) and, with ffmpeg, to the same name ``.mp4``.

    Parameters
    ----------
    trajectory : Trajectory
    path : str or Path
        GIF file to write (atomically).
    fps : float
        Frames per second of simulated time (real-time playback).
    size : (float, float)
        Figure size [inch]; with *dpi* it sets the frame size in pixels.
    dpi : int
    view_half_width : float, optional
        [m] half width of the view around the sphere; default ``4 r``.
    max_frames : int
        Refuse longer animations (lower *fps* or shorten the run).

    Returns
    -------
    list of Path
        The files written.
    """
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter  # heavy (matplotlib): only for an animation

    path = Path(path)
    if path.suffix != ".gif":
        raise SimulationError(f"animation path {str(path)!r} must end in .gif (an .mp4 is added with ffmpeg)")
    times, states = frame_states(trajectory, fps)
    if len(times) > max_frames:
        raise SimulationError(f"{len(times)} frames at fps = {fps:g} exceed max_frames = {max_frames}: lower fps "
                              f"or raise max_frames")
    model, p = trajectory.model, trajectory.params
    r = p.shell_radius
    n = len(times)
    pv = np.tile(p.to_vector()[:, None], n)
    cv = np.tile(trajectory.constants.reshape(-1, 1), n)
    geo = model.geometry.map(n)(x=states.T, p=pv, c=cv)
    rot_s = np.asarray(geo["shell_rotation"]).T.reshape(n, 3, 3).transpose(0, 2, 1)
    rot_p = np.asarray(geo["pendulum_rotation"]).T.reshape(n, 3, 3).transpose(0, 2, 1)
    centre = np.asarray(geo["centre"]).T
    half = view_half_width or 4 * r

    # shell-frame curves: meridians through the axle's poles (+-y) and parallels about the axle
    s = np.linspace(0, 2 * math.pi, 41)
    curves = [np.column_stack([np.cos(s) * math.cos(a), np.sin(s), np.cos(s) * math.sin(a)]) * r
              for a in np.linspace(0, math.pi, 6, endpoint=False)]
    curves += [np.column_stack([math.cos(b) * np.cos(s), np.full_like(s, math.sin(b)), math.cos(b) * np.sin(s)]) * r
               for b in np.radians([-60, -30, 0, 30, 60])]
    ang, hgt = np.meshgrid(np.linspace(0, 2 * math.pi, 13), np.array([0.0, -0.8 * r]))
    cyl = np.stack([0.1 * r * np.cos(ang), 0.1 * r * np.sin(ang), hgt], axis=-1)

    fig, _ = new_figure(0, 0, figsize=size, dpi=dpi)
    ax = fig.add_subplot(111, projection="3d")
    ax.set_box_aspect((1, 1, 0.6))
    ax.set_axis_off()
    x_all, y_all = trajectory.signals["x"], trajectory.signals["y"]
    lo = math.floor((min(x_all.min(), y_all.min()) - half) / r) * r
    hi = math.ceil((max(x_all.max(), y_all.max()) + half) / r) * r
    grid = np.arange(lo, hi + r / 2, r)
    if len(grid) > 400:  # a long run: a coarser grid keeps the drawing cheap
        grid = grid[:: int(math.ceil(len(grid) / 400))]
    for g in grid:
        ax.plot([g, g], [lo, hi], [0, 0], color="0.8", lw=0.4)
        ax.plot([lo, hi], [g, g], [0, 0], color="0.8", lw=0.4)
    shell_lines = [ax.plot([], [], [], color="tab:blue", alpha=0.35, lw=0.8)[0] for _ in curves]
    trace, = ax.plot([], [], [], color="tab:red", lw=1.0)
    label = ax.text2D(0.5, 0.95, "", transform=ax.transAxes, ha="center", fontsize=9)
    holder = {"pendulum": None}

    def draw(k):
        c = centre[k]
        for line, curve in zip(shell_lines, curves):
            pts = curve @ rot_s[k].T + c
            line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        pts = cyl @ rot_p[k].T + c
        if holder["pendulum"] is not None:
            holder["pendulum"].remove()
        holder["pendulum"] = ax.plot_surface(pts[..., 0], pts[..., 1], pts[..., 2], color="tab:orange",
                                             shade=False)
        trace.set_data_3d(centre[:k + 1, 0], centre[:k + 1, 1], np.zeros(k + 1))
        ax.set_xlim(c[0] - half, c[0] + half)
        ax.set_ylim(c[1] - half, c[1] + half)
        ax.set_zlim(0, 1.2 * half)
        label.set_text(f"elapsed time {times[k]:6.3f} s")
        return shell_lines + [trace, label]

    anim = FuncAnimation(fig, draw, frames=n, blit=False)
    with atomic_path(path) as tmp:
        anim.save(tmp, writer=PillowWriter(fps=fps))
    written = [path]
    if shutil.which("ffmpeg"):
        mp4 = path.with_suffix(".mp4")
        with atomic_path(mp4) as tmp:
            anim.save(tmp, writer=FFMpegWriter(fps=fps))
        written.append(mp4)
    return written
