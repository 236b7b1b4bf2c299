"""The output-feedback loop: plant -> sensors -> estimator -> controller -> actuators.

:class:`OutputFeedback` is a :class:`~spherectl.simulation.controller.Controller` that wraps any
full-state controller (the scheduled LQR, the MPCs). The simulator hands it the true
simulation-chart state ``x`` at every sample, as to any controller; it never passes ``x`` on.
Instead, at sample ``k``:

1. the :class:`~spherectl.estimation.noise.SensorStream` samples the plant (noise, bias,
   quantisation) and delivers the measurement taken ``delay`` samples ago, if one arrives;
2. the filter (:class:`~spherectl.estimation.filters.ExtendedKalmanFilter` or the constant-gain
   :class:`~spherectl.estimation.filters.SteadyStateFilter`) fuses it, at the time it was taken
   (the filter runs ``delay`` samples behind), then the estimate is predicted to now with the
   torques sent since (the standard compensation of a known latency);
3. the estimate is turned into a simulation-chart state (analysis chart -> physical state ->
   simulation chart) and given to the wrapped controller, whose torques go to the plant;
4. the filter is predicted one sample with the torques of its own time.

**Initial estimate.** The estimate starts at the true state plus an error drawn from the initial
covariance (seeded), the biases at zero (their truth drawn by the stream): an honest start, and
the one the NEES test needs. The heading is the exception: without a compass there is no absolute
heading, so it is defined by the start -- the robot's heading at power-on is the zero of every heading
reference -- and its estimate starts exact (variance :data:`HEADING_START_VARIANCE`), then
dead-reckons. (Started with a 2 degree error instead, the heading-step and figure-eight criteria
failed by that error alone, which no sensor here can remove.)

**Simulated process noise** (``plant_process_noise`` [rad/s^2/sqrt(Hz)], default 0: none): the
plant's analysis-chart speeds jump by a white angular acceleration of that density between samples
(:class:`~spherectl.estimation.noise.ProcessNoise`, through the simulator's
:meth:`~spherectl.simulation.controller.Controller.plant_disturbance` hook), the jump before sample
``k`` landing in the truth the sensors see at ``k``. At the filter's own ``process_noise`` the truth
moves exactly as the filter's model says (the speed block of ``Q``), which is what the Monte Carlo
consistency check runs on; the default plant is deterministic.

The loop keeps a log (:attr:`OutputFeedback.log`) of every update: time, estimate, true state,
covariance diagonal, NEES and NIS. The true state includes the encoders' rounding errors when the
estimator carries them (the stream's :attr:`~spherectl.estimation.noise.SensorStream.quantisation_error`);
the NEES is the marginal ``e_m' P_mm^-1 e_m`` over
:attr:`~spherectl.estimation.model.EstimatorModel.nees_indices` (the plant states and biases, the
quantisation states left out: :mod:`spherectl.estimation.model`).
"""

from __future__ import annotations

import math

import numpy as np

from ..model.chart_maps import AnalysisToSimulation, SimulationToAnalysis
from ..model.params import RobotParams
from ..model.sphere import SphereModel
from ..simulation.controller import Controller
from .config import EstimatorConfig
from .model import ANGLE_STATES, EstimatorModel
from .noise import ProcessNoise, SensorStream

__all__ = ["OutputFeedback", "EstimationLog", "wrap_errors", "HEADING_START_VARIANCE"]

HEADING_START_VARIANCE = 1e-8
"""[rad^2] variance of the heading estimate at the start (the heading is defined by the start)."""


