"""The estimator's model: the analysis-chart robot, discretised, with sensor-bias states.

**State** ``z`` (:attr:`EstimatorModel.state_names`): the analysis chart without the position
(cyclic, never measured, not needed by any controller) -- ``heading, lean, spin, pendulum_pitch,
tilt, lean_rate, axle_rate, normal_rate, pendulum_pitch_rate, tilt_rate`` -- then the gyro biases
``gyro_bias_x/y/z`` [rad/s] and, with ``accel_bias=True``, ``accel_bias_x/y/z`` [m/s^2] (random
walks). With ``position=True`` the position ``x, y`` leads the state (for the observability
table, :mod:`spherectl.estimation.observability`).

**Discrete model** at the sample time ``Ts`` with the torques held (zero-order hold):
``z[k+1] = f(z[k], u[k])``, one classical Runge-Kutta step of order 4 of the model's ``dynamics``
per ``substeps`` (biases constant). ``F = df/dz`` and ``G = df/du`` (``step_jacobian``) come in two
kinds, :data:`TRANSITION_JACOBIANS`:

* ``"exact"`` (default): the derivative of the Runge-Kutta step itself (algorithmic differentiation
  through its four stages, one model Jacobian ``(A, B)`` at each stage: four per substep);
* ``"linearised"``: the same Runge-Kutta step applied to the model linearised at the substep's start,
  ``x' = f(x0) + A (x - x0) + B (u - u0)``, whose step is exactly linear with
  ``F = I + hA + (hA)^2/2 + (hA)^3/6 + (hA)^4/24`` and ``G = h (I + hA/2 + (hA)^2/6 + (hA)^3/24) B``
  -- the fourth-order Taylor polynomial of the zero-order-hold ``exp(A h)``. One model Jacobian a
  substep instead of four, a quarter of the cost (the filter's hot path: 2-3x faster a step). It
  differs from the exact one by ``O(h^2 |dA/dx| |f|)``: not at all at a relative equilibrium (straight
  rolling or steady turning, where the model's Jacobian is the same at every stage: 1e-15 measured at
  0.5, 2 and 5 m/s), and by 0.13-0.22 % of ``F - I`` (0.1 % of the propagated covariance) at 0.1
  rad / rad/s off it at 200 Hz (``tests/test_estimation_jacobian.py``). Only the covariance and the
  gains use ``F``; the state is always propagated by the nonlinear step.

**Measurement** ``y[k] = h(z[k], u[k-1])``: :func:`~spherectl.estimation.sensors.sensor_function`
on the analysis chart plus the bias states on the gyro (and accelerometer) rows. The torques are
those held up to the sample, since the accelerometer sees the acceleration they cause.

**Encoder quantisation** (``quantisation``, the ``[estimator] encoder_quantisation`` field,
:data:`QUANTISATION_MODELS`). An encoder reads ``y = round(theta / q) q = theta + e`` (``q = 2 pi /
counts``). ``"white"``: ``e`` is fused as white noise of variance ``q^2 / 12``. That is right only
when the travel between samples is uncertain by many counts (Widrow's condition); a joint that
holds a count reads a constant error, up to ``q / 2``, that a white model averages down as if every
sample brought new information, and a joint that travels a steady ``n + f`` counts a sample reads an
error that drifts by ``f`` of a count a sample (aliasing). ``"markov"``: ``e`` is a state per encoder
(``drive_quantisation``, ``tilt_quantisation`` [rad], after the biases) on that encoder's
measurement row, a first-order Gauss-Markov process

    ``e[k+1] = a e[k] + w``,  ``a = 1 - 6 f (1 - f)``,  ``var(w) = (1 - a^2) (1 - phi) q^2 / 12``,

``f = d / q - floor(d / q)`` the fraction of a count in the encoder's travel ``d = theta(z_next) -
theta(z)`` over the sample, predicted by the model (the same Runge-Kutta step). ``a`` is the exact
correlation of two successive rounding errors of a steady travel from a uniformly distributed phase:
``e[k+1] = wrap(e[k] - d)`` and ``E[e[k] e[k+1]] = q^2/12 (1 - 6 f + 6 f^2)`` (the autocorrelation of a
sawtooth); the process is the AR(1) fit of that lag-1 correlation (Yule-Walker). Of the uniform
rounding error's variance ``q^2 / 12`` the state carries the part ``(1 - phi) q^2 / 12`` (its stationary
variance at every ``a``: ``a^2 V + (1 - a^2) V``) and the encoder's row of ``R`` the rest, ``phi q^2 /
12`` as white noise (``phi`` = :data:`ENCODER_NOISE_FRACTION`), so the reading's variance is ``q^2 / 12``
as the rounding's. Limits: ``a = 1`` holding a count (``d = 0``: a random constant) and at whole counts a sample
(aliasing: the same error every sample); ``a = -1/2`` at half a count; averaged over a travel spread
evenly over a count, ``a`` is 0 (the white model, Widrow's limit: ``integral_0^1 (1 - 6 f (1 - f)) df =
0``). ``a`` is a coefficient of the noise model scheduled on the estimate (a linear time-varying
process in ``e``), not a dynamics: ``F``'s block of ``e`` is ``diag(a)`` and ``a`` is not
differentiated (``e da/dz`` jumps at every whole count and means nothing); the state-dependent
``var(w)`` is :attr:`EstimatorModel.step_noise`, added to ``F P F' + Q`` by the filter. The white part
``phi`` is what the AR(1) state does not carry (the jump of a whole count at a crossing is not
Gaussian, and an AR(1) has the lag-1 correlation of the sawtooth but not its higher lags), a figure
chosen by measurement (docs/guide/estimation.md). The NEES
of the consistency checks (:attr:`EstimatorModel.nees_indices`) is the marginal ``e_m' P_mm^-1 e_m`` over
the plant states and biases: the same 13 degrees of freedom as the white model's, so the bounds and
the figures stay comparable, and the rounding error, a uniform (not Gaussian) variable, is left out of
it (the log keeps its truth and estimate).

**Noise covariances** from the sensor figures (:class:`~spherectl.estimation.config.SensorConfig`):
``R`` = :meth:`~spherectl.estimation.config.SensorConfig.measurement_variances`; ``Q`` per step:
the speeds ``q^2 Ts`` (``q`` = ``process_noise``, a white angular acceleration standing for
everything the model leaves out), the angles ``q^2 Ts^3 / 3`` (its integral), the biases
``Nb^2 Ts``, the quantisation states 0 (their noise is ``step_noise``'s).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model.params import PARAM_NAMES
from ..model.sphere import ModelSpec, SphereModel, build_model
from .config import QUANTISATION_MODELS, TRANSITION_JACOBIAN_KINDS, EstimatorConfig, SensorConfig
from .sensors import measurement_names, measurement_vector, sensor_expressions

__all__ = ["EstimatorModel", "estimator_model", "spin_is_cyclic", "PLANT_STATES", "ANGLE_STATES", "RATE_STATES",
           "TRANSITION_JACOBIANS", "QUANTISATION_STATES",
           "ENCODER_NOISE_FRACTION"]

ANGLE_STATES: tuple[str, ...] = ("heading", "lean", "spin", "pendulum_pitch", "tilt")
RATE_STATES: tuple[str, ...] = ("lean_rate", "axle_rate", "normal_rate", "pendulum_pitch_rate", "tilt_rate")
PLANT_STATES: tuple[str, ...] = ANGLE_STATES + RATE_STATES
TRANSITION_JACOBIANS: tuple[str, ...] = TRANSITION_JACOBIAN_KINDS
"""The kinds of ``F = df/dz`` (module docstring)."""
QUANTISATION_STATES: tuple[str, ...] = ("drive_quantisation", "tilt_quantisation")
"""[rad] the encoders' rounding errors, states of the ``"markov"`` quantisation model (module docstring)."""
ENCODER_NOISE_FRACTION = 0.2
"""``phi``: the white part of an encoder's rounding variance ``q^2 / 12`` under the ``"markov"`` model (its row
of ``R``); the rounding-error state carries the rest, ``1 - phi`` (module docstring)."""


