"""Eigenvalue sweeps about steady straight rolling: over speed, and over one or two parameters.

What is computed
----------------
For each speed ``v`` the steady straight rolling (:func:`~spherectl.straight_rolling`: pendulum
pitch and drive torque holding ``v``), the reduced-state linearisation (:mod:`spherectl.stability.linearisation`:
lean, pendulum pitch, [tilt], and the speeds; drive torque held at its steady value, tilt joint
``locked`` at 0, ``passive`` or a ``servo``) and the eigenvalues and eigenvectors of ``A``. The
batch runs through the compiled model mapped over all speeds at once (:mod:`spherectl.stability.batched`).

Modes
-----
Eigenvalues are followed along the sweep by continuity (an assignment that minimises the
distance to the linearly predicted eigenvalue plus the change of eigenvector direction), never
by sort order. Each eigenvalue is labelled from its eigenvector's *rate content*: the modulus of
its components in ``pendulum_pitch_rate`` (pitch), ``axle_rate`` (speed), ``lean_rate`` (lean),
``normal_rate`` (heading) and ``tilt_rate`` (tilt), all in rad/s so they compare:

* ``pitch wobble``: oscillatory, mostly pitch and speed (the fore-aft rocking of the pendulum
  and shell, thesis 3.3.1); ``speed``: real, mostly speed (the forward speed settling);
* ``lean/nutation``: oscillatory, mostly lean and heading: at rest the sideways rocking, at speed
  the nutation of the drive axis about the rolling direction (thesis 3.3.2);
  ``spin/heading``: real, mostly heading rate (the spin about the vertical decaying under the
  spin damping); ``lean`` when real and mostly lean;
* ``tilt wobble`` / ``tilt``: the pendulum swinging sideways on a free or servoed tilt joint;
* ``neutral``: ``|lambda|`` below :data:`NEUTRAL_TOL` (a family of steady motions, e.g. the speed
  without any damping); left out of the stability test.

Onset speed
-----------
The growth rate ``g(v)`` is the largest real part of the non-neutral eigenvalues. An **onset
speed** is a speed where ``g`` crosses :data:`NEUTRAL_TOL` (i.e. zero, up to rounding):
upwards, steady rolling *loses* stability there; downwards it regains it. Crossings are bracketed
on the sweep grid (so a pair closer than the grid spacing can be missed) and refined by root
finding to 1e-6 m/s or better; the crossing mode is the one whose eigenvalue is the largest at
the root. Modes tracked in the sweep and the labels above say *which* motion goes unstable.
"""

from __future__ import annotations

import csv
import io
import math
import platform
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import brentq, linear_sum_assignment

from .._version import __version__
from ..exceptions import ParameterError
from ..fileio import json_text
from ..model.params import RobotParams
from ..progress import progress_iter
from .axes import SWEEP_TILT_MODES, apply_parameter, axis_label, axis_meaning, check_axis_name
from .batched import batch_model
from .linearisation import reduced_indices
from .steady import (
    SteadyMotionError,
    check_servo_gains,
    check_tilt_mode,
    max_straight_speed,
    require_axisymmetric,
)

__all__ = [
    "Onset",
    "SpeedSweep",
    "ParameterSweep",
    "speed_sweep",
    "parameter_sweep",
    "growth_rate",
    "NEUTRAL_TOL",
    "ONSET_XTOL",
]

NEUTRAL_TOL = 1e-8
"""[1/s] eigenvalues with a smaller modulus are neutral; ``g`` crossing this value is an onset."""
ONSET_XTOL = 1e-7
"""[m/s] bracket width at which the root finding of an onset speed stops."""

_GROUPS = {"pitch": "pendulum_pitch_rate", "speed": "axle_rate", "lean": "lean_rate",
           "heading": "normal_rate", "tilt": "tilt_rate"}