class EstimationLog:
    """Per-update records of an output-feedback run, one entry per fused measurement.

    The loop stores what each update leaves (:meth:`append`: time, estimate, truth, the covariance, NIS);
    the error's angle wrap, the one-sigma and the NEES are computed when the records are read
    (:meth:`arrays`), all updates at once -- the same operations on the same numbers as per update (the
    wrap and the square root element-wise, the NEES by one LAPACK ``gesv`` per update and a 1-D dot),
    so the same bits. ``state_names`` names the estimate's entries (the angle entries are wrapped) and
    ``nees_indices`` the states of the marginal NEES.
    """

    def __init__(self, state_names=(), nees_indices=None):
        self.state_names = list(state_names)
        self.nees_indices = list(range(len(self.state_names)) if nees_indices is None else nees_indices)
        self._t: list[float] = []
        self._z: list[np.ndarray] = []
        self._truth: list[np.ndarray] = []
        self._P: list[np.ndarray | None] = []
        self._nis: list[float] = []
        self._arrays: dict[str, np.ndarray] | None = None

    def append(self, t: float, z: np.ndarray, truth: np.ndarray, P: np.ndarray | None, nis: float) -> None:
        """Record one update: time [s], estimate *z*, true estimator state *truth* (arrays the log keeps:
        pass copies), covariance *P* (``None`` for a constant-gain filter: sigma, NEES and NIS ``nan``)."""
        self._t.append(t)
        self._z.append(z)
        self._truth.append(truth)
        self._P.append(P)
        self._nis.append(float("nan") if P is None else nis)
        self._arrays = None

    def __len__(self) -> int:
        return len(self._t)

    def _compute(self) -> dict[str, np.ndarray]:
        est = np.array(self._z)
        if not est.size:
            empty = np.array([])
            return {"t": empty, "estimate": est, "truth": np.array([]), "error": est, "sigma": np.array([]),
                    "nees": empty.copy(), "nis": empty.copy()}
        e = wrap_errors(est - np.array(self._truth), self.state_names)
        tru = est - e  # the truth the log reports: the estimate minus the wrapped error
        sigma = np.full(est.shape, np.nan)
        nees = np.full(len(self._t), np.nan)
        rows = [k for k, P in enumerate(self._P) if P is not None]
        if rows:
            P = np.array([self._P[k] for k in rows])
            m = self.nees_indices
            sigma[rows] = np.sqrt(np.maximum(np.diagonal(P, axis1=1, axis2=2), 0.0))
            em = np.ascontiguousarray(e[rows][:, m])  # contiguous rows, as e[m] of one update
            # gesv per update, as solve(P_mm, e_m); each solution a contiguous vector (the dot below is BLAS ddot
            # on unit strides, as for one update: a strided dot sums in another order; e[:, m] alone is not C-ordered)
            x = np.ascontiguousarray(np.linalg.solve(P[:, m][:, :, m], em[:, :, None])[:, :, 0])
            nees[rows] = [float(em[j] @ x[j]) for j in range(len(rows))]  # the 1-D dot of each update
        return {"t": np.array(self._t), "estimate": est, "truth": tru, "error": est - tru, "sigma": sigma,
                "nees": nees, "nis": np.array(self._nis)}

    def arrays(self) -> dict[str, np.ndarray]:
        """The records as arrays: ``t`` (K,), ``estimate``, ``truth``, ``error`` and ``sigma`` (K, nz),
        ``nees``, ``nis`` (K,) (computed once per set of records; the arrays are the caller's copies)."""
        if self._arrays is None:
            self._arrays = self._compute()
        return {k: v.copy() for k, v in self._arrays.items()}

    @property
    def t(self) -> list[float]:
        """[s] the update times."""
        return list(self._t)

    @property
    def estimate(self) -> list[np.ndarray]:
        """The filter's estimate after each update (one array of ``nz`` per update)."""
        return list(self.arrays()["estimate"])

    @property
    def truth(self) -> list[np.ndarray]:
        """The true estimator state at each update's sample, its angles on the estimate's branch (the
        estimate minus the wrapped error)."""
        return list(self.arrays()["truth"])

    @property
    def sigma(self) -> list[np.ndarray]:
        """The filter's one-sigma per estimator state after each update (NaN without a covariance)."""
        return list(self.arrays()["sigma"])

    @property
    def nees(self) -> list[float]:
        """The NEES of each update over the plant and bias states (``EstimatorModel.nees_indices``)."""
        return self.arrays()["nees"].tolist()

    @property
    def nis(self) -> list[float]:
        """The NIS of each update's innovation."""
        return self.arrays()["nis"].tolist()


def wrap_errors(error: np.ndarray, state_names) -> np.ndarray:
    """*error* with its angle entries wrapped to [-pi, pi)."""
    e = np.array(error, dtype=float)
    a = [i for i, name in enumerate(state_names) if name in ANGLE_STATES]
    e[..., a] = (e[..., a] + math.pi) % (2 * math.pi) - math.pi
    return e


