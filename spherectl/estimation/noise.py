"""What the sensors deliver: the noise-free measurement plus bias, noise, quantisation, sample rate and latency.

:class:`SensorStream` is called once per controller sample ``k`` with the true plant state and
the torques held up to that sample. On a sensor sample (every ``decimation`` controller samples,
``decimation = controller rate / sensors.sample_rate``, an integer) it takes the noise-free
measurement of :func:`~spherectl.estimation.sensors.sensor_function` and

1. adds the gyro and accelerometer biases: drawn at :meth:`SensorStream.reset` with the standard
   deviation ``*_initial_bias`` on each axis, then a random walk ``b += Nb sqrt(Ts) w`` per
   sensor sample (``w`` standard normal);
2. adds white noise of standard deviation ``N sqrt(fs)`` (IMU) or ``current_noise`` (currents);
3. quantises: the IMU to its ``*_lsb`` and each encoder to ``2 pi / counts`` (``round``, the
   reading of a counter zeroed at a count boundary shifted by half a count); the encoders' rounding
   errors (reading minus angle) are kept per sample in :attr:`SensorStream.quantisation_error`, the
   truth of the estimator's quantisation states (:mod:`spherectl.estimation.model`);
4. delivers it ``delay = ceil(latency / Ts)`` controller samples later (the latency rounded up to
   whole controller samples: the sample is used at the first controller tick after it arrives).

Everything random comes from one ``numpy.random.Generator`` seeded at construction, so a run is
reproducible. The noise-free measurement runs as generated C (``-O2``, cached; the virtual machine
without a C compiler): the same numbers bit for bit as CasADi's virtual machine (the same operations in
the same order, no FMA contraction at ``-O2`` on x86-64; ``tests/test_estimation_noise.py`` compares
them on closed-loop states), about ten times faster.

:class:`ProcessNoise` is the plant's side of the filter's process model: a white angular
acceleration of density ``q`` [rad/s^2/sqrt(Hz)] on each of the five speeds of the analysis chart
(``lean_rate, axle_rate, normal_rate, pendulum_pitch_rate, tilt_rate``), applied as a jump of the
speeds by ``q sqrt(Ts) w`` (``w`` standard normal, independent per speed) between samples -- exactly
the speed block ``q^2 Ts`` of the filter's ``Q``
(:meth:`~spherectl.estimation.model.EstimatorModel.process_covariance`). It is what a Monte Carlo
consistency check needs (the truth moving by the filter's own noise model, the textbook check): the
simulated plant is otherwise deterministic, and a filter that assumes process noise the truth does not
have is pessimistic (docs/guide/estimation.md, "Consistency, measured").
"""

from __future__ import annotations

import functools
import math
from collections import deque

import casadi as ca
import numpy as np

from ..exceptions import ParameterError
from ..model.chart_maps import AnalysisToSimulation, SimulationToAnalysis
from ..model.codegen import CompilerNotFoundError, compile_functions
from ..model.params import RobotParams
from ..model.sphere import SphereModel
from .config import SensorConfig
from .filters import _Buffered
from .sensors import sensor_function

__all__ = ["SensorStream", "ProcessNoise", "sample_schedule", "compiled_sensor_function"]


def sample_schedule(sensors: SensorConfig, controller_sample_time: float) -> tuple[int, int]:
    """``(decimation, delay)`` in controller samples for *sensors* on a controller at
    *controller_sample_time* [s] (module docstring); a sensor rate that does not divide the
    controller rate raises :class:`~spherectl.exceptions.ParameterError`."""
    ratio = sensors.sample_time / controller_sample_time
    decimation = int(round(ratio))
    if decimation < 1 or abs(ratio - decimation) > 1e-6 * ratio:
        raise ParameterError(f"[sensors] sample_rate = {sensors.sample_rate:g} Hz must be the controller rate "
                             f"{1.0 / controller_sample_time:g} Hz divided by a whole number")
    delay = int(math.ceil(sensors.latency / controller_sample_time - 1e-9))
    return decimation, delay