# ====================================================================== results
@dataclass(frozen=True)
class Onset:
    """One crossing of the growth rate through zero.

    Attributes
    ----------
    speed : float
        [m/s], refined to :data:`ONSET_XTOL`.
    direction : {"loses stability", "regains stability"}
        As the speed increases through :attr:`speed`.
    mode : int
        Index of the crossing mode's track in the sweep (the member with ``Im >= 0``).
    label : str
        Its label at the crossing (module docstring).
    eigenvalue : complex
        The crossing eigenvalue at the root (its imaginary part is the frequency there [rad/s]).
    shape : dict
        The eigenvector at the root in the named reduced states, ``name -> (modulus, phase_deg)``,
        normalised to the largest modulus 1 with that component at phase 0.
    """

    speed: float
    direction: str
    mode: int
    label: str
    eigenvalue: complex
    shape: dict

    def to_dict(self) -> dict:
        """Plain dict (the eigenvalue as ``[real, imag]``)."""
        return {"speed": self.speed, "direction": self.direction, "mode": self.mode, "label": self.label,
                "eigenvalue": [self.eigenvalue.real, self.eigenvalue.imag],
                "frequency_rad_s": abs(self.eigenvalue.imag), "shape": self.shape}


@dataclass
class SpeedSweep:
    """Eigenvalues of steady straight rolling over speed, tracked mode by mode.

    ``eigenvalues[k, j]`` is track ``j`` at ``speeds[k]``; ``eigenvectors[k, :, j]`` its
    eigenvector in :attr:`state_names` (unit norm); ``labels[k, j]`` its label there.
    """

    params: RobotParams
    tilt_mode: str
    servo_kp: float | None
    servo_kd: float | None
    speeds: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    labels: np.ndarray
    state_names: list[str]
    residuals: np.ndarray
    onsets: list[Onset] = field(default_factory=list)

    # ------------------------------------------------------------------ derived
    @property
    def onset_speeds(self) -> list[float]:
        """Every onset speed [m/s], ascending (both directions; see :attr:`onsets`)."""
        return [o.speed for o in self.onsets]

    @property
    def growth_rates(self) -> np.ndarray:
        """``g(v)``: largest real part of the non-neutral eigenvalues [1/s] at each speed."""
        return _growth(self.eigenvalues)

    @property
    def frequencies(self) -> np.ndarray:
        """``|Im lambda|`` [rad/s], shape (n_speeds, n_modes)."""
        return np.abs(self.eigenvalues.imag)

    @property
    def damping_ratios(self) -> np.ndarray:
        """``-Re lambda / |lambda|`` [-] (nan for a neutral eigenvalue)."""
        mod = np.abs(self.eigenvalues)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(mod > NEUTRAL_TOL, -self.eigenvalues.real / mod, np.nan)

    @property
    def mode_labels(self) -> list[str]:
        """One label per track: the label it carries over most of the sweep."""
        out = []
        for j in range(self.labels.shape[1]):
            values, counts = np.unique(self.labels[:, j], return_counts=True)
            out.append(str(values[np.argmax(counts)]))
        return out

    def mode_shape(self, speed_index: int, mode: int) -> dict:
        """Eigenvector of track *mode* at ``speeds[speed_index]`` as ``name -> (modulus, phase_deg)``."""
        return _shape(self.eigenvectors[speed_index, :, mode], self.state_names)

    def modes(self) -> list[dict]:
        """A description of each track: label, its conjugate track, labels at both ends."""
        conj = _conjugates(self.eigenvalues)
        labels = self.mode_labels
        return [{"index": j, "label": labels[j], "conjugate": conj[j],
                 "label_at_lowest_speed": str(self.labels[0, j]),
                 "label_at_highest_speed": str(self.labels[-1, j])} for j in range(len(labels))]

    # ------------------------------------------------------------------ output
    def to_dict(self) -> dict:
        """Everything ``sweep.json`` holds (module docstring of :mod:`spherectl.cli.sweep`)."""
        return {
            "kind": "speed_sweep",
            "motion": "straight rolling",
            "tilt_mode": self.tilt_mode,
            "servo_kp": self.servo_kp,
            "servo_kd": self.servo_kd,
            "units": {"speeds": "m/s", "eigenvalues": "1/s", "onset_speeds": "m/s"},
            "states": self.state_names,
            "speeds": self.speeds.tolist(),
            "eigenvalues": [[[float(e.real), float(e.imag)] for e in row] for row in self.eigenvalues],
            "growth_rates": self.growth_rates.tolist(),
            "max_residual": float(np.max(self.residuals)),
            "modes": self.modes(),
            "onset_speeds": self.onset_speeds,
            "onsets": [o.to_dict() for o in self.onsets],
            "parameters": self.params.to_dict(),
            "metadata": _metadata(),
        }

    def csv_text(self) -> str:
        """CSV: one row per speed, growth rate, residual, real and imaginary part per mode."""
        buf = io.StringIO()
        writer = csv.writer(buf)
        labels = self.mode_labels
        header = ["speed_m_s", "growth_rate_1_s", "residual"]
        for j, label in enumerate(labels):
            header += [f"mode{j}_real ({label})", f"mode{j}_imag ({label})"]
        writer.writerow(header)
        for k, v in enumerate(self.speeds):
            row = [f"{v:.10g}", f"{self.growth_rates[k]:.10g}", f"{self.residuals[k]:.3g}"]
            for e in self.eigenvalues[k]:
                row += [f"{e.real:.10g}", f"{e.imag:.10g}"]
            writer.writerow(row)
        return buf.getvalue()

    def save(self, out_dir: str | Path, *, extra: dict | None = None) -> dict[str, Path]:
        """Write ``sweep.json`` (with *extra* keys merged in) and ``sweep.csv`` into *out_dir*
        (each atomically)."""
        out = Path(out_dir)
        payload = self.to_dict()
        payload.update(extra or {})
        return {"json": _write(out / "sweep.json", json_text(payload)),
                "csv": _write(out / "sweep.csv", self.csv_text())}

    def plot(self, out_dir: str | Path, *, prefix: str = "") -> dict[str, Path]:
        """Write ``eigenvalues_vs_speed.png`` (real parts solid, imaginary parts dashed, the
        Whipple-bicycle benchmark style) and ``eigenvalue_loci.png`` (complex plane, coloured
        by speed)."""
        plt = _pyplot()
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        labels = self.mode_labels
        colours = {}
        fig, ax = plt.subplots(figsize=(8, 5))
        for j, label in enumerate(labels):
            colour = colours.setdefault(label, f"C{len(colours)}")
            ax.plot(self.speeds, self.eigenvalues[:, j].real, "-", color=colour,
                    label=f"{label} (real)" if label not in [lab for lab in labels[:j]] else None)
            if np.any(self.eigenvalues[:, j].imag > 0):
                ax.plot(self.speeds, self.eigenvalues[:, j].imag, "--", color=colour, lw=0.9,
                        label=f"{label} (imag)" if not any(
                            labels[i] == label and np.any(self.eigenvalues[:, i].imag > 0) for i in range(j)) else None)
        ax.axhline(0.0, color="k", lw=0.8)
        for o in self.onsets:
            ax.axvline(o.speed, color="r", ls=":", lw=1)
            ax.annotate(f"{o.speed:.4g} m/s\n{o.label}", (o.speed, 0), textcoords="offset points",
                        xytext=(4, 8), fontsize=8, color="r")
        ax.set(xlabel="speed [m/s]", ylabel="eigenvalue [1/s]",
               title=f"Straight rolling, tilt {self.tilt_mode}: real (solid) and imaginary (dashed) parts")
        ax.grid(True, alpha=0.4)
        ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        paths = {"eigenvalues": out / f"{prefix}eigenvalues_vs_speed.png"}
        fig.savefig(paths["eigenvalues"], dpi=110)
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(6.5, 5.5))
        speeds = np.repeat(self.speeds[:, None], self.eigenvalues.shape[1], axis=1)
        sc_ = ax.scatter(self.eigenvalues.real.ravel(), self.eigenvalues.imag.ravel(), c=speeds.ravel(),
                         s=4, cmap="viridis")
        fig.colorbar(sc_, ax=ax, label="speed [m/s]")
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set(xlabel="real part [1/s]", ylabel="imaginary part [rad/s]",
               title=f"Eigenvalue loci, tilt {self.tilt_mode}")
        ax.grid(True, alpha=0.4)
        fig.tight_layout()
        paths["loci"] = out / f"{prefix}eigenvalue_loci.png"
        fig.savefig(paths["loci"], dpi=110)
        plt.close(fig)
        return paths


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
        return {"json": _write(out / f"{name}.json", json_text(self.to_dict())),
                "csv": _write(out / f"{name}.csv", self.csv_text())}

    def plot(self, out_dir: str | Path, *, name: str = "map") -> Path:
        """Write ``<name>.png``: the onset speed against the parameter (1-D) or as a contour map
        over the two parameters (2-D; hatched where no onset lies in the speed range)."""
        plt = _pyplot()
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        fig, ax = plt.subplots(figsize=(7, 5))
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
        fig.tight_layout()
        path = out / f"{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return path