@dataclass(eq=False)
class EstimatorModel:
    """The discrete estimator model (module docstring); Functions take ``(z, u, p)``."""

    analysis: SphereModel
    sensors: SensorConfig
    sample_time: float
    state_names: list[str]
    measurement_names: list[str]
    step: ca.Function  # (z, u, p) -> z_next
    step_jacobian: ca.Function  # (z, u, p) -> (F, G)
    measure: ca.Function  # (z, u, p) -> y
    measure_jacobian: ca.Function  # (z, u, p) -> H
    position: bool = False
    accel_bias: bool = False
    jacobian: str = "exact"
    cyclic_spin: bool = False
    quantisation: str = "white"
    step_noise: ca.Function | None = None  # (z, u, p) -> Qe, the state-dependent process noise ("markov")
    quantisation_coefficient: ca.Function | None = None  # (z, u, p) -> a, per encoder ("markov")

    @property
    def nz(self) -> int:
        """Length of the estimator state."""
        return len(self.state_names)

    @property
    def ny(self) -> int:
        """Length of the measurement vector."""
        return len(self.measurement_names)

    def index(self, name: str) -> int:
        """Position of the state *name*."""
        return self.state_names.index(name)

    @property
    def n_plant(self) -> int:
        """Number of plant states (the position, when estimated, and the analysis chart's angles and rates)."""
        return 12 if self.position else 10

    @property
    def quantisation_indices(self) -> list[int]:
        """Positions of the quantisation states (empty for the ``"white"`` model)."""
        return [i for i, name in enumerate(self.state_names) if name in QUANTISATION_STATES]

    @property
    def nees_indices(self) -> list[int]:
        """The states of the NEES (module docstring): all but the quantisation states."""
        return [i for i, name in enumerate(self.state_names) if name not in QUANTISATION_STATES]

    def measurement_covariance(self) -> np.ndarray:
        """``R`` [SI^2] from the sensor figures (module docstring; the ``"markov"`` model's encoder rows are
        :data:`ENCODER_NOISE_FRACTION` of ``q^2 / 12``)."""
        r = np.array(self.sensors.measurement_variances())
        if self.quantisation == "markov":
            enc = [self.measurement_names.index(n) for n in ("drive_encoder", "tilt_encoder")]
            r[enc] = ENCODER_NOISE_FRACTION * self.sensors.encoder_quantum ** 2 / 12.0
        return np.diag(r)

    def process_covariance(self, process_noise: float) -> np.ndarray:
        """``Q`` per step for the white angular-acceleration density *process_noise* (module docstring)."""
        ts, s = self.sample_time, self.sensors
        q = np.zeros(self.nz)
        for i, name in enumerate(self.state_names):
            if name in RATE_STATES:
                q[i] = process_noise ** 2 * ts
            elif name in ANGLE_STATES or name in ("x", "y"):
                q[i] = process_noise ** 2 * ts ** 3 / 3.0
            elif name.startswith("gyro_bias"):
                q[i] = s.gyro_bias_random_walk ** 2 * ts
            elif name.startswith("accel_bias"):
                q[i] = s.accel_bias_random_walk ** 2 * ts
        return np.diag(q)

    def initial_covariance(self, config: EstimatorConfig) -> np.ndarray:
        """``P0``: angles and rates from *config*'s sigmas, biases from the sensors' initial bias."""
        angle, rate = np.radians(config.initial_angle_sigma_deg), np.radians(config.initial_rate_sigma_deg_s)
        p = np.zeros(self.nz)
        for i, name in enumerate(self.state_names):
            if name in RATE_STATES:
                p[i] = rate ** 2
            elif name in ANGLE_STATES or name in ("x", "y"):
                p[i] = angle ** 2
            elif name.startswith("gyro_bias"):
                p[i] = max(self.sensors.gyro_initial_bias, 1e-6) ** 2
            elif name.startswith("accel_bias"):
                p[i] = max(self.sensors.accel_initial_bias, 1e-4) ** 2
            else:  # a rounding error: its stationary variance, the correlated part of q^2/12
                p[i] = (1.0 - ENCODER_NOISE_FRACTION) * self.sensors.encoder_quantum ** 2 / 12.0
        return np.diag(p)

    def from_analysis(self, x_analysis, biases=None, quantisation=None) -> np.ndarray:
        """The estimator state of an analysis-chart state (12 entries), bias values and rounding errors (zero
        by default)."""
        x = np.asarray(x_analysis, dtype=float).ravel()
        plant = x if self.position else x[2:]
        nq = len(self.quantisation_indices)
        nb = self.nz - plant.size - nq
        b = np.zeros(nb) if biases is None else np.asarray(biases, dtype=float).ravel()
        e = np.zeros(nq) if quantisation is None else np.asarray(quantisation, dtype=float).ravel()
        return np.concatenate([plant, b, e])

    def to_analysis(self, z) -> np.ndarray:
        """The analysis-chart state (12 entries; position zero unless estimated) of *z*."""
        z = np.asarray(z, dtype=float).ravel()
        return z[:12].copy() if self.position else np.concatenate([[0.0, 0.0], z[:10]])


