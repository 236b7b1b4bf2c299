"""The eigenvalue sweep of steady straight rolling over speed, its tracked modes and onsets.

What is computed
----------------
For each speed ``v`` the steady straight rolling (:func:`~spherectl.straight_rolling`: pendulum
pitch and drive torque holding ``v``), the reduced-state linearisation (:mod:`spherectl.stability.linearisation`:
lean, pendulum pitch, [tilt], and the speeds; drive torque held at its steady value, tilt joint
``locked`` at 0, ``passive`` or a ``servo``) and the eigenvalues and eigenvectors of ``A``, all
speeds at once (:mod:`spherectl.stability.rolling_batch`). The eigenvalues are tracked along the
sweep and labelled by the motion they describe (:mod:`spherectl.stability.modes`); the onset
speeds -- where the growth rate crosses zero -- are refined by root finding, with the mode that
crosses (:mod:`spherectl.stability.onset`). The same onsets over one or two design parameters:
:mod:`spherectl.stability.onset_map`.
"""

from __future__ import annotations

import csv
import io
import platform
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from .._version import __version__
from ..display import html_table, one_line
from ..figures import axes_for, figure_or_file
from ..fileio import atomic_write_json, atomic_write_text
from ..model.params import PARAM_NAMES, RobotParams
from .modes import (
    NEUTRAL_TOL,
    conjugate_tracks,
    eigenvector_shape,
    label_modes,
    largest_growth,
    non_neutral_real,
    track_modes,
)
from .onset import ONSET_XTOL, Onset, check_speeds, check_sweep_mode, growth_rate
from .rolling_batch import reduced_jacobians, reduced_state_names, straight_rolling_batch
from .steady import require_axisymmetric