# ====================================================================== public functions
def speed_sweep(params: RobotParams, speeds, tilt_mode: str = "locked", *, servo_kp: float | None = None,
                servo_kd: float | None = None, refine: bool = True) -> SpeedSweep:
    """Eigenvalues of steady straight rolling at each of *speeds* [m/s] (increasing).

    Parameters
    ----------
    params : RobotParams
    speeds : array_like
        At least two strictly increasing speeds [m/s]; each must allow steady rolling.
    tilt_mode : {"locked", "passive", "servo"}
    servo_kp, servo_kd : float
        Tilt servo gains [N m/rad], [N m s/rad] (servo mode only, then required).
    refine : bool
        Refine every onset speed by root finding (else only the grid bracket midpoint).

    Examples
    --------
    >>> import numpy as np, spherectl as sc
    >>> sweep = sc.speed_sweep(sc.preset(), np.linspace(0.0, 1.0, 21), "locked")
    >>> [round(v, 3) for v in sweep.onset_speeds]
    [0.072]
    """
    kp, kd = _check_mode(tilt_mode, servo_kp, servo_kd)
    speeds = _check_speeds(speeds)
    require_axisymmetric(params)
    pv = params.to_vector()
    x, u, c, residual = _straight_batch(np.broadcast_to(pv, (speeds.size, 15)), speeds, tilt_mode, kp, kd)
    a = _reduced_jacobians(x, u, c, np.broadcast_to(pv, (speeds.size, 15)), tilt_mode)
    values, vectors = np.linalg.eig(a)
    values, vectors = _track(values, vectors)
    names = [batch_model(tilt_mode).model.state_names[i] for i in reduced_indices(batch_model(tilt_mode).model.state_names)]
    labels = _labels(values, vectors, names)
    sweep = SpeedSweep(params, tilt_mode, kp if tilt_mode == "servo" else None,
                       kd if tilt_mode == "servo" else None, speeds, values, vectors, labels, names, residual)
    sweep.onsets = _onsets(sweep, refine=refine)
    return sweep