@functools.lru_cache(maxsize=16)
def estimator_model(sensors: SensorConfig, sample_time: float, *, substeps: int = 1, position: bool = False,
                    accel_bias: bool = False, jacobian: str = "exact", cyclic_spin: bool = False,
                    quantisation: str = "white") -> EstimatorModel:
    """Build the :class:`EstimatorModel` (module docstring) for a torque drive and tilt (cached);
    *jacobian* is the kind of ``step_jacobian``, one of :data:`TRANSITION_JACOBIANS`; *quantisation* the
    encoders' rounding-error model, one of :data:`QUANTISATION_MODELS`. *cyclic_spin*:
    evaluate the dynamics with the spin angle set to 0 too, valid only for parameters under which the
    spin is cyclic (an axisymmetric shell: :func:`spin_is_cyclic`; :func:`_without`).

    The robot parameters stay a symbolic input ``p`` of every Function
    (:meth:`~spherectl.model.params.RobotParams.to_vector`)."""
    if not (np.isfinite(sample_time) and sample_time > 0):
        raise ValueError(f"sample_time = {sample_time!r} s must be a finite number > 0")
    if jacobian not in TRANSITION_JACOBIANS:
        raise ValueError(f"jacobian = {jacobian!r} is not one of {', '.join(TRANSITION_JACOBIANS)}")
    if quantisation not in QUANTISATION_MODELS:
        raise ValueError(f"quantisation = {quantisation!r} is not one of {', '.join(QUANTISATION_MODELS)}")
    analysis = build_model(ModelSpec(chart="analysis", drive="torque", tilt="torque"))
    n_plant = 12 if position else 10
    names = (["x", "y"] if position else []) + list(PLANT_STATES)
    names += ["gyro_bias_x", "gyro_bias_y", "gyro_bias_z"]
    if accel_bias:
        names += ["accel_bias_x", "accel_bias_y", "accel_bias_z"]
    n_bias = len(names) - n_plant
    markov = quantisation == "markov"
    if markov:
        names += list(QUANTISATION_STATES)
    nq = len(names) - n_plant - n_bias
    z = ca.SX.sym("z", len(names))
    u = ca.SX.sym("u", 2)
    p = ca.SX.sym("p", len(PARAM_NAMES))
    c = ca.SX(0, 1)
    full = z[:12] if position else ca.vertcat(0, 0, z[:10])
    h = sample_time / substeps
    cyclic = _cyclic(analysis, position, cyclic_spin)
    dynamics = _without(analysis.dynamics, cyclic)
    xk = full
    for _ in range(substeps):
        k1 = dynamics(xk, u, p, c)
        k2 = dynamics(xk + h / 2 * k1, u, p, c)
        k3 = dynamics(xk + h / 2 * k2, u, p, c)
        k4 = dynamics(xk + h * k3, u, p, c)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    plant_next = xk if position else xk[2:]
    names_in = ["z", "u", "p"]
    e = z[n_plant + n_bias:]
    coefficient = noise = None
    if markov:  # a = 1 - 6 f (1 - f), f the fraction of a count of each encoder's travel over the sample
        travel = _encoders(analysis, xk, p) - _encoders(analysis, full, p)
        counts = travel / sensors.encoder_quantum
        fraction = counts - ca.floor(counts)
        a = ca.cse(1 - 6 * fraction * (1 - fraction))
        coefficient = ca.Function("quantisation_coefficient", [z, u, p], [a], names_in, ["a"])
        variance = (1 - a ** 2) * (1.0 - ENCODER_NOISE_FRACTION) * sensors.encoder_quantum ** 2 / 12.0
        qe = ca.diagcat(ca.SX(n_plant + n_bias, n_plant + n_bias), ca.diag(variance))
        noise = ca.Function("quantisation_noise", [z, u, p], [ca.cse(qe)], names_in, ["Qe"])
        e = a * e
    z_next = ca.cse(ca.vertcat(plant_next, z[n_plant:n_plant + n_bias], e))
    y = _measure_function(analysis, sensors, cyclic)(full, u, p, c)
    n_rest = y.numel() - 8
    encoder_error = z[n_plant + n_bias:] if markov else ca.SX.zeros(2)
    bias = ca.vertcat(z[n_plant:n_plant + 3], z[n_plant + 3:n_plant + 6] if accel_bias else ca.SX.zeros(3),
                      encoder_error, ca.SX.zeros(n_rest))
    y = ca.cse(y + bias)
    step = ca.Function("estimator_step", [z, u, p], [z_next], names_in, ["z_next"])
    return EstimatorModel(
        analysis=analysis, sensors=sensors, sample_time=float(sample_time), state_names=names,
        measurement_names=measurement_names(sensors), step=step,
        step_jacobian=(_rk4_jacobian if jacobian == "exact" else _linearised_jacobian)(
            analysis, len(names), n_plant, n_bias, h, substeps, position, cyclic, coefficient),
        measure=ca.Function("estimator_measure", [z, u, p], [y], names_in, ["y"]),
        measure_jacobian=ca.Function("estimator_measure_jacobian", [z, u, p],
                                     [ca.cse(ca.densify(ca.jacobian(y, z)))], names_in, ["H"]),
        position=position, accel_bias=accel_bias, jacobian=jacobian, cyclic_spin=cyclic_spin,
        quantisation=quantisation, step_noise=noise, quantisation_coefficient=coefficient,
    )


