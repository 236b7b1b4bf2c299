"""The ``[sensors]`` and ``[estimator]`` tables of a design file: what the robot measures and how it filters.

``[sensors]`` describes the hardware (defaults: a BMI088/MPU-6050-class IMU and 4096-count
encoders, figures and sources in docs/guide/estimation.md)::

    [sensors]
    imu_body = "pendulum"            # "shell" or "pendulum": the body the IMU is fixed to
    imu_position = [0.0, 0.0, -0.05] # [m] in that body's frame (pendulum: from the joint at the shell centre)
    sample_rate = 200.0              # [Hz] every sensor is sampled at this rate
    latency = 0.0                    # [s] from sampling to the estimator
    gyro_noise_density = 2.4e-4      # [rad/s/sqrt(Hz)]
    gyro_bias_random_walk = 4e-5     # [rad/s^2/sqrt(Hz)]
    gyro_initial_bias = 0.0175       # [rad/s] one sigma of the turn-on bias, each axis
    gyro_lsb = 1.065e-3              # [rad/s] quantum (+-2000 deg/s over 16 bits)
    accel_noise_density = 1.7e-3     # [m/s^2/sqrt(Hz)]
    accel_bias_random_walk = 6e-4    # [m/s^3/sqrt(Hz)]
    accel_initial_bias = 0.0         # [m/s^2] one sigma after calibration, each axis
    accel_lsb = 4.79e-3              # [m/s^2] quantum (+-16 g over 16 bits)
    encoder_counts = 4096            # counts per revolution of the drive and the tilt encoder
    current = false                  # also measure the motor currents (torque / torque_constant)
    torque_constant = 0.1            # [N m/A]
    current_noise = 0.01             # [A] one sigma

``[estimator]`` chooses the filter::

    [estimator]
    kind = "ekf"                     # "ekf" (extended Kalman filter) or "steady" (scheduled constant gain)
    process_noise = 0.005            # [rad/s^2/sqrt(Hz)] white angular-acceleration noise on every speed
    inflation_quantile = 0.999       # EKF: a push detected on an innovation beyond this chi-square quantile
    impulse_sigma = 10.0             # [N s] EKF: one sigma of the unknown horizontal impulse of a detected push
    initial_angle_sigma_deg = 0.5    # one sigma of the initial angle errors (docs/guide/estimation.md: why not 2)
    initial_rate_sigma_deg_s = 5.0   # one sigma of the initial rate errors
    transition_jacobian = "exact"    # "exact" or "linearised": F of the EKF's covariance prediction
                                     # (spherectl.estimation.model: "linearised" is a quarter of the cost,
                                     # equal at steady motions, 0.1-0.2 % of F - I off them)
    encoder_quantisation = "white"   # "white" or "markov": the encoders' rounding error fused as white noise
                                     # of variance q^2 / 12, or carried as one Gauss-Markov state per encoder
                                     # (spherectl.estimation.model, "Encoder quantisation")

The noise figures become the discrete covariances by the convention of the IEEE 952 / Kalibr
IMU model: a white noise of density ``N`` sampled at ``fs`` has the standard deviation ``N
sqrt(fs)``; a bias random walk of density ``Nb`` grows by ``Nb sqrt(Ts)`` a step; a quantum
``q`` adds the variance ``q^2 / 12``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping

from ..exceptions import ParameterError
from ..schema import boolean, check_table, integer, number, number_list, string

__all__ = ["SensorConfig", "EstimatorConfig", "SENSOR_SCHEMA", "ESTIMATOR_SCHEMA", "ESTIMATOR_KINDS", "IMU_BODIES",
           "TRANSITION_JACOBIAN_KINDS", "QUANTISATION_MODELS"]

IMU_BODIES: tuple[str, ...] = ("shell", "pendulum")
ESTIMATOR_KINDS: tuple[str, ...] = ("ekf", "steady")
TRANSITION_JACOBIAN_KINDS: tuple[str, ...] = ("exact", "linearised")
QUANTISATION_MODELS: tuple[str, ...] = ("white", "markov")

SENSOR_SCHEMA = {
    "imu_body": string(IMU_BODIES),
    "imu_position": number_list("m", -10.0, 10.0, min_len=3),
    "sample_rate": number("Hz", 0.0, 1e5, low_open=True),
    "latency": number("s", 0.0, 1.0),
    "gyro_noise_density": number("rad/s/sqrt(Hz)", 0.0, 1.0),
    "gyro_bias_random_walk": number("rad/s^2/sqrt(Hz)", 0.0, 1.0),
    "gyro_initial_bias": number("rad/s", 0.0, 1.0),
    "gyro_lsb": number("rad/s", 0.0, 1.0),
    "accel_noise_density": number("m/s^2/sqrt(Hz)", 0.0, 10.0),
    "accel_bias_random_walk": number("m/s^3/sqrt(Hz)", 0.0, 10.0),
    "accel_initial_bias": number("m/s^2", 0.0, 10.0),
    "accel_lsb": number("m/s^2", 0.0, 10.0),
    "encoder_counts": integer(4, 2 ** 31, unit="counts/rev"),
    "current": boolean(),
    "torque_constant": number("N m/A", 0.0, 100.0, low_open=True),
    "current_noise": number("A", 0.0, 100.0),
}
"""The ``[sensors]`` table (:mod:`spherectl.schema`)."""

ESTIMATOR_SCHEMA = {
    "kind": string(ESTIMATOR_KINDS),
    "process_noise": number("rad/s^2/sqrt(Hz)", 0.0, 1e3, low_open=True),
    "initial_angle_sigma_deg": number("deg", 0.0, 90.0, low_open=True),
    "initial_rate_sigma_deg_s": number("deg/s", 0.0, 1e3, low_open=True),
    "inflation_quantile": number("", 0.5, 1.0, low_open=True, high_open=True),
    "impulse_sigma": number("N s", 0.0, 1e3, low_open=True),
    "transition_jacobian": string(TRANSITION_JACOBIAN_KINDS),
    "encoder_quantisation": string(QUANTISATION_MODELS),
}
"""The ``[estimator]`` table (:mod:`spherectl.schema`)."""


@dataclass(frozen=True)
class SensorConfig:
    """The sensors of the robot (see the module docstring for every field, its unit and default)."""

    imu_body: str = "pendulum"
    imu_position: tuple[float, float, float] = (0.0, 0.0, -0.05)
    sample_rate: float = 200.0
    latency: float = 0.0
    gyro_noise_density: float = 2.4e-4
    gyro_bias_random_walk: float = 4e-5
    gyro_initial_bias: float = 0.0175
    gyro_lsb: float = 1.065e-3
    accel_noise_density: float = 1.7e-3
    accel_bias_random_walk: float = 6e-4
    accel_initial_bias: float = 0.0
    accel_lsb: float = 4.79e-3
    encoder_counts: int = 4096
    current: bool = False
    torque_constant: float = 0.1
    current_noise: float = 0.01

    def __post_init__(self) -> None:
        if self.imu_body not in IMU_BODIES:
            raise ParameterError(f"[sensors] imu_body = {self.imu_body!r} is not one of {', '.join(IMU_BODIES)}")
        pos = tuple(float(v) for v in self.imu_position)
        if len(pos) != 3 or not all(math.isfinite(v) for v in pos):
            raise ParameterError(f"[sensors] imu_position = {list(self.imu_position)!r} must be 3 finite numbers in m")
        object.__setattr__(self, "imu_position", pos)
        if not (math.isfinite(self.sample_rate) and self.sample_rate > 0):
            raise ParameterError(f"[sensors] sample_rate = {self.sample_rate!r} Hz must be a finite number > 0")
        for name in ("latency", "gyro_noise_density", "gyro_bias_random_walk", "gyro_initial_bias", "gyro_lsb",
                     "accel_noise_density", "accel_bias_random_walk", "accel_initial_bias", "accel_lsb",
                     "current_noise"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(f"[sensors] {name} = {value!r} must be a finite number >= 0")
        if int(self.encoder_counts) != self.encoder_counts or self.encoder_counts < 4:
            raise ParameterError(f"[sensors] encoder_counts = {self.encoder_counts!r} must be an integer >= 4")

    @property
    def sample_time(self) -> float:
        """[s] ``1 / sample_rate``."""
        return 1.0 / self.sample_rate

    @property
    def encoder_quantum(self) -> float:
        """[rad] one encoder count."""
        return 2.0 * math.pi / self.encoder_counts

    def gyro_sigma(self) -> float:
        """[rad/s] standard deviation of one gyro sample's white noise, ``N sqrt(fs)``."""
        return self.gyro_noise_density * math.sqrt(self.sample_rate)

    def accel_sigma(self) -> float:
        """[m/s^2] standard deviation of one accelerometer sample's white noise, ``N sqrt(fs)``."""
        return self.accel_noise_density * math.sqrt(self.sample_rate)

    def measurement_variances(self) -> list[float]:
        """Variance of every measurement in :func:`~spherectl.estimation.sensors.measurement_names`
        order: white noise plus the quantisation ``q^2 / 12``. (An encoder's quantisation error is not
        white -- it holds while a slow tilt stays within a count --, so fused as white it leaves the filter
        somewhat overconfident in the tilt: NEES per state about 2 in the push runs; ``q^2 / 3`` fixed the
        tilt but made the whole filter pessimistic, mean NEES/n 0.63 and NIS/m 0.80 against 0.84 and 0.99.)"""
        gyro = self.gyro_sigma() ** 2 + self.gyro_lsb ** 2 / 12.0
        accel = self.accel_sigma() ** 2 + self.accel_lsb ** 2 / 12.0
        enc = self.encoder_quantum ** 2 / 12.0
        out = [gyro] * 3 + [accel] * 3 + [enc] * 2
        if self.current:
            out += [self.current_noise ** 2] * 2
        return out

    def to_dict(self) -> dict:
        """Plain dict (the ``[sensors]`` table)."""
        d = asdict(self)
        d["imu_position"] = list(self.imu_position)
        return d

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, *, source: str = "design file") -> "SensorConfig":
        """Build from a ``[sensors]`` table; unknown keys and bad values raise one line naming them."""
        if data is None:
            return cls()
        values = check_table(data, SENSOR_SCHEMA, where=source, name="sensors")
        if "encoder_counts" in values:
            values["encoder_counts"] = int(values["encoder_counts"])
        try:
            return cls(**values)
        except ParameterError as exc:
            raise ParameterError(f"{source}: {exc}") from None


