"""Headless 3D animation of a trajectory, as the thesis's simulation program (5.1, appendix D).

The scene of :mod:`spherectl.simulation.scene`: a translucent sphere drawn as meridians and
parallels that turn with the shell (so rolling is visible; one meridian marked red), the axle
(black), the pendulum as a cylinder hanging from the centre (radius ``r/10``, length ``4r/5``, as
in appendix D), the heading arrow on the ground (green), a ground grid of spacing ``r``, the
contact trail and an elapsed-time label. As the thesis did, the trajectory is resampled at the
chosen frame rate by cubic splines (here of the whole simulation-chart state; the interpolated
quaternion is renormalised). The camera follows the sphere. The GIF is always written
(matplotlib's PillowWriter); an MP4 as well when ``ffmpeg`` is on the PATH. No display is needed:
the figure is matplotlib's own ``Figure``, no pyplot, and the user's backend is left as it is.
The interactive counterpart is :func:`spherectl.simulation.replay.replay_html`.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np

from ..exceptions import SimulationError
from ..figures import new_figure
from ..fileio import atomic_path
from .scene import frame_states, scene_frames, shell_curves
from .trajectory import Trajectory

__all__ = ["animate", "ground_grid_points"]


def animate(trajectory: Trajectory, path, *, fps: float = 12.0, size: tuple[float, float] = (6.0, 4.8),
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
        Figure size [inch]; with *dpi* it sets the frame size in pixels (default 480 x 384).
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
    from mpl_toolkits.mplot3d.art3d import Line3D  # heavy (matplotlib): only for an animation

    path = Path(path)
    if path.suffix != ".gif":
        raise SimulationError(f"animation path {str(path)!r} must end in .gif (an .mp4 is added with ffmpeg)")
    times, _states = frame_states(trajectory, fps)
    if len(times) > max_frames:
        raise SimulationError(f"{len(times)} frames at fps = {fps:g} exceed max_frames = {max_frames}: lower fps "
                              f"or raise max_frames")
    scene = scene_frames(trajectory, fps)
    r = scene.radius
    n = len(times)
    centre = scene.centre
    half = view_half_width or 4 * r
    curves = shell_curves(r)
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
    ax.add_line(Line3D(*ground_grid_points(grid, lo, hi).T, color="0.8", lw=0.4))  # one line, NaN between segments
    shell_lines = [ax.plot([], [], [], color="tab:red" if i == 0 else "tab:blue", alpha=0.8 if i == 0 else 0.35,
                           lw=1.4 if i == 0 else 0.8)[0] for i in range(len(curves))]
    axle, = ax.plot([], [], [], color="k", lw=2.2)
    arrow, = ax.plot([], [], [], color="tab:green", lw=2.5)
    trace, = ax.plot([], [], [], color="tab:red", lw=1.0)
    label = ax.text2D(0.5, 0.95, "", transform=ax.transAxes, ha="center", fontsize=10)
    holder = {"pendulum": None}

    def draw(k):
        c = centre[k]
        for line, pts in zip(shell_lines, scene.curves_at(k, curves)):
            line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        a = scene.axle[k]
        axle.set_data_3d(a[:, 0], a[:, 1], a[:, 2])
        h = scene.heading[k]
        if np.all(np.isfinite(h)):
            tip = scene.contact[k] + 1.6 * r * h
            side = 0.25 * r * np.array([-h[1], h[0], 0.0])
            head = [scene.contact[k], tip, tip - 0.35 * r * h + side, tip, tip - 0.35 * r * h - side]
            arrow.set_data_3d(*np.array(head).T)
        else:
            arrow.set_data_3d([], [], [])
        pts = cyl @ scene.pendulum_rotation[k].T + c
        if holder["pendulum"] is not None:
            holder["pendulum"].remove()
        holder["pendulum"] = ax.plot_surface(pts[..., 0], pts[..., 1], pts[..., 2], color="tab:orange",
                                             shade=False)
        trace.set_data_3d(centre[:k + 1, 0], centre[:k + 1, 1], np.zeros(k + 1))
        ax.set_xlim(c[0] - half, c[0] + half)
        ax.set_ylim(c[1] - half, c[1] + half)
        ax.set_zlim(0, 1.2 * half)
        label.set_text(f"elapsed time {times[k]:6.3f} s")
        return shell_lines + [axle, arrow, trace, label]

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



def ground_grid_points(grid, lo: float, hi: float) -> np.ndarray:
    """The ground grid as one polyline ``(6 n, 3)`` [m]: for each *g* of *grid* the segment ``x = g`` and the
    segment ``y = g`` from *lo* to *hi* on the ground, a NaN row after each (matplotlib breaks a line there).

    One line instead of one per segment: mplot3d projects and draws each line on its own, and a long run's
    grid has a hundred of them (the report's GIF: 116, 1.8 s of its 2.3 s CPU went to drawing them, 1.0 s
    now). The frames differ only where two grid lines cross (one stroked path instead of two overlapping
    ones: a few hundred to two thousand antialiased pixels of a 420 x 336 frame, alike to the eye)."""
    g = np.asarray(grid, dtype=float)
    n = len(g)
    pts = np.full((n, 2, 3, 3), np.nan)  # per g: two segments of (start, end, break)
    pts[:, :, :2, 2] = 0.0
    pts[:, 0, :2, 0] = g[:, None]
    pts[:, 0, 0, 1], pts[:, 0, 1, 1] = lo, hi
    pts[:, 1, 0, 0], pts[:, 1, 1, 0] = lo, hi
    pts[:, 1, :2, 1] = g[:, None]
    return pts.reshape(-1, 3)