def _encoders(analysis: SphereModel, x, p):
    """The drive and tilt encoders' angles [rad] (``drive_angle``, ``tilt``) of the analysis state *x*."""
    kin = analysis.kinematics(x=x, p=p, c=ca.SX(0, 1))
    return ca.vertcat(kin["drive_angle"], kin["tilt"])


def _rk4_jacobian(analysis: SphereModel, nz: int, n_plant: int, n_bias: int, h: float, substeps: int,
                  position: bool, cyclic: tuple[int, ...], coefficient: ca.Function | None = None) -> ca.Function:
    """``(F, G)`` of the Runge-Kutta step by the chain rule through its four stages, each with the
    model's exact ``dynamics_jacobian`` ``(A, B)``: ``J2 = A(x2) (I + h/2 J1)``, ... -- the same
    derivative as differentiating the whole step, at a fraction of the expression size (the
    differentiated step is 160 000 instructions, too large to compile quickly)."""
    z, u, p = ca.MX.sym("z", nz), ca.MX.sym("u", 2), ca.MX.sym("p", len(PARAM_NAMES))
    c = ca.MX(0, 1)
    dynamics = _without(analysis.dynamics, cyclic)
    jacobian = _jacobian_without(analysis, cyclic)
    x = z[:12] if position else ca.vertcat(0, 0, z[:10])
    eye = ca.MX.eye(12)
    # d x / d z_plant: the analysis state's position rows are constant without position
    dx = ca.MX.eye(12) if position else ca.vertcat(ca.MX.zeros(2, 10), ca.MX.eye(10))
    jx, ju = dx, ca.MX.zeros(12, 2)
    for _ in range(substeps):
        k1 = dynamics(x, u, p, c)
        a1, b1 = jacobian(x, u, p, c)
        x2 = x + h / 2 * k1
        k2 = dynamics(x2, u, p, c)
        a2, b2 = jacobian(x2, u, p, c)
        x3 = x + h / 2 * k2
        k3 = dynamics(x3, u, p, c)
        a3, b3 = jacobian(x3, u, p, c)
        x4 = x + h * k3
        a4, b4 = jacobian(x4, u, p, c)
        k4 = dynamics(x4, u, p, c)
        # stage derivatives with respect to the stage's start state (s) and the input (i)
        s1, i1 = a1, b1
        s2, i2 = a2 @ (eye + h / 2 * s1), a2 @ (h / 2 * i1) + b2
        s3, i3 = a3 @ (eye + h / 2 * s2), a3 @ (h / 2 * i2) + b3
        s4, i4 = a4 @ (eye + h * s3), a4 @ (h * i3) + b4
        step_x = eye + h / 6 * (s1 + 2 * s2 + 2 * s3 + s4)
        step_u = h / 6 * (i1 + 2 * i2 + 2 * i3 + i4)
        jx, ju = step_x @ jx, step_x @ ju + step_u
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    rows = slice(0, 12) if position else slice(2, 12)
    F = ca.diagcat(jx[rows, :], ca.MX.eye(n_bias), *_coefficient_block(coefficient, z, u, p))
    G = ca.vertcat(ju[rows, :], ca.MX.zeros(nz - n_plant, 2))
    return ca.Function("estimator_step_jacobian", [z, u, p], [F, G], ["z", "u", "p"], ["F", "G"])


