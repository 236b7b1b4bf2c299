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
   reading of a counter zeroed at a count boundary shifted by half a count);
4. delivers it ``delay = ceil(latency / Ts)`` controller samples later (the latency rounded up to
   whole controller samples: the sample is used at the first controller tick after it arrives).

Everything random comes from one ``numpy.random.Generator`` seeded at construction, so a run is
reproducible.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..exceptions import ParameterError
from ..model.params import RobotParams
from ..model.sphere import SphereModel
from .config import SensorConfig
from .sensors import sensor_function

__all__ = ["SensorStream", "sample_schedule"]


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
                 seed: int = 0):
        self.model, self.sensors = model, sensors
        self._fn = sensor_function(model, sensors)
        self._p = params.to_vector()
        self._c = np.zeros(len(model.constants))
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
        self.reset()

    def reset(self) -> None:
        """Draw new turn-on biases and empty the latency buffer (the generator restarts from the seed)."""
        s = self.sensors
        self.rng = np.random.default_rng(self.seed)
        self.gyro_bias = self.rng.normal(0.0, s.gyro_initial_bias, 3)
        self.accel_bias = self.rng.normal(0.0, s.accel_initial_bias, 3)
        self._buffer: deque = deque()
        self.bias_history: list[tuple[int, np.ndarray, np.ndarray]] = []

    def true_measurement(self, x, u_prev) -> np.ndarray:
        """The noise-free measurement of state *x* with torques *u_prev* held."""
        return np.asarray(self._fn(x, u_prev, self._p, self._c)[0]).ravel()

    def sample(self, k: int, x, u_prev) -> tuple[int, np.ndarray] | None:
        """Called at controller sample *k* with the true state *x* and the held torques *u_prev*:
        returns ``(sample_index, y)`` of the measurement that arrives now, or ``None``."""
        if k % self.decimation == 0:
            s = self.sensors
            y = self.true_measurement(x, u_prev)
            y[0:3] += self.gyro_bias
            y[3:6] += self.accel_bias
            self.bias_history.append((k, self.gyro_bias.copy(), self.accel_bias.copy()))
            y += self._sigma * self.rng.standard_normal(y.size)
            q = self._lsb > 0
            y[q] = np.round(y[q] / self._lsb[q]) * self._lsb[q]
            self._buffer.append((k, y))
            dt = s.sample_time
            self.gyro_bias = self.gyro_bias + s.gyro_bias_random_walk * math.sqrt(dt) * self.rng.standard_normal(3)
            self.accel_bias = self.accel_bias + s.accel_bias_random_walk * math.sqrt(dt) * self.rng.standard_normal(3)
        if self._buffer and self._buffer[0][0] + self.delay <= k:
            return self._buffer.popleft()
        return None