def growth_rate(params: RobotParams, speed: float, tilt_mode: str = "locked", *, servo_kp: float | None = None,
                servo_kd: float | None = None) -> float:
    """``g(v)``: the largest real part [1/s] of the non-neutral eigenvalues of straight rolling."""
    kp, kd = _check_mode(tilt_mode, servo_kp, servo_kd)
    require_axisymmetric(params)
    return float(_growth_at(params.to_vector()[None, :], np.array([float(speed)]), tilt_mode, kp, kd)[0])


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
    kp, kd = _check_mode(tilt_mode, servo_kp, servo_kd)
    speeds = _check_speeds(speeds)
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
        growth[lo:hi] = _growth_at(p_rows, v_rows, tilt_mode, kp, kd).reshape(hi - lo, n_sp)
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
        roots = _batched_root(pmat[pts], lo_v, hi_v, lo_g, hi_g, tilt_mode, kp, kd)
        onset[pts] = roots
        status[pts] = "onset"
        crossing[pts] = _crossing_labels(pmat[pts], roots + ONSET_XTOL, tilt_mode, kp, kd)
    return ParameterSweep(params, tilt_mode, kp if tilt_mode == "servo" else None,
                          kd if tilt_mode == "servo" else None, names, grids, speeds, onset.reshape(shape),
                          status.reshape(shape), crossing.reshape(shape), growth[:, -1].reshape(shape))