def _coefficient_block(coefficient: ca.Function | None, z, u, p) -> list:
    """``[diag(a)]``, the quantisation states' block of ``F`` (the coefficient held: module docstring), or ``[]``."""
    return [] if coefficient is None else [ca.diag(coefficient(z, u, p))]


def _linearised_jacobian(analysis: SphereModel, nz: int, n_plant: int, n_bias: int, h: float, substeps: int,
                         position: bool, cyclic: tuple[int, ...], coefficient: ca.Function | None = None) -> ca.Function:
    """``(F, G)`` of the Runge-Kutta step of the model linearised at each substep's start (module
    docstring, ``"linearised"``): one model Jacobian a substep, an SX graph (a pure SX filter step
    expands it into straight-line code). The Taylor polynomial of ``F`` is evaluated with ``(hA)^2``
    computed once (Paterson and Stockmeyer's scheme), ``F = I + hA + (hA)^2 (I/2 + hA/6 + (hA)^2/24)``:
    two matrix products instead of four, the same polynomial."""
    z, u, p = ca.SX.sym("z", nz), ca.SX.sym("u", 2), ca.SX.sym("p", len(PARAM_NAMES))
    c = ca.SX(0, 1)
    dynamics = _without(analysis.dynamics, cyclic)
    jacobian = _jacobian_without(analysis, cyclic)
    x = z[:12] if position else ca.vertcat(0, 0, z[:10])
    eye = ca.SX.eye(12)
    jx = ca.SX.eye(12) if position else ca.vertcat(ca.SX(2, 10), ca.SX.eye(10))
    ju = ca.SX(12, 2)
    for k in range(substeps):
        a, b = jacobian(x, u, p, c)
        ha = h * a
        ha2 = ha @ ha
        step_x = eye + ha + ha2 @ (eye / 2 + ha / 6 + ha2 / 24)
        step_u = h * ((eye + ha / 2 + ha2 @ (eye / 6 + ha / 24)) @ b)
        jx, ju = step_x @ jx, step_x @ ju + step_u
        if k + 1 < substeps:  # the next substep's start: the nonlinear Runge-Kutta step
            k1 = dynamics(x, u, p, c)
            k2 = dynamics(x + h / 2 * k1, u, p, c)
            k3 = dynamics(x + h / 2 * k2, u, p, c)
            k4 = dynamics(x + h * k3, u, p, c)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    rows = slice(0, 12) if position else slice(2, 12)
    F = ca.diagcat(jx[rows, :], ca.SX.eye(n_bias), *_coefficient_block(coefficient, z, u, p))
    G = ca.vertcat(ju[rows, :], ca.SX(nz - n_plant, 2))
    return ca.Function("estimator_step_jacobian", [z, u, p], ca.cse([F, G]), ["z", "u", "p"], ["F", "G"])