class OutputFeedback(Controller):
    """A full-state *controller* run on the estimate of a filter fed by sensors (module docstring).

    Parameters
    ----------
    controller : Controller
        The full-state controller (simulation-chart state in, torques out).
    filter : ExtendedKalmanFilter or SteadyStateFilter
        Built on *estimator_model* with the design's (nominal) parameters.
    estimator_model : EstimatorModel
    plant : SphereModel
        The simulation-chart model of the plant (torque drive and tilt).
    params : RobotParams
        The parameters the estimator assumes (the plant may differ, as in the mismatch scenario).
    config : EstimatorConfig
    seed : int
        Seeds the sensor noise, the initial estimation error and the plant's process noise.
    plant_process_noise : float
        [rad/s^2/sqrt(Hz)] density of the simulated process noise on the plant (module docstring); 0: none.
    """

    def __init__(self, controller: Controller, filter, estimator_model: EstimatorModel, plant: SphereModel,
                 params: RobotParams, config: EstimatorConfig, *, seed: int = 0, plant_process_noise: float = 0.0):
        if abs(estimator_model.sample_time - controller.sample_time) > 1e-12:
            raise ValueError(f"the estimator's sample time {estimator_model.sample_time} s differs from the "
                             f"controller's {controller.sample_time} s")
        self.controller, self.filter, self.em = controller, filter, estimator_model
        self.plant, self.params, self.config = plant, params, config
        self.sample_time = controller.sample_time
        self.seed = int(seed)
        self.stream = SensorStream(plant, params, config.sensors, self.sample_time, seed=self.seed)
        self.process_noise = (ProcessNoise(plant, estimator_model.analysis, params, plant_process_noise,
                                           self.sample_time, seed=self.seed + 104729)
                              if plant_process_noise > 0.0 else None)
        self._pv = params.to_vector()
        self._drive = plant.index("drive_angle")
        # the charts' conversions fused on the physical readers' buffers: the same operations, the same numbers
        self._to_analysis = SimulationToAnalysis(plant, estimator_model.analysis, params)
        self._to_simulation = AnalysisToSimulation(plant, estimator_model.analysis, params)
        self._spin, self._pitch = estimator_model.index("spin"), estimator_model.index("pendulum_pitch")
        self._quantisation_indices = estimator_model.quantisation_indices
        self._n_plant = estimator_model.n_plant
        self._n_bias = estimator_model.nz - estimator_model.n_plant - len(estimator_model.quantisation_indices)
        self.reset()

    def reset(self) -> None:
        """Reset the controller, the sensors and the filter (the estimate starts at the next call)."""
        self.controller.reset()
        self.stream.reset()
        if self.process_noise is not None:
            self.process_noise.reset()
        self._rng = np.random.default_rng(self.seed + 7919)
        self._k = 0
        self._tf = 0
        self._u: list[np.ndarray] = []
        self._truth: list[np.ndarray] = []
        self.log = EstimationLog(self.em.state_names, self.em.nees_indices)

    # ------------------------------------------------------------------ conversions
    def true_estimator_state(self, x) -> np.ndarray:
        """The estimator state of the true plant state *x* with the stream's true biases (the rounding
        errors zero): ``em.from_analysis`` of its analysis-chart state, the entries copied in place."""
        xa = self._to_analysis(x)
        z = np.zeros(self.em.nz)
        n_plant, n_bias, stream = self._n_plant, self._n_bias, self.stream
        z[:n_plant] = xa if self.em.position else xa[2:]
        z[n_plant:n_plant + n_bias] = stream.biases[:n_bias]  # the gyro's, then the accelerometer's
        # the multi-turn drive angle: spin = pendulum_pitch - alpha, as the encoder counts it
        z[self._spin] = z[self._pitch] - float(x[self._drive])
        return z

    def simulation_state(self, z) -> np.ndarray:
        """The simulation-chart state of the estimate *z* (``em.to_analysis``'s entries written into the
        conversion's input)."""
        xa = self._to_simulation.input
        if self.em.position:
            xa[:] = z[:12]
        else:
            xa[:2] = 0.0
            xa[2:] = z[:10]
        return self._to_simulation.convert()

    # ------------------------------------------------------------------ the loop
    def plant_disturbance(self, t: float, x) -> np.ndarray | None:
        """The plant's state jumped by the simulated process noise before every sample but the first
        (module docstring); ``None`` without it."""
        if self.process_noise is None or self._k == 0:
            return None
        return self.process_noise(x)

    def __call__(self, t: float, x, reference) -> np.ndarray:
        k = self._k
        nu = len(self.plant.inputs)
        u_prev = self._u[-1] if self._u else np.zeros(nu)
        truth = self.true_estimator_state(x)
        self._truth.append(truth)
        if k == 0:
            p0 = self.em.initial_covariance(self.config)
            ih = self.em.index("heading")
            p0[ih, ih] = HEADING_START_VARIANCE
            z0 = truth + np.sqrt(np.diag(p0)) * self._rng.standard_normal(truth.size)
            z0[self.em.n_plant:] = 0.0  # the biases and the rounding errors: their mean
            self.filter.reset(z0, p0)
        arrived = self.stream.sample(k, x, u_prev)
        if arrived is not None:
            s, y = arrived
            u_at_sample = self._u[s - 1] if s >= 1 else np.zeros(nu)
            self.filter.update(y, u_at_sample)
            self._record(s, self._truth[s])
        z_now = self.filter.z
        for j in range(self._tf, k):
            z_now = np.asarray(self.em.step(z_now, self._u[j], self._pv)).ravel()
        u = np.asarray(self.controller(t, self.simulation_state(z_now), reference), dtype=float).ravel()
        self._u.append(u)
        if k - self.stream.delay >= 0:
            self.filter.predict(self._u[self._tf])
            self._tf += 1
        self._k += 1
        return u

    def _record(self, s: int, truth: np.ndarray) -> None:
        iq = self._quantisation_indices
        truth = truth.copy()
        if iq:
            truth[iq] = self.stream.quantisation_error[s]
        has_P = hasattr(self.filter, "P")
        self.log.append(s * self.sample_time, self.filter.z.copy(), truth,
                        self.filter.P.copy() if has_P else None, self.filter.nis() if has_P else float("nan"))
