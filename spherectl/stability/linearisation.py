"""Linear models about steady motions: the reduced-state linearisation with exact Jacobians.

About an :class:`~spherectl.stability.steady.OperatingPoint` the analysis-chart model (torque drive held
at the operating drive torque, tilt joint in one of :data:`~spherectl.stability.steady.TILT_MODES`) is
linearised with CasADi's algorithmic derivatives, ``A = dxdot/dx`` and ``B = dxdot/du``.

**The reduced state.** The position ``x, y``, the heading and the spin angle are cyclic (no
equation depends on them; for the spin this needs an axisymmetric shell), and along a steady
motion they change at constant rates. They are dropped: the reduced state is ``lean,
pendulum_pitch, [tilt], lean_rate, axle_rate, normal_rate, pendulum_pitch_rate, [tilt_rate]``
(the tilt entries only when the tilt joint is free), the steady motion is an equilibrium of it,
and ``A`` is constant. Dropping the cyclic coordinates removes their zero eigenvalues and
nothing else: the reduced rows of ``A`` have zero entries in the cyclic columns (checked).

**Inputs.** ``drive_torque`` [N m] in every mode, plus ``tilt_reference`` [rad] (servo) or
``tilt_torque`` [N m] (torque mode, for control design); all deviations from the operating
values.

**Navigation states** (``navigation=True``): the heading and the position re-attached, as
deviations from the steady motion expressed in the frame that moves with it:
``heading_error`` [rad], ``along_track`` and ``cross_track`` [m] (cross-track positive to the
left). Their equations, ``d(heading_error)/dt = d(yaw rate)`` and ``d(e)/dt = -Omega J e +
J v0 heading_error + dv_local``, with ``J`` the 90-degree rotation and ``Omega`` the steady yaw
rate, keep ``A`` constant also in a turn.

A shell that is not axisymmetric makes steady rolling a periodic orbit, for which
:func:`linearise` raises :class:`~spherectl.stability.steady.NotAnEquilibriumError` rather than return a
meaningless matrix (Floquet multipliers are the right tool there).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING
from pathlib import Path

import numpy as np

from ..fileio import atomic_write_json
from .batched import batch_model
from .steady import OperatingPoint, check_tilt_mode, require_axisymmetric

if TYPE_CHECKING:
    import control

__all__ = ["LinearModel", "linearise", "CYCLIC_STATES", "reduced_indices"]

CYCLIC_STATES: tuple[str, ...] = ("x", "y", "heading", "spin")
"""Analysis-chart states dropped from the reduced state (cyclic about a steady motion)."""

NAVIGATION_STATES: tuple[str, ...] = ("heading_error", "along_track", "cross_track")


def reduced_indices(state_names) -> list[int]:
    """Positions of the non-cyclic states in a full analysis-chart state."""
    return [i for i, name in enumerate(state_names) if name not in CYCLIC_STATES]


@dataclass(frozen=True, eq=False)
class LinearModel:
    """A linear model about a steady motion.

    Attributes
    ----------
    a, b : numpy.ndarray
        ``dx/dt = A x + B u`` (deviations; rows and columns in :attr:`state_names`, columns of ``b``
        in :attr:`input_names`).
    states, inputs : tuple of str
    name : str
        The name of :attr:`system`.
    operating_point : OperatingPoint
    tilt_mode : str
    servo_kp, servo_kd : float or None
        Tilt servo gains (servo mode).
    dropped_states : tuple of str
        The cyclic coordinates left out (see the module docstring).
    """

    a: np.ndarray
    b: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    name: str
    operating_point: OperatingPoint
    tilt_mode: str
    servo_kp: float | None
    servo_kd: float | None
    dropped_states: tuple[str, ...] = CYCLIC_STATES

    @functools.cached_property
    def system(self) -> "control.StateSpace":
        """The model as a python-control ``StateSpace``: ``dx/dt = A x + B u``, ``y = x``, with named
        states, inputs and outputs; built on first use (python-control and scipy.signal take about a
        second to import, which a design or report that only reads ``A`` and ``B`` never pays)."""
        import control  # heavy (1 s with scipy.signal): only where the StateSpace is asked for

        n, m = len(self.states), len(self.inputs)
        return control.ss(self.a, self.b, np.eye(n), np.zeros((n, m)), states=list(self.states),
                          inputs=list(self.inputs), outputs=list(self.states), name=self.name)

    @property
    def A(self) -> np.ndarray:
        """State matrix [1/s] (rows and columns in :attr:`state_names`)."""
        return self.a.copy()

    @property
    def B(self) -> np.ndarray:
        """Input matrix (columns in :attr:`input_names`)."""
        return self.b.copy()

    @property
    def state_names(self) -> list[str]:
        """Names of the (reduced, optionally navigation) states."""
        return list(self.states)

    @property
    def input_names(self) -> list[str]:
        """Names of the inputs (deviations from the operating values)."""
        return list(self.inputs)

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``A`` [1/s], sorted by decreasing real part."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.lexsort((-ev.imag, -ev.real))]

    def to_dict(self) -> dict:
        """Plain dict: matrices, names, eigenvalues and the operating point."""
        ev = self.eigenvalues()
        return {
            "tilt_mode": self.tilt_mode,
            "servo_kp": self.servo_kp,
            "servo_kd": self.servo_kd,
            "states": self.state_names,
            "inputs": self.input_names,
            "dropped_states": list(self.dropped_states),
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "eigenvalues": [[float(e.real), float(e.imag)] for e in ev],
            "operating_point": self.operating_point.to_dict(),
        }

    def save(self, path: str | Path) -> Path:
        """Write the model as JSON (atomically)."""
        return atomic_write_json(path, self.to_dict(), indent=2)


def linearise(operating_point: OperatingPoint, tilt_mode: str = "locked", *, servo_kp: float | None = None,
              servo_kd: float | None = None, navigation: bool = False) -> LinearModel:
    """Linearise the robot about *operating_point* in the reduced state.

    Parameters
    ----------
    operating_point : OperatingPoint
        From :func:`~spherectl.straight_rolling` or :func:`~spherectl.steady_turn`.
    tilt_mode : {"locked", "passive", "servo", "torque"}
        The tilt joint: locked at the operating tilt, passive (needs an operating point with
        no tilt torque), a servo with gains *servo_kp* [N m/rad] and *servo_kd* [N m s/rad],
        or the tilt torque as an input.
    navigation : bool
        Append ``heading_error``, ``along_track`` and ``cross_track`` (module docstring).

    Returns
    -------
    LinearModel

    Raises
    ------
    NotAnEquilibriumError
        For a shell that is not axisymmetric about its axle.
    SteadyMotionError
        For a passive tilt at an operating point that needs a tilt torque.

    Examples
    --------
    >>> import spherectl as sc
    >>> lin = sc.linearise(sc.straight_rolling(sc.preset(), 1.0), "locked")
    >>> lin.state_names
    ['lean', 'pendulum_pitch', 'lean_rate', 'axle_rate', 'normal_rate', 'pendulum_pitch_rate']
    """
    check_tilt_mode(tilt_mode)
    op = operating_point
    require_axisymmetric(op.params)
    x, u, c = op.vectors(tilt_mode, servo_kp=servo_kp, servo_kd=servo_kd)
    bm = batch_model(tilt_mode)
    model = bm.model
    a_full, b_full = bm.jacobian(x, u, op.params.to_vector(), c)
    a_full, b_full = a_full[0], b_full[0]
    red = reduced_indices(model.state_names)
    cyc = [i for i in range(model.nx) if i not in red]
    scale = max(1.0, float(np.max(np.abs(a_full))))
    leak = float(np.max(np.abs(a_full[np.ix_(red, cyc)])))
    if leak > 1e-9 * scale:  # pragma: no cover - would be a modelling bug
        raise RuntimeError(f"the reduced equations depend on a cyclic coordinate (|dA| = {leak:.3g})")
    a = a_full[np.ix_(red, red)]
    b = b_full[red, :]
    states = [model.state_names[i] for i in red]
    if navigation:
        a, b = _navigation(a_full, b_full, red, model, op, a, b)
        states = states + list(NAVIGATION_STATES)
    kp = float(servo_kp) if tilt_mode == "servo" else None
    kd = float(servo_kd) if tilt_mode == "servo" else None
    a, b = np.array(a, dtype=float), np.array(b, dtype=float)
    a.flags.writeable = b.flags.writeable = False  # A and B hand out copies; the model stays as linearised
    return LinearModel(a, b, tuple(states), tuple(model.input_names), f"spherectl_{op.kind}_{tilt_mode}", op,
                       tilt_mode, kp, kd)


def _navigation(a_full, b_full, red, model, op, a, b):
    """Append heading error and along/cross-track position deviations (module docstring)."""
    n = len(red)
    i_heading, i_x, i_y = model.index("heading"), model.index("x"), model.index("y")
    omega = op.yaw_rate
    # rows of the full Jacobian at heading = 0: velocity in the moving frame = world velocity
    a_aug = np.zeros((n + 3, n + 3))
    b_aug = np.zeros((n + 3, b_full.shape[1]))
    a_aug[:n, :n] = a
    b_aug[:n] = b
    a_aug[n, :n] = a_full[i_heading, red]
    b_aug[n] = b_full[i_heading]
    for row, i in ((n + 1, i_x), (n + 2, i_y)):
        a_aug[row, :n] = a_full[i, red]
        a_aug[row, n] = a_full[i, i_heading]  # = J v0 (velocity turned by the heading error)
        b_aug[row] = b_full[i]
    # the moving frame turns at the steady yaw rate: d e/dt gains -Omega J e
    a_aug[n + 1, n + 2] += omega
    a_aug[n + 2, n + 1] -= omega
    return a_aug, b_aug