def spin_is_cyclic(params) -> bool:
    """Whether the analysis chart's dynamics do not depend on the spin angle under *params* (a
    :class:`~spherectl.model.params.RobotParams`): true for an axisymmetric shell (``Ixx = Izz`` about the
    axle, centre of mass at the centre, as the thesis's), false otherwise. Decided by the model itself: the
    spin's column of its Jacobian ``A`` at three seeded random states, zero to 1e-12 of ``A``'s size."""
    analysis = build_model(ModelSpec(chart="analysis", drive="torque", tilt="torque"))
    rng = np.random.default_rng(20261223)
    pv, spin = params.to_vector(), analysis.index("spin")
    for _ in range(3):
        A = np.asarray(analysis.dynamics_jacobian(rng.uniform(-1, 1, analysis.nx), rng.uniform(-1, 1, 2), pv,
                                                  np.zeros(len(analysis.constants)))[0])
        if np.abs(A[:, spin]).max() > 1e-12 * np.abs(A).max():
            return False
    return True


def _cyclic(analysis: SphereModel, position: bool, cyclic_spin: bool) -> tuple[int, ...]:
    """The analysis-state indices the model calls set to 0: the heading when the position is not estimated,
    the spin with *cyclic_spin* (:func:`_without`)."""
    names = ([] if position else ["heading"]) + (["spin"] if cyclic_spin else [])
    return tuple(analysis.index(name) for name in names)


