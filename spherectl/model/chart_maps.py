"""State conversions between the simulation and the analysis chart, fused, for one parameter set.

``plant.from_physical(analysis.physical_reader(params)(x_analysis), params)`` and the way back build a
:class:`~spherectl.model.charts.PhysicalState` between the two charts (its arrays copied out of the
reader's buffers, a frozen dataclass, the chart's lists of numbers and the dispatch through the model);
an output-feedback loop converts the truth and the estimate at every sample, and that round trip was
most of its per-sample Python. :class:`SimulationToAnalysis` and :class:`AnalysisToSimulation` do the
same conversions on the readers' output buffers directly, **with the same floating-point operations in
the same order** (the same numpy calls -- trigonometry, the 3x3 products on arrays of the same memory
layout, so the same BLAS routines -- and the scalar arithmetic of the charts on the same numbers), so
their results are the generic chain's bit for bit (``tests/test_estimation_log.py`` compares them on
closed-loop and random states).

They apply to the models with both joints free and nothing else (no gimbal, no rotors): the states of
:func:`~spherectl.model.sphere.simulation_model` and of the estimator's analysis-chart model. For any
other pair of models they fall back to the generic chain (the same results, at its cost).
"""

from __future__ import annotations

import numpy as np

from .params import RobotParams
from .rotations import np_matrix_to_quat
from .sphere import SphereModel

__all__ = ["SimulationToAnalysis", "AnalysisToSimulation", "SIMULATION_STATES", "ANALYSIS_STATES"]

SIMULATION_STATES = ("x", "y", "quat_w", "quat_x", "quat_y", "quat_z", "drive_angle", "tilt",
                     "omega_x", "omega_y", "omega_z", "drive_rate", "tilt_rate")
"""The simulation chart's states with both joints free, which the fused conversions take and give."""

ANALYSIS_STATES = ("x", "y", "heading", "lean", "spin", "pendulum_pitch", "tilt",
                   "lean_rate", "axle_rate", "normal_rate", "pendulum_pitch_rate", "tilt_rate")
"""The analysis chart's states with both joints free, which the fused conversions take and give."""


class SimulationToAnalysis:
    """``analysis.from_physical(plant.physical_reader(params)(x), params)`` for simulation-chart states *x*
    of *plant* (module docstring): the analysis-chart state (12 entries), a new array per call."""

    def __init__(self, plant: SphereModel, analysis: SphereModel, params: RobotParams):
        self.plant, self.analysis, self.params = plant, analysis, params
        self._reader = plant.physical_reader(params)
        self.fused = _fusable(plant, analysis)
        # Rz(psi) and Rx(phi) as np_rot_z and np_rot_x build them (C-ordered), refilled per call
        self._rz, self._rx = np.eye(3), np.eye(3)

    def __call__(self, x) -> np.ndarray:
        if not self.fused:
            return self.analysis.from_physical(self._reader(x), self.params)
        self._reader.load(x)
        centre, rotation, omega, alpha, beta, alpha_dot, beta_dot = self._reader.evaluate_loaded()
        # charts._analysis_from_physical on the reader's outputs; rotations.np_euler_zxy first
        r = rotation.tolist()
        phi = np.arcsin(min(max(r[2][1], -1.0), 1.0))  # np.clip(r[2, 1], -1.0, 1.0): the same number
        psi = float(np.arctan2(-r[0][1], r[1][1]))
        theta = float(np.arctan2(-r[2][0], r[2][2]))
        phi = float(phi)
        rz, rx = self._rz, self._rx
        c, s = np.cos(psi), np.sin(psi)  # np_rot_z(psi)
        rz[0, 0], rz[0, 1], rz[1, 0], rz[1, 1] = c, -s, s, c
        c, s = np.cos(phi), np.sin(phi)  # np_rot_x(phi)
        rx[1, 1], rx[1, 2], rx[2, 1], rx[2, 2] = c, -s, s, c
        frame_a = rz @ rx
        w0, w1, w2 = (frame_a.T @ omega.ravel()).tolist()
        theta_dot = w1 - w2 * float(np.tan(phi))
        cx, cy = centre[0, 0], centre[1, 0]
        return np.array([cx, cy, psi, phi, theta, theta + float(alpha[0, 0]), float(beta[0, 0]),
                         w0, w1, w2, theta_dot + float(alpha_dot[0, 0]), float(beta_dot[0, 0])])


class AnalysisToSimulation:
    """``plant.from_physical(analysis.physical_reader(params)(x), params)`` for analysis-chart states *x*
    (module docstring): the simulation-chart state of *plant* (13 entries), a new array per call. A caller
    that has the analysis state's entries elsewhere (the estimator's state) writes them into :attr:`input`
    in place and calls :meth:`convert`."""

    def __init__(self, plant: SphereModel, analysis: SphereModel, params: RobotParams):
        self.plant, self.analysis, self.params = plant, analysis, params
        self._reader = analysis.physical_reader(params)
        self.fused = _fusable(plant, analysis)
        self.input = self._reader.load(np.zeros(analysis.nx))  # the bound analysis state (:meth:`convert`)

    def __call__(self, x) -> np.ndarray:
        if not self.fused:
            return self.plant.from_physical(self._reader(x), self.params)
        self._reader.load(x)
        return self.convert()

    def convert(self) -> np.ndarray:
        """The simulation-chart state of the analysis state in :attr:`input`."""
        if not self.fused:
            return self.plant.from_physical(self._reader(self.input.copy()), self.params)
        centre, rotation, omega, alpha, beta, alpha_dot, beta_dot = self._reader.evaluate_loaded()
        # charts._simulation_from_physical on the reader's outputs: the rotation C-ordered as the
        # PhysicalState's copy, so that R.T @ omega is the same BLAS product
        rot = rotation.copy()
        q = np_matrix_to_quat(rot).tolist()
        o0, o1, o2 = (rot.T @ omega.ravel()).tolist()
        return np.array([centre[0, 0], centre[1, 0], *q, float(alpha[0, 0]), float(beta[0, 0]),
                         o0, o1, o2, float(alpha_dot[0, 0]), float(beta_dot[0, 0])])


def _fusable(plant: SphereModel, analysis: SphereModel) -> bool:
    """Whether the fused conversions apply to *plant* and *analysis* (their states are
    :data:`SIMULATION_STATES` and :data:`ANALYSIS_STATES`); else the generic chain runs."""
    return tuple(plant.state_names) == SIMULATION_STATES and tuple(analysis.state_names) == ANALYSIS_STATES