# ====================================================================== numerics
def _check_mode(tilt_mode, servo_kp, servo_kd):
    check_tilt_mode(tilt_mode)
    if tilt_mode not in SWEEP_TILT_MODES:
        raise ParameterError(f"tilt mode {tilt_mode!r}: an open-loop stability sweep takes the tilt "
                             f"{', '.join(SWEEP_TILT_MODES)} (the torque mode is for control design: linearise())")
    if tilt_mode == "servo":
        return check_servo_gains(servo_kp, servo_kd)
    if servo_kp is not None or servo_kd is not None:
        raise ParameterError(f"servo_kp/servo_kd were given but tilt mode is {tilt_mode!r}; they apply to "
                             "tilt mode 'servo' only")
    return None, None


def _check_speeds(speeds) -> np.ndarray:
    arr = np.asarray(speeds, dtype=float).ravel()
    if arr.size < 2 or not np.all(np.isfinite(arr)) or np.any(np.diff(arr) <= 0):
        raise ParameterError(f"speeds must be at least two finite, strictly increasing values in m/s; got "
                             f"{arr.size} value(s) from {arr[:3].tolist()}{'...' if arr.size > 3 else ''}")
    return arr


def _straight_batch(p_rows, speeds, tilt_mode, kp, kd, *, tol=1e-12, max_iter=8):
    """Straight rolling at every (parameters, speed) row: closed form, then vectorized Newton
    on ``(axle_rate, pendulum_pitch_rate)`` accelerations over ``(pendulum_pitch, drive_torque)``."""
    bm = batch_model(tilt_mode)
    model = bm.model
    n = speeds.size
    ms, r, mp, d, g, f1, f3 = (p_rows[:, i] for i in (0, 1, 5, 6, 10, 11, 13))
    weight = mp * g * d
    load = f3 * r * speeds
    bad = np.abs(load) >= weight
    if bad.any():
        k = int(np.argmax(bad))
        raise SteadyMotionError(f"speed = {speeds[k]:g} m/s is not possible: the rolling resistance needs "
                                f"f3 r v = {abs(load[k]):.6g} N m but the pendulum's weight can react at most "
                                f"Mp g d = {weight[k]:.6g} N m (pendulum horizontal)")
    i_pitch, i_axle, i_pitch_rate = (model.index(s) for s in ("pendulum_pitch", "axle_rate", "pendulum_pitch_rate"))
    x = np.zeros((n, model.nx))
    with np.errstate(invalid="ignore", divide="ignore"):
        x[:, i_pitch] = np.where(weight > 0, -np.arcsin(load / np.where(weight > 0, weight, 1)), 0.0)
    x[:, i_axle] = speeds / r
    u = np.zeros((n, bm.nu))
    u[:, 0] = -(f3 * r + f1 / r) * speeds
    if tilt_mode == "servo":
        c = np.array([kp, kd])
    elif tilt_mode == "locked":
        c = np.array([0.0])
    else:
        c = np.zeros(0)
    red = reduced_indices(model.state_names)
    eq = [i_axle, i_pitch_rate]
    for _ in range(max_iter):
        xdot = bm.xdot(x, u, p_rows, c)
        f = xdot[:, eq]
        if np.max(np.abs(f)) < tol:
            break
        a, b = bm.jacobian(x, u, p_rows, c)
        jac = np.stack([a[:, eq, i_pitch], b[:, eq, 0]], axis=2)
        step = np.linalg.solve(jac, -f[:, :, None])[:, :, 0]
        x[:, i_pitch] += step[:, 0]
        u[:, 0] += step[:, 1]
    residual = np.max(np.abs(bm.xdot(x, u, p_rows, c)[:, red]), axis=1)
    if np.max(residual) > 1e-10:
        k = int(np.argmax(residual))
        raise SteadyMotionError(f"straight rolling at {speeds[k]:g} m/s: Newton's method stopped at a residual "
                                f"of {residual[k]:.3g} 1/s^2")
    return x, u, np.broadcast_to(c, (n, c.size)), residual


def _reduced_jacobians(x, u, c, p_rows, tilt_mode):
    bm = batch_model(tilt_mode)
    a, _ = bm.jacobian(x, u, p_rows, c)
    red = reduced_indices(bm.model.state_names)
    return a[:, red][:, :, red]


def _growth(values: np.ndarray) -> np.ndarray:
    re = np.where(np.abs(values) > NEUTRAL_TOL, values.real, -np.inf)
    return np.max(re, axis=-1)


