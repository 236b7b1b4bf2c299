"""LQR design for drive and tilt about straight rolling, augmented for tracking speed and heading.

The plant (:func:`~spherectl.stability.linearisation.linearise`, tilt mode ``torque``) is the reduced
analysis-chart model about steady straight rolling at speed ``v0``, in deviations from it::

    d/dt x = A x + B u,    x = (lean, pendulum_pitch, tilt, lean_rate, axle_rate, normal_rate,
                                pendulum_pitch_rate, tilt_rate),   u = (drive_torque, tilt_torque)

**Augmented model** (the *design states*, :data:`DESIGN_STATES`, in this order)::

    d/dt heading_error        = normal_rate            (linearised yaw rate, lean = 0)
    d/dt speed_error_integral = r * axle_rate          (linearised forward-speed error)

``heading_error = heading - heading_reference`` [rad] (wrapped to (-pi, pi]) re-attaches the
cyclic heading; ``speed_error_integral = integral (v - v_ref) dt`` [m] removes the steady-state
speed error. A constant heading reference is then tracked without steady-state error too, since
the heading is an integrator of the plant itself.

**Control law** (signs): ``u = u0 - K x_aug`` with ``x_aug`` the deviation of the design states
from the operating point and ``u0`` the operating torques (``drive_torque`` < 0 rolls towards +X,
see docs/model.md). The continuous gain minimises ``integral (x' Q x + u' R u) dt``; the
discrete gain is designed on the zero-order-hold discretisation of the plant at the sample time
``Ts`` with the integrator discretised as the controller runs it, ``z[k+1] = z[k] + Ts r
axle_rate[k]`` (forward Euler), and minimises ``sum (x' Qd x + u' Rd u)`` with ``Qd = Q Ts`` and
``Rd = R Ts`` (the rectangle rule of the continuous cost: the discrete gain tends to the
continuous one as ``Ts -> 0``, with an error of order ``Ts``).

**Heading at standstill.** At ``v0 = 0`` the tilt torque has no yaw moment (the gyroscopic
coupling that steers is proportional to the speed), so the heading is uncontrollable and no LQR
can include it: a design with ``heading=False`` leaves it out (its column of ``K`` and its row and
column of ``P`` are zero). The schedule (:mod:`spherectl.control.schedule`) does this below a stated
speed.

**Weights.** :class:`LqrWeights` holds ``Q`` (design-state units, SI) and ``R`` (1/(N m)^2);
:meth:`LqrWeights.bryson` builds them by Bryson's rule ``Q_ii = 1 / max_i^2``, ``R_jj = 1 /
max_j^2`` from allowed deviations in physical terms: angles in degrees (``lean_deg = 2``), rates
in degrees per second (``lean_rate_deg_s``), ``forward_speed`` [m/s] for the axle rate (``max
axle_rate = max forward_speed / r``), torques in N m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import scipy.linalg

from ..exceptions import ParameterError, did_you_mean
from ..fileio import to_jsonable
from ..stability.linearisation import linearise
from ..stability.steady import OperatingPoint

__all__ = [
    "STATE_INDEX",
    "BRYSON_SPAN",
    "bryson_value",
    "N_STATES",
    "N_INPUTS",
    "DESIGN_STATES",
    "DESIGN_INPUTS",
    "STATE_DEFINITIONS",
    "INPUT_DEFINITIONS",
    "LqrWeights",
    "AugmentedModel",
    "LqrDesign",
    "augmented_model",
    "zoh",
    "continuous_lqr",
    "discrete_lqr",
    "design_lqr",
    "discrete_gain",
    "turn_trim_slopes",
]

PLANT_STATES: tuple[str, ...] = ("lean", "pendulum_pitch", "tilt", "lean_rate", "axle_rate", "normal_rate",
                                 "pendulum_pitch_rate", "tilt_rate")
DESIGN_STATES: tuple[str, ...] = PLANT_STATES + ("heading_error", "speed_error_integral")
"""The augmented design states, in the order of the columns of every gain matrix."""

DESIGN_INPUTS: tuple[str, ...] = ("drive_torque", "tilt_torque")
"""The inputs, in the order of the rows of every gain matrix."""

STATE_INDEX: dict[str, int] = {name: i for i, name in enumerate(DESIGN_STATES)}
"""The index of each design state in :data:`DESIGN_STATES`."""

N_STATES, N_INPUTS = len(DESIGN_STATES), len(DESIGN_INPUTS)
"""The number of design states and of inputs."""

STATE_DEFINITIONS: dict[str, tuple[str, str]] = {
    "lean": ("rad", "elevation of the axle above horizontal, positive with the axle's +y end up "
                    "(ZXY Euler angle phi of the shell, R_S = Rz(heading) Rx(lean) Ry(spin))"),
    "pendulum_pitch": ("rad", "absolute pitch of the pendulum about the axle, spin + drive angle; 0 hanging, "
                              "negative with its centre of mass ahead of the shell centre, wrapped to (-pi, pi]"),
    "tilt": ("rad", "tilt joint angle beta of the pendulum about its own x axis"),
    "lean_rate": ("rad/s", "shell angular velocity about the x axis of the axle frame A = Rz(heading) Rx(lean) "
                           "(the direction of travel)"),
    "axle_rate": ("rad/s", "shell angular velocity about the axle (y axis of A); forward speed = shell_radius * "
                           "axle_rate when the axle is level"),
    "normal_rate": ("rad/s", "shell angular velocity about the z axis of A; = yaw rate * cos(lean)"),
    "pendulum_pitch_rate": ("rad/s", "rate of pendulum_pitch"),
    "tilt_rate": ("rad/s", "tilt joint rate"),
    "heading_error": ("rad", "heading minus heading reference, wrapped to (-pi, pi]; heading is the direction of "
                             "travel from world X, positive turning left"),
    "speed_error_integral": ("m", "integral over time of (forward speed - reference speed)"),
}
"""Design state -> (unit, definition). Gains act on deviations from the operating point."""

INPUT_DEFINITIONS: dict[str, tuple[str, str]] = {
    "drive_torque": ("N m", "drive motor torque on the pendulum about the axle (reaction on the shell); negative "
                            "swings the pendulum forward and rolls the robot forward"),
    "tilt_torque": ("N m", "tilt motor torque on the pendulum about its own x axis (reaction on the shell)"),
}
"""Input -> (unit, definition)."""

_ANGLE_STATES = ("lean", "pendulum_pitch", "tilt", "heading_error")
_RATE_STATES = ("lean_rate", "axle_rate", "normal_rate", "pendulum_pitch_rate", "tilt_rate")


BRYSON_SPAN: tuple[float, float] = (1e-4, 1e4)
"""Range of a finite allowed deviation or input in Bryson's rule, in the file's units (deg, deg/s,
m/s, m, N m): the weights ``1 / max^2`` then span at most 1e16, what a double-precision Riccati
solve resolves (an allowed lean of 1e-9 deg failed inside it as "not stabilisable")."""


def bryson_value(what: str, value, *, allow_inf: bool = False) -> float:
    """*value* as an allowed deviation or input of Bryson's rule: a number > 0 within
    :data:`BRYSON_SPAN` (``inf`` too when *allow_inf*: not weighted); else a one-line
    :class:`ParameterError` naming *what*."""
    return _positive(what, value, allow_inf=allow_inf, span=BRYSON_SPAN)

@dataclass(frozen=True)
class LqrWeights:
    """LQR weights on the design states and the inputs (SI units throughout).

    Attributes
    ----------
    Q : ndarray, shape (10, 10)
        Symmetric positive semi-definite, rows and columns in :data:`DESIGN_STATES`.
    R : ndarray, shape (2, 2)
        Symmetric positive definite [1/(N m)^2], rows and columns in :data:`DESIGN_INPUTS`.
    source : dict
        How the weights were made (``{"rule": "bryson", ...}`` or ``{"rule": "raw"}``), for the
        design file.
    """

    Q: np.ndarray
    R: np.ndarray
    source: dict = field(default_factory=lambda: {"rule": "raw"})

    def __post_init__(self) -> None:
        q = _matrix("Q", self.Q, len(DESIGN_STATES))
        r = _matrix("R", self.R, len(DESIGN_INPUTS))
        if np.min(np.linalg.eigvalsh(q)) < -1e-12 * max(1.0, float(np.max(np.abs(q)))):
            raise ParameterError(f"Q has a negative eigenvalue ({np.min(np.linalg.eigvalsh(q)):.3g}): it must be "
                                 "positive semi-definite (a weight cannot reward a deviation)")
        if not np.min(np.linalg.eigvalsh(r)) > 0:
            raise ParameterError(f"R has eigenvalues {np.linalg.eigvalsh(r).tolist()}: it must be positive definite "
                                 "(every torque must cost something, else the gain is unbounded)")
        object.__setattr__(self, "Q", q)
        object.__setattr__(self, "R", r)

    @classmethod
    def bryson(cls, allowed_deviation: Mapping[str, float], allowed_input: Mapping[str, float], *,
               shell_radius: float) -> "LqrWeights":
        """Bryson's rule: ``Q_ii = 1 / max_i^2``, ``R_jj = 1 / max_j^2``.

        Parameters
        ----------
        allowed_deviation : mapping
            One entry for every design state, by its SI name (``lean`` [rad]) or with a unit
            suffix: ``<angle>_deg`` [deg] for angles, ``<rate>_deg_s`` [deg/s] for rates, and
            ``forward_speed`` [m/s] for the axle rate. Values > 0; ``inf`` leaves a state
            unweighted.
        allowed_input : mapping
            ``drive_torque`` and ``tilt_torque`` [N m], finite and > 0.
        shell_radius : float
            [m], converts ``forward_speed`` into the axle rate.
        """
        maxima = {}
        for key, value in allowed_deviation.items():
            state, scale = _deviation_key(key, shell_radius)
            if state in maxima:
                raise ParameterError(f"allowed deviation of {state!r} given twice (as {key!r} and another key)")
            maxima[state] = bryson_value(f"allowed deviation {key}", value, allow_inf=True) * scale
        missing = [s for s in DESIGN_STATES if s not in maxima]
        if missing:
            raise ParameterError(f"allowed deviations missing for {', '.join(missing)}: give every design state "
                                 f"({', '.join(DESIGN_STATES)}), inf for one that is not weighted")
        for key in allowed_input:
            if key not in DESIGN_INPUTS:
                raise ParameterError(f"allowed input {key!r} is not an input{did_you_mean(key, DESIGN_INPUTS)}; "
                                     f"inputs: {', '.join(DESIGN_INPUTS)}")
        missing = [u for u in DESIGN_INPUTS if u not in allowed_input]
        if missing:
            raise ParameterError(f"allowed input missing for {', '.join(missing)} [N m]")
        rmax = [bryson_value(f"allowed input {u}", allowed_input[u]) for u in DESIGN_INPUTS]
        q = np.diag([0.0 if math.isinf(maxima[s]) else 1.0 / maxima[s] ** 2 for s in DESIGN_STATES])
        r = np.diag([1.0 / m ** 2 for m in rmax])
        source = {"rule": "bryson", "allowed_deviation": dict(allowed_deviation),
                  "allowed_input": dict(allowed_input),
                  "allowed_deviation_si": {s: maxima[s] for s in DESIGN_STATES}}
        return cls(q, r, source)

    def restricted(self, keep: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """``(Q, R)`` with Q restricted to the design states at positions *keep*."""
        return self.Q[np.ix_(keep, keep)], self.R

    def to_dict(self) -> dict:
        """Plain dict: ``Q``, ``R`` as nested lists, names and the source."""
        return {"state_names": list(DESIGN_STATES), "input_names": list(DESIGN_INPUTS),
                "Q": self.Q.tolist(), "R": self.R.tolist(), "source": to_jsonable(self.source)}


@dataclass(frozen=True)
class AugmentedModel:
    """The augmented continuous model ``d/dt x = A x + B u`` about one operating point.

    Attributes
    ----------
    A, B : ndarray
        In the order of :attr:`state_names` and :data:`DESIGN_INPUTS`.
    state_names : tuple of str
        :data:`DESIGN_STATES`, without ``heading_error`` when ``heading`` is False.
    operating_point : OperatingPoint
    """

    A: np.ndarray
    B: np.ndarray
    state_names: tuple[str, ...]
    operating_point: OperatingPoint

    @property
    def integrator_row(self) -> np.ndarray:
        """Row ``C`` with ``d/dt speed_error_integral = C x`` (the linearised speed error)."""
        return self.A[self.state_names.index("speed_error_integral")]

    def discrete(self, sample_time: float) -> tuple[np.ndarray, np.ndarray]:
        """``(Ad, Bd)``: the plant's zero-order hold at *sample_time* [s], with the speed-error
        integrator discretised by the forward Euler rule the controller uses."""
        ts = _sample_time(sample_time)
        i = self.state_names.index("speed_error_integral")
        plant = [k for k in range(len(self.state_names)) if k != i]
        ad_p, bd_p = zoh(self.A[np.ix_(plant, plant)], self.B[plant], ts)
        n = len(self.state_names)
        ad, bd = np.zeros((n, n)), np.zeros((n, self.B.shape[1]))
        ad[np.ix_(plant, plant)] = ad_p
        bd[plant] = bd_p
        ad[i, i] = 1.0
        ad[i, plant] = ts * self.A[i, plant]
        return ad, bd


def augmented_model(operating_point: OperatingPoint, *, heading: bool = True) -> AugmentedModel:
    """The augmented model (module docstring) about a straight-rolling *operating_point*.

    Raises
    ------
    ParameterError
        If the operating point is not straight rolling.
    """
    op = operating_point
    if op.kind != "straight":
        raise ParameterError(f"operating point kind = {op.kind!r}: the LQR design is about straight rolling "
                             "(spherectl.straight_rolling)")
    lin = linearise(op, "torque")
    if tuple(lin.state_names) != PLANT_STATES or tuple(lin.input_names) != DESIGN_INPUTS:
        raise RuntimeError(f"unexpected reduced model layout {lin.state_names}, {lin.input_names}")  # pragma: no cover
    names = tuple(s for s in DESIGN_STATES if heading or s != "heading_error")
    n, n_p = len(names), len(PLANT_STATES)
    a, b = np.zeros((n, n)), np.zeros((n, len(DESIGN_INPUTS)))
    a[:n_p, :n_p] = lin.A
    b[:n_p] = lin.B
    if heading:
        a[names.index("heading_error"), PLANT_STATES.index("normal_rate")] = 1.0
    a[names.index("speed_error_integral"), PLANT_STATES.index("axle_rate")] = op.params.shell_radius
    return AugmentedModel(a, b, names, op)


def zoh(a, b, sample_time: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation: ``Ad = e^{A Ts}``, ``Bd = integral_0^Ts e^{A s} ds B``
    (one matrix exponential of the block matrix ``[[A, B], [0, 0]] Ts``)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ts = _sample_time(sample_time)
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    e = scipy.linalg.expm(block * ts)
    return e[:n, :n], e[:n, n:]


def continuous_lqr(a, b, q, r) -> tuple[np.ndarray, np.ndarray]:
    """``(K, P)``: ``P`` the stabilising solution of ``A'P + PA - PBR^-1B'P + Q = 0``,
    ``K = R^-1 B' P``; ``u = -K x`` minimises ``integral (x'Qx + u'Ru) dt``.

    Raises
    ------
    ParameterError
        If no stabilising solution exists (an unstable or neutral mode that the inputs cannot
        move, or that ``Q`` does not see).
    """
    a, b, q, r = (np.asarray(m, dtype=float) for m in (a, b, q, r))
    try:
        p = scipy.linalg.solve_continuous_are(a, b, q, r)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ParameterError(f"the continuous Riccati equation has no stabilising solution ({exc}): an unstable or "
                             "neutral mode is not stabilisable by the inputs or not weighted in Q") from None
    p = 0.5 * (p + p.T)
    k = np.linalg.solve(r, b.T @ p)
    return k, p


def discrete_lqr(ad, bd, qd, rd) -> tuple[np.ndarray, np.ndarray]:
    """``(K, P)``: ``P`` the stabilising solution of the discrete Riccati equation
    ``P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q``, ``K = (R + B'PB)^-1 B'PA``; ``u[k] = -K x[k]``
    minimises ``sum (x'Qx + u'Ru)``.

    Raises
    ------
    ParameterError
        If no stabilising solution exists.
    """
    ad, bd, qd, rd = (np.asarray(m, dtype=float) for m in (ad, bd, qd, rd))
    try:
        p = scipy.linalg.solve_discrete_are(ad, bd, qd, rd)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ParameterError(f"the discrete Riccati equation has no stabilising solution ({exc}): an unstable or "
                             "neutral mode is not stabilisable by the inputs or not weighted in Q") from None
    p = 0.5 * (p + p.T)
    k = np.linalg.solve(rd + bd.T @ p @ bd, bd.T @ p @ ad)
    return k, p


@dataclass(frozen=True)
class LqrDesign:
    """Continuous and discrete LQR gains about one straight-rolling operating point.

    Gains and Riccati solutions are always full size, in :data:`DESIGN_INPUTS` x
    :data:`DESIGN_STATES`; with ``heading=False`` the heading column (and row/column of ``P``)
    is zero.

    Attributes
    ----------
    operating_point : OperatingPoint
    sample_time : float
        [s] of the discrete design.
    heading : bool
        Whether the heading is part of the design.
    A, B : ndarray
        Augmented continuous model, always full size (the heading row ``d heading_error / dt =
        normal_rate`` is kept even when the heading is not designed for).
    Ad, Bd : ndarray
        Its discretisation (:meth:`AugmentedModel.discrete`).
    weights : LqrWeights
    K_continuous, P_continuous, K_discrete, P_discrete : ndarray
    """

    operating_point: OperatingPoint
    sample_time: float
    heading: bool
    A: np.ndarray
    B: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    weights: LqrWeights
    K_continuous: np.ndarray
    P_continuous: np.ndarray
    K_discrete: np.ndarray
    P_discrete: np.ndarray

    @property
    def speed(self) -> float:
        """Forward speed of the operating point [m/s]."""
        return self.operating_point.speed

    @property
    def active(self) -> list[int]:
        """Positions of the designed states (all but the heading when ``heading`` is False)."""
        return [i for i, s in enumerate(DESIGN_STATES) if self.heading or s != "heading_error"]

    def closed_loop_continuous(self) -> np.ndarray:
        """Eigenvalues of ``A - B K`` over the designed states [1/s] (decreasing real part)."""
        i = self.active
        ev = np.linalg.eigvals(self.A[np.ix_(i, i)] - self.B[i] @ self.K_continuous[:, i])
        return ev[np.lexsort((-ev.imag, -ev.real))]

    def closed_loop_discrete(self) -> np.ndarray:
        """Eigenvalues of ``Ad - Bd K`` over the designed states (decreasing modulus)."""
        i = self.active
        ev = np.linalg.eigvals(self.Ad[np.ix_(i, i)] - self.Bd[i] @ self.K_discrete[:, i])
        return ev[np.lexsort((-ev.imag, -np.abs(ev)))]

    def open_loop(self) -> np.ndarray:
        """Eigenvalues of ``A`` over all design states [1/s] (the two integrators at 0)."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.lexsort((-ev.imag, -ev.real))]

    def to_dict(self) -> dict:
        """Plain dict: both gains, the Riccati solutions, names, eigenvalues, the operating point."""
        op = self.operating_point
        return {
            "speed": self.speed,
            "sample_time": self.sample_time,
            "heading_in_design": self.heading,
            "state_names": list(DESIGN_STATES),
            "input_names": list(DESIGN_INPUTS),
            "K_discrete": self.K_discrete.tolist(),
            "K_continuous": self.K_continuous.tolist(),
            "P_discrete": self.P_discrete.tolist(),
            "P_continuous": self.P_continuous.tolist(),
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "operating_point": {
                "state": {**{s: _op_value(op, s) for s in DESIGN_STATES}},
                "inputs": {"drive_torque": op.drive_torque, "tilt_torque": op.tilt_torque},
                "forward_speed": op.speed,
                "residual": op.residual,
            },
            "closed_loop_eigenvalues_continuous": _complex_list(self.closed_loop_continuous()),
            "closed_loop_eigenvalues_discrete": _complex_list(self.closed_loop_discrete()),
            "open_loop_eigenvalues": _complex_list(self.open_loop()),
        }


def design_lqr(operating_point: OperatingPoint, weights: LqrWeights, sample_time: float, *,
               heading: bool = True) -> LqrDesign:
    """Continuous and discrete (ZOH at *sample_time* [s]) LQR about a straight-rolling point.

    Parameters
    ----------
    operating_point : OperatingPoint
        From :func:`~spherectl.straight_rolling`.
    weights : LqrWeights
    sample_time : float
        [s] of the controller, > 0.
    heading : bool
        Include the heading (impossible at standstill: see the module docstring).

    Raises
    ------
    ParameterError
        For an operating point that is not straight rolling, or weights with no stabilising
        solution (the message names the speed).

    Examples
    --------
    >>> import spherectl as sc
    >>> w = sc.LqrWeights.bryson({"lean_deg": 2, "pendulum_pitch_deg": 10, "tilt_deg": 20,
    ...     "lean_rate_deg_s": 50, "forward_speed": 0.2, "normal_rate_deg_s": 50,
    ...     "pendulum_pitch_rate_deg_s": 100, "tilt_rate_deg_s": 100, "heading_error_deg": 10,
    ...     "speed_error_integral": 0.2}, {"drive_torque": 5, "tilt_torque": 5}, shell_radius=0.25)
    >>> d = sc.design_lqr(sc.straight_rolling(sc.preset(), 3.0), w, 0.005)
    >>> bool(max(d.closed_loop_continuous().real) < 0), bool(max(abs(d.closed_loop_discrete())) < 1)
    (True, True)
    """
    ts = _sample_time(sample_time)
    aug = augmented_model(operating_point, heading=True)
    full = list(range(len(DESIGN_STATES)))
    keep = full if heading else [i for i in full if DESIGN_STATES[i] != "heading_error"]
    a, b = aug.A, aug.B
    ad, bd = aug.discrete(ts)
    q, r = weights.restricted(keep)
    where = f"at speed {operating_point.speed:g} m/s"
    try:
        kc_k, pc_k = continuous_lqr(a[np.ix_(keep, keep)], b[keep], q, r)
        kd_k, pd_k = discrete_lqr(ad[np.ix_(keep, keep)], bd[keep], q * ts, r * ts)
    except ParameterError as exc:
        raise ParameterError(f"LQR {where}: {exc}") from None
    kc, kd = np.zeros((2, len(full))), np.zeros((2, len(full)))
    pc, pd = np.zeros((len(full), len(full))), np.zeros((len(full), len(full)))
    kc[:, keep], kd[:, keep] = kc_k, kd_k
    pc[np.ix_(keep, keep)], pd[np.ix_(keep, keep)] = pc_k, pd_k
    design = LqrDesign(operating_point, ts, heading, a, b, ad, bd, weights, kc, pc, kd, pd)
    worst_c = float(np.max(design.closed_loop_continuous().real))
    worst_d = float(np.max(np.abs(design.closed_loop_discrete())))
    if not (worst_c < 0 and worst_d < 1):
        unweighted = [DESIGN_STATES[i] for i in keep if weights.Q[i, i] == 0]
        raise ParameterError(
            f"LQR {where}: the closed loop is not asymptotically stable (largest real part {worst_c:.3g} 1/s, "
            f"largest discrete |z| {worst_d:.6g}); a neutral or unstable mode is not weighted"
            + (f" (unweighted states: {', '.join(unweighted)}: give them a finite allowed deviation)"
               if unweighted else "")
        )
    return design


def discrete_gain(operating_point: OperatingPoint, weights: LqrWeights, sample_time: float, *,
                  heading: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """``(K, P)`` of the discrete design (:func:`design_lqr`): the gain and the Riccati solution,
    e.g. for an MPC's terminal cost ``x' P x`` and fallback ``u = -K x``."""
    d = design_lqr(operating_point, weights, sample_time, heading=heading)
    return d.K_discrete, d.P_discrete


def turn_trim_slopes(operating_point: OperatingPoint) -> tuple[np.ndarray, np.ndarray]:
    """Feedforward for turning: the change of the steady design state and torques per unit yaw
    rate [per rad/s] at constant forward speed, from the linear model about straight rolling.

    Solves the five acceleration rows of ``A x + B u = 0`` for ``(lean, pendulum_pitch, tilt,
    drive_torque, tilt_torque)`` with ``normal_rate = 1`` and ``axle_rate = 0`` (speed held) and
    the joint rates zero. Returns ``(dx, du)`` over :data:`DESIGN_STATES` and
    :data:`DESIGN_INPUTS`; zeros at standstill, where no steady turn exists. To first order,
    the steady turn with yaw rate ``w`` is ``x0 + w dx``, ``u0 + w du``
    (:func:`~spherectl.stability.steady.steady_turn` gives the exact one).
    """
    dx, du = np.zeros(len(DESIGN_STATES)), np.zeros(len(DESIGN_INPUTS))
    if operating_point.speed == 0.0:
        return dx, du
    lin = linearise(operating_point, "torque")
    rows = [PLANT_STATES.index(n) for n in ("lean_rate", "axle_rate", "normal_rate", "pendulum_pitch_rate", "tilt_rate")]
    cols = [PLANT_STATES.index(n) for n in ("lean", "pendulum_pitch", "tilt")]
    m = np.hstack([lin.A[np.ix_(rows, cols)], lin.B[rows]])
    rhs = -lin.A[rows, PLANT_STATES.index("normal_rate")]
    sol = np.linalg.solve(m, rhs)
    for k, c in enumerate(cols):
        dx[c] = sol[k]
    dx[PLANT_STATES.index("normal_rate")] = 1.0
    du[:] = sol[3:]
    return dx, du


# ---------------------------------------------------------------------- helpers
def _op_value(op: OperatingPoint, state: str) -> float:
    if state in ("heading_error", "speed_error_integral", "lean_rate", "pendulum_pitch_rate", "tilt_rate"):
        return 0.0
    return float(getattr(op, state))


def _complex_list(values) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in values]


def _deviation_key(key: str, shell_radius: float) -> tuple[str, float]:
    """Design state and SI scale of an allowed-deviation key."""
    if key in DESIGN_STATES:
        return key, 1.0
    if key == "forward_speed":
        return "axle_rate", 1.0 / shell_radius
    if key.endswith("_deg_s") and key[:-6] in _RATE_STATES:
        return key[:-6], math.pi / 180.0
    if key.endswith("_deg") and key[:-4] in _ANGLE_STATES:
        return key[:-4], math.pi / 180.0
    options = list(DESIGN_STATES) + [f"{s}_deg" for s in _ANGLE_STATES] + [f"{s}_deg_s" for s in _RATE_STATES] + [
        "forward_speed"]
    raise ParameterError(f"allowed deviation {key!r} is not a design state{did_you_mean(key, options)}; use a state "
                         f"name in SI units ({', '.join(DESIGN_STATES)}), <angle>_deg, <rate>_deg_s or forward_speed")


def _positive(what: str, value, *, allow_inf: bool = False, span: tuple[float, float] | None = None) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} = {value!r} must be a number") from None
    if isinstance(value, bool) or math.isnan(v) or not v > 0 or (math.isinf(v) and not allow_inf):
        raise ParameterError(f"{what} = {value!r} is not allowed: it must be a "
                             f"{'number > 0 (inf: not weighted)' if allow_inf else 'finite number > 0'}")
    if span is not None and math.isfinite(v) and not span[0] <= v <= span[1]:
        raise ParameterError(f"{what} = {value!r} is not allowed: a finite allowed deviation or input lies in "
                             f"[{span[0]:g}, {span[1]:g}] of its unit{' (inf: not weighted)' if allow_inf else ''}; "
                             "beyond, the weights span more than the Riccati solver resolves")
    return v


def _matrix(name: str, value, n: int) -> np.ndarray:
    try:
        m = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a {n}x{n} matrix of numbers") from None
    if m.shape != (n, n):
        raise ParameterError(f"{name} has shape {m.shape}; it must be {n}x{n} "
                             f"({', '.join(DESIGN_STATES if n == len(DESIGN_STATES) else DESIGN_INPUTS)})")
    if not np.all(np.isfinite(m)):
        raise ParameterError(f"{name} has non-finite entries; every weight must be a finite number")
    if not np.allclose(m, m.T, rtol=1e-10, atol=1e-12):
        raise ParameterError(f"{name} is not symmetric (largest |{name} - {name}'| = {np.max(np.abs(m - m.T)):.3g})")
    return 0.5 * (m + m.T)


def _sample_time(value) -> float:
    try:
        ts = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"sample_time = {value!r} must be a number in s") from None
    if not (math.isfinite(ts) and ts > 0):
        raise ParameterError(f"sample_time = {value!r} s is not allowed: it must be a finite number > 0")
    return ts
