"""Build an estimator for a design: the EKF or the speed-scheduled constant-gain filter, and the loop around a controller.

:func:`build_filter` makes the filter of an :class:`~spherectl.estimation.config.EstimatorConfig`
on the design's parameters and sample time; :func:`output_feedback` wraps a full-state controller in
:class:`~spherectl.estimation.loop.OutputFeedback`. The constant-gain table
(:func:`steady_gain_table`) is computed at straight rolling at every speed of the design's grid,
with the heading left out of the Riccati equation (it is not detectable: no compass).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ..exceptions import CompilerNotFoundError
from ..model.params import RobotParams
from ..model.sphere import simulation_model
from ..simulation.controller import Controller
from ..stability.steady import straight_rolling
from .config import EstimatorConfig
from .filters import ExtendedKalmanFilter, SteadyStateFilter, compile_filter, ekf_functions, kalman_gain
from .jump import impulse_jacobian
from .loop import OutputFeedback
from .model import RATE_STATES, EstimatorModel, estimator_model, spin_is_cyclic

__all__ = ["build_filter", "steady_gain_table", "output_feedback", "forward_speed_of", "impulse_covariance"]


def forward_speed_of(model: EstimatorModel, radius: float):
    """``z -> forward speed`` [m/s] ``r (axle_rate cos(lean) - normal_rate sin(lean))`` of an estimate."""
    i_lean, i_axle, i_normal = model.index("lean"), model.index("axle_rate"), model.index("normal_rate")

    def speed(z) -> float:
        return radius * (z[i_axle] * math.cos(z[i_lean]) - z[i_normal] * math.sin(z[i_lean]))

    return speed


def steady_gain_table(model: EstimatorModel, params: RobotParams, config: EstimatorConfig, speeds):
    """``(speeds, gains, covariances)``: the steady-state gain and prior covariance
    (:func:`~spherectl.estimation.filters.kalman_gain`) at straight rolling at every speed [m/s]."""
    pv = params.to_vector()
    Q, R = model.process_covariance(config.process_noise), model.measurement_covariance()
    quantised = model.quantisation_indices
    keep = [i for i, name in enumerate(model.state_names) if name not in ("x", "y", "heading")
            and i not in quantised]
    gains, covs = [], []
    for v in speeds:
        x, u, _ = straight_rolling(params, float(v)).vectors("torque")
        z = model.from_analysis(x)
        F = np.asarray(model.step_jacobian(z, u, pv)[0])
        H = np.asarray(model.measure_jacobian(z, u, pv))
        # the rounding errors left out of the constant gain: fused as white, their stationary variance in R
        Hq = H[:, quantised]
        K, P = kalman_gain(F, H, Q, R + Hq @ model.initial_covariance(config)[np.ix_(quantised, quantised)] @ Hq.T,
                           keep=keep)
        gains.append(K)
        covs.append(P)
    return np.asarray(speeds, dtype=float), np.array(gains), np.array(covs)


def build_filter(params: RobotParams, config: EstimatorConfig, sample_time: float, *, speeds=(0.0, 1.0, 2.0, 3.0),
                 compiled: bool = True):
    """``(filter, estimator_model)`` for *config* at *sample_time* [s] (module docstring); *speeds* is the
    grid of the constant-gain table. With *compiled* the EKF's update and predict run as generated C
    (:func:`~spherectl.estimation.filters.compile_filter`, cached; the same Functions, about ten times
    faster than CasADi's virtual machine), falling back to the virtual machine without a C compiler. The
    model leaves the spin out of its dynamics when *params* make it cyclic (an axisymmetric shell,
    :func:`~spherectl.estimation.model.spin_is_cyclic`): the same filter at a third fewer operations."""
    model = estimator_model(config.sensors, float(sample_time), jacobian=config.transition_jacobian,
                            cyclic_spin=spin_is_cyclic(params), quantisation=config.encoder_quantisation)
    if config.kind == "ekf":
        fns = dict(_ekf_loop_functions(config.sensors, float(sample_time), config.transition_jacobian,
                                       spin_is_cyclic(params), config.encoder_quantisation, compiled))
        flt = ExtendedKalmanFilter(fns, params.to_vector(), model.process_covariance(config.process_noise),
                                   model.measurement_covariance(), inflation_quantile=config.inflation_quantile,
                                   impulse_covariance=impulse_covariance(config),
                                   inflate=[model.index(name) for name in RATE_STATES])
    else:
        grid, gains, _ = steady_gain_table(model, params, config, speeds)
        flt = SteadyStateFilter(model.step, model.measure, params.to_vector(), grid, gains,
                                forward_speed_of(model, params.shell_radius))
    return flt, model


@functools.lru_cache(maxsize=8)
def _ekf_loop_functions(sensors, sample_time: float, jacobian: str, cyclic_spin: bool, quantisation: str,
                        compiled: bool) -> dict:
    """The EKF's Functions of :func:`build_filter` for one estimator model (built once per process: the
    symbolic graphs, their common subexpressions and, compiled, the C source hashed to find the cached
    library take about half a second; each filter binds its own buffers to them)."""
    model = estimator_model(sensors, sample_time, jacobian=jacobian, cyclic_spin=cyclic_spin, quantisation=quantisation)
    fns = ekf_functions(model.step, model.step_jacobian, model.measure, model.measure_jacobian, model.step_noise,
                        jump_jacobian=impulse_jacobian(model))
    if compiled:
        try:
            fns = compile_filter({k: fns[k] for k in ("ekf_update", "ekf_predict", "ekf_jump")}, name="ekf_loop")
        except (CompilerNotFoundError, RuntimeError):
            pass
    return fns


def impulse_covariance(config: EstimatorConfig) -> np.ndarray:
    """``Sigma_J = impulse_sigma^2 I_2`` [N^2 s^2]: the horizontal impulse of a detected push, isotropic
    (:mod:`~spherectl.estimation.jump`)."""
    return config.impulse_sigma ** 2 * np.eye(2)


def output_feedback(controller: Controller, params: RobotParams, config: EstimatorConfig, *,
                    speeds=(0.0, 1.0, 2.0, 3.0), seed: int = 0, plant_process_noise: float = 0.0) -> OutputFeedback:
    """*controller* run on the estimate of the filter of *config* (:class:`OutputFeedback`; *plant_process_noise*
    [rad/s^2/sqrt(Hz)] jumps the plant's speeds between samples, 0: a deterministic plant)."""
    flt, model = build_filter(params, config, controller.sample_time, speeds=speeds)
    return OutputFeedback(controller, flt, model, simulation_model(), params, config, seed=seed,
                          plant_process_noise=plant_process_noise)