def _growth_at(p_rows, speeds, tilt_mode, kp, kd):
    x, u, c, _ = _straight_batch(p_rows, speeds, tilt_mode, kp, kd)
    return _growth(np.linalg.eigvals(_reduced_jacobians(x, u, c, p_rows, tilt_mode)))


def _batched_root(p_rows, lo_v, hi_v, lo_g, hi_g, tilt_mode, kp, kd):
    """Roots of ``g(v) - NEUTRAL_TOL`` in the brackets ``[lo_v, hi_v]`` at once: false position
    (Illinois) steps with a bisection every third iteration, to :data:`ONSET_XTOL`."""
    a, b = lo_v.copy(), hi_v.copy()
    fa, fb = lo_g - NEUTRAL_TOL, hi_g - NEUTRAL_TOL
    side = np.zeros(a.size, dtype=int)
    for it in range(200):
        width = b - a
        active = width > ONSET_XTOL
        if not active.any():
            break
        with np.errstate(invalid="ignore", divide="ignore"):
            mid = np.where((it % 3 == 2) | (fb == fa), 0.5 * (a + b), b - fb * (b - a) / (fb - fa))
        mid = np.clip(mid, a + 0.01 * width, b - 0.01 * width)
        f_mid = np.zeros(a.size)
        f_mid[active] = _growth_at(p_rows[active], mid[active], tilt_mode, kp, kd) - NEUTRAL_TOL
        left = active & (f_mid <= 0)   # the root lies above mid
        right = active & (f_mid > 0)
        a[left], fa[left] = mid[left], f_mid[left]
        fb[left & (side == 1)] *= 0.5
        b[right], fb[right] = mid[right], f_mid[right]
        fa[right & (side == -1)] *= 0.5
        side = np.where(left, 1, np.where(right, -1, side))
    return 0.5 * (a + b)


def _crossing_labels(p_rows, speeds, tilt_mode, kp, kd):
    x, u, c, _ = _straight_batch(p_rows, speeds, tilt_mode, kp, kd)
    values, vectors = np.linalg.eig(_reduced_jacobians(x, u, c, p_rows, tilt_mode))
    names = [batch_model(tilt_mode).model.state_names[i] for i in reduced_indices(batch_model(tilt_mode).model.state_names)]
    labels = _labels(values, vectors, names)
    re = np.where(np.abs(values) > NEUTRAL_TOL, values.real, -np.inf)
    return labels[np.arange(len(speeds)), np.argmax(re, axis=1)]


def _track(values: np.ndarray, vectors: np.ndarray):
    """Reorder eigenvalues (and eigenvector columns) along the sweep by continuity."""
    n_sp, n = values.shape
    vals = np.empty_like(values)
    vecs = np.empty_like(vectors)
    order0 = np.lexsort((values[0].imag, values[0].real))
    vals[0], vecs[0] = values[0, order0], vectors[0][:, order0]
    for k in range(1, n_sp):
        pred = 2 * vals[k - 1] - vals[k - 2] if k >= 2 else vals[k - 1]
        scale = 1.0 + np.abs(pred)
        cost = np.abs(pred[:, None] - values[k][None, :]) / scale[:, None]
        overlap = np.abs(vecs[k - 1].conj().T @ vectors[k])
        cost = cost + 0.5 * (1.0 - np.clip(overlap, 0, 1))
        _, cols = linear_sum_assignment(cost)
        vals[k], vecs[k] = values[k, cols], vectors[k][:, cols]
    return vals, vecs