def _without(fn: ca.Function, cyclic: tuple[int, ...]):
    """*fn* ``(x, u, p, c)`` of the analysis chart called with the coordinates *cyclic* set to 0.

    **Heading** (always, when the position is not estimated): flat horizontal ground, vertical gravity and
    isotropic loads make a rotation about the vertical a symmetry of the robot, so its dynamics (all but
    the position's rates, which the estimator without position drops), their Jacobian and the sensors
    (body-frame rates and specific force, joint angles) do not depend on the heading, for every parameter
    vector. **Spin** (``cyclic_spin``): the dynamics do not depend on the spin angle when the shell is
    axisymmetric (:func:`spin_is_cyclic`); the sensors do (the drive encoder reads ``pendulum_pitch -
    spin``, a shell IMU turns with the shell), so :func:`_measure_function` keeps it there. The model's
    expressions hold these coordinates all the same, their derivatives cancelling to zero; left out, the
    filter step costs a third fewer operations (``tests/test_estimation_jacobian.py`` checks the
    Functions against the model's own at random headings and spins)."""
    if not cyclic:
        return fn

    def call(x, *args):
        return fn(_zeroed(x, cyclic), *args)

    return call


def _zeroed(x, cyclic):
    return ca.vertcat(*[0 if i in cyclic else x[i] for i in range(x.shape[0])])


def _jacobian_without(analysis: SphereModel, cyclic: tuple[int, ...]):
    """The model's ``(A, B)`` of the :func:`_without` dynamics, differentiated as such: the columns of the
    coordinates left out are structural zeros, not expressions that evaluate to zero."""
    if not cyclic:
        return analysis.dynamics_jacobian
    x, u = ca.SX.sym("x", analysis.nx), ca.SX.sym("u", len(analysis.inputs))
    p, c = ca.SX.sym("p", len(PARAM_NAMES)), ca.SX.sym("c", len(analysis.constants))
    xdot = _without(analysis.dynamics, cyclic)(x, u, p, c)
    return ca.Function("dynamics_jacobian_reduced", [x, u, p, c], ca.cse([ca.jacobian(xdot, x), ca.jacobian(xdot, u)]),
                       ["x", "u", "p", "c"], ["A", "B"])


def _measure_function(analysis: SphereModel, sensors: SensorConfig, cyclic: tuple[int, ...]) -> ca.Function:
    """``y(x, u, p, c)`` of :func:`~spherectl.estimation.sensors.sensor_expressions`, called with the heading
    set to 0 (every measurement is in body axes or a joint angle), its acceleration from the dynamics
    without the spin when that is cyclic. (Not without the heading inside: the position's rates turn with
    it, and the acceleration is their derivative along the motion, heading rate included.)"""
    x, u = ca.SX.sym("x", analysis.nx), ca.SX.sym("u", len(analysis.inputs))
    p, c = ca.SX.sym("p", len(PARAM_NAMES)), ca.SX.sym("c", len(analysis.constants))
    heading = tuple(i for i in cyclic if i == analysis.index("heading"))
    xdot = _without(analysis.dynamics, tuple(i for i in cyclic if i not in heading))(x, u, p, c)
    y = measurement_vector(sensor_expressions(analysis, sensors, x, u, p, c, xdot=xdot))
    fn = ca.Function("estimator_sensors", [x, u, p, c], [ca.cse(y)], ["x", "u", "p", "c"], ["y"])
    return _without(fn, heading)