__all__ = ["SpeedSweep", "speed_sweep"]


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

    def __repr__(self) -> str:
        return one_line("SpeedSweep", tilt_mode=self.tilt_mode, speeds=f"{self.speeds[0]:g}..{self.speeds[-1]:g} m/s "
                        f"({len(self.speeds)})", modes=len(self.mode_labels),
                        onset_speeds=[round(v, 4) for v in self.onset_speeds])

    def _repr_html_(self) -> str:
        rows = [("tilt mode", self.tilt_mode), ("speeds [m/s]", f"{self.speeds[0]:g} to {self.speeds[-1]:g}, "
                                                                f"{len(self.speeds)} points"),
                ("modes", ", ".join(dict.fromkeys(self.mode_labels)))]
        rows += [(f"onset at {o.speed:.4g} m/s", f"{o.label} {o.direction}") for o in self.onsets]
        return html_table("SpeedSweep", rows)

    # ------------------------------------------------------------------ derived
    @property
    def onset_speeds(self) -> list[float]:
        """Every onset speed [m/s], ascending (both directions; see :attr:`onsets`)."""
        return [o.speed for o in self.onsets]

    @property
    def growth_rates(self) -> np.ndarray:
        """``g(v)``: largest real part of the non-neutral eigenvalues [1/s] at each speed."""
        return largest_growth(self.eigenvalues)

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
        return eigenvector_shape(self.eigenvectors[speed_index, :, mode], self.state_names)

    def modes(self) -> list[dict]:
        """A description of each track: label, its conjugate track, labels at both ends."""
        conj = conjugate_tracks(self.eigenvalues)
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
        return {"json": atomic_write_json(out / "sweep.json", payload, indent=1),
                "csv": atomic_write_text(out / "sweep.csv", self.csv_text())}

    def plot(self, out_dir: str | Path, *, prefix: str = "") -> dict[str, Path]:
        """Write ``<prefix>eigenvalues_vs_speed.png`` (:meth:`plot_eigenvalues`) and
        ``<prefix>eigenvalue_loci.png`` (:meth:`plot_loci`) into *out_dir*; return their paths."""
        out = Path(out_dir)
        return {"eigenvalues": self.plot_eigenvalues(out / f"{prefix}eigenvalues_vs_speed.png"),
                "loci": self.plot_loci(out / f"{prefix}eigenvalue_loci.png")}

    def plot_eigenvalues(self, path: str | Path | None = None, *, ax=None):
        """Real parts (solid) and imaginary parts (dashed) against speed, the onsets marked (the
        Whipple-bicycle benchmark style): the Figure, or written to *path* and the path returned;
        drawn on *ax* (an ``Axes`` or a ``Figure``) when given."""
        labels = self.mode_labels
        colours = {}
        fig, ax = axes_for(ax, figsize=(8, 5), what="plot_eigenvalues")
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
        return figure_or_file(fig, path, dpi=110)

    def plot_loci(self, path: str | Path | None = None, *, ax=None):
        """The eigenvalues in the complex plane, coloured by speed: the Figure, or written to *path*;
        drawn on *ax* (an ``Axes`` or a ``Figure``) when given."""
        fig, ax = axes_for(ax, figsize=(6.5, 5.5), what="plot_loci")
        speeds = np.repeat(self.speeds[:, None], self.eigenvalues.shape[1], axis=1)
        sc_ = ax.scatter(self.eigenvalues.real.ravel(), self.eigenvalues.imag.ravel(), c=speeds.ravel(),
                         s=4, cmap="viridis")
        fig.colorbar(sc_, ax=ax, label="speed [m/s]")
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set(xlabel="real part [1/s]", ylabel="imaginary part [rad/s]",
               title=f"Eigenvalue loci, tilt {self.tilt_mode}")
        ax.grid(True, alpha=0.4)
        return figure_or_file(fig, path, dpi=110)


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
    kp, kd = check_sweep_mode(tilt_mode, servo_kp, servo_kd)
    speeds = check_speeds(speeds)
    require_axisymmetric(params)
    pv = params.to_vector()
    x, u, c, residual = straight_rolling_batch(np.broadcast_to(pv, (speeds.size, len(PARAM_NAMES))), speeds, tilt_mode, kp, kd)
    a = reduced_jacobians(x, u, c, np.broadcast_to(pv, (speeds.size, len(PARAM_NAMES))), tilt_mode)
    values, vectors = np.linalg.eig(a)
    values, vectors = track_modes(values, vectors)
    names = reduced_state_names(tilt_mode)
    labels = label_modes(values, vectors, names)
    sweep = SpeedSweep(params, tilt_mode, kp if tilt_mode == "servo" else None,
                       kd if tilt_mode == "servo" else None, speeds, values, vectors, labels, names, residual)
    sweep.onsets = _onsets(sweep, refine=refine)
    return sweep



# ---------------------------------------------------------------------- helpers
def _onsets(sweep: SpeedSweep, *, refine: bool) -> list[Onset]:
    """The onsets of *sweep* (:mod:`spherectl.stability.onset`): bracketed on its grid, refined by Brent's method."""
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
        x, u, c, _ = straight_rolling_batch(p.to_vector()[None, :], np.array([probe]), sweep.tilt_mode,
                                             sweep.servo_kp, sweep.servo_kd)
        values, vectors = np.linalg.eig(reduced_jacobians(x, u, c, p.to_vector()[None, :], sweep.tilt_mode))
        values, vectors = values[0], vectors[0]
        best = int(np.argmax(non_neutral_real(values) + 1e-12 * np.sign(values.imag)))  # the member with Im >= 0
        label = str(label_modes(values[None, :], vectors[None, :, :], sweep.state_names)[0, best])
        # which track: the nearest tracked eigenvalue, interpolated to the root
        t = (root - lo) / (hi - lo)
        tracked = (1 - t) * sweep.eigenvalues[k] + t * sweep.eigenvalues[k + 1]
        mode = int(np.argmin(np.abs(tracked - values[best])))
        out.append(Onset(float(root), direction, mode, label, complex(values[best]),
                         eigenvector_shape(vectors[:, best], sweep.state_names)))
    return out



def _metadata() -> dict:
    return {"spherectl_version": __version__, "casadi_version": ca.__version__, "numpy_version": np.__version__,
            "python": platform.python_version()}
