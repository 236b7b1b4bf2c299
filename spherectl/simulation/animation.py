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

__all__ = ["animate"]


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

    class _GridLine(Line3D):
        """A line of the ground grid: no projection while hidden (out of view, :func:`_hide_lines_out_of_view`);
        mplot3d's own line projects itself before it looks whether it is visible."""

        def draw(self, renderer):
            if self.get_visible():
                super().draw(renderer)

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
    grid_lines, grid_ends = [], []
    for g in grid:
        for ends in (((g, lo, 0.0), (g, hi, 0.0)), ((lo, g, 0.0), (hi, g, 0.0))):
            grid_lines.append(ax.add_line(_GridLine(*np.transpose(ends), color="0.8", lw=0.4)))
            grid_ends.append(ends)
    grid_ends = np.array(grid_ends, dtype=float)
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
        _hide_lines_out_of_view(ax, grid_lines, grid_ends)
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


def _hide_lines_out_of_view(ax, lines, ends, margin_px: float = 4.0) -> None:
    """Hide each straight 3D line of *lines* (its two ends in *ends*, ``(n, 2, 3)`` [m]) whose projection
    lies wholly outside the axes' clip box (widened by *margin_px* for the line's width and antialiasing)
    for the view the next draw uses; show the others. A hidden line would have drawn no pixel: the frame
    is the same, drawn without the ground grid's lines the camera does not see (most of a long run's).
    A line with an end behind the camera is always shown."""
    m = ax.get_proj()  # the projection Axes3D.draw computes from the limits and view just set
    flat = ends.reshape(-1, 3)
    h = np.column_stack([flat, np.ones(len(flat))]) @ m.T
    w = h[:, 3]
    ahead = (w > 0).reshape(-1, 2).all(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = ax.transData.transform(h[:, :2] / w[:, None]).reshape(-1, 2, 2)
    box = ax.bbox
    outside = ((xy[:, :, 0] < box.x0 - margin_px).all(axis=1) | (xy[:, :, 0] > box.x1 + margin_px).all(axis=1)
               | (xy[:, :, 1] < box.y0 - margin_px).all(axis=1) | (xy[:, :, 1] > box.y1 + margin_px).all(axis=1))
    for line, hide in zip(lines, ahead & outside):
        line.set_visible(not hide)