@dataclass(frozen=True)
class EstimatorConfig:
    """The state estimator of an output-feedback design (module docstring)."""

    kind: str = "ekf"
    process_noise: float = 0.005
    initial_angle_sigma_deg: float = 0.5
    initial_rate_sigma_deg_s: float = 5.0
    inflation_quantile: float | None = 0.999
    transition_jacobian: str = "exact"
    encoder_quantisation: str = "white"
    impulse_sigma: float = 10.0
    sensors: SensorConfig = field(default_factory=SensorConfig)

    def __post_init__(self) -> None:
        if self.kind not in ESTIMATOR_KINDS:
            raise ParameterError(f"[estimator] kind = {self.kind!r} is not one of {', '.join(ESTIMATOR_KINDS)}")
        if self.transition_jacobian not in TRANSITION_JACOBIAN_KINDS:
            raise ParameterError(f"[estimator] transition_jacobian = {self.transition_jacobian!r} is not one of "
                                 f"{', '.join(TRANSITION_JACOBIAN_KINDS)}")
        if self.encoder_quantisation not in QUANTISATION_MODELS:
            raise ParameterError(f"[estimator] encoder_quantisation = {self.encoder_quantisation!r} is not one of "
                                 f"{', '.join(QUANTISATION_MODELS)}")
        for name in ("process_noise", "initial_angle_sigma_deg", "initial_rate_sigma_deg_s", "impulse_sigma"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"[estimator] {name} = {value!r} must be a finite number > 0")
        q = self.inflation_quantile
        if q is not None and not (0.5 < q < 1.0):
            raise ParameterError(f"[estimator] inflation_quantile = {q!r} must lie in (0.5, 1)")

    def to_dict(self) -> dict:
        """Plain dict: the ``[estimator]`` table with the ``sensors`` table inside."""
        d = {k: getattr(self, k) for k in ("kind", "process_noise", "initial_angle_sigma_deg",
                                           "initial_rate_sigma_deg_s", "transition_jacobian",
                                           "encoder_quantisation", "impulse_sigma")}
        if self.inflation_quantile is not None:
            d["inflation_quantile"] = self.inflation_quantile
        d["sensors"] = self.sensors.to_dict()
        return d

    @classmethod
    def from_tables(cls, estimator: Mapping[str, Any] | None, sensors: Mapping[str, Any] | None, *,
                    source: str = "design file") -> "EstimatorConfig | None":
        """The config of a design file's ``[estimator]`` and ``[sensors]`` tables; ``None`` when the file
        has neither (a full-state design). ``[sensors]`` alone takes the default estimator."""
        if estimator is None and sensors is None:
            return None
        values = {} if estimator is None else check_table(estimator, ESTIMATOR_SCHEMA, where=source, name="estimator")
        try:
            return cls(sensors=SensorConfig.from_mapping(sensors, source=source), **values)
        except ParameterError as exc:
            raise ParameterError(f"{source}: {exc}") from None