class SensorStream:
    """The sensors of the plant *model* (simulation chart) on a controller at *sample_time* [s]."""

    def __init__(self, model: SphereModel, params: RobotParams, sensors: SensorConfig, sample_time: float, *,
                 seed: int = 0, compiled: bool = True):
        self.model, self.sensors = model, sensors
        self._fn = compiled_sensor_function(model, sensors) if compiled else sensor_function(model, sensors)
        self._p = params.to_vector()
        self._c = np.zeros(len(model.constants))
        # the sensor Function on bound arrays (a plain call converts its four arguments each sample)
        ins = self._fn.mx_in()
        self._sensor = _Buffered(ca.Function("sensors_dense", ins, [ca.densify(self._fn.call(ins)[0])]))
        self._sensor.args[2][:], self._sensor.args[3][:] = self._p, self._c
        self.sample_time = float(sample_time)
        self.decimation, self.delay = sample_schedule(sensors, self.sample_time)
        self.seed = int(seed)
        n = 10 if sensors.current else 8
        sigma = [sensors.gyro_sigma()] * 3 + [sensors.accel_sigma()] * 3 + [0.0, 0.0]
        if sensors.current:
            sigma += [sensors.current_noise] * 2
        self._sigma = np.array(sigma[:n])
        lsb = [sensors.gyro_lsb] * 3 + [sensors.accel_lsb] * 3 + [sensors.encoder_quantum] * 2 + [0.0] * (n - 8)
        self._lsb = np.array(lsb)
        self._quantised = np.flatnonzero(self._lsb > 0)  # the entries quantised, and their steps
        self._steps = self._lsb[self._quantised]
        root = math.sqrt(sensors.sample_time)
        # Nb sqrt(Ts) of each bias entry (gyro x, y, z, accel x, y, z), as the module docstring's random walk
        self._walk = np.array([sensors.gyro_bias_random_walk * root] * 3 + [sensors.accel_bias_random_walk * root] * 3)
        q = self._quantised
        if q.size and np.array_equal(q, np.arange(q[0], q[-1] + 1)):  # one run of entries: a slice, not a gather
            self._quantised = slice(int(q[0]), int(q[-1]) + 1)
        self.reset()

    @property
    def biases(self) -> np.ndarray:
        """[rad/s, m/s^2] the current gyro (x, y, z) and accelerometer (x, y, z) biases in one vector (a new
        array after every sensor sample: keep it, it stays what it was)."""
        return self._bias

    @property
    def gyro_bias(self) -> np.ndarray:
        """[rad/s] the current gyro bias (x, y, z)."""
        return self._bias[:3]

    @gyro_bias.setter
    def gyro_bias(self, value) -> None:
        self._bias = np.concatenate([np.asarray(value, dtype=float).ravel(), self._bias[3:]])

    @property
    def accel_bias(self) -> np.ndarray:
        """[m/s^2] the current accelerometer bias (x, y, z)."""
        return self._bias[3:]

    @accel_bias.setter
    def accel_bias(self, value) -> None:
        self._bias = np.concatenate([self._bias[:3], np.asarray(value, dtype=float).ravel()])

    def reset(self) -> None:
        """Draw new turn-on biases and empty the latency buffer (the generator restarts from the seed)."""
        s = self.sensors
        self.rng = np.random.default_rng(self.seed)
        gyro = self.rng.normal(0.0, s.gyro_initial_bias, 3)
        self._bias = np.concatenate([gyro, self.rng.normal(0.0, s.accel_initial_bias, 3)])
        self._buffer: deque = deque()
        self.bias_history: list[tuple[int, np.ndarray, np.ndarray]] = []
        self.quantisation_error: dict[int, np.ndarray] = {}  # sample -> (drive, tilt) reading minus angle [rad]

    def true_measurement(self, x, u_prev) -> np.ndarray:
        """The noise-free measurement of state *x* with torques *u_prev* held."""
        args = self._sensor.args
        args[0][:] = np.asarray(x, dtype=float).ravel()
        args[1][:] = np.asarray(u_prev, dtype=float).ravel()
        self._sensor()
        return self._sensor.res[0].copy()

    def sample(self, k: int, x, u_prev) -> tuple[int, np.ndarray] | None:
        """Called at controller sample *k* with the true state *x* and the held torques *u_prev*:
        returns ``(sample_index, y)`` of the measurement that arrives now, or ``None``."""
        if k % self.decimation == 0:
            y = self.true_measurement(x, u_prev)
            n = y.size
            # the white noise, then the gyro's and the accelerometer's walks: one draw, the generator's order
            w = self.rng.standard_normal(n + 6)
            bias = self._bias
            y[:6] += bias
            self.bias_history.append((k, bias[:3].copy(), bias[3:].copy()))
            y += self._sigma * w[:n]
            q, step = self._quantised, self._steps
            exact = y[6:8].copy()
            y[q] = np.round(y[q] / step) * step
            self.quantisation_error[k] = y[6:8] - exact
            self._buffer.append((k, y))
            self._bias = bias + self._walk * w[n:]
        if self._buffer and self._buffer[0][0] + self.delay <= k:
            return self._buffer.popleft()
        return None


