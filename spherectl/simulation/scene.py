"""The 3D scene of a trajectory at frame times: one description drawn by the GIF (matplotlib,
:mod:`spherectl.simulation.animation`) and by the interactive replay (plotly,
:mod:`spherectl.simulation.replay`).

What is drawn, in world coordinates [m] (docs/model.md): the shell as meridians through the axle's
poles (shell +-y) and parallels about the axle, turning with the shell (so rolling is visible;
meridian 0 is marked); the axle (shell y axis, 1.3 r each side of the centre); the pendulum as
a rod from the centre to ``4 r / 5`` along its -z axis (appendix D's cylinder) with its centre of
mass ``d`` down the rod; the contact point ``c - r e_Z``; and the heading arrow on the ground, the
forward direction of rolling ``(R_S e_y) x e_Z`` normalised (a positive shell rotation about the
axle rolls the robot that way), undefined, and not drawn, while the axle is vertical.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from ..exceptions import SimulationError
from .trajectory import Trajectory

__all__ = ["Scene", "frame_states", "scene_frames", "shell_curves"]


def shell_curves(radius: float, *, points: int = 41, meridians: int = 6, parallels=(-60, -30, 0, 30, 60)) -> list:
    """Curves on the shell in the shell frame [m]: *meridians* through the axle's poles (+-y), then
    the *parallels* at the given latitudes [deg] about the axle; each an array ``(points, 3)``."""
    s = np.linspace(0, 2 * math.pi, points)
    curves = [np.column_stack([np.cos(s) * math.cos(a), np.sin(s), np.cos(s) * math.sin(a)]) * radius
              for a in np.linspace(0, math.pi, meridians, endpoint=False)]
    curves += [np.column_stack([math.cos(b) * np.cos(s), np.full_like(s, math.sin(b)), math.cos(b) * np.sin(s)])
               * radius for b in np.radians(parallels)]
    return curves


@dataclass
class Scene:
    """Frame-by-frame geometry of a trajectory (arrays over the frames, world frame, [m] and [s]).

    Attributes
    ----------
    times : (n,)
    radius : float
        Shell radius r.
    centre : (n, 3)
        Shell centre.
    shell_rotation, pendulum_rotation : (n, 3, 3)
        ``R_S`` and ``R_P`` (body to world).
    contact : (n, 3)
        Contact point, ``centre - r e_Z``.
    axle : (n, 2, 3)
        The axle's two ends.
    pendulum : (n, 2, 3)
        The pendulum rod: centre and its end ``4 r / 5`` down.
    pendulum_com : (n, 3)
    heading : (n, 3)
        Unit forward direction on the ground; NaN while the axle is (nearly) vertical.
    """

    times: np.ndarray
    radius: float
    centre: np.ndarray
    shell_rotation: np.ndarray
    pendulum_rotation: np.ndarray
    contact: np.ndarray
    axle: np.ndarray
    pendulum: np.ndarray
    pendulum_com: np.ndarray
    heading: np.ndarray

    def curves_at(self, k: int, curves) -> list:
        """*curves* (shell frame, from :func:`shell_curves`) placed in the world at frame *k*."""
        return [c @ self.shell_rotation[k].T + self.centre[k] for c in curves]


def frame_states(trajectory: Trajectory, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Frame times ``0, 1/fps, ...`` up to the end of the run and the spline-interpolated
    states at those times (quaternions renormalised), as the thesis's program resampled its runs."""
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


def scene_frames(trajectory: Trajectory, fps: float) -> Scene:
    """The :class:`Scene` of *trajectory* at the frame times of :func:`frame_states`."""
    times, states = frame_states(trajectory, fps)
    model, p = trajectory.model, trajectory.params
    r = p.shell_radius
    n = len(times)
    pv = np.tile(p.to_vector()[:, None], n)
    cv = np.tile(trajectory.constants.reshape(-1, 1), n)
    geo = model.geometry.map(n)(x=states.T, p=pv, c=cv)
    rot_s = np.asarray(geo["shell_rotation"]).T.reshape(n, 3, 3).transpose(0, 2, 1)
    rot_p = np.asarray(geo["pendulum_rotation"]).T.reshape(n, 3, 3).transpose(0, 2, 1)
    centre = np.asarray(geo["centre"]).T
    com = np.asarray(geo["pendulum_com"]).T
    axle_dir = rot_s[:, :, 1]
    axle = np.stack([centre - 1.3 * r * axle_dir, centre + 1.3 * r * axle_dir], axis=1)
    rod = np.stack([centre, centre - 0.8 * r * rot_p[:, :, 2]], axis=1)
    forward = np.cross(axle_dir, np.array([0.0, 0.0, 1.0]))
    norm = np.linalg.norm(forward, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        heading = np.where(norm > 0.05, forward / norm, np.nan)
    contact = centre - np.array([0.0, 0.0, r])
    return Scene(times, r, centre, rot_s, rot_p, contact, axle, rod, com, heading)
