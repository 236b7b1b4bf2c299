"""Mobility limits of a sphere that moves by displacing its centre of mass (thesis chapter 2.6).

A sphere of radius ``R`` whose centre of mass can be displaced at most ``x`` from its centre can
hold, and so climb at constant speed, an incline up to ``asin(x / R)`` (thesis eq. 2.1: the centre
of mass directly above the contact point), and can climb from rest a step up to
``R - sqrt(R^2 - x^2)`` (eq. 2.2: the centre of mass directly above the step edge when the shell
first touches it). The *usable volume fraction* of figure 2-16 is the fraction of the sphere's
inside that a uniform internal mass may fill when it fills a bottom spherical cap whose centroid
lies at depth ``x`` below the centre (massless shell).

Derivation of the volume fraction. Measure the depth ``z`` downwards from the centre. A bottom cap
of height ``h`` spans ``R - h <= z <= R`` with cross-section ``pi (R^2 - z^2)``, so its volume is
``V = pi h^2 (3 R - h) / 3`` and its first moment ``pi h^2 (2 R - h)^2 / 4``; the centroid depth is

    zbar(h) = 3 (2 R - h)^2 / (4 (3 R - h)),

which falls monotonically from ``R`` (``h -> 0``) to ``0`` (``h = 2 R``, the whole sphere). The cap
height for a displacement ``x`` is the root of ``zbar(h) = x`` (found by Brent's method), and the
fraction is ``V / (4/3 pi R^3) = h^2 (3 R - h) / (4 R^3)``.

Units: lengths in metres, angles in radians unless a name ends in ``_deg``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import brentq

from ..exceptions import ParameterError
from ..figures import axes_for, figure_or_axes, new_figure
from ..fileio import write_json_atomic  # noqa: F401  (public here since the mobility analyses)
from ..model.params import RobotParams

__all__ = [
    "max_incline",
    "max_step_from_rest",
    "cap_centroid_depth",
    "cap_height_for_displacement",
    "usable_volume_fraction",
    "MobilityLimits",
    "mobility_limits",
    "plot_mobility_limits",
    "plot_limit_geometry",
    "write_json_atomic",
]


# ---------------------------------------------------------------------- pure functions of (x, R)
def max_incline(displacement: float, radius: float) -> float:
    """Steepest incline held (and climbed steadily) by centre-of-mass shift, eq. 2.1 [rad].

    Parameters
    ----------
    displacement : float
        ``x`` [m], the largest distance the centre of mass can be moved from the sphere's centre,
        ``0 <= x < R``.
    radius : float
        ``R`` [m], the radius of the sphere, ``> 0``.

    Returns
    -------
    float
        ``asin(x / R)`` [rad].

    Examples
    --------
    >>> round(math.degrees(max_incline(0.5, 1.0)), 6)
    30.0
    """
    x, r = _check_xr(displacement, radius)
    return math.asin(x / r)


def max_step_from_rest(displacement: float, radius: float) -> float:
    """Tallest step climbed from rest by centre-of-mass shift alone, eq. 2.2 [m].

    When the shell first touches a step of height ``h`` the edge is ``sqrt(R^2 - (R - h)^2)``
    ahead of the centre; the sphere tips over it from rest only if the centre of mass can be
    moved that far forward, which gives ``h = R - sqrt(R^2 - x^2)``.

    Parameters
    ----------
    displacement : float
        ``x`` [m], ``0 <= x < R``.
    radius : float
        ``R`` [m], ``> 0``.

    Returns
    -------
    float
        ``R - sqrt(R^2 - x^2)`` [m].
    """
    x, r = _check_xr(displacement, radius)
    return r - math.sqrt(r * r - x * x)


def cap_centroid_depth(cap_height: float, radius: float) -> float:
    """Depth below the sphere's centre of the centroid of a bottom spherical cap [m].

    Parameters
    ----------
    cap_height : float
        ``h`` [m], height of the cap, ``0 < h <= 2 R``.
    radius : float
        ``R`` [m], ``> 0``.

    Returns
    -------
    float
        ``3 (2 R - h)^2 / (4 (3 R - h))`` [m] (derivation in the module docstring).
    """
    r = _check_radius(radius)
    h = float(cap_height)
    if not (0.0 < h <= 2.0 * r):
        raise ParameterError(f"cap_height = {cap_height!r} m must satisfy 0 < cap_height <= 2 * radius = {2 * r!r} m")
    return 3.0 * (2.0 * r - h) ** 2 / (4.0 * (3.0 * r - h))


def cap_height_for_displacement(displacement: float, radius: float) -> float:
    """Height of the bottom cap whose centroid lies at depth *displacement* [m] (root finding).

    Parameters
    ----------
    displacement : float
        ``x`` [m], ``0 <= x < R``.
    radius : float
        ``R`` [m], ``> 0``.

    Returns
    -------
    float
        ``h`` [m] with ``cap_centroid_depth(h, R) == x``; ``2 R`` for ``x = 0``.
    """
    x, r = _check_xr(displacement, radius)
    if x == 0.0:
        return 2.0 * r
    return brentq(lambda h: cap_centroid_depth(h, r) - x, 1e-15 * r, 2.0 * r, xtol=1e-15 * r, rtol=1e-14)


def usable_volume_fraction(displacement: float, radius: float) -> float:
    """Fraction of the sphere's inside a uniform internal mass may fill for displacement x.

    Figure 2-16 (massless shell, the internal mass spread evenly over a bottom spherical cap whose
    centroid is at depth ``x``): 56 %, 34 % and 16 % for ``x = R/3, R/2, 2R/3``.

    Parameters
    ----------
    displacement : float
        ``x`` [m], ``0 <= x < R``.
    radius : float
        ``R`` [m], ``> 0``.

    Returns
    -------
    float
        ``h^2 (3 R - h) / (4 R^3)`` with ``h = cap_height_for_displacement(x, R)``, in ``(0, 1]``.

    Examples
    --------
    >>> round(usable_volume_fraction(1.0, 3.0), 3)
    0.556
    """
    h = cap_height_for_displacement(displacement, radius)
    r = float(radius)
    return h * h * (3.0 * r - h) / (4.0 * r**3)


# ---------------------------------------------------------------------- a robot's limits
@dataclass(frozen=True)
class MobilityLimits:
    """The chapter 2.6 limits of one robot (result of :func:`mobility_limits`).

    Attributes
    ----------
    com_displacement : float
        ``x`` [m], the robot's centre-of-mass displacement (``params.com_displacement``).
    shell_radius : float
        ``R`` [m].
    displacement_ratio : float
        ``x / R`` [-].
    max_incline : float
        [rad], eq. 2.1.
    max_incline_deg : float
        [deg], eq. 2.1.
    max_step : float
        [m], eq. 2.2, from rest.
    max_step_ratio : float
        ``max_step / R`` [-] (the thesis quotes 0.06 for the prototype).
    usable_volume_fraction : float
        [-], figure 2-16's fraction for this ``x / R``.
    """

    com_displacement: float
    shell_radius: float
    displacement_ratio: float
    max_incline: float
    max_incline_deg: float
    max_step: float
    max_step_ratio: float
    usable_volume_fraction: float

    def to_dict(self) -> dict:
        """Plain dict of the fields (SI units, angles in rad and deg as named)."""
        return asdict(self)


def mobility_limits(params: RobotParams) -> MobilityLimits:
    """The chapter 2.6 limits of *params* (``x = params.com_displacement``, ``R = params.shell_radius``).

    The displacement is the pendulum hung straight down: ``x = Mp d / (Ms + Mp)``, the largest the
    pendulum can give when it is swung horizontal.

    Parameters
    ----------
    params : RobotParams
        The robot.

    Returns
    -------
    MobilityLimits

    Examples
    --------
    >>> from spherectl import preset
    >>> round(mobility_limits(preset("prototype")).max_incline_deg, 2)
    20.35
    """
    x, r = params.com_displacement, params.shell_radius
    incline = max_incline(x, r)
    step = max_step_from_rest(x, r)
    return MobilityLimits(
        com_displacement=x, shell_radius=r, displacement_ratio=x / r, max_incline=incline,
        max_incline_deg=math.degrees(incline), max_step=step, max_step_ratio=step / r,
        usable_volume_fraction=usable_volume_fraction(x, r),
    )


# ---------------------------------------------------------------------- plots
def plot_mobility_limits(limits: MobilityLimits | None = None, *, ax=None, mark_ratio: float = 0.5):
    """Figure 2-18: maximum incline and maximum step versus ``x / R``, with the volume fraction.

    Parameters
    ----------
    limits : MobilityLimits, optional
        A robot whose own point is marked.
    ax : matplotlib Axes, optional
        Axes for the incline (left axis); a twin axis carries the step height. New figure if None.
    mark_ratio : float
        The ``x / R`` marked as in the thesis (default 1/2).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if ax is None:
        fig, ax = new_figure(figsize=(7, 4.5))
    else:
        fig = ax.figure
    ratio = np.linspace(0.0, 0.999, 400)
    incline = np.degrees(np.arcsin(ratio))
    step = 1.0 - np.sqrt(1.0 - ratio**2)
    volume = [usable_volume_fraction(k, 1.0) for k in ratio]
    ax.plot(ratio, incline, "C0", label="max incline [deg] (2.1)")
    ax.set_xlabel("CM displacement x / R")
    ax.set_ylabel("max continuous incline [deg]", color="C0")
    twin = ax.twinx()
    twin.plot(ratio, step, "C1", label="max step from rest / R (2.2)")
    twin.plot(ratio, volume, "C2--", label="usable volume fraction (fig. 2-16)")
    twin.set_ylabel("step height / R, volume fraction [-]")
    twin.set_ylim(0.0, 1.05)
    marks = [(mark_ratio, "k", f"x = {mark_ratio:g} R")]
    if limits is not None:
        marks.append((limits.displacement_ratio, "C3", f"this robot, x = {limits.displacement_ratio:.3f} R"))
    for k, colour, label in marks:
        ax.plot([k], [math.degrees(math.asin(k))], "o", color=colour, label=label)
        twin.plot([k], [1.0 - math.sqrt(1.0 - k * k)], "s", color=colour)
    lines = ax.get_legend_handles_labels()
    lines2 = twin.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="upper left", fontsize=8)
    ax.set_title("Mobility limits vs CM displacement (thesis fig. 2-18)")
    ax.grid(True, alpha=0.3)
    return fig