@functools.lru_cache(maxsize=32)
def compiled_sensor_function(model: SphereModel, sensors: SensorConfig):
    """:func:`~spherectl.estimation.sensors.sensor_function` as generated C (module docstring), loaded once
    per process; the virtual machine's Function without a C compiler."""
    fn = sensor_function(model, sensors)
    try:
        loaded, _, _ = compile_functions([fn], name="sensor_stream", flags=("-O2",))
    except (CompilerNotFoundError, RuntimeError):
        return fn
    return loaded[fn.name()]


class ProcessNoise:
    """Random jumps of the analysis-chart speeds of the *plant* (simulation chart) state (module docstring).

    Parameters
    ----------
    plant : SphereModel
        The simulation-chart model whose states are jumped.
    analysis : SphereModel
        The analysis-chart model (same joints) whose speeds carry the noise.
    params : RobotParams
        The plant's parameters (the charts' conversions need the shell radius).
    density : float
        [rad/s^2/sqrt(Hz)] ``q``, >= 0 (0: no jumps).
    sample_time : float
        [s] the interval between jumps, ``Ts``.
    seed : int
        Seeds the generator (restarted by :meth:`reset`).
    speeds : sequence of str
        The analysis-chart speeds that are jumped (default all five).
    """

    SPEEDS: tuple[str, ...] = ("lean_rate", "axle_rate", "normal_rate", "pendulum_pitch_rate", "tilt_rate")

    def __init__(self, plant: SphereModel, analysis: SphereModel, params: RobotParams, density: float,
                 sample_time: float, *, seed: int = 0, speeds=SPEEDS):
        if not (math.isfinite(density) and density >= 0.0):
            raise ParameterError(f"process noise density = {density!r} rad/s^2/sqrt(Hz) must be a finite number >= 0")
        self.plant, self.analysis, self.params = plant, analysis, params
        # the charts' conversions fused on the physical readers' buffers: the same operations, the same numbers
        self._to_analysis = SimulationToAnalysis(plant, analysis, params)
        self._to_simulation = AnalysisToSimulation(plant, analysis, params)
        self.density, self.sample_time, self.seed = float(density), float(sample_time), int(seed)
        self._speeds = [analysis.state_names.index(name) for name in speeds]
        n_speeds = len(self.SPEEDS)
        # the simulation chart's speeds (omega, joint rates) are its last entries, as the analysis chart's
        self._plant_speeds = slice(len(plant.state_names) - n_speeds, None)
        self.reset()

    def reset(self) -> None:
        """Restart the generator from the seed."""
        self.rng = np.random.default_rng(self.seed)

    def __call__(self, x) -> np.ndarray:
        """*x* with its speeds jumped by one sample's noise (its configuration unchanged)."""
        x = np.asarray(x, dtype=float).ravel()
        w = self.density * math.sqrt(self.sample_time) * self.rng.standard_normal(len(self._speeds))
        xa = self._to_analysis(x)
        xa[self._speeds] += w
        jumped = self._to_simulation(xa)
        out = x.copy()
        out[self._plant_speeds] = jumped[self._plant_speeds]
        return out
