"""Onset maps: the lowest onset speed of straight rolling over one or two design parameters.

For every point of a grid over one or two parameter axes (:data:`~spherectl.stability.axes.PARAMETER_AXES`:
a :class:`~spherectl.model.params.RobotParams` entry, or a derived axis such as ``mass_ratio``) the
growth rate of steady straight rolling is evaluated on a speed grid -- all points and speeds in
chunks through the compiled model (:mod:`spherectl.stability.rolling_batch`) -- and the first
speed at which it rises through zero is refined for all points at once
(:func:`~spherectl.stability.onset.onset_roots`), with the label of the crossing mode.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..exceptions import ParameterError, SteadyMotionError
from ..figures import axes_for, figure_or_file
from ..fileio import atomic_write_json, atomic_write_text
from ..model.params import RobotParams
from ..progress import progress_iter
from .axes import apply_parameter, axis_label, axis_meaning, check_axis_name
from .modes import NEUTRAL_TOL
from .onset import ONSET_XTOL, check_speeds, check_sweep_mode, crossing_labels, onset_roots
from .rolling_batch import growth_at
from .steady import max_straight_speed, require_axisymmetric

__all__ = ["ParameterSweep", "parameter_sweep"]


@dataclass
class ParameterSweep:
    """The lowest onset speed over one or two parameter axes.

    ``onset_speed`` has shape ``(len(values[0]),)`` or ``(len(values[0]), len(values[1]))``:
    the lowest speed of :attr:`speeds` at which steady straight rolling loses stability, nan
    where it does not within the speed range; ``status`` says which ("onset", "stable",
    "unstable throughout": already unstable at the lowest speed); ``crossing_mode`` labels the
    mode that crosses; ``growth_at_top`` the growth rate at the highest speed.
    """

    params: RobotParams
    tilt_mode: str
    servo_kp: float | None
    servo_kd: float | None
    axes: list[str]
    values: list[np.ndarray]
    speeds: np.ndarray
    onset_speed: np.ndarray
    status: np.ndarray
    crossing_mode: np.ndarray
    growth_at_top: np.ndarray

    def to_dict(self) -> dict:
        """Plain dict: axes, speeds, onset-speed grid (None where there is none), status, modes."""
        def grid(a, fmt=float):
            return np.vectorize(lambda v: None if isinstance(v, float) and math.isnan(v) else fmt(v),
                                otypes=[object])(a).tolist()
        return {
            "kind": "parameter_map" if len(self.axes) == 2 else "parameter_sweep",
            "motion": "straight rolling",
            "tilt_mode": self.tilt_mode, "servo_kp": self.servo_kp, "servo_kd": self.servo_kd,
            "axes": [{"name": n, "meaning": axis_meaning(n), "values": v.tolist()}
                     for n, v in zip(self.axes, self.values)],
            "speeds": self.speeds.tolist(),
            "onset_speed": grid(self.onset_speed),
            "status": self.status.tolist(),
            "crossing_mode": self.crossing_mode.tolist(),
            "growth_rate_at_highest_speed": grid(self.growth_at_top),
            "units": {"onset_speed": "m/s", "growth_rate_at_highest_speed": "1/s"},
            "parameters": self.params.to_dict(),
        }

    def csv_text(self) -> str:
        """CSV: one row per grid point."""
        buf = io.StringIO()
        writer = csv.writer(buf)
        writer.writerow(list(self.axes) + ["onset_speed_m_s", "status", "crossing_mode", "growth_at_top_1_s"])
        for idx in np.ndindex(self.onset_speed.shape):
            coords = [f"{self.values[a][i]:.10g}" for a, i in enumerate(idx)]
            writer.writerow(coords + [f"{self.onset_speed[idx]:.10g}", self.status[idx], self.crossing_mode[idx],
                                      f"{self.growth_at_top[idx]:.6g}"])
        return buf.getvalue()

    def save(self, out_dir: str | Path, *, name: str = "map") -> dict[str, Path]:
        """Write ``<name>.json`` and ``<name>.csv`` into *out_dir* (atomically)."""
        out = Path(out_dir)
        return {"json": atomic_write_json(out / f"{name}.json", self.to_dict(), indent=1),
                "csv": atomic_write_text(out / f"{name}.csv", self.csv_text())}

    def plot(self, out_dir: str | Path, *, name: str = "map") -> Path:
        """Write ``<name>.png`` (:meth:`plot_map`) into *out_dir*; return its path."""
        return self.plot_map(Path(out_dir) / f"{name}.png")

    def plot_map(self, path: str | Path | None = None, *, ax=None):
        """The onset speed against the parameter (1-D) or as a contour map over the two parameters
        (2-D; crossed where no onset lies in the speed range): the Figure, or written to *path*;
        drawn on *ax* (an ``Axes`` or a ``Figure``) when given."""
        fig, ax = axes_for(ax, figsize=(7, 5), what="plot_map")
        title = f"Onset speed of straight rolling, tilt {self.tilt_mode}"
        if len(self.axes) == 1:
            ax.plot(self.values[0], self.onset_speed, "o-", ms=3)
            ax.set(xlabel=axis_label(self.axes[0]), ylabel="onset speed [m/s]", title=title)
            ax.grid(True, alpha=0.4)
        else:
            xv, yv = np.meshgrid(self.values[0], self.values[1], indexing="ij")
            data = np.ma.masked_invalid(self.onset_speed)
            if data.count() >= 4:
                cs = ax.contourf(xv, yv, data, levels=14, cmap="viridis")
                ax.contour(xv, yv, data, levels=cs.levels, colors="k", linewidths=0.4)
                fig.colorbar(cs, ax=ax, label="onset speed [m/s]")
            none = np.isnan(self.onset_speed)
            if none.any():
                ax.scatter(xv[none], yv[none], marker="x", s=8, c="0.5",
                           label="no onset in the speed range")
                ax.legend(fontsize=8, loc="upper right")
            ax.set(xlabel=axis_label(self.axes[0]), ylabel=axis_label(self.axes[1]), title=title)
        return figure_or_file(fig, path, dpi=110)



def parameter_sweep(params: RobotParams, axes, speeds, tilt_mode: str = "locked", *,
                    servo_kp: float | None = None, servo_kd: float | None = None,
                    progress: bool = False) -> ParameterSweep:
    """The lowest onset speed of straight rolling over one or two parameter axes.

    Parameters
    ----------
    params : RobotParams
        The base design; each grid point changes only the swept axes.
    axes : dict or sequence of (name, values)
        One or two axes, ``name`` from :data:`PARAMETER_AXES`, ``values`` increasing.
    speeds : array_like
        Speed grid [m/s] on which the onset is bracketed (then refined to :data:`ONSET_XTOL`).
    progress : bool
        Show a progress bar.
    """
    kp, kd = check_sweep_mode(tilt_mode, servo_kp, servo_kd)
    speeds = check_speeds(speeds)
    items = list(axes.items()) if isinstance(axes, dict) else list(axes)
    if not 1 <= len(items) <= 2:
        raise ParameterError(f"axes: give one or two parameter axes, got {len(items)}")
    names, grids = [], []
    for name, values in items:
        check_axis_name(name)
        arr = np.asarray(values, dtype=float).ravel()
        if arr.size < 1 or not np.all(np.isfinite(arr)):
            raise ParameterError(f"axis {name}: values must be one or more finite numbers, got {values!r}")
        names.append(name)
        grids.append(arr)
    shape = tuple(g.size for g in grids)
    variants = []
    for idx in np.ndindex(shape):
        p = params
        for name, grid, i in zip(names, grids, idx):
            p = apply_parameter(p, name, float(grid[i]))
        require_axisymmetric(p)
        if speeds[-1] >= max_straight_speed(p) or -speeds[0] >= max_straight_speed(p):
            raise SteadyMotionError(f"at {', '.join(f'{n} = {g[i]:g}' for n, g, i in zip(names, grids, idx))} "
                                    f"steady rolling is possible only below {max_straight_speed(p):.6g} m/s; "
                                    "narrow the speed range")
        variants.append(p.to_vector())
    pmat = np.array(variants)
    n_pts, n_sp = pmat.shape[0], speeds.size
    growth = np.empty((n_pts, n_sp))
    chunk = max(1, 20_000 // n_sp)
    for lo in progress_iter(range(0, n_pts, chunk), desc=f"map ({tilt_mode})", unit="chunk", disable=not progress):
        hi = min(n_pts, lo + chunk)
        p_rows = np.repeat(pmat[lo:hi], n_sp, axis=0)
        v_rows = np.tile(speeds, hi - lo)
        growth[lo:hi] = growth_at(p_rows, v_rows, tilt_mode, kp, kd).reshape(hi - lo, n_sp)
    above = growth > NEUTRAL_TOL
    onset = np.full(n_pts, np.nan)
    status = np.where(above[:, 0], "unstable throughout", "stable").astype(object)
    crossing = np.full(n_pts, "", dtype=object)
    rising = (~above[:, :-1]) & above[:, 1:]
    has = rising.any(axis=1)
    if has.any():
        k = np.argmax(rising, axis=1)[has]
        pts = np.nonzero(has)[0]
        lo_v, hi_v = speeds[k], speeds[k + 1]
        lo_g, hi_g = growth[pts, k], growth[pts, k + 1]
        roots = onset_roots(pmat[pts], lo_v, hi_v, lo_g, hi_g, tilt_mode, kp, kd)
        onset[pts] = roots
        status[pts] = "onset"
        crossing[pts] = crossing_labels(pmat[pts], roots + ONSET_XTOL, tilt_mode, kp, kd)
    return ParameterSweep(params, tilt_mode, kp if tilt_mode == "servo" else None,
                          kd if tilt_mode == "servo" else None, names, grids, speeds, onset.reshape(shape),
                          status.reshape(shape), crossing.reshape(shape), growth[:, -1].reshape(shape))