def plot_limit_geometry(displacement: float, radius: float, ax=None, *, fig=None):
    """Figure 2-17: the limiting incline and the limiting step for displacement x.

    Parameters
    ----------
    displacement : float
        ``x`` [m], ``0 <= x < R``.
    radius : float
        ``R`` [m].
    ax : two matplotlib Axes or a Figure, optional
        Where to draw (a Figure without axes gets two); a new figure if None.
    fig : matplotlib Figure, optional
        The older name of *ax* for a Figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    x, r = _check_xr(displacement, radius)
    fig, (ax_a, ax_b) = axes_for(figure_or_axes(ax, fig), 1, 2, figsize=(9, 4), what="plot_limit_geometry")
    theta = max_incline(x, r)
    # (a) incline: contact at the origin, centre along the slope normal, CM straight above contact
    normal = np.array([-math.sin(theta), math.cos(theta)])
    centre = r * normal
    phi = np.linspace(0.0, 2.0 * math.pi, 200)
    ax_a.plot([-1.6 * r * math.cos(theta), 1.6 * r * math.cos(theta)],
              [-1.6 * r * math.sin(theta), 1.6 * r * math.sin(theta)], "k")
    ax_a.plot(centre[0] + r * np.cos(phi), centre[1] + r * np.sin(phi), "C0")
    com = np.array([0.0, r * math.cos(theta)])  # |com - centre| = r sin(theta) = x
    ax_a.plot(*centre, "k+")
    ax_a.plot(*com, "C3o", label=f"CM, x = {x / r:.3f} R")
    ax_a.plot([0.0, 0.0], [0.0, centre[1] + r], "C3:", lw=1)
    ax_a.set_title(f"(a) max incline {math.degrees(theta):.1f} deg")
    # (b) step: edge at (0, h), centre touching it, CM straight above the edge
    h = max_step_from_rest(x, r)
    centre = np.array([-x, r])
    ax_b.plot([-2.2 * r, 0.0, 0.0, 1.2 * r], [0.0, 0.0, h, h], "k")
    ax_b.plot(centre[0] + r * np.cos(phi), centre[1] + r * np.sin(phi), "C0")
    ax_b.plot(*centre, "k+")
    ax_b.plot([0.0], [r], "C3o", label="CM")
    ax_b.plot([0.0, 0.0], [h, 2 * r], "C3:", lw=1)
    ax_b.set_title(f"(b) max step from rest {h / r:.3f} R = {100 * h:.2f} cm")
    for ax in (ax_a, ax_b):
        ax.set_aspect("equal")
        ax.legend(fontsize=8, loc="upper right")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("Mobility limits (thesis fig. 2-17)")
    return fig


# ---------------------------------------------------------------------- helpers
def _check_radius(radius: float) -> float:
    r = float(radius)
    if not (math.isfinite(r) and r > 0.0):
        raise ParameterError(f"radius = {radius!r} m must be a finite number > 0")
    return r


def _check_xr(displacement: float, radius: float) -> tuple[float, float]:
    r = _check_radius(radius)
    x = float(displacement)
    if not (math.isfinite(x) and 0.0 <= x < r):
        raise ParameterError(
            f"displacement = {displacement!r} m must satisfy 0 <= displacement < radius = {r!r} m "
            "(the centre of mass lies inside the sphere)"
        )
    return x, r