def _labels(values: np.ndarray, vectors: np.ndarray, names: list[str]) -> np.ndarray:
    """Label of each eigenvalue from its eigenvector's rate content (module docstring)."""
    groups = [g for g in _GROUPS if _GROUPS[g] in names]
    rows = [names.index(_GROUPS[g]) for g in groups]
    content = np.abs(vectors[..., rows, :]) ** 2  # (..., group, mode)
    total = content.sum(axis=-2, keepdims=True)
    share = content / np.where(total > 0, total, 1)
    weights = {g: share[..., i, :] for i, g in enumerate(groups)}
    zero = np.zeros(values.shape)
    longitudinal = weights["pitch"] + weights["speed"]
    lateral = weights["lean"] + weights["heading"]
    tilt = weights.get("tilt", zero)
    oscillatory = np.abs(values.imag) > 1e-9 * (1 + np.abs(values))
    out = np.empty(values.shape, dtype=object)
    lon = (longitudinal >= lateral) & (longitudinal >= tilt)
    lat = ~lon & (lateral >= tilt)
    til = ~lon & ~lat
    out[lon & oscillatory] = "pitch wobble"
    out[lon & ~oscillatory & (weights["speed"] >= weights["pitch"])] = "speed"
    out[lon & ~oscillatory & (weights["speed"] < weights["pitch"])] = "pitch"
    out[lat & oscillatory] = "lean/nutation"
    out[lat & ~oscillatory & (weights["heading"] >= weights["lean"])] = "spin/heading"
    out[lat & ~oscillatory & (weights["heading"] < weights["lean"])] = "lean"
    out[til & oscillatory] = "tilt wobble"
    out[til & ~oscillatory] = "tilt"
    out[np.abs(values) <= NEUTRAL_TOL] = "neutral"
    return out


def _conjugates(values: np.ndarray) -> list[int | None]:
    """For each track, the track that is its complex conjugate along the sweep (or None)."""
    n = values.shape[1]
    out: list[int | None] = [None] * n
    for j in range(n):
        if np.all(np.abs(values[:, j].imag) < 1e-12):
            continue
        dist = [np.max(np.abs(values[:, i] - values[:, j].conj())) if i != j else np.inf for i in range(n)]
        i = int(np.argmin(dist))
        if dist[i] < 1e-6 * (1 + np.max(np.abs(values[:, j]))):
            out[j] = i
    return out


def _shape(vector: np.ndarray, names: list[str]) -> dict:
    k = int(np.argmax(np.abs(vector)))
    v = vector / vector[k]
    return {name: [float(abs(c)), float(np.degrees(np.angle(c)))] for name, c in zip(names, v)}


def _onsets(sweep: SpeedSweep, *, refine: bool) -> list[Onset]:
    g = sweep.growth_rates - NEUTRAL_TOL
    out = []
    p = sweep.params
    kwargs = dict(servo_kp=sweep.servo_kp, servo_kd=sweep.servo_kd)
    for k in np.nonzero((g[:-1] > 0) != (g[1:] > 0))[0]:
        lo, hi = sweep.speeds[k], sweep.speeds[k + 1]
        if refine:
            root = brentq(lambda v: growth_rate(p, v, sweep.tilt_mode, **kwargs) - NEUTRAL_TOL, lo, hi,
                          xtol=ONSET_XTOL, rtol=4 * np.finfo(float).eps)
        else:
            root = 0.5 * (lo + hi)
        direction = "loses stability" if g[k + 1] > 0 else "regains stability"
        # the crossing mode: at the unstable side of the root, the largest eigenvalue
        probe = root + (ONSET_XTOL if direction == "loses stability" else -ONSET_XTOL)
        probe = min(max(probe, lo), hi)
        x, u, c, _ = _straight_batch(p.to_vector()[None, :], np.array([probe]), sweep.tilt_mode,
                                     sweep.servo_kp, sweep.servo_kd)
        values, vectors = np.linalg.eig(_reduced_jacobians(x, u, c, p.to_vector()[None, :], sweep.tilt_mode))
        values, vectors = values[0], vectors[0]
        re = np.where(np.abs(values) > NEUTRAL_TOL, values.real, -np.inf)
        best = int(np.argmax(re + 1e-12 * np.sign(values.imag)))  # the member with Im >= 0
        label = str(_labels(values[None, :], vectors[None, :, :], sweep.state_names)[0, best])
        # which track: the nearest tracked eigenvalue, interpolated to the root
        t = (root - lo) / (hi - lo)
        tracked = (1 - t) * sweep.eigenvalues[k] + t * sweep.eigenvalues[k + 1]
        mode = int(np.argmin(np.abs(tracked - values[best])))
        out.append(Onset(float(root), direction, mode, label, complex(values[best]),
                         _shape(vectors[:, best], sweep.state_names)))
    return out


# ====================================================================== files
def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path


def _metadata() -> dict:
    import casadi as ca

    return {"spherectl_version": __version__, "casadi_version": ca.__version__, "numpy_version": np.__version__,
            "python": platform.python_version()}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
